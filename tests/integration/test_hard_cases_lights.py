"""Hard cases 11, 14, 15, 16: many lights, tiny and edge-on area lights, tiny and huge scenes.

Cases 11 and 16 apply to the rasterizers too; 14 and 15 are area-light estimator cases of
the ray tracer (both its sampled and its analytic estimator).
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from PIL import Image

from shadecheck.scenes.model import PointLight
from shadecheck.shading.image_io import read_exr, srgb_encode
from tests.hard_support import (
    RASTER_ENGINES,
    compare_images,
    finite_nonnegative,
    hard,
    measured,
    phong_direct,
    plane_hits,
    raster_render,
    rel_error,
    rescale,
    to_viewer,
    trace,
)

UP = np.array([0.0, 1.0, 0.0])


# --- case 11: 1,000 point lights ----------------------------------------------------------------

def many_lights_expected(scene):
    """Float64 sums of the diffuse and specular of every light over the plane: (H, W, 3) each."""
    p, _, inside = plane_hits(scene, (0, 0, 0), UP, half_size=(20, 20), axes=((1, 0, 0), (0, 0, 1)))
    m = scene.materials["white"]
    V = to_viewer(scene)
    diffuse = np.zeros(p.shape)
    specular = np.zeros(p.shape)
    for start in range(0, len(scene.lights), 100):  # 100 lights at a time keeps (H, W, K, 3) small
        lights = scene.lights[start:start + 100]
        pos = np.array([l.position for l in lights])
        I = np.array([l.intensity for l in lights])
        L = pos[None, None] - p[:, :, None]
        L /= np.linalg.norm(L, axis=-1, keepdims=True)
        d, s = phong_direct(UP, V[:, :, None], L, I, m.kd, m.ks, m.n)
        diffuse += d.sum(axis=2)
        specular += s.sum(axis=2)
    return inside, diffuse, specular


def check_many_lights(image, scene, label, rtol):
    inside, diffuse, specular = many_lights_expected(scene)
    assert finite_nonnegative(image)
    px = inside & (image.alpha == 1)
    assert px.sum() > 1000
    err_d = rel_error(image.diffuse[px], diffuse[px]).max()
    err_s = rel_error(image.specular[px], specular[px], 1e-3 * specular[px].max()).max()
    measured(label, "diffuse sum of 1,000 lights, relative", err_d)
    measured(label, "specular sum of 1,000 lights, relative (floor 1e-3 of max)", err_s)
    assert err_d <= rtol and err_s <= 10 * rtol


def test_case11_thousand_point_lights_sum_in_float32():
    scene = hard("many_lights")
    assert len(scene.lights) == 1000
    result = trace(scene)
    check_many_lights(result.image, scene, "11 raytrace", 1e-5)
    assert result.image.beauty.max() > 1.2  # HDR: the sum overflows [0, 1]
    assert result.stats["light_samples_per_hit"] == 1000


def test_case11_huge_intensities_stay_finite():
    """Intensities ×1e34: each term near 1e32, the sum near 1e34 — still far from float32's 3.4e38."""
    scene = hard("many_lights")
    scene = replace(scene, lights=tuple(replace(l, intensity=tuple(i * 1e34 for i in l.intensity))
                                        for l in scene.lights))
    result = trace(scene)
    assert np.isfinite(result.image.beauty).all() and result.image.beauty.max() > 1e33
    check_many_lights(result.image, scene, "11 raytrace, intensities ×1e34", 1e-5)


def test_case11_exr_keeps_hdr_png_clamps_and_counts_overflow(tmp_path):
    scene = hard("many_lights")
    result = trace(scene)
    beauty = result.image.beauty
    overflow = int(np.any(beauty > 1.0, axis=-1).sum())
    assert 0 < overflow < beauty.shape[0] * beauty.shape[1]  # some pixels overflow, not all
    result.save(tmp_path / "hdr.exr")
    image, meta = read_exr(tmp_path / "hdr.exr")
    for layer in ("beauty", "diffuse", "specular", "ambient", "alpha"):
        np.testing.assert_array_equal(image.layer(layer), result.image.layer(layer))
    assert meta["scene"] == "hard/many_lights"
    saved = result.save(tmp_path / "preview.png")
    assert saved["overflow_pixels"] == overflow == result.stats["overflow_pixels"]
    png = np.asarray(Image.open(tmp_path / "preview.png"))
    over = beauty > 1.0
    assert (png[over] == 255).all()
    expected = (srgb_encode(beauty[~over]) * 255 + 0.5).astype(np.uint8)
    np.testing.assert_array_equal(png[~over], expected)
    measured("11", f"PNG overflow count (of {overflow + (~np.any(over, -1)).sum()} pixels)", overflow)


@pytest.mark.subprocess
def test_case11_render_command_reports_the_overflow_count(tmp_path, capsys):
    from shadecheck.validation.cli.main import main

    expected = int(np.any(trace(hard("many_lights")).image.beauty > 1.0, axis=-1).sum())
    out = tmp_path / "o.png"
    r = subprocess.run([sys.executable, "-m", "shadecheck", "render", "hard/many_lights", "-o", str(out),
                        "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["stats"]["overflow_pixels"] == expected
    assert main(["render", "hard/many_lights", "-o", str(tmp_path / "p.png")]) == 0  # in-process: faster
    assert f"{expected} pixels overflowed 1.0 and were clamped in the PNG" in capsys.readouterr().out


@pytest.mark.parametrize("engine", RASTER_ENGINES)
def test_case11_thousand_point_lights_in_rasterizers(engine):
    scene = hard("many_lights")
    image = raster_render(engine, scene).image
    check_many_lights(image, scene, f"11 {engine}", RASTER_ENGINES[engine][1])
    assert image.beauty.max() > 1.2


# --- case 14: an area light of area 1e-8 ----------------------------------------------------------

def tiny_area_expected(scene):
    """kd·L·A·cos θ_light·cos θ / d² from the light's centre, and cos θ_light: (H, W) each."""
    light = scene.lights[0]
    centre = np.array(light.corner) + (np.array(light.edge1) + np.array(light.edge2)) / 2
    p, _, _ = plane_hits(scene, (0, 0, 0), UP)
    v = centre - p
    d = np.linalg.norm(v, axis=-1)
    cos = v[..., 1] / d  # the receiver faces +y and the light faces −y: both cosines are v_y/d
    area = np.linalg.norm(np.cross(light.edge1, light.edge2))
    assert abs(area - 1e-8) < 1e-20
    kd = scene.materials["grey"].kd[0]
    return kd * light.radiance[0] * area * cos * cos / d**2, cos, centre


@pytest.mark.parametrize("samples, estimator, tol", [(1, "sampled", 5e-4), (16, "sampled", 5e-5),
                                                      (1, "analytic", 1e-5)])
def test_case14_tiny_area_light_is_the_equivalent_point_light(samples, estimator, tol):
    scene = hard("tiny_area").with_overrides(area_samples=samples, area_estimator=estimator)
    result = trace(scene)
    expected, _, _ = tiny_area_expected(scene)
    image = result.image
    hit = image.alpha == 1
    assert finite_nonnegative(image) and hit.sum() > 1000 and (image.diffuse[hit] > 0).all()
    err = rel_error(image.diffuse[hit][:, 0], expected[hit]).max()
    # One sample sits up to 7e-5 off the centre: a first-order error of about 4·7e-5/d.
    measured("14", f"samples = {samples}, {estimator}: diffuse vs point-light limit, relative", err)
    assert err <= tol
    assert result.stats["shadow_rays"] == int(hit.sum()) * samples


def test_case14_tiny_area_light_equals_a_point_light_times_cos_theta_light():
    scene = hard("tiny_area")
    _, cos_light, centre = tiny_area_expected(scene)
    point = replace(scene, lights=(PointLight(position=tuple(centre), intensity=(1.0, 1.0, 1.0),
                                              attenuation=(0.0, 0.0, 1.0)),))
    area, bulb = trace(scene).image, trace(point).image
    hit = area.alpha == 1
    err = rel_error(area.diffuse[hit], (bulb.diffuse * cos_light[..., None])[hit]).max()
    measured("14", "area light vs point light (L·A) × cos θ_light, relative", err)
    assert err < 5e-4


# --- case 15: an area light seen edge-on, a receiver straddling its plane ------------------------

def edge_on_receivers(scene):
    """First hits on the wall or the floor: positions, normals, masks, kd, all (H, W, ...)."""
    wall_obj = scene.objects[0]
    pw, tw, wall = plane_hits(scene, wall_obj.translate, (-1, 0, 0), half_size=(1, 1),
                              axes=((0, 1, 0), (0, 0, 1)))
    pf, tf, floor = plane_hits(scene, (0, 0, 0), UP, half_size=(2, 2), axes=((1, 0, 0), (0, 0, 1)))
    tw, tf = np.where(wall, tw, np.inf), np.where(floor, tf, np.inf)
    wall, floor = wall & (tw <= tf), floor & (tf < tw)
    p = np.where(wall[..., None], pw, pf)
    n = np.where(wall[..., None], np.array([-1.0, 0.0, 0.0]), UP)
    kd = np.where(wall, scene.materials["wall"].kd[0], scene.materials["floor"].kd[0])
    return p, n, wall, floor, kd


def brute_force_irradiance(light, points, normals, n=256, clip=True):
    """Midpoint rule over an n × n grid on the light, float64: (M,). ``clip=False`` drops max(0, cos θ)."""
    g = (np.arange(n) + 0.5) / n
    s, t = (a.reshape(-1, 1) for a in np.meshgrid(g, g))
    q = np.array(light.corner) + s * np.array(light.edge1) + t * np.array(light.edge2)
    normal = np.cross(light.edge1, light.edge2)
    area = np.linalg.norm(normal)
    normal /= area
    v = q[None] - points[:, None]
    d2 = np.sum(v * v, axis=-1)
    cos = np.sum(v * normals[:, None], axis=-1) / np.sqrt(d2)
    cos = np.maximum(cos, 0) if clip else cos
    cos_light = np.maximum(0, -(v @ normal) / np.sqrt(d2))
    return light.radiance[0] * area / len(q) * (cos * cos_light / d2).sum(axis=1)


def edge_on_reference(scene):
    """kd·E at every receiver pixel: Lambert's formula if shading.polygon_irradiance exists, else brute force."""
    p, n, wall, floor, kd = edge_on_receivers(scene)
    light = scene.lights[0]
    hit = wall | floor
    irradiance = np.zeros(hit.shape)
    try:
        from shadecheck.shading.polygon_irradiance import parallelogram, polygon_irradiance
    except ImportError:
        irradiance[hit] = brute_force_irradiance(light, p[hit], n[hit], n=128)
    else:
        irradiance[hit] = polygon_irradiance(p[hit], n[hit], parallelogram(light.corner, light.edge1, light.edge2),
                                             light.radiance)[:, 0]
    return kd * irradiance, p, wall, floor


def test_case15_reference_needs_horizon_clipping_and_matches_brute_force():
    """The case exercises clipping: dropping max(0, cos θ) changes wall pixels by far more than the tolerance."""
    scene = hard("edge_on_area")
    expected, p, wall, _ = edge_on_reference(scene)
    below = wall & (p[..., 1] < 0.98)
    rows = np.argwhere(below)[:: max(1, below.sum() // 20)]  # about 20 wall points below the light
    pts, nrm = p[tuple(rows.T)], np.tile([-1.0, 0.0, 0.0], (len(rows), 1))
    kd = scene.materials["wall"].kd[0]
    clipped = kd * brute_force_irradiance(scene.lights[0], pts, nrm, n=256)
    unclipped = kd * brute_force_irradiance(scene.lights[0], pts, nrm, n=256, clip=False)
    err = rel_error(expected[tuple(rows.T)], clipped).max()
    measured("15", f"reference vs 256² brute force at {len(rows)} wall points, relative", err)
    assert err < 1e-3
    assert (np.abs(unclipped - clipped) / clipped).max() > 0.2


@pytest.mark.parametrize("samples, estimator, max_tol, mean_tol", [
    (1024, "sampled", 0.03, 2e-3), (16, "analytic", 1e-4, 1e-6)])
def test_case15_edge_on_and_straddling_receivers(samples, estimator, max_tol, mean_tol):
    scene = hard("edge_on_area").with_overrides(area_samples=samples, area_estimator=estimator)
    image = trace(scene).image
    expected, p, wall, floor = edge_on_reference(scene)
    assert finite_nonnegative(image)
    hit = wall | floor
    assert ((image.alpha == 1) == hit).all()
    got = image.diffuse[..., 0]
    # Behind the emitter's plane: exactly nothing. In it (the centre row): edge-on, ~0.
    above = wall & (p[..., 1] > 1.0 + 1e-9)
    edge_on = wall & (np.abs(p[..., 1] - 1.0) < 1e-9)
    assert above.sum() > 200 and edge_on.sum() > 5
    assert (got[above] == 0).all()
    assert got[edge_on].max() < 1e-6 * expected.max()
    rel = rel_error(got[hit], expected[hit], 1e-2 * expected.max())
    measured("15", f"{estimator}, {samples} samples: worst / mean relative error", rel.max())
    measured("15", f"{estimator}, {samples} samples: mean relative error", rel.mean())
    assert rel.max() <= max_tol and rel.mean() <= mean_tol


def test_case15_one_sample_works():
    scene = hard("edge_on_area").with_overrides(area_samples=1)
    image = trace(scene).image
    expected, p, wall, floor = edge_on_reference(scene)
    assert finite_nonnegative(image)
    hit = wall | floor
    # One sample per pixel is noisy but unbiased: the image mean is within a few percent.
    ratio = image.diffuse[..., 0][hit].mean() / expected[hit].mean()
    measured("15", "1 sample: image mean / reference mean", ratio)
    assert abs(ratio - 1) < 0.1
    assert (image.diffuse[..., 0][wall & (p[..., 1] > 1.0 + 1e-9)] == 0).all()


# --- case 16: tiny and huge scenes ------------------------------------------------------------------

def scale_triplet():
    tiny, huge = hard("tiny"), hard("huge")
    unit = rescale(tiny, 1e4)
    # The two files are one scene: huge is the unit scene ×1e6, to the files' 6 digits.
    assert np.allclose(np.array(rescale(unit, 1e6).camera.position), huge.camera.position, rtol=1e-6)
    return tiny, unit, huge


def check_scales(images, label, tol):
    tiny, unit, huge = images
    assert all(finite_nonnegative(i) for i in images)
    for name, image in (("1e-4", tiny), ("1e6", huge)):
        worst, mismatched, both = compare_images(image, unit)
        measured(label, f"coordinates {name} vs unit scale: coverage mismatches", mismatched)
        measured(label, f"coordinates {name} vs unit scale: beauty, relative", worst["beauty"])
        measured(label, f"coordinates {name} vs unit scale: diffuse, relative (floor 1e-3 of max)", worst["diffuse"])
        assert mismatched == 0 and both.sum() > 800
        assert worst["beauty"] <= tol and worst["diffuse"] <= 10 * tol and worst["specular"] <= 10 * tol


def test_case16_tiny_and_huge_scenes_give_the_same_image():
    scenes = scale_triplet()
    results = [trace(s) for s in scenes]
    check_scales([r.image for r in results], "16 raytrace", 1e-4)
    # Shadows were cast at every scale, and the same shadows: the same lit pixels per light.
    assert len({r.stats["shadow_rays"] for r in results}) == 1 and results[0].stats["shadow_rays"] > 1000


@pytest.mark.parametrize("engine", RASTER_ENGINES)
def test_case16_tiny_and_huge_scenes_in_rasterizers(engine):
    images = [raster_render(engine, s).image for s in scale_triplet()]
    check_scales(images, f"16 {engine}", max(1e-4, RASTER_ENGINES[engine][1]))


# --- case 17: attenuation by the viewer distance, and depth cue, at the eye -------------------------

EYE_SCENE = """
[camera]
position = [0.0, 0.0, 0.0]
look_at = [0.0, -0.2, -1.0]
width = 40
height = 30
[materials.m]
ka = 0.2
kd = 0.6
ks = 0.4
n = 12.0
[[objects]]   # a floor, 10 wide: the scene's extent sets the clamp distance
shape = "plane"
size = [10.0, 10.0]
translate = [0.0, -1.0, -5.0]
material = "m"
[[objects]]   # a speck 1e-9 in front of the eye, facing it: well inside the clamp distance
shape = "plane"
size = [1e-10, 1e-10]
rotate = [90.0, 0.0, 0.0]
translate = [0.0, -2e-10, -1e-9]
material = "m"
[ambient]
intensity = 0.1
[[lights]]
type = "point"
position = [0.0, 0.0, 1.0]
intensity = 1.0
attenuation = "quadratic"
attenuation_distance = "viewer"
[[lights]]
type = "directional"
direction = [0.0, 0.0, -1.0]
intensity = 0.5
attenuation = [0.0, 1.0, 0.0]
attenuation_distance = "viewer"
[[lights]]
type = "area"
corner = [-0.5, 0.5, 0.5]
edge1 = [1.0, 0.0, 0.0]
edge2 = [0.0, -0.2, -0.5]
radiance = 2.0
samples = 4
attenuation = [0.0, 0.0, 2.0]
attenuation_distance = "viewer"
[depth_cue]
mode = "linear"
near = 0.0
far = 20.0
color = 0.5
"""


def eye_shading(scene, offsets):
    """The shared Shader at points ``offsets`` in front of the eye (normal and V toward it)."""
    from shadecheck.scenes.geometry import build_geometry
    from shadecheck.shading.camera import PinholeCamera
    from shadecheck.shading.illumination import MIN_DISTANCE_FRACTION
    from shadecheck.shading.plan import make_plan
    from shadecheck.shading.samplers import light_samplers
    from shadecheck.shading.shade import Shader, SurfacePoints

    geometry = build_geometry(scene)
    plan = make_plan(scene, geometry, "raster", shadows_supported=False)
    d_min = MIN_DISTANCE_FRACTION * geometry.extent
    eye = PinholeCamera.from_scene(scene.camera).position
    shader = Shader(scene, geometry, plan, light_samplers(scene.lights, 0, d_min), eye)
    offsets = np.asarray(offsets, np.float64) * d_min
    position = np.stack([np.zeros_like(offsets), np.zeros_like(offsets), -offsets], axis=1)
    normal = np.tile(np.float32([0, 0, 1]), (len(offsets), 1))
    points = SurfacePoints(position, normal, normal, normal, np.zeros(len(offsets), np.intp))
    return shader.shade(points, np.zeros(len(offsets), np.int64)), d_min


def test_case17_the_eye_distance_is_clamped_like_the_light_distance(scene_from_toml):
    """d = 0 (a point on the eye) and d = 1e-9 stay finite: below d_min = 1e-6 × the scene's extent
    every distance gives f_att(d_min) ≤ 1/(c1·d_min + c2·d_min²), for every kind of light."""
    scene = scene_from_toml(EYE_SCENE)
    inside = [0.0, 1e-6, 1e-3, 0.5, 0.99]  # × d_min: the eye itself, 1e-9 and closer, up to the clamp
    shaded, d_min = eye_shading(scene, inside + [1.0])
    for name in ("ambient", "diffuse", "specular"):
        layer = getattr(shaded, name).astype(np.float64)
        assert np.isfinite(layer).all() and (layer >= 0).all(), name
        # The same as at the clamp distance itself (the light directions move by ~1e-5 there at most).
        np.testing.assert_allclose(layer[:-1], np.broadcast_to(layer[-1], layer[:-1].shape), rtol=1e-4, err_msg=name)
    # Depth cue needs no clamp: f(0) = 1 exactly, no fog on the eye.
    assert (shaded.depth_cue[0] == 0).all() and (shaded.depth_cue <= 0.5).all()
    # Exactly the caps, without the area light: a quadratic point light straight above (cos 1, R·V 1)
    # and a linearly attenuated directional light along the normal.
    no_area = replace(scene, lights=scene.lights[:2])
    shaded, _ = eye_shading(no_area, inside)
    cap = 1.0 / (d_min * d_min) + 0.5 / d_min
    f = 1 - 0.0 / 20.0  # depth cue at d ≤ d_min: (20 − d)/20 ≈ 1
    np.testing.assert_allclose(shaded.diffuse[:, 0], 0.6 * cap * f, rtol=1e-5)
    np.testing.assert_allclose(shaded.specular[:, 0], 0.4 * cap * f, rtol=1e-5)


def test_case17_a_surface_inside_the_clamp_renders_finite(scene_from_toml):
    """The ray tracer hits the speck 1e-9 from the eye (rasterizers clip it at their near plane)."""
    scene = scene_from_toml(EYE_SCENE)
    image = trace(scene, local_only=True).image
    assert finite_nonnegative(image)
    centre = image.beauty[15, 20]
    assert centre.max() > 1e6  # the speck: lit at the clamped (huge, finite) factor
    floor = image.beauty[-3, 20]
    assert 0 < floor.max() < 10
