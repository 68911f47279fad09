"""Profiles: named bundles of pipeline conventions, from the scene file, the command line, the API and the
pytest plugin to the judge (the model reference, the truth and the approximation's textbook distance).

These tests check the plumbing — which conventions reach the scene, the references, their store keys,
the settings and the outputs — not the rendered values of the conventions (checked in
tests/unit/test_conventions.py against closed forms).
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import shadecheck
from shadecheck.scenes.conventions import CONVENTIONS, EQUATION_CONVENTIONS, PROFILES
from shadecheck.scenes.errors import SceneError
from shadecheck.scenes.loader import loads_scene
from shadecheck.scenes.model import RasterConventions
from tests.support import ROOT

pytestmark = pytest.mark.subprocess

pytest_plugins = ["pytester"]

SCENE = """
name = "ball"
[camera]
position = [0, 0, 5]
look_at = [0, 0, 0]
width = 20
height = 15
[materials.m]
kd = 0.6
ka = 0.2
ks = 0.4
n = 12
[[objects]]
shape = "sphere"
material = "m"
subdivisions = 2
[ambient]
intensity = 0.1
[[lights]]
type = "point"
position = [2, 3, 4]
{light_extra}
{raster}
"""


def scene_text(raster: str = "", light_extra: str = "") -> str:
    return SCENE.format(raster=f"[raster]\n{raster}" if raster else "", light_extra=light_extra)


def scene_file(tmp_path, raster: str = "", light_extra: str = "", name: str = "ball.toml"):
    path = tmp_path / name
    path.write_text(scene_text(raster, light_extra))
    return path


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "shadecheck", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=600)


def exported_raster(tmp_path, scene, *options) -> tuple[dict, str]:
    out = tmp_path / "export"
    r = run("export", scene, "-o", out, *options)
    assert r.returncode == 0, r.stderr
    return json.loads((out / "scene.json").read_text())["raster"], r.stderr


# --- the registry ---------------------------------------------------------------------------------------

def test_every_profile_rule_is_a_known_convention_value_with_its_source():
    assert list(PROFILES)[:5] == ["textbook", "opengl-fixed-function", "threejs-phong", "threejs-lambert",
                                  "threejs-gouraud"]
    assert PROFILES["textbook"].conventions == {}
    for p in PROFILES.values():
        for name, value in p.conventions.items():
            assert value in CONVENTIONS[name].choices and value != CONVENTIONS[name].default, (p.name, name)
            assert p.sources.get(name), f"{p.name}.{name} has no source"
        assert set(p.sources) <= set(p.conventions), p.name
    assert set(EQUATION_CONVENTIONS) <= set(CONVENTIONS)


# --- the scene file ---------------------------------------------------------------------------------------

def test_the_profile_gives_every_value_and_a_single_key_overrides_it():
    plain = loads_scene(scene_text()).raster
    assert plain.profile == "textbook" and plain == RasterConventions()
    phong = loads_scene(scene_text('profile = "threejs-phong"')).raster
    assert phong.values() == PROFILES["threejs-phong"].values() and phong.profile == "threejs-phong"
    assert phong.overridden == {} and phong.describe() == "threejs-phong"
    mixed = loads_scene(scene_text('profile = "threejs-phong"\nclamp = "vertex"\nflat = "centroid"')).raster
    assert mixed.clamp == "vertex" and mixed.flat == "centroid"
    assert mixed.diffuse == "kd-over-pi" and mixed.fresnel == "schlick-sg"  # the rest is the profile's
    assert mixed.overridden == {"clamp": "vertex", "flat": "centroid"}
    assert mixed.describe() == "threejs-phong with clamp = vertex, flat = centroid"
    # the key order in the file does not matter
    assert loads_scene(scene_text('clamp = "vertex"\nflat = "centroid"\nprofile = "threejs-phong"')).raster == mixed


@pytest.mark.parametrize("value, shown", [('"threejs"', "'threejs'"), ("3", "3"), ('""', "''")])
def test_an_unknown_profile_in_the_file_is_one_line_naming_file_field_and_names(value, shown):
    with pytest.raises(SceneError) as e:
        loads_scene(scene_text(f"profile = {value}"), source="my.toml")
    text = str(e.value)
    assert text.startswith("my.toml: raster.profile: unknown profile ") and shown in text
    assert all(name in text for name in PROFILES) and "\n" not in text


def test_with_overrides_a_profile_replaces_the_set_and_single_conventions_override_it():
    scene = loads_scene(scene_text('profile = "threejs-lambert"\ninterpolation = "screen"'))
    assert scene.with_overrides(raster={"clamp": "vertex"}).raster.describe() == \
        "threejs-lambert with interpolation = screen, clamp = vertex"
    replaced = scene.with_overrides(raster={"profile": "threejs-phong"}).raster
    assert replaced == RasterConventions.from_profile("threejs-phong")  # the file's screen no longer applies
    kept = scene.with_overrides(raster={"profile": "threejs-phong", "interpolation": "screen"}).raster
    assert kept.interpolation == "screen" and kept.overridden == {"interpolation": "screen"}
    # the same through the sorted pairs the suite's tasks carry
    assert scene.with_overrides(raster=(("interpolation", "screen"), ("profile", "threejs-phong"))).raster == kept
    with pytest.raises(ValueError, match="raster.profile: unknown profile 'nope' .*threejs-gouraud"):
        scene.with_overrides(raster={"profile": "nope"})


# --- the command line -------------------------------------------------------------------------------------

def test_command_line_precedence_over_the_file(tmp_path):
    path = scene_file(tmp_path, 'profile = "threejs-lambert"\ninterpolation = "screen"')
    raster, err = exported_raster(tmp_path, path)
    assert raster["profile"] == "threejs-lambert" and raster["interpolation"] == "screen"
    assert raster["specular"] == "none"
    # a single flag over the file: the file's profile and keys stay
    raster, err = exported_raster(tmp_path, path, "--diffuse", "kd")
    assert (raster["profile"], raster["interpolation"], raster["diffuse"], raster["specular"]) == \
        ("threejs-lambert", "screen", "kd", "none")
    # --profile replaces the file's table (with a note naming what no longer applies) …
    raster, err = exported_raster(tmp_path, path, "--profile", "threejs-phong")
    assert {k: raster[k] for k in CONVENTIONS} == PROFILES["threejs-phong"].values()
    assert raster["profile"] == "threejs-phong"
    assert "interpolation = 'screen' no longer applies" in err and "--interpolation screen" in err
    # … and each single flag overrides the profile given beside it
    raster, err = exported_raster(tmp_path, path, "--profile", "threejs-phong", "--interpolation", "screen",
                                  "--fresnel", "none")
    assert (raster["profile"], raster["interpolation"], raster["fresnel"], raster["diffuse"]) == \
        ("threejs-phong", "screen", "none", "kd-over-pi")
    assert "no longer applies" not in err


@pytest.mark.parametrize("command", [
    ["render", "spheres", "-o", "x.exr"], ["validate", "spheres"], ["compare", "x.png", "spheres"],
    ["export", "spheres", "-o", "out"], ["references", "spheres"], ["cost", "spheres"]])
def test_an_unknown_profile_on_the_command_line_is_one_line_listing_the_names(tmp_path, command):
    r = run(*command, "--profile", "threejs", cwd=tmp_path)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--profile" in lines[0] and "'threejs'" in lines[0]
    assert all(name in lines[0] for name in PROFILES)
    assert not any(tmp_path.iterdir())  # nothing written


# --- shadecheck profiles ----------------------------------------------------------------------------------

def test_profiles_lists_each_profile_with_what_differs_and_its_sources():
    r = run("profiles")
    assert r.returncode == 0, r.stderr
    out = r.stdout
    for p in PROFILES.values():
        assert f"{p.name}: {p.description}" in out
        for source in p.sources.values():
            assert source in out
    assert "every convention at its textbook value" in out  # the textbook itself
    block = out.split("threejs-gouraud: ")[1]
    assert "specular" in block and "(textbook computed)" in block and "interpolation" not in block


def test_profiles_name_all_and_json():
    one = run("profiles", "opengl-fixed-function")
    assert one.returncode == 0 and "threejs" not in one.stdout
    assert one.stdout.count("(textbook ") == 3  # clamp, flat, highlight
    every = run("profiles", "opengl-fixed-function", "--all")
    assert all(name in every.stdout for name in CONVENTIONS) and "(as the textbook)" in every.stdout
    data = json.loads(run("profiles", "--json").stdout)
    assert data == shadecheck.profiles()
    assert list(data) == list(PROFILES)
    flat = data["threejs-phong"]["conventions"]["flat"]
    assert flat == {"value": "fragment", "textbook": "centroid", "differs": True, "equation": False,
                    "source": PROFILES["threejs-phong"].sources["flat"], "help": CONVENTIONS["flat"].help}
    assert data["threejs-phong"]["conventions"]["diffuse"]["equation"] is True
    assert data["textbook"]["default"] is True and data["textbook"]["conventions"] == {}
    bad = run("profiles", "threejs")
    assert bad.returncode == 2 and bad.stdout == "" and len(bad.stderr.strip().splitlines()) == 1
    assert "unknown profile 'threejs'" in bad.stderr and "threejs-lambert" in bad.stderr


# --- the Python API ---------------------------------------------------------------------------------------

def test_api_profiles_and_profile_keywords(tmp_path):
    assert shadecheck.profiles("threejs-gouraud", all_conventions=True)["threejs-gouraud"]["conventions"].keys() \
        == CONVENTIONS.keys()
    with pytest.raises(ValueError, match="unknown profile 'x'"):
        shadecheck.profiles("x")
    path = scene_file(tmp_path)
    scene = shadecheck.load_scene(path, profile="threejs-phong", raster={"clamp": "vertex"})
    assert scene.raster.describe() == "threejs-phong with clamp = vertex"
    with pytest.raises(ValueError, match="unknown profile"):
        shadecheck.load_scene(path, profile="x")
    result = shadecheck.render(path, engine="raster", shading="gouraud", profile="opengl-fixed-function")
    assert result.settings["raster"]["profile"] == "opengl-fixed-function"
    assert result.settings["raster"]["clamp"] == "vertex"
    with pytest.raises(ValueError, match="a profile applies when the reference is a scene"):
        shadecheck.compare(result.image, result.image, profile="threejs-phong")


def test_validate_takes_a_profile_and_reports_it(tmp_path):
    path = scene_file(tmp_path)
    run_ = shadecheck.validate([path], engines=["raster"], shadings=["gouraud"], profile="threejs-lambert",
                               store=tmp_path / "store", report=tmp_path / "report")
    (r,) = run_.results
    assert r.status == "pass", r.message
    assert r.test["settings"]["raster"]["profile"] == "threejs-lambert"
    c = run_.summary["results"][0]["comparison"]
    assert c["labels"]["conventions"] == "threejs-lambert"
    assert c["approximation"]["labels"]["truth"] == "threejs-lambert"
    assert c["approximation"]["truth_vs_textbook"]["label"] == "threejs-lambert"
    html = (tmp_path / "report" / "index.html").read_text()
    assert "Pipeline conventions: profile <b>threejs-lambert" in html
    assert "threejs-lambert truth vs textbook: rel RMSE" in html


# --- the judge --------------------------------------------------------------------------------------------

def _stated(result, raster: dict):
    result.settings = {**result.settings, "raster": raster}
    return result


def test_the_judge_applies_a_profile_the_test_states(tmp_path):
    """An engine that states only its profile (as the three.js engine does) is judged by the profile's model
    reference, the approximation against the profile's truth, with the textbook truth's distance beside it."""
    from shadecheck.validation.suite.judge import scene_as_tested

    path = scene_file(tmp_path)
    scene = shadecheck.load_scene(path)
    tested = scene_as_tested(scene, {"settings": {"raster": {"profile": "threejs-phong"}}})
    assert tested.raster == RasterConventions.from_profile("threejs-phong")
    test = _stated(shadecheck.render(scene, engine="raster", shading="flat"), {"profile": "threejs-phong"})
    judgement = shadecheck.validation.api.compare_detailed(test, scene, store=tmp_path / "store")
    c = judgement.comparison
    assert c.labels["conventions"] == "threejs-phong"
    by_variant = {r.variant: r for r in judgement.records}
    model = by_variant["flat"].metadata["settings"]["model"]
    # Every convention in the key but those of a sub-pixel grid, which apply only where one is set.
    assert set(CONVENTIONS) - set(model) == {"subpixel_bits", "subpixel_weights", "facing"}
    assert {k: model[k] for k in CONVENTIONS if k in model} == {
        k: v for k, v in PROFILES["threejs-phong"].values().items() if k in model}
    truths = [r for r in judgement.records if r.variant == "shadows"]
    assert len(truths) == 2  # the profile's truth and the textbook's
    profile_truth, textbook_truth = truths
    equation = {k: v for k, v in PROFILES["threejs-phong"].conventions.items() if k in EQUATION_CONVENTIONS}
    assert profile_truth.metadata["settings"]["equation"] == equation
    assert "equation" not in textbook_truth.metadata["settings"]
    a = c.approximation
    assert a.labels["truth"] == "threejs-phong" and a.labels["reference"] == profile_truth.path
    assert a.truth_distance is not None and a.truth_distance.label == "threejs-phong"
    assert "from the threejs-phong truth" in c.summary() and "threejs-phong truth vs textbook: rel RMSE" in c.summary()
    # a test that states the textbook (every engine of this project, by default) gets no such line
    plain = shadecheck.compare(shadecheck.render(scene, engine="raster", shading="flat"), scene,
                               store=tmp_path / "store")
    assert plain.approximation.truth_distance is None and plain.approximation.labels["truth"] == "textbook"
    assert plain.to_dict()["approximation"]["truth_vs_textbook"] is None
    assert "vs textbook" not in plain.summary() and "from the truth" in plain.summary()


def test_only_the_equation_conventions_reach_the_truth_and_its_key(tmp_path):
    from shadecheck.raytrace.renderer import render_settings
    from shadecheck.validation.suite.judge import truth_scene

    scene = shadecheck.load_scene(scene_file(tmp_path))
    # a pipeline that differs only in how it evaluates the equation has the textbook truth, same key
    evaluated = scene.with_overrides(raster={"profile": "opengl-fixed-function", "highlight": "scene"})
    assert truth_scene(evaluated).raster.equation_is_textbook
    assert render_settings(truth_scene(evaluated)) == render_settings(scene)
    # the textbook's keys are what they were: no profile name, no equation
    assert "equation" not in render_settings(scene) and "model" not in render_settings(scene, shading="phong")
    model = render_settings(scene.with_overrides(raster={"clamp": "vertex"}), shading="gouraud")["model"]
    assert "profile" not in model
    # the opengl engine names its profile in the conventions it states
    from shadecheck.raster.fixed_function import stated_conventions

    stated = stated_conventions(scene)
    assert stated["profile"] == "opengl-fixed-function" and stated["clamp"] == "vertex"


def test_a_single_equation_convention_on_the_textbook_is_measured_against_the_textbook(tmp_path):
    scene = shadecheck.load_scene(scene_file(tmp_path), raster={"highlight": "blinn-phong"})
    image = shadecheck.render(scene, engine="raster", shading="gouraud")
    c = shadecheck.compare(image, scene, store=tmp_path / "store")
    assert c.approximation.truth_distance.label == "textbook with highlight = blinn-phong"


def test_the_textbook_distance_against_closed_forms():
    from shadecheck.validation.comparison.truth_distance import truth_distance

    base = np.random.default_rng(1).random((6, 8, 3)).astype(np.float32)
    d = truth_distance(2 * base, base, "double")
    assert d.rel_rmse == pytest.approx(1.0, rel=1e-6) and d.max_abs == pytest.approx(float(base.max()), rel=1e-6)
    assert d.describe() == "double truth vs textbook: rel RMSE 1"
    assert truth_distance(base, base, "same").rel_rmse == 0
    black = np.zeros_like(base)
    assert truth_distance(black, black, "x").rel_rmse == 0
    d = truth_distance(base, black, "x")
    assert d.rel_rmse is None and d.describe().startswith("x truth vs textbook: RMSE ")


# --- the pytest plugin ------------------------------------------------------------------------------------

def test_the_fixture_takes_a_profile_keyword_and_marker(pytester, tmp_path):
    path = scene_file(tmp_path)
    pytester.makepyfile(test_prof=f"""
        import pytest
        import shadecheck

        SCENE = {str(path)!r}

        def render(profile=None, **raster):
            # An array: no stated conventions, so the fixture's profile is what it is judged by.
            scene = shadecheck.load_scene(SCENE, profile=profile, **({{"raster": raster}} if raster else {{}}))
            return shadecheck.render(scene, engine="raster", shading="gouraud").image.beauty

        def test_keyword(shadecheck_compare):
            lambert = render("threejs-lambert", specular="computed")
            r = shadecheck_compare(lambert, reference=SCENE, shading="gouraud", profile="threejs-lambert",
                                   raster={{"specular": "computed"}})
            assert r.labels["conventions"] == "threejs-lambert with specular = computed"
            assert r.approximation.truth_distance.label == "threejs-lambert with specular = computed"

        @pytest.mark.shadecheck(profile="threejs-lambert")
        def test_marker(shadecheck_compare):
            lambert = render("threejs-lambert", specular="computed")
            r = shadecheck_compare(lambert, reference=SCENE, shading="gouraud", raster={{"specular": "computed"}})
            assert r.labels["conventions"] == "threejs-lambert with specular = computed"
            # the keyword wins over the marker
            r = shadecheck_compare(render(), reference=SCENE, shading="gouraud", profile="textbook")
            assert r.labels["conventions"] == "textbook" and r.approximation.truth_distance is None

        def test_unknown(shadecheck_compare):
            shadecheck_compare(render(), reference=SCENE, profile="threejs")

        def test_not_a_scene(shadecheck_compare):
            shadecheck_compare(render(), reference=render(), profile="threejs-phong")
    """)
    result = pytester.runpytest("-q", "-p", "no:cacheprovider", f"--shadecheck-store={tmp_path / 'store'}")
    result.assert_outcomes(passed=2, failed=2)
    result.stdout.fnmatch_lines([
        "*ValueError: shadecheck_compare(profile=...): unknown profile 'threejs' (expected one of: textbook, *",
        "*TypeError: shadecheck_compare: profile 'threejs-phong' applies when the reference is a scene*"])


def test_the_docs_table_is_the_registry():
    """docs/conventions.md's profiles table says what PROFILES holds (a profile added or changed there shows here)."""
    text = (ROOT / "docs" / "conventions.md").read_text(encoding="utf-8")
    rows = {}
    for line in text.split("| profile | pipeline | what differs from the textbook |")[1].splitlines()[2:]:
        if not line.startswith("| `"):
            break
        name, _, differs = (cell.strip() for cell in line.strip("|").split(" | "))
        rows[name.strip("`")] = differs
    assert list(rows) == list(PROFILES)
    for p in PROFILES.values():
        expected = [f"{k} = {v}" for k, v in p.conventions.items()] or ["nothing"]
        assert sorted(rows[p.name].split(", ")) == sorted(expected), p.name  # the page lists them in registry order


def test_compare_prints_the_textbook_distance_under_a_profile_only(tmp_path):
    path = scene_file(tmp_path)
    image = tmp_path / "gouraud.png"
    r = run("render", path, "-o", image, "--engine", "raster", "--shading", "gouraud")
    assert r.returncode == 0, r.stderr
    store = tmp_path / "store"
    line = run("compare", image, path, "--shading", "gouraud", "--store", store, "--profile", "threejs-lambert")
    assert line.returncode in (0, 1), line.stderr
    assert "from the threejs-lambert truth" in line.stdout
    assert "threejs-lambert truth vs textbook: rel RMSE" in line.stdout
    data = json.loads(run("compare", image, path, "--shading", "gouraud", "--store", store, "--profile",
                          "threejs-lambert", "--json").stdout)
    c = data["results"][0]["comparison"]
    assert c["labels"]["conventions"] == "threejs-lambert"
    assert c["approximation"]["truth_vs_textbook"]["label"] == "threejs-lambert"
    plain = run("compare", image, path, "--shading", "gouraud", "--store", store, "--json")
    c = json.loads(plain.stdout)["results"][0]["comparison"]
    assert c["labels"]["conventions"] == "textbook" and c["approximation"]["truth_vs_textbook"] is None
