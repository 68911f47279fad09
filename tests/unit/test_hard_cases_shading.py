"""Hard cases 1, 2, 3, 6, 7: the illumination equation at its edges, in every renderer.

Each test loads its scene from ``scenes/library/hard/`` and states the numbers every pixel
must hold (computed here in float64 from the scene), first for the ray tracer, then for
the rasterizers (engine ``raster`` and ``gl``, Phong shading, compared also with the ray
tracer's local-only render), which are skipped while their modules are missing.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from shadecheck.scenes.geometry import build_geometry
from shadecheck.shading.illumination import MIN_DISTANCE_FRACTION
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
    sphere_mask,
    to_viewer,
    trace,
)

UP = np.array([0.0, 1.0, 0.0])


# --- case 1: grazing light ------------------------------------------------------------------

GRAZING = (1e-7, 0.0, -1e-7)  # N·L of the directional light


def grazing_scene(eps: float, camera_x: float | None = None):
    scene = hard("grazing")
    light = replace(scene.lights[0], direction=(-math.sqrt(1.0 - eps * eps), -eps, 0.0))
    scene = replace(scene, lights=(light,))
    if camera_x is not None:
        scene = replace(scene, camera=replace(scene.camera, position=(camera_x,) + scene.camera.position[1:]))
    return scene


def check_grazing(images, scene, rtol, case_label):
    """Diffuse = kd·I·max(0, ε) per pixel, and the beauty moves by no more than that."""
    kd = np.array(scene.materials["matte"].kd)
    for eps, image in zip(GRAZING, images):
        assert finite_nonnegative(image)
        covered = image.alpha == 1
        assert covered.sum() > 0.8 * covered.size
        expected = kd * max(float(np.float32(eps)), 0.0)
        got = image.diffuse[covered]
        if eps > 0:
            err = rel_error(got, expected).max()
            measured(case_label, f"diffuse at N·L = {eps:g}, relative", err)
            assert err <= rtol
        else:
            assert (got == 0).all(), f"N·L = {eps}: light at or below the horizon must give exactly 0"
    base = images[1].beauty.astype(np.float64)
    for eps, image in zip(GRAZING, images):
        jump = np.abs(image.beauty - base)[images[1].alpha == 1]
        # "no jump beyond the value's own size": the diffuse kd·I·|ε| plus float32 rounding of the sum
        allowed = kd.max() * abs(eps) * (1 + rtol) + 2 * np.spacing(np.float32(base.max()))
        measured(case_label, f"beauty jump N·L = {eps:g} vs 0", jump.max())
        assert jump.max() <= allowed


def test_case1_grazing_light_is_finite_nonnegative_and_continuous():
    scenes = [grazing_scene(eps) for eps in GRAZING]
    results = [trace(s) for s in scenes]
    check_grazing([r.image for r in results], scenes[0], 1e-6, "1 raytrace")
    # Camera on the light's side: R ≈ −L points away from it, so no highlight anywhere.
    for r in results:
        assert (r.image.specular == 0).all()
    # The lit render really cast its grazing shadow rays, and none hit the plane itself.
    assert results[0].stats["shadow_rays"] == results[0].stats["hits"] > 0
    assert results[1].stats["shadow_rays"] == results[2].stats["shadow_rays"] == 0


def test_case1_specular_is_cut_at_the_horizon_by_definition():
    """Camera opposite the light: R·V > 0 at grazing, so the Phong specular jumps at N·L = 0.

    The model defines the specular as zero where N·L ≤ 0 (no highlight from a light below the
    horizon), so at N·L = +1e-7 it is ks·I·(R·V)^n and at 0 and −1e-7 exactly 0: a jump of
    the size of the highlight, by definition — while diffuse and ambient stay continuous.
    """
    scenes = [grazing_scene(eps, camera_x=-3.0) for eps in GRAZING]
    images = [trace(s).image for s in scenes]
    m = scenes[0].materials["matte"]
    p, _, inside = plane_hits(scenes[0], (0, 0, 0), UP)
    lit = inside & (images[0].alpha == 1)
    L = np.array([math.sqrt(1 - 1e-14), float(np.float32(1e-7)), 0.0])
    _, spec = phong_direct(UP, to_viewer(scenes[0]), L, 1.0, m.kd, m.ks, m.n)
    err = rel_error(images[0].specular[lit], spec[lit]).max()
    measured("1", "specular at N·L = 1e-7 (camera opposite), relative", err)
    assert err < 1e-4 and spec[lit].max() > 0.05 and (spec[lit] > 0).all()  # a highlight on one side of N·L = 0 ...
    assert (images[1].specular == 0).all() and (images[2].specular == 0).all()  # ... none on the other
    assert np.abs(images[0].diffuse - images[1].diffuse).max() <= 1e-6


@pytest.mark.parametrize("engine", RASTER_ENGINES)
def test_case1_grazing_light_in_rasterizers(engine):
    scenes = [grazing_scene(eps) for eps in GRAZING]
    images = [raster_render(engine, s).image for s in scenes]
    check_grazing(images, scenes[0], RASTER_ENGINES[engine][1], f"1 {engine}")
    for image in images:
        assert (image.specular == 0).all()


# --- case 2: light behind the surface, mirror direction toward the viewer -------------------

def behind_light_plane(scene):
    """Plane pixels (outside the sphere's outline) and R·V, N·L there."""
    p, _, inside = plane_hits(scene, (0, 0, 0), UP)
    light = np.array(scene.lights[0].position)
    L = light - p
    L /= np.linalg.norm(L, axis=-1, keepdims=True)
    V = to_viewer(scene)
    R = 2 * L[..., 1:2] * UP - L
    sphere = scene.objects[1]
    c = np.array(sphere.translate) - np.array(scene.camera.position)
    d = -V
    miss = np.linalg.norm(np.cross(d, c), axis=-1) > 1.05 * sphere.radius  # well clear of the ball
    return inside & miss, np.sum(R * V, axis=-1), L[..., 1]





def check_no_leak(image, scene, plane):
    m = scene.materials["glossy"]
    ambient = np.float32(scene.ambient[0]) * np.float32(m.ka[0])
    assert finite_nonnegative(image)
    plane = plane & (image.alpha == 1)  # the 40 × 40 plane ends before the horizon
    assert plane.sum() > 500
    assert (image.diffuse[plane] == 0).all() and (image.specular[plane] == 0).all()
    assert (image.beauty[plane] == ambient).all()
    # Everywhere (sphere included): a highlight only where the diffuse term is lit, i.e. N·L > 0.
    assert not ((image.specular > 0) & (image.diffuse == 0)).any()


def test_case2_light_behind_surface_leaks_no_highlight():
    scene = hard("behind_light")
    plane, r_dot_v, n_dot_l = behind_light_plane(scene)
    assert plane.sum() > 500 and (n_dot_l[plane] < 0).all()
    assert r_dot_v[plane].max() > 0.5  # the formal mirror direction does point at the viewer
    measured("2", "largest R·V on the plane (where N·L < 0)", r_dot_v[plane].max())
    for local_only in (False, True):
        result = trace(scene, local_only=local_only)
        check_no_leak(result.image, scene, plane)
    # Without shadows the sphere's underside is lit from below: the implication above is not vacuous.
    assert result.image.specular.max() > 0.1


@pytest.mark.parametrize("engine", RASTER_ENGINES)
def test_case2_no_highlight_leak_in_rasterizers(engine):
    scene = hard("behind_light")
    plane, _, _ = behind_light_plane(scene)
    image = raster_render(engine, scene).image
    check_no_leak(image, scene, plane)
    assert image.specular.max() > 0.1


# --- case 3: back faces seen by the camera ----------------------------------------------------

def face_up(scene):
    return replace(scene, objects=tuple(replace(o, rotate=(0.0, 0.0, 0.0)) for o in scene.objects))


def backface_expected(scene):
    """Float64 diffuse and specular of the two planes seen from above, normal +y toward the camera."""
    p, _, _ = plane_hits(scene, (0, 0, 0), UP)
    m = scene.materials["paint"]
    V = to_viewer(scene)
    sun, bulb = scene.lights
    d1, s1 = phong_direct(UP, V, -np.array(sun.direction), sun.intensity, m.kd, m.ks, m.n)
    L = np.array(bulb.position) - p
    L /= np.linalg.norm(L, axis=-1, keepdims=True)
    d2, s2 = phong_direct(UP, V, L, bulb.intensity, m.kd, m.ks, m.n)
    return d1 + d2, s1 + s2


def test_case3_back_faces_are_shaded_two_sided_like_front_faces():
    scene = hard("backfaces")
    back, front = trace(scene).image, trace(face_up(scene)).image
    assert (back.alpha == front.alpha).all() and back.alpha.sum() > 400
    worst, mismatched, _ = compare_images(back, front)
    measured("3", "back faces vs the same planes face up, relative", max(worst.values()))
    # Not bit-identical: the turned-over triangles list their vertices in another order, so
    # Embree's float32 barycentrics (and the hit points, V, L) differ by an ulp or so.
    assert mismatched == 0 and max(worst.values()) < 1e-5
    diffuse, specular = backface_expected(scene)
    lit = back.alpha == 1
    err_d = rel_error(back.diffuse[lit], diffuse[lit]).max()
    err_s = np.abs(back.specular[lit] - specular[lit]).max()
    measured("3", "diffuse vs float64 formula, relative", err_d)
    measured("3", "specular vs float64 formula, absolute", err_s)
    assert err_d < 1e-5 and err_s < 1e-5 and specular[lit].max() > 0.05


@pytest.mark.parametrize("engine", RASTER_ENGINES)
def test_case3_back_faces_in_rasterizers_match_the_ray_tracer(engine):
    scene = hard("backfaces")
    tol = RASTER_ENGINES[engine][1]
    test = raster_render(engine, scene).image
    reference = trace(scene, local_only=True).image
    worst, mismatched, both = compare_images(test, reference)
    measured("3", f"{engine} vs ray tracer, relative", max(worst.values()))
    assert both.sum() > 400, "back faces were culled"
    assert mismatched <= 4 and max(worst.values()) <= tol, (worst, mismatched)
    flipped = raster_render(engine, face_up(scene)).image
    worst, mismatched, _ = compare_images(test, flipped)
    assert mismatched <= 4 and max(worst.values()) <= tol


# --- case 6: a point light on or 1e-9 from the surface ----------------------------------------

LIGHT_ON_SURFACE = [(h, att) for h in (1e-9, 0.0) for att in ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0))]


def light_on_surface_scene(height, attenuation):
    scene = hard("light_on_surface")
    light = replace(scene.lights[0], position=(0.0, height, 0.0), attenuation=attenuation)
    return replace(scene, lights=(light,))


def check_light_on_surface(image, scene, height, attenuation, rtol, label, exact_centre=True):
    kd = np.array(scene.materials["grey"].kd)
    c = np.array(attenuation)
    d_min = float(np.float32(MIN_DISTANCE_FRACTION * build_geometry(scene).extent))
    assert finite_nonnegative(image) and (image.alpha == 1).all()
    centre = image.diffuse[24, 24]
    if height == 0:
        # The light lies in the plane: N·L = 0 at every point, whatever 1/d does.
        assert (image.diffuse == 0).all()
        return
    # The centre pixel's hit is exactly under the light at d = 1e-9 < d_min: the clamp decides.
    clamp = kd / (c[1] * d_min + c[2] * d_min**2)
    err = rel_error(centre, clamp).max()
    measured(label, f"clamped centre pixel, c = {tuple(attenuation)}, relative", err)
    if exact_centre:
        assert err < 1e-5
    else:
        # GL interpolates the position as a float32 varying: off by ~1e-8 sideways, ten times
        # the light's height, so N·L there is anything in [0, 1] — but never above the clamp.
        assert (centre <= clamp * (1 + rtol)).all() and (centre >= 0).all()
    # Elsewhere d ≫ d_min: the plain formula, kd·I·(h/d)·f_att(d).
    p, _, _ = plane_hits(scene, (0, 0, 0), UP)
    d = np.linalg.norm(np.array([0.0, height, 0.0]) - p, axis=-1)
    expected = kd * (height / d / (c[1] * d + c[2] * d * d))[..., None]
    off = np.ones(d.shape, bool)
    off[24, 24] = False
    err = rel_error(image.diffuse[off], expected[off]).max()
    measured(label, f"off-centre pixels, c = {tuple(attenuation)}, relative", err)
    assert err < rtol


@pytest.mark.parametrize("height, attenuation", LIGHT_ON_SURFACE)
def test_case6_light_on_the_surface_is_finite_and_clamped(height, attenuation):
    scene = light_on_surface_scene(height, attenuation)
    image = trace(scene).image
    check_light_on_surface(image, scene, height, attenuation, 3e-5, "6 raytrace")


@pytest.mark.parametrize("engine", RASTER_ENGINES)
@pytest.mark.parametrize("height, attenuation", LIGHT_ON_SURFACE)
def test_case6_light_on_the_surface_in_rasterizers(engine, height, attenuation):
    scene = light_on_surface_scene(height, attenuation)
    image = raster_render(engine, scene).image
    check_light_on_surface(image, scene, height, attenuation, max(3e-5, RASTER_ENGINES[engine][1]),
                           f"6 {engine}", exact_centre=engine != "gl")


# --- case 7: specular exponents 0, 1e-6, 1e4, 1e7 -----------------------------------------------

QUADS = {"n0": -1.65, "n1e_6": -0.55, "n1e4": 0.55, "n1e7": 1.65}


def check_exponents(image, scene, label, rtol):
    assert finite_nonnegative(image)
    sun = scene.lights[0]
    L = -np.array(sun.direction)
    V = to_viewer(scene)
    for name, x in QUADS.items():
        m = scene.materials[name]
        _, _, inside = plane_hits(scene, (x, 0, 0), UP, half_size=(0.48, 0.48), axes=((1, 0, 0), (0, 0, 1)))
        quad = inside & (image.alpha == 1)
        assert quad.sum() > 20
        blinn = m.specular_model == "blinn-phong"
        _, expected = phong_direct(UP, V, L, sun.intensity, m.kd, m.ks, m.n, blinn=blinn)
        got = image.specular[quad]
        bound = np.float32(m.ks[0]) * np.float32(sun.intensity[0])
        assert got.max() <= bound
        if m.n == 0:
            assert (got == bound).all()  # 0^0 = 1: ks·I wherever N·L > 0 (all of the quad)
        elif m.n < 1:
            err = rel_error(got, expected[quad]).max()
            measured(label, f"n = {m.n:g}, relative", err)
            assert err < max(rtol, 1e-5)
        else:
            # x^n amplifies the float32 rounding of R·V or N·H (≈ 6e-8) n-fold: judge with that sensitivity.
            err = np.abs(got - expected[quad]).max()
            measured(label, f"n = {m.n:g}, absolute (highlight peak {expected[quad].max():.3g})", err)
            rv = (expected[quad] / m.ks[0]) ** (1 / m.n)
            allowed = m.ks[0] * np.minimum(1.0, m.n * 2e-7 * rv ** (m.n - 1)).max() + 1e-6
            assert err <= allowed
    # The n = 1e4 highlight is really there (the light was aimed to put it on that quad).
    _, _, inside = plane_hits(scene, (0.55, 0, 0), UP, half_size=(0.48, 0.48), axes=((1, 0, 0), (0, 0, 1)))
    assert image.specular[inside].max() > 0.1
    # The n = 0 sphere: specular is exactly ks·I where lit (diffuse > 0) and exactly 0 past the terminator.
    sphere = scene.materials["sphere"]
    ball = scene.objects[-1]
    ks = np.array(sphere.ks, np.float32) * np.array(sun.intensity, np.float32)
    on_sphere = sphere_mask(scene, ball.translate, 0.95 * ball.radius) & (image.alpha == 1)
    lit = image.diffuse[..., 0] > 0
    assert on_sphere.sum() > 30 and (lit & on_sphere).any() and (~lit & on_sphere).any()
    assert (image.specular[on_sphere & lit] == ks).all()
    assert (image.specular[on_sphere & ~lit] == 0).all()


@pytest.mark.parametrize("case", ["exponents", "exponents_blinn"])
def test_case7_extreme_specular_exponents(case):
    scene = hard(case)
    check_exponents(trace(scene).image, scene, f"7 raytrace {case}", 1e-5)


@pytest.mark.parametrize("case", ["exponents", "exponents_blinn"])
@pytest.mark.parametrize("engine", RASTER_ENGINES)
def test_case7_extreme_specular_exponents_in_rasterizers(engine, case):
    scene = hard(case)
    check_exponents(raster_render(engine, scene).image, scene, f"7 {engine} {case}", RASTER_ENGINES[engine][1])
