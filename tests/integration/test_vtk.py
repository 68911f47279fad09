"""The vtk engine: VTK 9.7's own vtkProperty Phong (OpenGL2 backend, Mesa EGL, a worker process), judged as a
user's pipeline is — against the model reference of the ``vtk-opengl2`` profile it states.

The mapping tests need no VTK. The render tests skip softly where vtk is not installed (and fail under
SHADECHECK_REQUIRE_ALL=1). What they hold: the correct engine passes with no pixel over the fail threshold
(measured at 64 × 48: ≤ 2e-5 on lowpoly and spheres); the float colour texture keeps values above 1 (an
8-bit window buffer would clamp them); the Gouraud row is unavailable with VTK's reason; each planted
set-up mistake fails where the mode shows it; nothing outlives the process; the doctor has a row.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import shadecheck
from shadecheck.scenes.loader import loads_scene
from shadecheck.validation.engines import EngineUnavailable, render_with
from shadecheck.validation.interop.vtk import host
from shadecheck.validation.interop.vtk.engine import MISTAKE_VARIABLE, vtk
from shadecheck.validation.interop.vtk.mapping import GOURAUD_REASON, vtk_pipeline
from tests.conftest import skip_optional

pytestmark = pytest.mark.subprocess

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
kd = [2.0, 0.5, 0.25]
ks = [0.5, 0.4, 0.3]
n = 20
[[objects]]
shape = "plane"
size = [3.0, 3.0]
material = "m"
[[lights]]
type = "point"
position = [0.5, 1.5, 1.0]
intensity = [3.0, 2.0, 1.0]
attenuation = [1.0, 0.2, 0.05]
"""


@pytest.fixture(scope="module")
def vtk_here():
    reason = host.missing()
    if reason is not None:
        skip_optional(f"vtk engine unavailable: {reason}")
    yield
    host.close()


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return tmp_path_factory.mktemp("vtk-references")


# ---- the mapping (no VTK needed) -------------------------------------------------------------------------

def test_mapping_is_the_identity_where_vtk_has_the_parameter():
    scene = loads_scene(PLANE, source="plane.toml")
    section = vtk_pipeline(scene, 0.5, 9.0)
    p = section["materials"]["m"]["parameters"]
    assert p["DiffuseColor"] == [2.0, 0.5, 0.25] and p["SpecularColor"] == [0.5, 0.4, 0.3]
    assert p["SpecularPower"] == 20.0 and (p["Ambient"], p["Diffuse"], p["Specular"]) == (1.0, 1.0, 1.0)
    assert np.allclose(p["AmbientColor"], [0.05, 0.08, 0.09])  # ka·Ia: VTK has no scene ambient light
    light = section["lights"][0]["parameters"]
    assert light["Positional"] and light["ConeAngle"] >= 90 and light["AttenuationValues"] == [1.0, 0.2, 0.05]
    assert np.allclose(np.multiply(light["Color"], light["Intensity"]), [3.0, 2.0, 1.0])
    cam = section["camera"]["parameters"]
    assert cam["ClippingRange"] == [0.5, 9.0] and cam["ViewAngle"] == 45.0 and not cam["UseHorizontalViewAngle"]
    r = section["renderer"]["parameters"]
    assert not r["AutomaticLightCreation"] and not r["LightFollowCamera"] and r["MultiSamples"] == 0
    assert r["pass"]["ColorFormat"] == "Float32"
    assert section["modes"]["gouraud"] == {"unsupported": GOURAUD_REASON} and section["unsupported"] == []
    for entry in [section["camera"], section["renderer"], section["materials"]["m"], section["lights"][0]]:
        assert set(entry["parameters"]) <= set(entry["explain"]), entry  # every parameter explained


@pytest.mark.parametrize("change,reason", [
    ('[[lights]]\ntype = "area"\ncorner = [0, 2, 0]\nedge1 = [0.5, 0, 0]\nedge2 = [0, 0, 0.5]\nradiance = 1\n',
     "area emitter"),
    ('[[lights]]\ntype = "point"\nposition = [0, 1, 0]\nintensity = 1\nrange = 2.0\n', "no cut-off distance"),
    ('[[lights]]\ntype = "point"\nposition = [0, 1, 0]\nintensity = 1\nattenuation_distance = "viewer"\n',
     "distance to the viewer"),
    ('[materials.sharp]\nkd = 0.5\nks = 0.5\nn = 500\n', "above 128"),
    ('[depth_cue]\nmode = "linear"\nnear = 1\nfar = 5\n', "no depth cueing"),
])
def test_mapping_refuses_what_vtk_cannot_express(change, reason):
    scene = loads_scene(PLANE + change, source="plane.toml")
    assert any(reason in line for line in vtk_pipeline(scene, 0.5, 9.0)["unsupported"])
    with pytest.raises(EngineUnavailable, match=reason):
        vtk(scene, shading="phong")


def test_export_writes_the_vtk_section(tmp_path):
    from shadecheck.validation.interop.export import export

    export(loads_scene(PLANE, source="plane.toml"), tmp_path / "out")
    section = json.loads((tmp_path / "out" / "scene.json").read_text())["pipelines"]["vtk"]
    assert list(section["profiles"]) == ["vtk-opengl2"]
    assert section["lights"][0]["class"] == "vtkLight"


def test_missing_vtk_makes_the_engine_unavailable(monkeypatch):
    monkeypatch.setattr(host, "vtk_version", lambda: None)
    with pytest.raises(EngineUnavailable, match="vtk is not installed"):
        render_with("vtk", loads_scene(PLANE, source="plane.toml"))
    from shadecheck.validation.tools import CHECKS

    assert CHECKS["vtk"]() == (False, host.missing())


# ---- renders ---------------------------------------------------------------------------------------------

def test_float_readback_keeps_values_above_one(vtk_here):
    result = vtk(loads_scene(PLANE, source="plane.toml"), shading="phong")
    assert result.stats["float_texture"] == 10  # VTK_FLOAT
    assert result.image.beauty[..., 0].max() > 1.5  # kd = 2 under I = 3: an 8-bit buffer would clamp at 1
    assert set(np.unique(result.image.alpha)) <= {0.0, 1.0} and result.stats["covered_pixels"] > 0


@pytest.mark.parametrize("name", ["lowpoly", "spheres"])
@pytest.mark.parametrize("mode", ["flat", "phong"])
def test_the_correct_engine_passes(vtk_here, store, name, mode):
    scene = shadecheck.load_scene(name, **SIZE)
    result = vtk(scene, shading=mode)
    assert result.settings["raster"]["profile"] == "vtk-opengl2"
    assert result.settings["raster"]["subpixel_bits"] == result.stats["subpixel_bits"] is not None
    c = shadecheck.compare(result, scene, store=store)
    assert c.passed and c.beauty.pixels_over_fail == 0, c.summary()
    print(f"\n{name} {mode}: max error {c.beauty.max_error:.2e}")


def test_gouraud_is_unavailable_with_the_reason(vtk_here):
    with pytest.raises(EngineUnavailable, match="no per-vertex lighting"):
        render_with("vtk", shadecheck.load_scene("lowpoly", **SIZE), shading="gouraud")


# (scene, mode, mistake) where the mistake shows: lowpoly's point light has attenuation [1, 0, 0.05]-like
# terms, spheres' lights none (reversed: 1/d²); spheres' highlights are sharp in both modes.
VISIBLE = [("lowpoly", "phong", "attenuation"), ("spheres", "flat", "attenuation"),
           ("spheres", "flat", "exponent"), ("spheres", "phong", "exponent"),
           ("lowpoly", "flat", "positional-off"), ("spheres", "phong", "positional-off")]


@pytest.mark.parametrize("name,mode,mistake", VISIBLE)
def test_a_planted_setup_mistake_fails_its_verdict(vtk_here, store, name, mode, mistake):
    scene = shadecheck.load_scene(name, **SIZE)
    result = vtk(scene, shading=mode, mistake=mistake)
    assert result.stats["mistake"] == mistake
    c = shadecheck.compare(result, scene, store=store, identify="none")
    assert not c.passed, f"{mistake} in {name}/{mode} passed: {c.summary()}"
    print(f"\n{mistake} {name}/{mode}: max error {c.beauty.max_error:.3g}")


def test_validate_runs_the_engine_and_fails_a_planted_mistake(vtk_here, store, monkeypatch):
    run = shadecheck.validate(["spheres", "cornell"], engines=["vtk"], overrides=SIZE, store=store, report=None,
                              workers=1)
    rows = {(r.scene_name, r.task.shading): r for r in run.results}
    assert {k: r.status for k, r in rows.items()} == {
        ("spheres", "flat"): "pass", ("spheres", "phong"): "pass", ("spheres", "gouraud"): "unavailable",
        ("cornell", "flat"): "unavailable", ("cornell", "phong"): "unavailable",
        ("cornell", "gouraud"): "unavailable"}
    assert "per-vertex" in rows[("spheres", "gouraud")].message and "area" in rows[("cornell", "phong")].message
    monkeypatch.setenv(MISTAKE_VARIABLE, "exponent")
    run = shadecheck.validate(["spheres"], engines=["vtk"], shadings=["phong"], overrides=SIZE, store=store,
                              report=None, workers=1)
    assert [r.status for r in run.results] == ["fail"] and not run.passed


def _children(pid: int) -> list[int]:
    """Every process below ``pid`` (from /proc)."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parents[int(entry.name)] = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                pass
    found, frontier = [], {pid}
    while frontier:
        frontier = {p for p, pp in parents.items() if pp in frontier}
        found += sorted(frontier)
    return found


def test_no_worker_outlives_its_process(vtk_here):
    code = ("import os, shadecheck\n"
            "from shadecheck.validation.engines import render_with\n"
            "from tests.integration.test_vtk import _children\n"
            "render_with('vtk', shadecheck.load_scene('spheres', width=32, height=24))\n"
            "print(' '.join(map(str, _children(os.getpid()))))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=180,
                          cwd=Path(__file__).resolve().parents[2])
    assert proc.returncode == 0, proc.stderr[-2000:]
    pids = [int(p) for p in proc.stdout.split()]
    assert pids, "the render started no worker?"
    deadline = time.time() + 10
    while time.time() < deadline and any(Path(f"/proc/{p}").exists() for p in pids):
        time.sleep(0.2)
    assert not [p for p in pids if Path(f"/proc/{p}").exists()]


def test_a_render_past_its_timeout_fails_and_the_next_one_works(vtk_here):
    scene = loads_scene(PLANE, source="plane.toml")
    with pytest.raises(host.RenderFailed, match="within"):
        host._worker._kill()  # a fresh worker: its VTK import alone takes longer than the limit
        vtk(scene, shading="phong", timeout=0.05)
    assert vtk(scene, shading="phong").stats["covered_pixels"] > 0


def test_bench_row(vtk_here):
    from shadecheck.validation.performance.bench_engines import row_vtk

    row = row_vtk(quick=True)
    assert row.value is not None and row.value > 0 and "llvmpipe" in row.detail, row.detail
    print(f"\nbench: {row.value:.2f}x ({row.detail})")


def test_doctor_row(vtk_here):
    from shadecheck.validation.tools import CHECKS

    ok, detail = CHECKS["vtk"]()
    assert ok and "VTK 9.7" in detail and "sub-pixel bits" in detail, detail
    assert "vtk" not in sys.modules  # VTK's GL lives in the worker process only


def test_many_lights_are_refused_before_the_worker_starts():
    with pytest.raises(EngineUnavailable, match="1000 lights: VTK writes one copy"):
        vtk(shadecheck.load_scene("hard/many_lights", width=32, height=24), shading="phong")
