"""The project's limits on a function's shape, held on every module of the package (STYLE, issue 27).

No function takes more than 6 positional parameters; none outside the public API takes more than 10
parameters in all; no function's (or method's) body is above cyclomatic complexity 30. Complexity is
McCabe's, computed here from the syntax tree (1 + one per decision: ``if``/``elif``, a loop, an
``except``, a ``case``, a conditional expression, each extra operand of ``and``/``or``, each ``for``
and ``if`` of a comprehension; a nested function is a block of its own) so the test needs nothing
installed and gives the same number on every machine. It reads as radon's ``cc`` does within one or two.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("scenes", "shading", "raytrace", "raster", "validation", "shadecheck")

MAX_POSITIONAL = 6
MAX_PARAMETERS = 10
MAX_COMPLEXITY = 30

# The public API (``shadecheck.*`` of shadecheck/__init__.py): keyword-only convenience wrappers a user calls
# by name, exempt from the 10-parameter limit (never from the positional one). Each builds a request.
PUBLIC_API = {
    "validation/api.py": {"load_scene", "render", "compare", "compare_detailed", "validate", "run_validation",
                          "profiles"},
    "validation/tools.py": {"compare_image", "identify", "export", "crosscheck", "cost", "bench", "references",
                            "doctor", "list_scenes"},
    "validation/engines.py": {"engine"},
}

# Temporary: the renderer-side parameter chains (raster/, raytrace/, shading/) that another helper ("decode",
# issue 27.1) rewrites to take typed convention forms — left alone here so that the two branches do not edit the
# same signatures. The integrator removes these rows after merging that work; a row that no longer applies fails
# test_the_allow_list_names_only_functions_still_over_a_limit.
ALLOWED: set[tuple[str, str]] = set()  # (module, function) rows excused while a change is under way: none now


def modules() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def complexity(fn: ast.AST) -> int:
    """McCabe complexity of ``fn``'s own body (nested functions, classes and lambdas are their own blocks)."""
    score = 1
    stack = list(ast.iter_child_nodes(fn))
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)):
            continue
        if isinstance(node, (ast.If, ast.IfExp, ast.For, ast.AsyncFor, ast.While, ast.ExceptHandler)):
            score += 1
        elif isinstance(node, ast.BoolOp):
            score += len(node.values) - 1
        elif isinstance(node, ast.comprehension):
            score += 1 + len(node.ifs)
        elif isinstance(node, ast.match_case):
            score += 1
        stack.extend(ast.iter_child_nodes(node))
    return score


def parameters(fn: ast.FunctionDef | ast.AsyncFunctionDef, method: bool) -> tuple[int, int]:
    """(positional, all) named parameters of ``fn``, not counting a method's ``self`` or ``cls``."""
    a = fn.args
    positional = [p.arg for p in a.posonlyargs + a.args]
    if method and positional and positional[0] in ("self", "cls"):
        positional = positional[1:]
    return len(positional), len(positional) + len(a.kwonlyargs)


def functions(tree: ast.Module):
    """Every function and method in ``tree`` as (qualified name, node, is_method)."""
    out = []

    def walk(node, prefix, in_class):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = f"{prefix}{child.name}"
                out.append((name, child, in_class))
                walk(child, f"{name}.", False)
            elif isinstance(child, ast.ClassDef):
                walk(child, f"{prefix}{child.name}.", True)
            else:
                walk(child, prefix, in_class)

    walk(tree, "", False)
    return out


def violations() -> list[tuple[str, str, str]]:
    """(module, function, what) for every function over a limit."""
    found = []
    for path in modules():
        rel = path.relative_to(ROOT).as_posix()
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=rel)
        public = PUBLIC_API.get(rel, set())
        for name, fn, method in functions(tree):
            positional, total = parameters(fn, method)
            if positional > MAX_POSITIONAL:
                found.append((rel, name, f"{positional} positional parameters (at most {MAX_POSITIONAL})"))
            if total > MAX_PARAMETERS and name not in public:
                found.append((rel, name, f"{total} parameters (at most {MAX_PARAMETERS} outside the public API)"))
            cc = complexity(fn)
            if cc > MAX_COMPLEXITY:
                found.append((rel, name, f"cyclomatic complexity {cc} (at most {MAX_COMPLEXITY})"))
    return found


def test_no_function_is_over_the_limits():
    over = [f"{rel}:{name}: {what}" for rel, name, what in violations() if (rel, name) not in ALLOWED]
    assert not over, "functions over the project's limits:\n" + "\n".join(over)


def test_the_allow_list_names_only_functions_still_over_a_limit():
    still = {(rel, name) for rel, name, _ in violations()}
    stale = sorted(ALLOWED - still)
    assert not stale, f"remove these rows from ALLOWED, they are within the limits now: {stale}"


def test_the_public_api_list_names_real_functions():
    for rel, names in PUBLIC_API.items():
        tree = ast.parse((ROOT / rel).read_text(encoding="utf-8"))
        defined = {name for name, _, _ in functions(tree)}
        assert names <= defined, f"{rel}: not defined there: {sorted(names - defined)}"


@pytest.mark.parametrize("source, expected", [
    ("def f(a):\n    return a\n", 1),
    ("def f(a):\n    if a and a > 1 or a < -1:\n        return 1\n    elif a:\n        return 2\n"
     "    return [x for x in a if x]\n", 1 + 1 + 2 + 1 + 2),
    ("def f(a):\n    try:\n        pass\n    except ValueError:\n        pass\n    except KeyError:\n        pass\n"
     "    while a:\n        a = a - 1 if a else 0\n    def g():\n        if a:\n            pass\n", 1 + 2 + 1 + 1),
])
def test_complexity_counts_each_decision_once(source, expected):
    fn = ast.parse(source).body[0]
    assert complexity(fn) == expected


def test_a_planted_long_signature_is_found():
    tree = ast.parse("class C:\n    def m(self, a, b, c, d, e, f, g):\n        pass\n"
                     "def h(a, *, b, c, d, e, f, g, h, i, j, k):\n    pass\n")
    shapes = {name: parameters(fn, method) for name, fn, method in functions(tree)}
    assert shapes == {"C.m": (7, 7), "h": (1, 11)}
