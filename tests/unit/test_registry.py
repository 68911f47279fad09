"""The registry is the one place where mode, engine, convention, profile and policy names are listed.

Every package module is parsed; a tuple, list or set literal made only of two or more names of
one family, outside the registry modules, fails naming the file and line — the lists
that used to be copied into seven modules (the shading modes, the engine names, a convention's
values) cannot be copied again.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import shadecheck
from shadecheck.scenes.conventions import AREA_ESTIMATORS, CONVENTIONS, PROFILES, SHADING_MODES
from shadecheck.validation.engines import ENGINES, FLIP_POLICIES, Engine, engine, engine_modes, register
from tests.support import ROOT

PACKAGES = ("scenes", "shading", "raytrace", "raster", "validation", "shadecheck")
REGISTRY = {ROOT / "scenes" / "conventions.py", ROOT / "validation" / "engines.py"}


def families() -> dict[str, frozenset[str]]:
    out = {"shading modes": frozenset(SHADING_MODES), "engines": frozenset(ENGINES),
           "area estimators": frozenset(AREA_ESTIMATORS), "FLIP policies": frozenset(FLIP_POLICIES),
           "profiles": frozenset(PROFILES)}
    for name, c in CONVENTIONS.items():
        out[f"the values of the {name} convention"] = frozenset(c.choices)
    return out


def listed_names(tree: ast.AST):
    """(line, strings) of every collection literal in ``tree``."""
    for node in ast.walk(tree):
        if not isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            continue
        if all(isinstance(e, ast.Constant) and isinstance(e.value, str) for e in node.elts) and len(node.elts) >= 2:
            yield node.lineno, {e.value for e in node.elts}


def offenders(files, fams) -> list[str]:
    found = []
    for path in files:
        path = Path(path)
        for line, strings in listed_names(ast.parse(path.read_text(), str(path))):
            for family, names in fams.items():
                if len(strings) >= 2 and strings <= names:
                    found.append(f"{path.relative_to(ROOT)}:{line} lists {family} {sorted(strings & names)}")
    return found


def package_files():
    return [p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py")) if p not in REGISTRY]


def test_no_module_lists_registry_names_outside_the_registry():
    assert offenders(package_files(), families()) == []


def test_a_planted_copy_of_the_modes_is_found(tmp_path):
    planted = ROOT / "tests" / "_planted_registry_copy.py"
    planted.write_text('MODES = ("flat", "gouraud", "phong")\nROWS = ("raytrace", "threads")\n')
    try:
        found = offenders([planted], families())
    finally:
        planted.unlink()
    assert found == ["tests/_planted_registry_copy.py:1 lists shading modes ['flat', 'gouraud', 'phong']"]


def test_the_checked_tree_is_the_installed_package():
    assert Path(shadecheck.__file__).resolve().parent == ROOT / "shadecheck"
    assert len(package_files()) > 50


def test_every_engine_is_a_typed_record_with_its_facts():
    for name in ("raytrace", "raster", "gl", "opengl", "mitsuba"):
        record = engine(name)
        assert isinstance(record, Engine) and record.name == name
        assert set(record.modes) <= set(SHADING_MODES)
        assert set(record.conventions) <= set(CONVENTIONS)
        assert (record.default_mode is None) == (not record.modes)
    assert engine("raytrace").reference and engine("raytrace").modes == ()
    assert engine("opengl").modes == ("flat", "gouraud")[:len(engine("opengl").modes)]
    assert engine_modes("mitsuba") == ()


def test_a_registered_record_travels_and_a_bare_function_keeps_its_names_record(monkeypatch):
    monkeypatch.setitem(ENGINES, "gl", lambda scene, **kw: None)
    assert engine("gl").subpixel == "context" and callable(engine("gl").target)
    monkeypatch.delitem(ENGINES, "mine", raising=False)
    record = register(Engine("mine", "some.module:render", modes=("flat",), origin="external program"))
    try:
        assert engine("mine") == record and engine_modes("mine") == ("flat",)
    finally:
        ENGINES.pop("mine", None)


def test_unknown_engine_lists_the_known_ones():
    with pytest.raises(KeyError, match="expected one of: raytrace, raster, gl"):
        engine("nope")
