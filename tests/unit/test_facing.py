"""``facing``: the side a triangle is lit from — its face normal against the view ray (``normal``), or its
snapped window winding (``winding``, a GPU's gl_FrontFacing, three.js's faceDirection).

Closed form: one sliver triangle facing the eye, lit head-on by a directional light from the eye's side.
Its window corners are chosen so that snapping to 1/16 px turns its winding over while a pixel centre
stays strictly inside the snapped triangle (as on the torus's silhouette). Lit on the side facing the
eye, that pixel is ka·Ia + kd·I; lit on the other side (the turned winding), ka·Ia alone.
"""

from __future__ import annotations

import numpy as np
import pytest

from shadecheck.raytrace.renderer import render as trace
from shadecheck.scenes.conventions import CONVENTIONS, PROFILES

W, H, BITS = 64, 48, 4
PIXEL = (32, 24)  # (column, row): its centre is the grid point the sliver straddles
# Window corners in 1/16 px about that centre: snapped, the triangle holds the centre strictly and has the
# opposite winding of the exact one (found by a search; the test checks both facts below).
EXACT_16 = np.array([[-155.088, -1.71], [147.21, 1.642], [5.084, 0.354]])
DEPTH = 5.0
KA, IA, KD, I = 0.5, 0.2, 0.8, 0.6

SCENE = """
name = "sliver"
[camera]
position = [0.0, 0.0, 0.0]
look_at = [0.0, 0.0, -1.0]
fov = 40.0
width = {W}
height = {H}
[ambient]
intensity = {IA}
[materials.m]
ka = {KA}
kd = {KD}
ks = 0.0
[[objects]]
shape = "mesh"
path = "sliver.obj"
normals = "flat"
material = "m"
[[lights]]
type = "directional"
direction = [0.0, 0.0, -1.0]
intensity = {I}
[raster]
{raster}
"""


def area2(p):
    (ax, ay), (bx, by), (cx, cy) = p
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


def holds_centre(p):
    (ax, ay), (bx, by), (cx, cy) = p
    e = [(bx - ax) * -ay - (by - ay) * -ax, (cx - bx) * -by - (cy - by) * -bx, (ax - cx) * -cy - (ay - cy) * -cx]
    return all(x > 0 for x in e) or all(x < 0 for x in e)


def sliver_obj(tmp_path):
    """The sliver at camera depth DEPTH, its corners unprojected from window coordinates (independently of
    the reference: the pinhole model of the scene's camera at the origin looking down −z)."""
    tan = np.tan(np.radians(40.0) / 2)
    px = PIXEL[0] + 0.5 + EXACT_16[:, 0] / 16
    py = PIXEL[1] + 0.5 + EXACT_16[:, 1] / 16
    x = (2 * px / W - 1) * tan * (W / H) * DEPTH
    y = (1 - 2 * py / H) * tan * DEPTH
    lines = [f"v {float(a)!r} {float(b)!r} {-DEPTH!r}" for a, b in zip(x, y)]
    # wound so that the face normal faces the eye (+z): counter-clockwise seen from the eye
    first = np.cross([x[1] - x[0], y[1] - y[0], 0], [x[2] - x[0], y[2] - y[0], 0])[2] > 0
    lines.append("f 1 2 3" if first else "f 1 3 2")
    (tmp_path / "sliver.obj").write_text("\n".join(lines) + "\n")


def test_the_sliver_is_turned_over_by_snapping():
    snapped = np.round(EXACT_16)
    assert np.sign(area2(snapped)) == -np.sign(area2(EXACT_16)) and holds_centre(snapped)


@pytest.mark.parametrize("mode,flat", [("phong", "centroid"), ("gouraud", "centroid"), ("flat", "centroid"),
                                       ("flat", "fragment")])
def test_facing_winding_lights_the_snapped_side(tmp_path, scene_from_toml, mode, flat):
    sliver_obj(tmp_path)
    lit, unlit = KA * IA + KD * I, KA * IA
    values = {}
    for facing in ("normal", "winding"):
        for bits in (None, BITS):
            raster = f'flat = "{flat}"\nfacing = "{facing}"' + (f"\nsubpixel_bits = {bits}" if bits else "")
            scene = scene_from_toml(SCENE.format(W=W, H=H, IA=IA, KA=KA, KD=KD, I=I, raster=raster))
            values[facing, bits] = trace(scene, shading=mode, threads=1).image
    for facing in ("normal", "winding"):  # snapped, the ray through the centre hits the sliver
        assert values[facing, BITS].alpha[PIXEL[1], PIXEL[0]] == 1.0
    np.testing.assert_allclose(values["normal", BITS].beauty[PIXEL[1], PIXEL[0]], lit, rtol=1e-5)
    np.testing.assert_allclose(values["winding", BITS].beauty[PIXEL[1], PIXEL[0]], unlit, rtol=1e-5)
    # Without a grid nothing is turned over: the two rules are the same image (the sliver lit where it shows).
    exact = values["normal", None]
    assert np.array_equal(exact.beauty, values["winding", None].beauty)
    shown = exact.alpha > 0
    np.testing.assert_allclose(exact.beauty[shown], lit, rtol=1e-5)


def test_the_threejs_profiles_light_the_winding_side():
    assert CONVENTIONS["facing"].default == "normal"
    for name in ("threejs-phong", "threejs-lambert", "threejs-gouraud"):
        assert PROFILES[name].values()["facing"] == "winding" and "gl_FrontFacing" in PROFILES[name].sources["facing"]


@pytest.mark.parametrize("mode,flat", [("phong", "centroid"), ("gouraud", "centroid"), ("flat", "centroid"),
                                       ("flat", "fragment")])
@pytest.mark.parametrize("facing", ["normal", "winding"])
def test_the_numpy_rasterizer_lights_the_same_side(tmp_path, scene_from_toml, mode, flat, facing):
    import shadecheck

    sliver_obj(tmp_path)
    raster = f'flat = "{flat}"\nfacing = "{facing}"\nsubpixel_bits = {BITS}'
    scene = scene_from_toml(SCENE.format(W=W, H=H, IA=IA, KA=KA, KD=KD, I=I, raster=raster))
    image = shadecheck.render(scene, engine="raster", shading=mode).image
    assert image.alpha[PIXEL[1], PIXEL[0]] == 1.0
    expected = KA * IA + KD * I if facing == "normal" else KA * IA
    np.testing.assert_allclose(image.beauty[PIXEL[1], PIXEL[0]], expected, rtol=1e-5)
