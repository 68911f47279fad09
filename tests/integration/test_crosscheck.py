"""The Mitsuba cross-check and the analytic ground truth: they pass on correct scenes and fail on broken ones."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from shadecheck.scenes.model import AreaLight
from shadecheck.shading.camera import PinholeCamera
from tests.conftest import skip_optional

pytestmark = pytest.mark.mitsuba

W, H = 48, 36
SPP, SEEDS, RT_SPP = 36, 16, 8  # small but enough: the verdict is noise-aware (36 = a 6×6 multijitter grid)

HEADER = f"""
[camera]
position = [0.0, 2.2, 4.2]
look_at = [0.0, 0.3, 0.0]
fov = 45.0
width = {W}
height = {H}
[ambient]
intensity = 0.0
[materials.floor]
kd = [0.7, 0.6, 0.5]
[materials.block]
kd = [0.2, 0.5, 0.8]
[[objects]]
shape = "plane"
size = [40.0, 40.0]  # far enough that the area light is seen in front of it
material = "floor"
[[objects]]   # the occluder: its shadow falls on the floor
shape = "box"
extents = [0.6, 0.8, 0.6]
material = "block"
rotate = [0.0, 25.0, 0.0]
translate = [0.0, 0.4, 0.0]
"""

LIGHTS = {
    "point": """
[[lights]]
type = "point"
position = [1.0, 2.5, 1.0]
intensity = [6.0, 5.0, 4.0]
attenuation = "quadratic"
""",
    "directional": """
[[lights]]
type = "directional"
direction = [-0.5, -1.0, -0.3]
intensity = [1.0, 0.9, 0.8]
""",
    # Tilted and in view from behind: Mitsuba sees its (black) back, so those pixels are left out.
    "area": """
[[lights]]
type = "area"
corner = [-0.2, 1.6, -0.3]
edge1 = [0.9, 0.0, 0.0]
edge2 = [0.0, 0.25, 0.7]
radiance = [5.0, 4.0, 3.0]
samples = 16
""",
}


@pytest.fixture(scope="module")
def mitsuba_ready():
    try:
        from shadecheck.validation.groundtruth.mitsuba_variant import choose_variant

        return choose_variant()
    except ImportError as exc:
        skip_optional(f"Mitsuba cannot run here: {exc}")


def make_scene(kind: str):
    from shadecheck.scenes.loader import loads_scene

    return loads_scene(f'name = "x{kind}"\n' + HEADER + LIGHTS[kind], source=f"{kind}.toml", base=".")


def halved(scene):
    light = scene.lights[0]
    if isinstance(light, AreaLight):
        light = replace(light, radiance=tuple(v / 2 for v in light.radiance))
    else:
        light = replace(light, intensity=tuple(v / 2 for v in light.intensity))
    return replace(scene, lights=(light,) + scene.lights[1:])


def shifted(scene, pixels=0.5):
    """The camera turned by ``pixels`` pixel widths to the right (at the look-at distance)."""
    cam = PinholeCamera.from_scene(scene.camera)
    dist = np.linalg.norm(np.subtract(scene.camera.look_at, scene.camera.position))
    step = 2 * cam.tan_half_fov * cam.aspect / scene.camera.width * pixels * dist
    return replace(scene, camera=replace(scene.camera, look_at=tuple(np.add(scene.camera.look_at, step * cam.right))))


@pytest.fixture(scope="module")
def stacks(mitsuba_ready):
    """Per light kind: the scene, the result of the full cross-check and the ray tracer's renders."""
    from shadecheck.validation.groundtruth import crosscheck as cc

    out = {}
    for kind in LIGHTS:
        scene = make_scene(kind)
        result = cc.crosscheck(scene, spp=SPP, seeds=SEEDS, raytrace_spp=RT_SPP)
        rt, rt_alpha = cc._raytrace_stack(scene, RT_SPP, SEEDS, None)
        out[kind] = (scene, result, rt, rt_alpha)
    return out


@pytest.mark.parametrize("kind", list(LIGHTS))
def test_correct_scene_passes_the_crosscheck(stacks, kind):
    scene, r, _, _ = stacks[kind]
    assert r.verdict == "pass", r.to_dict()
    assert r.share_accepted >= 0.995 and r.mean_relative_error <= 0.01
    assert 0 < r.noise_level < 0.01  # the noise is estimated, and small against the bound
    assert r.pixels_compared > 0.5 * W * H
    assert r.variant in ("llvm_ad_rgb", "scalar_rgb")
    assert r.width == W and r.height == H and r.seeds == SEEDS and r.spp == SPP
    d = r.to_dict()
    assert json.loads(json.dumps(d)) == d and "z" not in d  # JSON-able, the z map stays out
    assert r.z.shape == (H, W) and int((r.z > r.z_critical).sum()) == r.pixels_rejected


def test_the_occluder_really_casts_a_shadow(stacks):
    for kind in LIGHTS:
        _, _, rt, alpha = stacks[kind]
        floor_values = rt.mean(axis=0)[alpha].sum(axis=-1)
        lit = np.median(floor_values[floor_values > 0])
        assert (floor_values < 0.1 * lit).sum() > 10, kind  # dark shadow pixels on a surface


def test_area_light_in_view_is_left_out(stacks):
    _, r, _, _ = stacks["area"]
    assert r.pixels_excluded > 0
    assert any("area light's rectangle" in n for n in r.notes)


def _verdict_against(stacks, kind, mitsuba_scene, monkeypatch=None):
    from shadecheck.validation.groundtruth import crosscheck as cc
    from shadecheck.validation.groundtruth.mitsuba_engine import backfacing_normal_pixels, emitter_pixels

    scene, _, rt, rt_alpha = stacks[kind]
    mi, mi_alpha, _ = cc._mitsuba_stack(mitsuba_scene, SPP, SEEDS)
    compared = (rt_alpha | mi_alpha) & ~emitter_pixels(scene) & ~backfacing_normal_pixels(scene)
    return cc.compare(rt, mi, compared)


@pytest.mark.parametrize("kind", list(LIGHTS))
def test_halved_intensity_fails(stacks, kind):
    v = _verdict_against(stacks, kind, halved(stacks[kind][0]))
    assert not v["passed"]
    assert v["mean_relative_error"] > 0.5 and v["share_accepted"] < 0.5


@pytest.mark.parametrize("kind", list(LIGHTS))
def test_camera_shifted_by_half_a_pixel_fails(stacks, kind):
    v = _verdict_against(stacks, kind, shifted(stacks[kind][0], 0.5))
    assert not v["passed"]
    assert v["share_accepted"] < 0.995


@pytest.mark.parametrize("kind", list(LIGHTS))
def test_dropping_the_pi_fails(stacks, kind, monkeypatch):
    import shadecheck.validation.groundtruth.mitsuba_engine as me

    monkeypatch.setattr(me, "DIFFUSE_SCALE", 1.0)  # Mitsuba's radiance ρ/π·E taken as the diffuse term
    v = _verdict_against(stacks, kind, stacks[kind][0])
    assert not v["passed"]
    np.testing.assert_allclose(v["mean_relative_error"], np.pi - 1, rtol=0.02)  # |ρE − ρE/π| / (ρE/π)


def test_crosscheck_of_a_wrong_mitsuba_scene_fails_end_to_end(stacks):
    from shadecheck.validation.groundtruth.crosscheck import crosscheck

    scene = stacks["point"][0]
    r = crosscheck(scene, spp=SPP, seeds=SEEDS, raytrace_spp=RT_SPP, mitsuba_scene=halved(scene), analytic=False)
    assert r.verdict == "fail" and not r.passed
    np.testing.assert_allclose(r.mean_relative_error, 1.0, rtol=0.02)  # ray tracer = 2 × Mitsuba


def test_compare_accepts_pure_noise_and_rejects_a_small_bias():
    from shadecheck.validation.groundtruth.crosscheck import compare

    rng = np.random.default_rng(5)
    truth = rng.uniform(0.2, 1.0, size=(30, 40, 3))
    rt = truth + rng.normal(0, 0.01, size=(16, 30, 40, 3))
    mi = truth + rng.normal(0, 0.02, size=(16, 30, 40, 3))
    everywhere = np.ones((30, 40), bool)
    ok = compare(rt, mi, everywhere)
    assert ok["passed"] and ok["share_accepted"] >= 0.995
    # se of the difference of the means ≈ sqrt(0.01² + 0.02²)/4 ≈ 0.0056: the estimate recovers it.
    expected_noise = np.sqrt(0.01**2 + 0.02**2) / 4 * truth.size / truth.sum()
    np.testing.assert_allclose(ok["noise_level"], expected_noise, rtol=0.1)
    biased = compare(rt + 0.05, mi, everywhere)  # ~9 standard errors
    assert not biased["passed"] and biased["share_accepted"] < 0.1
    assert compare(rt, mi, np.zeros((30, 40), bool))["pixels_compared"] == 0


def test_physical_scene_forces_attenuation_and_shadows_and_says_so(scene_from_toml):
    from shadecheck.validation.groundtruth.crosscheck import physical_scene

    scene = scene_from_toml('name = "p"\n' + HEADER.replace('kd = [0.7, 0.6, 0.5]', 'kd = 0.5\nks = 0.3') + """
[[lights]]
type = "point"
position = [1.0, 2.5, 1.0]
attenuation = "none"
shadows = false
[[lights]]
type = "directional"
direction = [0.0, -1.0, 0.0]
shadows = false
""")
    phys, notes = physical_scene(scene)
    assert phys.lights[0].attenuation == (0.0, 0.0, 1.0) and all(l.shadows for l in phys.lights)
    text = " ".join(notes)
    assert "quadratic attenuation forced" in text and "lights[0]" in text
    assert "shadows forced on both sides for all 2 lights" in text
    assert "ambient and specular terms are not compared" in text


# ---- analytic ground truth ------------------------------------------------------------------


def test_area_light_diffuse_matches_lambert_and_converges_at_least_as_1_over_sqrt_samples():
    from shadecheck.validation.groundtruth.analytic import convergence

    scene = make_scene("area").with_overrides(shadows=False)
    c = convergence(scene, samples=(4, 16, 64, 256))
    errors = c["errors"]
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert c["slope"] <= -0.5, c  # at least as fast as 1/√samples (stratification: ≈ −1)
    assert errors[-1] < 0.005, errors


def test_delta_lights_match_the_closed_form_exactly_with_shadows():
    from shadecheck.raytrace import render
    from shadecheck.validation.groundtruth.analytic import analytic_diffuse

    for kind in ("point", "directional"):
        scene = make_scene(kind)
        exact = analytic_diffuse(scene)
        got = render(scene).image.diffuse  # spp = 1: exactly the pixel-centre rays
        m = exact.alpha
        assert (exact.diffuse[m].sum(axis=-1) == 0).sum() > 10  # shadowed pixels exist
        np.testing.assert_allclose(got[m], exact.diffuse[m], rtol=2e-5, atol=1e-7)


def test_analytic_refuses_a_shadowed_or_non_inverse_square_area_light():
    from shadecheck.validation.groundtruth.analytic import AnalyticUnavailable, analytic_diffuse

    scene = make_scene("area")
    with pytest.raises(AnalyticUnavailable, match="unshadowed"):
        analytic_diffuse(scene)
    linear = replace(scene, lights=(replace(scene.lights[0], shadows=False, attenuation=(0.0, 1.0, 0.0)),))
    with pytest.raises(AnalyticUnavailable, match="1/"):
        analytic_diffuse(linear)


def test_crosscheck_reports_the_analytic_comparison(stacks):
    a = stacks["area"][1].analytic
    assert a["area_lights_unshadowed"] and a["samples"] == [16]
    assert 0 < a["relative_rms_error"] < 0.05
    assert stacks["point"][1].analytic["relative_rms_error"] < 1e-5


# ---- engine, variant, CLI ------------------------------------------------------------------


def test_rectangle_to_world_maps_the_corners_and_the_emitting_side():
    from shadecheck.validation.groundtruth.mitsuba_engine import rectangle_to_world

    light = make_scene("area").lights[0]
    m = np.array(rectangle_to_world(light))
    c, e1, e2 = (np.array(v) for v in (light.corner, light.edge1, light.edge2))
    np.testing.assert_allclose(m @ [-1, -1, 0, 1], [*c, 1], atol=1e-12)
    np.testing.assert_allclose(m @ [1, 1, 0, 1], [*(c + e1 + e2), 1], atol=1e-12)
    np.testing.assert_allclose(m @ [1, -1, 0, 1], [*(c + e1), 1], atol=1e-12)
    normal = np.linalg.inv(m[:3, :3]).T @ [0, 0, 1]  # how Mitsuba transforms the rectangle's normal
    n = np.cross(e1, e2)
    np.testing.assert_allclose(normal / np.linalg.norm(normal), n / np.linalg.norm(n), atol=1e-12)


def test_mitsuba_engine_renders_the_diffuse_layer(mitsuba_ready):
    from shadecheck.validation.engines import EngineUnavailable, render_with

    scene = make_scene("point").with_overrides(spp=64)
    result = render_with("mitsuba", scene)
    reference = render_with("raytrace", scene.with_overrides(spp=16)).image.diffuse
    img = result.image
    assert result.engine == "mitsuba" and result.stats["variant"] == mitsuba_ready.variant
    np.testing.assert_array_equal(img.beauty, img.diffuse)
    assert img.specular.max() == 0 and img.ambient.max() == 0
    assert abs(img.diffuse.sum() / reference.sum() - 1) < 0.01
    assert any("diffuse term only" in n for n in result.notes)
    with pytest.raises(EngineUnavailable, match="shadows"):
        render_with("mitsuba", scene, local_only=True)


def test_flat_scenes_have_no_backfacing_normal_pixels_and_a_coarse_sphere_has_some():
    from shadecheck.scenes.loader import load_scene
    from shadecheck.validation.groundtruth.mitsuba_engine import backfacing_normal_pixels

    assert not backfacing_normal_pixels(make_scene("point")).any()
    lowpoly = load_scene("lowpoly").with_overrides(width=W, height=W)
    mask = backfacing_normal_pixels(lowpoly)
    assert 0 < mask.sum() < 0.2 * W * W
    assert not mask[W // 2, W // 2]  # the sphere's centre faces the camera


def test_variant_probe_runs_with_an_empty_home_and_detects_an_abort():
    from shadecheck.validation.groundtruth.mitsuba_variant import FALLBACK, decide, probe_variant

    empty_home = "import os, sys; sys.exit(0 if os.listdir(os.environ['HOME']) == [] else 4)"
    assert probe_variant("llvm_ad_rgb", script=empty_home)[0]
    ok, detail = probe_variant("llvm_ad_rgb", script="import os; os.abort()")
    assert not ok and "SIGABRT" in detail
    choice = decide(None, probe=lambda v: probe_variant(v, script="import os; os.abort()"))
    assert choice.variant == FALLBACK and not choice.probe_ok
    assert any("fell back to scalar_rgb" in n for n in choice.notes)
    forced = decide("scalar_rgb")
    assert forced.variant == "scalar_rgb" and "forced" in forced.notes[0]


def test_cli_crosscheck_with_the_scalar_fallback(mitsuba_ready, scene_file):
    # A separate process: the variant is chosen once per process, here forced to the fallback.
    path = scene_file('name = "cli"\n' + HEADER + LIGHTS["directional"])
    env = dict(os.environ, SHADECHECK_MITSUBA_VARIANT="scalar_rgb")
    proc = subprocess.run([sys.executable, "-m", "shadecheck", "crosscheck", str(path), "--spp", "16",
                           "--seeds", "8", "--raytrace-spp", "4", "--width", "32", "--height", "24", "--json"],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr + proc.stdout
    d = json.loads(proc.stdout)
    assert d["verdict"] == "pass" and d["variant"] == "scalar_rgb" and (d["width"], d["height"]) == (32, 24)
    assert any("forced by SHADECHECK_MITSUBA_VARIANT" in n for n in d["notes"])


def test_cli_exit_status_and_report(mitsuba_ready, scene_file, capsys, monkeypatch):
    import shadecheck.validation.groundtruth.mitsuba_engine as me
    from shadecheck.validation.cli.main import main

    path = scene_file('name = "cli"\n' + HEADER + LIGHTS["point"])
    args = ["crosscheck", str(path), "--spp", "16", "--seeds", "8", "--raytrace-spp", "4",
            "--width", "32", "--height", "24"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "crosscheck cli: PASS" in out and "mean relative error" in out and "noise level" in out
    assert mitsuba_ready.variant in out
    monkeypatch.setattr(me, "DIFFUSE_SCALE", 1.0)
    assert main(args) == 1
    assert "FAIL" in capsys.readouterr().out
    assert main(["crosscheck", str(path), "--seeds", "1"]) == 2


@pytest.mark.parametrize("name", ["cornell", "torus"])
def test_physically_attenuated_library_scenes_pass(mitsuba_ready, name):
    from shadecheck.scenes.loader import load_scene
    from shadecheck.validation.groundtruth.crosscheck import crosscheck

    r = crosscheck(load_scene(name), spp=16, seeds=12, raytrace_spp=4, max_pixels=40 * 30, analytic=False)
    assert r.verdict == "pass", r.summary()
    assert r.pixels_compared > 300
    if name == "cornell":  # the ceiling light is in view: its pixels are left out
        assert r.pixels_excluded > 0


def test_mitsuba_sample_counts_are_even_square_grids():
    from shadecheck.validation.groundtruth.mitsuba_engine import grid_spp

    assert [grid_spp(n) for n in (1, 4, 5, 16, 32, 36, 49, 64, 65)] == [4, 4, 16, 16, 36, 36, 64, 64, 100]
