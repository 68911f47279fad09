"""Conventions are decoded once: no module but the decode module compares a convention's value as a string.

pbrt's ``Create`` functions read a parameter's name once; here :mod:`shadecheck.scenes.forms` turns a
scene's ``[raster]`` conventions into typed forms, and every renderer and reference asks the forms.
This test parses every module of the package and fails on ``x.flat == "fragment"``,
``conv["clamp"] != "none"``, ``highlight in ("phong", ...)`` and the like anywhere else.
"""

from __future__ import annotations

import ast
from pathlib import Path

from shadecheck.scenes.conventions import CONVENTIONS

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("scenes", "shading", "raster", "raytrace", "validation", "shadecheck")
# The one module that asks "which value is this?", and the registry that spells the values.
ALLOWED = {"scenes/forms.py", "scenes/conventions.py"}


def _convention_named(node: ast.AST) -> str | None:
    """The convention a compared expression reads: ``x.flat``, ``x["flat"]``, ``flat``, ``x.get("flat")``."""
    name = None
    if isinstance(node, ast.Attribute):
        name = node.attr
    elif isinstance(node, ast.Name):
        name = node.id
    elif isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant):
        name = node.slice.value
    elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "get"
          and node.args and isinstance(node.args[0], ast.Constant)):
        name = node.args[0].value
    return name if isinstance(name, str) and name in CONVENTIONS else None


def _literals(node: ast.AST) -> list[str]:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return [node.value]
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return [v for e in node.elts for v in _literals(e)]
    return []


def string_comparisons(source: str) -> list[tuple[int, str, str]]:
    """(line, convention, value) of every comparison of a convention's value as a string literal."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Compare):
            continue
        operands = [node.left, *node.comparators]
        for a, b in zip(operands, operands[1:]):
            for subject, other in ((a, b), (b, a)):
                name = _convention_named(subject)
                if name is None:
                    continue
                for value in _literals(other):
                    if value in CONVENTIONS[name].choices:
                        found.append((node.lineno, name, value))
    return found


def package_modules():
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            yield path.relative_to(ROOT).as_posix(), path.read_text(encoding="utf-8")


def test_no_convention_value_is_compared_as_a_string_outside_the_decode_module():
    offenders = [f"{rel}:{line}: {name} compared with {value!r}"
                 for rel, text in package_modules() if rel not in ALLOWED
                 for line, name, value in string_comparisons(text)]
    assert not offenders, "decode it in scenes/forms.py instead:\n" + "\n".join(offenders)


def test_a_planted_comparison_is_found():
    planted = ("def per_pixel(mode, conv, raster):\n"
               "    a = conv.flat == 'fragment'\n"
               "    b = 'vertex' != raster['clamp']\n"
               "    c = raster.get('facing') in ('winding',)\n"
               "    d = mode == 'phong'\n"  # a shading mode, not a convention: allowed
               "    return conv.depth_cue_at == 'fragment' and a\n")
    assert string_comparisons(planted) == [(2, "flat", "fragment"), (3, "clamp", "vertex"),
                                           (4, "facing", "winding"), (6, "depth_cue_at", "fragment")]


def test_the_modules_are_found():
    names = {rel for rel, _ in package_modules()}
    assert {"raster/gl.py", "raster/software.py", "raytrace/model_reference.py", "shading/shade.py"} <= names
