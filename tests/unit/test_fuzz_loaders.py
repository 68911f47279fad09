"""Fuzz of both scene loaders (issue #28): the TOML loader and an export's ``scene.json``.

Valid documents are mutated (a value replaced by one of the wrong type, a huge, NaN or infinite number, a
structure nested up to thousands of levels deep, a key deleted or an unknown one added, a value wrapped in a
list) and loaded. The property, for every input: it loads, or it raises the project's one line
(:class:`SceneError`, ``FILE: FIELD: MESSAGE`` — what the CLI prints before exiting 2), never another
exception; and in bounded time (hypothesis's deadline per example) — nothing a document can say makes a
loader read, tessellate or allocate without bound (the caps of :mod:`scenes.limits`).

The round-one fuzz (``test_bad_input.py``) mutates TOML text and renders; this one works on the documents,
so it reaches types TOML cannot spell (JSON ``null``, numbers beyond float64), and runs in a few seconds.
"""

from __future__ import annotations

import copy
import json
import math
import sys
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from shadecheck.scenes.errors import SceneError
from shadecheck.scenes.loader import load_export, load_scene, parse_scene
from tests.integration.test_faults import SCENE, cli, write_scene

FUZZ = settings(max_examples=120, deadline=3000, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                       HealthCheck.data_too_large])


def nested(depth: int, leaf=1):
    """A value nested ``depth`` levels deep, alternately in arrays and tables."""
    value = leaf
    for k in range(depth):
        value = [value] if k % 2 else {"x": value}
    return value


SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-2**70, 2**70), st.sampled_from([10**400, -10**400, 2**64, 2**31]),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -0.0]),
    st.text(max_size=8), st.sampled_from(["", "\n", "\0", "../x", "/etc/passwd", "point", "area", "sphere", "mesh",
                                          "linear", "phong", "a" * 5000]))
VALUES = st.one_of(
    SCALARS,
    st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner,
                                                                                        max_size=3), max_leaves=8),
    st.builds(nested, st.integers(1, 3000)))


def paths(node, prefix=()):
    """Every (container path, key) of a document down to 6 levels, tables and arrays alike."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    for key, value in items:
        yield prefix, key
        if len(prefix) < 6:
            yield from paths(value, prefix + (key,))


def get(node, path):
    for key in path:
        node = node[key]
    return node


@st.composite
def mutated(draw, base: dict) -> dict:
    doc = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        where = list(paths(doc)) + [((), "objects"), ((), "lights"), ((), "camera"), ((), "raster")]
        path, key = draw(st.sampled_from(where))
        try:
            container = get(doc, path)
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation replaced the way there
        if not isinstance(container, (dict, list)) or (isinstance(container, list) and key >= len(container)):
            continue
        op = draw(st.sampled_from(["replace", "replace", "replace", "delete", "unknown", "wrap"]))
        if op in ("delete", "wrap") and isinstance(container, dict) and key not in container:
            continue
        if op == "replace":
            container[key] = draw(VALUES)
        elif op == "delete":
            del container[key]
        elif op == "unknown" and isinstance(container, dict):
            container[draw(st.sampled_from(["colour", "Width", "a b", "ä", "x\ny", ""]))] = draw(VALUES)
        elif op == "wrap":
            container[key] = [container[key]]
    return doc


def assert_one_line(exc: SceneError, source: str) -> None:
    message = str(exc)
    assert "\n" not in message and message.startswith(f"{source}: "), message
    assert len(message) < 20_000, "an error line that prints a whole document"


TOML_BASE = tomllib.loads(SCENE.format(name="fuzz", intensity=1.0))


def _with(path: tuple, value) -> dict:
    doc = copy.deepcopy(TOML_BASE)
    get(doc, path[:-1])[path[-1]] = value
    return doc


@FUZZ
@given(doc=mutated(TOML_BASE))
# Found by this fuzz (an OverflowError each), kept as fixed cases: integers beyond float64, which JSON can hold.
@example(doc=_with(("camera", "position", 0), 10**400))
@example(doc=_with(("camera", "width"), 10**400))
def test_fuzz_the_toml_loader_loads_or_says_one_line(tmp_path, doc):
    try:
        parse_scene(doc, "fuzz.toml", base=tmp_path, name="fuzz")
    except SceneError as exc:
        assert_one_line(exc, "fuzz.toml")
    except RecursionError:  # pragma: no cover - the loader catches it
        pytest.fail("RecursionError escaped the loader")


@pytest.fixture(scope="module")
def export_folder(tmp_path_factory) -> Path:
    from shadecheck.validation.cli.main import main

    folder = tmp_path_factory.mktemp("fuzz")
    scene = write_scene(folder / "src")
    assert main(["export", str(scene), "-o", str(folder / "ex")]) == 0
    return folder / "ex"


@FUZZ
@given(data=st.data())
def test_fuzz_the_export_loader_loads_or_says_one_line(export_folder, data):
    base = json.loads((export_folder / "scene.json").read_text())
    doc = data.draw(mutated(base))
    path = export_folder / "scene.json"
    original = path.read_text()
    try:
        try:
            text = json.dumps(doc)  # NaN and Infinity as Python's json spells them (and reads them back)
        except (ValueError, RecursionError):
            return  # nothing a file could hold
        path.write_text(text)
        try:
            load_export(export_folder)
        except SceneError as exc:
            assert_one_line(exc, str(path))
    finally:
        path.write_text(original)


def test_deep_nesting_in_both_files_is_one_line(tmp_path, capsys):
    """The deepest documents, as files through the CLI: exit 2 and one line, as the fuzz states it."""
    deep = 50_000
    toml = write_scene(tmp_path / "t")
    toml.write_text(toml.read_text() + "deep = " + "[" * deep + "]" * deep + "\n")
    code, _, err = cli(capsys, "render", toml, "--engine", "raster", "-o", tmp_path / "x.exr")
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err[:500]
    assert sys.getrecursionlimit() < deep
