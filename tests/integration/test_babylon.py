"""The babylon engine: Babylon.js 9.35.0's StandardMaterial in headless Chromium (the browser shared with the
threejs engine), judged as a user's pipeline is — against the model reference of the ``babylon-standard``
profile it states (provisional: only the conventions that exist today, see scenes.conventions).

The mapping tests need neither Chromium nor Babylon. The browser tests skip softly where Chromium, Playwright
or the pinned Babylon.js is missing (and fail under SHADECHECK_REQUIRE_ALL=1). What they hold: the correct
engine passes on scenes that need none of the missing conventions; the float render target keeps values above
1; Gouraud and what Babylon cannot express are unavailable with the reason; Babylon's two defaults a user
forgets (a left-handed scene, clockwise front faces) fail where the mode shows them; one browser serves both
browser engines; the doctor has a row.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import shadecheck
from shadecheck.scenes.loader import loads_scene
from shadecheck.validation.engines import EngineUnavailable, render_with
from shadecheck.validation.interop.babylon import browser
from shadecheck.validation.interop.babylon.engine import MISTAKE_VARIABLE, babylon
from shadecheck.validation.interop.babylon.mapping import GOURAUD_REASON, babylon_pipeline
from tests.conftest import skip_optional

pytestmark = pytest.mark.browser

SIZE = {"width": 64, "height": 48}

PLANE = """
[camera]
position = [0.0, 2.0, 3.0]
look_at = [0.0, 0.0, 0.0]
fov = 45
width = 48
height = 36
[ambient]
intensity = [0.1, 0.2, 0.3]
[materials.m]
ka = [0.5, 0.4, 0.3]
kd = [0.4, 0.3, 0.2]
ks = [0.5, 0.4, 0.3]
n = 20
[[objects]]
shape = "plane"
size = [3.0, 3.0]
material = "m"
[[lights]]
type = "point"
position = [0.5, 1.5, 1.0]
intensity = [6.0, 4.0, 2.0]
"""


@pytest.fixture(scope="module")
def babylon_here():
    reason = browser.missing()
    if reason is not None:
        skip_optional(f"babylon engine unavailable: {reason}")
    yield
    browser.close()


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return tmp_path_factory.mktemp("babylon-references")


# ---- the mapping (no browser needed) ---------------------------------------------------------------------

def test_mapping_is_the_identity_where_babylon_has_the_parameter():
    scene = loads_scene(PLANE, source="plane.toml")
    section = babylon_pipeline(scene, 0.5, 9.0)
    p = section["materials"]["m"]["parameters"]
    assert (p["diffuseColor"], p["specularColor"], p["ambientColor"]) == ([0.4, 0.3, 0.2], [0.5, 0.4, 0.3],
                                                                          [0.5, 0.4, 0.3])
    assert p["specularPower"] == 20.0 and p["maxSimultaneousLights"] >= 1 and not p["backFaceCulling"]
    s = section["scene"]["parameters"]
    assert s["useRightHandedSystem"] and s["ambientColor"] == [0.1, 0.2, 0.3]
    assert s["imageProcessingConfiguration.isEnabled"] is False
    assert section["meshes"]["parameters"]["sideOrientation"] == "Material.CounterClockWiseSideOrientation"
    assert section["renderTarget"]["parameters"]["type"] == "TEXTURETYPE_FLOAT"
    light = section["lights"][0]
    assert light["class"] == "PointLight" and light["parameters"]["diffuse"] == [6.0, 4.0, 2.0]
    assert "range" not in light["parameters"]  # Babylon's default Number.MAX_VALUE: no falloff
    assert np.isclose(section["camera"]["parameters"]["fov"], np.radians(45.0))
    assert section["modes"]["gouraud"] == {"unsupported": GOURAUD_REASON} and section["unsupported"] == []
    for entry in [section["camera"], section["scene"], section["engine"], section["materials"]["m"],
                  section["renderTarget"], light]:
        assert set(entry["parameters"]) <= set(entry["explain"]), entry  # every parameter explained


def test_mapping_folds_a_constant_attenuation_and_keeps_the_range():
    scene = loads_scene(PLANE.replace('intensity = [6.0, 4.0, 2.0]', 'intensity = [6.0, 4.0, 2.0]\n'
                                      'attenuation = [2.0, 0.0, 0.0]\nrange = 4.0'), source="plane.toml")
    light = babylon_pipeline(scene, 0.5, 9.0)["lights"][0]["parameters"]
    assert light["diffuse"] == [3.0, 2.0, 1.0] and light["range"] == 4.0


@pytest.mark.parametrize("change,reason", [
    ('[[lights]]\ntype = "area"\ncorner = [0, 2, 0]\nedge1 = [0.5, 0, 0]\nedge2 = [0, 0, 0.5]\nradiance = 1\n',
     "area emitter"),
    ('[[lights]]\ntype = "point"\nposition = [0, 1, 0]\nintensity = 1\nattenuation = [1, 0, 0.5]\n',
     "only distance falloff is its range"),
    ('[[lights]]\ntype = "point"\nposition = [0, 1, 0]\nintensity = 1\nattenuation_distance = "viewer"\n',
     "distance to the viewer"),
])
def test_mapping_refuses_what_babylon_cannot_express(change, reason):
    scene = loads_scene(PLANE + change, source="plane.toml")
    assert any(reason in line for line in babylon_pipeline(scene, 0.5, 9.0)["unsupported"])
    with pytest.raises(EngineUnavailable, match=reason):
        babylon(scene, shading="phong")


def test_export_writes_the_babylon_section(tmp_path):
    from shadecheck.validation.interop.export import export

    export(loads_scene(PLANE, source="plane.toml"), tmp_path / "out")
    section = json.loads((tmp_path / "out" / "scene.json").read_text())["pipelines"]["babylon"]
    assert section["babylon"] == "9.35.0" and list(section["profiles"]) == ["babylon-standard"]


def test_missing_babylon_makes_the_engine_unavailable(monkeypatch, tmp_path):
    monkeypatch.setenv("SHADECHECK_BABYLON_DIR", str(tmp_path))
    with pytest.raises(EngineUnavailable, match="npm ci"):
        render_with("babylon", loads_scene(PLANE, source="plane.toml"))
    from shadecheck.validation.tools import CHECKS

    ok, detail = CHECKS["babylon"]()
    assert not ok and ("npm ci" in detail or "chromium" in detail or "playwright" in detail), detail


def test_gouraud_is_unavailable_with_the_reason():
    from shadecheck.validation.interop.babylon.engine import refusal

    scene = shadecheck.load_scene("lowpoly", **SIZE)
    assert refusal(scene, "gouraud") == GOURAUD_REASON and refusal(scene, "phong") is None
    assert "per-vertex lighting" in GOURAUD_REASON


# ---- renders ---------------------------------------------------------------------------------------------

def test_float_readback_keeps_values_above_one(babylon_here):
    result = babylon(loads_scene(PLANE, source="plane.toml"), shading="phong")
    assert result.stats["subpixel_bits"] == result.settings["raster"]["subpixel_bits"] == 4  # SwiftShader
    # ks·I at the highlight: 0.5·6 = 3 at most; an 8-bit target would clamp every value at 1.
    assert result.image.beauty[..., 0].max() > 1.2
    assert set(np.unique(result.image.alpha)) <= {0.0, 1.0} and result.stats["covered_pixels"] > 0


@pytest.mark.parametrize("name", ["lowpoly", "spheres"])
@pytest.mark.parametrize("mode", ["flat", "phong"])
def test_the_correct_engine_passes(babylon_here, store, name, mode):
    scene = shadecheck.load_scene(name, **SIZE)
    result = babylon(scene, shading=mode)
    assert result.settings["raster"]["profile"] == "babylon-standard"
    c = shadecheck.compare(result, scene, store=store, identify="none")
    assert c.passed, c.summary()
    print(f"\n{name} {mode}: max error {c.beauty.max_error:.2e}, {c.beauty.pixels_over_fail} pixels over fail")


@pytest.mark.parametrize("name,mode,mistake", [("lowpoly", "phong", "left-handed"), ("spheres", "flat", "left-handed"),
                                               ("lowpoly", "phong", "clockwise"), ("spheres", "phong", "clockwise")])
def test_a_planted_default_fails_its_verdict(babylon_here, store, name, mode, mistake):
    scene = shadecheck.load_scene(name, **SIZE)
    result = babylon(scene, shading=mode, mistake=mistake)
    assert result.stats["mistake"] == mistake
    c = shadecheck.compare(result, scene, store=store, identify="none")
    assert not c.passed, f"{mistake} in {name}/{mode} passed: {c.summary()}"
    print(f"\n{mistake} {name}/{mode}: max error {c.beauty.max_error:.3g}")


def test_clockwise_front_faces_cannot_show_in_flat_mode(babylon_here, store):
    # convertToFlatShadedMesh computes each face normal from the winding Babylon takes as front: the normal and
    # the side turn together, so the image does not change.
    scene = shadecheck.load_scene("spheres", **SIZE)
    correct = babylon(scene, shading="flat")
    planted = babylon(scene, shading="flat", mistake="clockwise")
    assert np.allclose(planted.image.beauty, correct.image.beauty, atol=1e-5)
    assert shadecheck.compare(planted, scene, store=store, identify="none").passed


def test_one_sided_lighting_is_lit_sides_front(babylon_here, store):
    # twoSidedLighting left false (Babylon's default): no TWOSIDEDLIGHTING, so the back faces of hard/backfaces are
    # lit with their normals facing away. babylon-standard (lit_sides = "both") fails it; the model reference
    # under lit_sides = "front" is that image, and the correct page is "both"'s.
    from shadecheck.raytrace.renderer import render as trace

    scene = shadecheck.load_scene("hard/backfaces", **SIZE)
    planted = babylon(scene, shading="phong", mistake="one-sided")
    assert not shadecheck.compare(planted, scene, store=store, identify="none").passed
    grid = {k: planted.settings["raster"][k] for k in ("subpixel_bits", "subpixel_weights")}
    error = {}
    for sides in ("both", "front"):
        model = shadecheck.load_scene("hard/backfaces", profile="babylon-standard", raster={"lit_sides": sides, **grid},
                                      **SIZE)
        ref = trace(model, shading="phong", threads=1).image
        for name, image in (("planted", planted), ("correct", babylon(scene, shading="phong"))):
            interior = (ref.alpha == 1) & (ref.edge_distance > 1)  # pixel centres a pixel from any edge
            error[name, sides] = float(np.abs(image.image.beauty - ref.beauty)[interior].max())
    assert error["planted", "front"] < 1e-4 and error["correct", "both"] < 1e-4, error
    assert error["planted", "both"] > 0.1 and error["correct", "front"] > 0.1, error


def test_validate_runs_the_engine_and_fails_a_planted_mistake(babylon_here, store, monkeypatch):
    run = shadecheck.validate(["lowpoly", "cornell"], engines=["babylon"], overrides=SIZE, store=store, report=None,
                              workers=1)
    rows = {(r.scene_name, r.task.shading): r.status for r in run.results}
    assert rows == {("lowpoly", "flat"): "pass", ("lowpoly", "phong"): "pass", ("lowpoly", "gouraud"): "unavailable",
                    ("cornell", "flat"): "unavailable", ("cornell", "phong"): "unavailable",
                    ("cornell", "gouraud"): "unavailable"}
    monkeypatch.setenv(MISTAKE_VARIABLE, "left-handed")
    run = shadecheck.validate(["lowpoly"], engines=["babylon"], shadings=["phong"], overrides=SIZE, store=store,
                              report=None, workers=1)
    assert [r.status for r in run.results] == ["fail"] and not run.passed


def _browsers(pid: int) -> set[int]:
    """The main Chromium processes below ``pid``: chromium processes whose parent is not one (a browser's renderer,
    GPU and zygote processes come and go with its pages)."""
    from pathlib import Path

    info = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
                info[int(entry.name)] = (int(stat.rsplit(")", 1)[1].split()[1]), stat.split("(", 1)[1].rsplit(")", 1)[0])
            except (OSError, IndexError, ValueError):
                pass
    below, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, (pp, _) in info.items() if pp in frontier}
        below |= frontier
    return {p for p in below if "chrom" in info[p][1] and "chrom" not in info.get(info[p][0], (0, ""))[1]}


def test_one_browser_serves_both_browser_engines(babylon_here):
    import os

    from shadecheck.validation.interop import chromium
    from shadecheck.validation.interop.threejs import browser as three_browser

    if three_browser.missing() is not None:
        skip_optional(f"threejs engine unavailable: {three_browser.missing()}")
    scene = loads_scene(PLANE, source="plane.toml")
    babylon(scene, shading="phong")
    before = _browsers(os.getpid())
    assert len(before) == 1, before
    render_with("threejs", scene, shading="phong")
    babylon(scene, shading="phong")
    assert _browsers(os.getpid()) == before  # the same one browser: no second Chromium started
    chromium.close()
    assert _browsers(os.getpid()) == set()


def test_bench_row(babylon_here):
    from shadecheck.validation.performance.bench_engines import row_babylon

    row = row_babylon(quick=True)
    assert row.value is not None and row.value > 0 and "SwiftShader" in row.detail, row.detail
    print(f"\nbench: {row.value:.2f}x ({row.detail})")


def test_doctor_row(babylon_here):
    from shadecheck.validation.tools import CHECKS

    ok, detail = CHECKS["babylon"]()
    assert ok and "Babylon.js 9.35.0" in detail and "4 sub-pixel bits" in detail, detail
