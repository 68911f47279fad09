"""The ray-traced reference: exact numbers at pixel centres, shadows, and exact ray counts."""

from __future__ import annotations

import numpy as np
import pytest

from shadecheck.raytrace import render
from shadecheck.shading.camera import PinholeCamera

PLANE = """
[camera]
position = [0.3, 3.0, 2.5]
look_at = [0.0, 0.0, 0.0]
fov = 50.0
width = 64
height = 48
[materials.m]
kd = [0.5, 0.6, 0.7]
[[objects]]
shape = "plane"
size = [40.0, 40.0]
material = "m"
"""

POINT = """
[[lights]]
type = "point"
position = [0.4, 2.0, -0.3]
intensity = [1.0, 0.8, 0.5]
attenuation = [1.0, 0.5, 0.25]
"""


def plane_hits(scene):
    """Float64 hit points of the renderer's own float32 primary rays with the plane y = 0."""
    cam = PinholeCamera.from_scene(scene.camera)
    px, py = cam.sample_positions(0, scene.camera.width * scene.camera.height, 1, 0)
    d = cam.directions(px, py).astype(np.float64)
    t = -cam.position[1] / d[:, 1]
    p = cam.position + t[:, None] * d
    shape = (scene.camera.height, scene.camera.width)
    return p.reshape(shape + (3,)), (t > 0).reshape(shape)


def test_point_light_diffuse_matches_the_formula_to_float32_precision(scene_from_toml):
    scene = scene_from_toml(PLANE + POINT)
    result = render(scene)
    p, valid = plane_hits(scene)
    to_light = np.array([0.4, 2.0, -0.3]) - p
    d = np.linalg.norm(to_light, axis=-1)
    cos = to_light[..., 1] / d
    f_att = 1.0 / (1.0 + 0.5 * d + 0.25 * d * d)
    expected = np.array([0.5, 0.6, 0.7]) * np.array([1.0, 0.8, 0.5]) * (cos * f_att)[..., None]
    got = result.image.diffuse
    assert valid.all() and (result.image.alpha == 1).all()
    rel = np.abs(got - expected) / expected
    assert rel.max() < 1e-5, rel.max()
    assert (result.image.specular == 0).all() and (result.image.ambient == 0).all()
    np.testing.assert_array_equal(result.image.beauty, result.image.diffuse)


def test_directional_light_diffuse_is_kd_I_cos(scene_from_toml):
    scene = scene_from_toml(PLANE + '[[lights]]\ntype = "directional"\ndirection = [0.3, -1.0, 0.2]\nintensity = 0.7\n')
    got = render(scene).image.diffuse
    cos = 1.0 / np.linalg.norm([0.3, -1.0, 0.2])
    expected = np.array([0.5, 0.6, 0.7]) * 0.7 * cos
    assert np.abs(got - expected).max() / expected.min() < 1e-6


def test_specular_and_ambient_terms_at_a_pixel_centre(scene_from_toml):
    text = PLANE.replace("kd = [0.5, 0.6, 0.7]", "kd = 0.2\nka = 0.5\nks = [0.3, 0.4, 0.5]\nn = 7.0") + POINT
    text += "[ambient]\nintensity = [0.1, 0.2, 0.3]\n"
    scene = scene_from_toml(text)
    image = render(scene).image
    p, _ = plane_hits(scene)
    cam = PinholeCamera.from_scene(scene.camera)
    L = np.array([0.4, 2.0, -0.3]) - p
    d = np.linalg.norm(L, axis=-1, keepdims=True)
    L /= d
    V = cam.position - p
    V /= np.linalg.norm(V, axis=-1, keepdims=True)
    N = np.array([0.0, 1.0, 0.0])
    R = 2 * L[..., 1:2] * N - L
    f_att = 1.0 / (1.0 + 0.5 * d + 0.25 * d * d)
    lobe = np.clip((R * V).sum(-1, keepdims=True), 0, 1) ** 7.0
    expected = np.array([0.3, 0.4, 0.5]) * np.array([1.0, 0.8, 0.5]) * f_att * lobe
    np.testing.assert_allclose(image.specular, expected, rtol=2e-4, atol=1e-7)
    np.testing.assert_allclose(image.ambient, np.broadcast_to([0.05, 0.1, 0.15], image.ambient.shape), rtol=1e-7)
    np.testing.assert_allclose(image.beauty, image.ambient + image.diffuse + image.specular, rtol=1e-6)


OCCLUDER = """
[[objects]]
shape = "box"
extents = [0.6, 0.1, 0.6]
material = "m"
translate = [0.4, 1.0, -0.3]
"""


def test_shadowed_point_is_dark_and_lit_point_is_lit(scene_from_toml):
    scene = scene_from_toml(PLANE + POINT + OCCLUDER)
    image = render(scene).image
    # The plane point straight below the light is shadowed by the box; a far point is lit.
    cam = PinholeCamera.from_scene(scene.camera)

    def pixel_of(point):
        px, py = cam.camera_to_pixels(cam.to_camera_space(np.array([point])))
        return int(py[0]), int(px[0])

    below = pixel_of([0.4, 0.0, -0.3])
    far = pixel_of([-1.5, 0.0, 1.0])
    assert image.diffuse[below].max() == 0.0
    assert image.diffuse[far].min() > 0.01
    unshadowed = render(scene.with_overrides(shadows=False)).image
    assert unshadowed.diffuse[below].min() > 0.05


def test_shadow_ray_counts_are_exact(scene_from_toml):
    lit = render(scene_from_toml(PLANE + POINT))
    assert lit.stats["primary_rays"] == 64 * 48
    assert lit.stats["hits"] == 64 * 48
    assert lit.stats["shadow_rays"] == lit.stats["hits"], "one shadow ray per lit hit pixel"
    assert lit.stats["shadow_rays_per_light"] == [64 * 48]
    off = render(scene_from_toml(PLANE + POINT.replace('attenuation', 'shadows = false\nattenuation')))
    assert off.stats["shadow_rays"] == 0
    assert off.plan["lights"][0]["shadow_rays"] is False
    np.testing.assert_array_equal(off.image.diffuse, lit.image.diffuse)


def test_area_light_casts_samples_shadow_rays_only_in_front_of_the_light(scene_from_toml):
    area = """
[[lights]]
type = "area"
corner = [-0.5, 2.0, -0.5]
edge1 = [1.0, 0.0, 0.0]
edge2 = [0.0, 0.0, 1.0]
radiance = 3.0
samples = 5
"""
    down = render(scene_from_toml(PLANE + area))  # edge1 × edge2 = −y: emits toward the plane
    assert down.stats["shadow_rays"] == 64 * 48 * 5
    up = render(scene_from_toml(PLANE + area.replace("edge1 = [1.0, 0.0, 0.0]\nedge2 = [0.0, 0.0, 1.0]",
                                                    "edge1 = [0.0, 0.0, 1.0]\nedge2 = [1.0, 0.0, 0.0]")))
    assert up.stats["shadow_rays"] == 0 and up.image.diffuse.max() == 0


def test_plan_skips_terms_the_scene_does_not_call_for(scene_from_toml):
    result = render(scene_from_toml(PLANE + POINT))
    assert result.plan["diffuse"] and not result.plan["specular"] and not result.plan["ambient"]
    dark = render(scene_from_toml(PLANE + POINT.replace("intensity = [1.0, 0.8, 0.5]", "intensity = 0")))
    assert dark.stats["shadow_rays"] == 0 and not dark.plan["diffuse"]
    assert dark.plan["lights"][0]["contributes"] is False


def test_spp_gives_coverage_fractions_at_silhouettes(scene_from_toml):
    text = PLANE.replace('shape = "plane"\nsize = [40.0, 40.0]', 'shape = "sphere"\nradius = 1.0') + POINT
    one = render(scene_from_toml(text))
    many = render(scene_from_toml(text + "[render]\nspp = 9\n"))
    assert set(np.unique(one.image.alpha)) <= {0.0, 1.0}
    partial = (many.image.alpha > 0) & (many.image.alpha < 1)
    assert partial.sum() > 10
    assert many.stats["primary_rays"] == 64 * 48 * 9
    assert abs(many.image.alpha.sum() - one.image.alpha.sum()) / one.image.alpha.sum() < 0.05


@pytest.mark.parametrize("name", ["spheres", "cornell", "sun"])
def test_builtin_scenes_render_finite_images(name):
    from shadecheck.scenes import load_scene

    result = render(load_scene(name).with_overrides(width=40, height=30))
    for layer in ("beauty", "ambient", "diffuse", "specular"):
        values = result.image.layer(layer)
        assert np.isfinite(values).all() and (values >= 0).all()
    assert result.image.beauty.max() > 0.1


def test_area_light_diffuse_approaches_lambert_irradiance_as_samples_grow(scene_from_toml):
    from shadecheck.shading.polygon_irradiance import parallelogram, polygon_irradiance

    area = """
[[lights]]
type = "area"
corner = [-0.6, 1.5, -0.4]
edge1 = [1.2, 0.0, 0.0]
edge2 = [0.0, 0.3, 0.8]
radiance = [3.0, 2.0, 1.0]
shadows = false
"""
    scene = scene_from_toml(PLANE + area)
    p, _ = plane_hits(scene)
    light = scene.lights[0]
    exact = polygon_irradiance(p.reshape(-1, 3), np.tile([0.0, 1.0, 0.0], (p.size // 3, 1)),
                               parallelogram(light.corner, light.edge1, light.edge2), light.radiance)
    exact = exact.reshape(p.shape) * np.array([0.5, 0.6, 0.7])
    errors = []
    for samples in (4, 16, 64, 256):
        got = render(scene.with_overrides(area_samples=samples)).image.diffuse
        errors.append(np.sqrt(np.mean((got - exact) ** 2)) / np.mean(exact))
    # Stratified sampling converges at least as fast as 1/sqrt(samples): ×4 samples, error ÷ ≥ 2.
    assert all(b < a / 1.8 for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 5e-3, errors
