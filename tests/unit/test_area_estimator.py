"""The analytic area-light estimator: exact unshadowed diffuse, ratio-estimated shadows, sampled specular."""

from __future__ import annotations

import numpy as np
import pytest

from shadecheck.raytrace import render
from shadecheck.shading.area_estimators import AnalyticAreaLight, ratio_visibility
from shadecheck.shading.camera import PinholeCamera
from shadecheck.shading.polygon_irradiance import parallelogram, polygon_irradiance

FLOOR = """
[camera]
position = [0.2, 2.2, 1.8]
look_at = [0.0, 0.0, 0.0]
fov = 55.0
width = 48
height = 36
[materials.m]
kd = [0.5, 0.6, 0.7]
[[objects]]
shape = "plane"
size = [30.0, 30.0]
material = "m"
"""

LIGHT = """
[[lights]]
type = "area"
corner = [-0.4, 1.2, -0.3]
edge1 = [0.8, 0.0, 0.0]
edge2 = [0.0, 0.1, 0.6]
radiance = [3.0, 2.0, 1.0]
samples = {samples}
attenuation = {attenuation}
shadows = {shadows}
"""

# A plate between the light and part of the floor: umbra, penumbra and fully lit floor.
OCCLUDER = """
[[objects]]
shape = "plane"
size = [1.0, 3.0]
material = "m"
translate = [-0.7, 0.6, 0.0]
"""


def scene_text(samples=16, attenuation='"quadratic"', shadows="true", occluder=False, estimator="analytic"):
    text = FLOOR + LIGHT.format(samples=samples, attenuation=attenuation, shadows=shadows)
    if occluder:
        text += OCCLUDER
    return text + f'[render]\narea_estimator = "{estimator}"\n'


def floor_hits(scene):
    """Float64 hit points of the renderer's primary rays with the floor y = 0: (H, W, 3)."""
    cam = PinholeCamera.from_scene(scene.camera)
    px, py = cam.sample_positions(0, scene.camera.width * scene.camera.height, 1, 0)
    d = cam.directions(px, py).astype(np.float64)
    t = -cam.position[1] / d[:, 1]
    assert (t > 0).all()
    return (cam.position + t[:, None] * d).reshape(scene.camera.height, scene.camera.width, 3)


def rel_rmse(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.mean(b))


def test_unshadowed_diffuse_is_lamberts_formula_and_draws_no_samples(scene_from_toml, monkeypatch):
    def no_sampling(self, points, ids):
        raise AssertionError("the analytic estimator sampled a light that needs no samples")

    monkeypatch.setattr(AnalyticAreaLight, "sample", no_sampling)
    # Quadratic attenuation with c2 = 2 halves the irradiance: the 1/c2 factor must be there.
    scene = scene_from_toml(scene_text(samples=64, attenuation="[0.0, 0.0, 2.0]", shadows="false"))
    result = render(scene)
    assert result.stats["shadow_rays"] == 0
    p = floor_hits(scene).reshape(-1, 3)
    light = scene.lights[0]
    e = polygon_irradiance(p, np.tile([0.0, 1.0, 0.0], (len(p), 1)),
                           parallelogram(light.corner, light.edge1, light.edge2), light.radiance) / 2.0
    expected = (np.array([0.5, 0.6, 0.7]) * e).reshape(result.image.diffuse.shape)
    rel = np.abs(result.image.diffuse - expected) / np.maximum(expected, 1e-30)
    assert expected.max() > 0.1 and rel.max() < 1e-5, rel.max()


def test_sampled_estimator_converges_to_the_analytic_one(scene_from_toml):
    exact = render(scene_from_toml(scene_text(shadows="false"))).image.diffuse
    errors = [rel_rmse(render(scene_from_toml(scene_text(samples=n, shadows="false", estimator="sampled")))
                       .image.diffuse, exact) for n in (4, 64)]
    assert errors[1] < 0.25 * errors[0] and errors[1] < 0.02, errors


def test_fully_lit_points_are_exact_with_shadows_on(scene_from_toml):
    unshadowed = render(scene_from_toml(scene_text(shadows="false"))).image.diffuse
    # Nothing blocks the light: every ratio is exactly 1, so the result is bit-identical.
    lit = render(scene_from_toml(scene_text(shadows="true")))
    assert lit.stats["shadow_rays"] > 0
    np.testing.assert_array_equal(lit.image.diffuse, unshadowed)
    # With an occluder, the pixels none of whose shadow rays are blocked stay exact too.
    occluded = render(scene_from_toml(scene_text(shadows="true", occluder=True))).image.diffuse
    reference = render(scene_from_toml(scene_text(samples=1024, shadows="true", occluder=True))).image.diffuse
    fully_lit = np.all(np.abs(reference - unshadowed) == 0, axis=-1)
    assert 0.1 < fully_lit.mean() < 0.9
    np.testing.assert_array_equal(occluded[fully_lit], unshadowed[fully_lit])
    assert (occluded[..., 0] < 0.5 * unshadowed[..., 0]).mean() > 0.05  # and the shadow is there


def test_ratio_estimator_beats_the_sampled_one_and_converges(scene_from_toml):
    reference = render(scene_from_toml(scene_text(samples=2048, occluder=True, estimator="sampled"))).image.diffuse
    err = {est: [rel_rmse(render(scene_from_toml(scene_text(samples=n, occluder=True, estimator=est)))
                          .image.diffuse, reference) for n in (4, 64)]
           for est in ("sampled", "analytic")}
    assert err["analytic"][0] < 0.7 * err["sampled"][0], err
    assert err["analytic"][1] < 0.3 * err["analytic"][0] and err["analytic"][1] < 0.02, err


def test_specular_stays_sampled_with_the_same_samples(scene_from_toml):
    text = scene_text(occluder=True).replace('kd = [0.5, 0.6, 0.7]', 'kd = [0.5, 0.6, 0.7]\nks = 0.4\nn = 12.0')
    analytic = render(scene_from_toml(text))
    sampled = render(scene_from_toml(text.replace('"analytic"', '"sampled"')))
    assert analytic.image.specular.max() > 0.01
    np.testing.assert_array_equal(analytic.image.specular, sampled.image.specular)
    assert analytic.stats["shadow_rays"] == sampled.stats["shadow_rays"]
    # Unshadowed, the highlight still needs the samples (and no shadow rays).
    unshadowed = render(scene_from_toml(text.replace("shadows = true", "shadows = false")))
    assert unshadowed.stats["shadow_rays"] == 0 and unshadowed.image.specular.max() > 0.01


def test_output_does_not_depend_on_the_thread_count(scene_from_toml):
    scene = scene_from_toml(scene_text(occluder=True))
    one, two = render(scene, threads=1), render(scene, threads=2)
    np.testing.assert_array_equal(one.image.beauty, two.image.beauty)


def test_non_inverse_square_light_falls_back_to_sampling_with_a_note(scene_from_toml):
    analytic = render(scene_from_toml(scene_text(attenuation='"linear"', occluder=True)))
    sampled = render(scene_from_toml(scene_text(attenuation='"linear"', occluder=True, estimator="sampled")))
    np.testing.assert_array_equal(analytic.image.diffuse, sampled.image.diffuse)
    assert any("stays sampled" in n for n in analytic.notes)
    assert not any("stays sampled" in n for n in sampled.notes)


def test_ratio_visibility_edge_cases():
    w = np.array([[1.0, 3.0, 0.0], [0.0, 0.0, 0.0], [0.2, 0.2, 0.6], [0.5, 0.5, 0.0]], np.float32)
    v = np.array([[True, False, False], [False, False, False], [True, True, True], [False, False, True]])
    got = ratio_visibility(w, v)
    # weighted visible fraction; no weight → no evidence of shadow → 1; all visible → exactly 1
    np.testing.assert_allclose(got, [0.25, 1.0, 1.0, 0.0], rtol=1e-6)
    assert got[2] == 1.0 and got.dtype == np.float32


@pytest.mark.parametrize("estimator", ["sampled", "analytic"])
def test_local_only_casts_no_shadow_rays(scene_from_toml, estimator):
    result = render(scene_from_toml(scene_text(occluder=True, estimator=estimator)), local_only=True)
    assert result.stats["shadow_rays"] == 0


def test_plan_and_stats_say_an_unshadowed_analytic_light_draws_no_samples(scene_from_toml):
    from shadecheck.raytrace import render

    scene = scene_from_toml("""
[camera]
position = [0, 2, 3]
look_at = [0, 0, 0]
width = 16
height = 12
[materials.m]
kd = 0.5
[[objects]]
shape = "plane"
size = [4, 4]
material = "m"
[[lights]]
type = "area"
corner = [-0.5, 1.5, -0.5]
edge1 = [1, 0, 0]
edge2 = [0, 0, 1]
radiance = 2.0
samples = 9
shadows = false
[render]
area_estimator = "analytic"
""")
    result = render(scene)
    assert result.plan["lights"][0]["samples"] == 0 and result.plan["area_estimator"] == "analytic"
    assert result.stats["light_samples_per_hit"] == 0 and result.stats["shadow_rays"] == 0
    sampled = render(scene.with_overrides(area_estimator="sampled"))
    assert sampled.plan["lights"][0]["samples"] == 9 and sampled.stats["light_samples_per_hit"] == 9
    with_shadows = render(scene.with_overrides(shadows=True))
    assert with_shadows.plan["lights"][0]["samples"] == 9 and with_shadows.stats["shadow_rays"] > 0
