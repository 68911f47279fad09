"""Hard cases 4 and 5: shadow rays neither shadow their own surface (acne) nor pass through walls (leaks).

Shadows are the ray tracer's alone (the rasterizers simulate local illumination), so
these cases apply to it only.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import shadecheck.raytrace.offset as raytrace_offset
from shadecheck.scenes.errors import SceneError
from shadecheck.scenes.geometry import build_geometry
from tests.hard_support import finite_nonnegative, hard, measured, rel_error, rescale, trace

# --- case 4: shadow acne at 85°, at three scales and far from the origin ---------------------

# (scale, translation along x, y and z); 1e-3 at 1e5 is not representable in float32 (the
# plane's 3e-3 extent is less than the 7.8e-3 spacing of float32 numbers there): see below.
ACNE_SCALES = [(1e-3, 0.0), (1.0, 0.0), (1e4, 0.0), (1.0, 1e5), (1e4, 1e5)]


def acne_image(scale, shift):
    scene = rescale(hard("acne"), scale, (shift, shift, shift))
    result = trace(scene)
    geometry = build_geometry(scene)
    return scene, result, geometry


def lit_everywhere(scene, result, geometry, label):
    """Worst relative deviation of the diffuse from kd·I·(N·L) over the visible pixels."""
    image = result.image
    visible = image.alpha == 1
    assert visible.sum() > 0.6 * visible.size
    # The float32 plane: its own (rounded) normal, which is what 85° means for it.
    n = geometry.face_normals.astype(np.float64)
    assert np.abs(n - n[0]).max() < 1e-6
    to_light = -np.asarray(scene.lights[0].direction, np.float32).astype(np.float64)
    cos = float(n[0] @ to_light)
    assert abs(cos - np.cos(np.radians(85))) < 3e-3
    expected = np.array(scene.materials["grey"].kd) * cos
    err = rel_error(image.diffuse[visible], expected).max()
    measured("4", f"{label}: diffuse vs kd·I·cos θ, relative (0 = lit, 1 = shadowed)", err)
    # Every visible pixel cast a shadow ray (the test is not vacuous) and none came back blocked.
    assert result.stats["shadow_rays"] == result.stats["hits"] == int(visible.sum())
    assert finite_nonnegative(image)
    return err


@pytest.mark.parametrize("scale, shift", ACNE_SCALES)
def test_case4_no_shadow_acne_at_any_scale_or_position(scale, shift):
    scene, result, geometry = acne_image(scale, shift)
    err = lit_everywhere(scene, result, geometry, f"scale {scale:g}, translated {shift:g}")
    assert err < 1e-5


def test_case4_unrepresentable_tiny_plane_far_away_is_a_clear_error():
    """At 1e5 float32 numbers are 7.8e-3 apart: a 3e-3 plane collapses, and the loader says so."""
    with pytest.raises(SceneError, match=r"objects\[0\]: expected at least one triangle with non-zero area"):
        acne_image(1e-3, 1e5)


def test_case4_detects_acne_when_the_offset_is_removed(monkeypatch):
    """The case can fail: without the origin offset (or with 1 ulp) the plane shadows itself."""
    for ulps in (0, 1):
        monkeypatch.setattr(raytrace_offset, "OFFSET_ULPS", ulps)
        scene, result, _ = acne_image(1.0, 0.0)
        visible = result.image.alpha == 1
        dark = int((result.image.diffuse[visible][:, 0] < 0.5 * result.image.diffuse.max()).sum())
        measured("4", f"acne pixels with a {ulps}-ulp offset (of {visible.sum()})", dark)
        assert dark > 5


# --- case 5: light leaking into a closed box ---------------------------------------------------

def test_case5_lights_outside_a_closed_box_leave_only_ambient_inside():
    scene = hard("leak_box")
    result = trace(scene)
    image = result.image
    assert (image.alpha == 1).all() and finite_nonnegative(image)
    assert image.diffuse.max() == 0 and image.specular.max() == 0
    np.testing.assert_array_equal(image.beauty, image.ambient)
    assert image.ambient.min() > 0
    # Shadow rays were cast toward every light (each one is above some inside surface) ...
    assert min(result.stats["shadow_rays_per_light"]) > 300
    # ... and every light would light the inside if the walls did not stop it.
    for k in range(len(scene.lights)):
        alone = replace(scene, lights=(replace(scene.lights[k], shadows=False),))
        leak = trace(alone).image.diffuse
        assert (leak.max(axis=-1) > 0).sum() > 300


@pytest.mark.parametrize("gap", [1e-3, 3e-4, 1e-4])
@pytest.mark.parametrize("where", [(1.0, 0.0, 0.0), (1.0, 1.0, 0.2), (-1.0, -1.0, -1.0)],
                         ids=["face-diagonal", "edge", "corner"])
def test_case5_no_leak_for_a_light_close_outside_a_wall(gap, where):
    """The light `gap` outside the face centre (on its diagonal), an edge or a corner of the box."""
    scene = hard("leak_box")
    position = tuple(w + np.sign(w) * gap if abs(w) == 1 else w for w in where)
    scene = replace(scene, lights=(replace(scene.lights[0], position=position),))
    image = trace(scene).image
    leaked = int((image.diffuse.max(axis=-1) > 0).sum())
    assert leaked == 0, f"{leaked} pixels lit through the wall by a light {gap} outside"


@pytest.mark.parametrize("gap", [1e-5, 3e-6])
def test_case5_no_leak_for_a_light_a_hair_outside_a_wall(gap):
    """Shadow rays stop TFAR_ULPS (8) ulps short of the light (raytrace.offset.shadow_tfar), not a
    fraction of the distance, so even a wall 3e-6 in front of the light (13 ulps at 2) blocks it."""
    scene = hard("leak_box")
    scene = replace(scene, lights=(replace(scene.lights[0], position=(1.0 + gap, 0.0, 0.0)),))
    image = trace(scene).image
    assert (image.diffuse.max(axis=-1) > 0).sum() == 0
