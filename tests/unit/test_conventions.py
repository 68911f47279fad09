"""The pipeline conventions against closed forms, on the ray tracer's model reference and on both rasterizers.

One triangle with three different vertex normals, lit by a directional light, seen at a slant
so that perspective-correct and screen-space interpolation differ. The test computes, in float64
and from the README's camera convention alone, what each convention must give at every pixel
centre well inside the triangle — perspective weights from the ray–plane hit, screen weights from
the projected vertices, the clamped vertex colours, the provoking vertex's colour, the highlight
with V = −forward — and each renderer must match it to 1e-4 of its peak.
"""

from __future__ import annotations

import numpy as np
import pytest

from shadecheck.scenes.loader import loads_scene
from shadecheck.validation.engines import render_with
from tests.support import NORMALS, PLY, camera_frame, need_gl, weights

LIGHT = np.array([-0.4, -0.5, -1.0])  # travel direction
TOLERANCE = 1e-4

SCENE = """
[camera]
position = [0.0, 0.0, 4.0]
look_at = [0.0, 0.0, 0.0]
fov = 50.0
width = 64
height = 48
[ambient]
intensity = 0.1
[materials.m]
ka = 0.5
kd = 0.8
ks = {ks}
n = 6.0
[[objects]]
shape = "mesh"
path = "tri.ply"
material = "m"
[[lights]]
type = "directional"
direction = {light}
intensity = {intensity}
[raster]
{raster}
"""


@pytest.fixture(params=["raytrace", "raster", "gl"])
def engine(request):
    if request.param == "gl":
        need_gl()
    return request.param


@pytest.fixture
def make(tmp_path):
    (tmp_path / "tri.ply").write_text(PLY)

    def scene(raster="", ks=0.0, intensity=1.0):
        return loads_scene(SCENE.format(raster=raster, ks=ks, intensity=intensity, light=LIGHT.tolist()),
                           source="tri.toml", base=tmp_path)

    return scene


def render(engine, scene, mode):
    return render_with(engine, scene, shading=mode).image  # the ray tracer's is the model reference


def vertex_colours(intensity):
    """kd·I·max(0, N·L) + ka·Ia at each vertex (no highlight): (3,)."""
    cos = np.maximum(NORMALS @ (-LIGHT / np.linalg.norm(LIGHT)), 0)
    return 0.8 * intensity * cos, 0.5 * 0.1


def close(got, want, inside, what):
    got, want = got[inside].astype(np.float64), want[inside]
    err = float(np.abs(got - want).max()) / float(np.abs(want).max())
    assert err <= TOLERANCE, f"{what}: max error {err:.3g} of the peak"


@pytest.mark.parametrize("interpolation", ["perspective", "screen"])
def test_gouraud_interpolation(engine, make, interpolation):
    scene = make(f'interpolation = "{interpolation}"')
    perspective, screen, inside, _ = weights(scene)
    w = perspective if interpolation == "perspective" else screen
    diffuse, ambient = vertex_colours(1.0)
    image = render(engine, scene, "gouraud")
    close(image.diffuse[..., 0], w @ diffuse, inside, f"{engine} gouraud {interpolation}")
    close(image.beauty[..., 0], w @ diffuse + ambient, inside, f"{engine} gouraud {interpolation} beauty")
    # the two really differ here: the test can tell them apart
    assert np.abs((perspective - screen)[inside] @ diffuse).max() > 100 * TOLERANCE


def test_vertex_clamping(engine, make):
    scene = make('clamp = "vertex"', intensity=2.0)
    perspective, _, inside, _ = weights(scene)
    diffuse, ambient = vertex_colours(2.0)
    assert (diffuse + ambient).max() > 1.2 and (diffuse + ambient).min() < 1  # some vertices clamp
    image = render(engine, scene, "gouraud")
    close(image.beauty[..., 0], perspective @ np.minimum(diffuse + ambient, 1), inside, f"{engine} clamped beauty")
    close(image.diffuse[..., 0], perspective @ diffuse, inside, f"{engine} unclamped diffuse layer")


def test_provoking_vertex_flat_shading(engine, make):
    scene = make('flat = "provoking"')
    _, _, inside, _ = weights(scene)
    diffuse, ambient = vertex_colours(1.0)
    image = render(engine, scene, "flat")
    close(image.beauty[..., 0], np.full(inside.shape, diffuse[2] + ambient), inside, f"{engine} provoking")
    centroid = render(engine, make(), "flat").beauty[..., 0]
    assert np.abs(centroid[inside] - image.beauty[inside][:, 0]).max() > 0.05  # not the centroid's colour


@pytest.mark.parametrize("viewer", ["local", "infinite"])
def test_the_viewer_of_the_highlight(engine, make, viewer):
    scene = make(f'viewer = "{viewer}"', ks=0.9)
    perspective, _, inside, p = weights(scene)
    eye, f, _, _, _ = camera_frame(scene)
    normal = perspective @ NORMALS
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    to_light = -LIGHT / np.linalg.norm(LIGHT)
    view = np.broadcast_to(-f, p.shape) if viewer == "infinite" else (eye - p) / np.linalg.norm(
        eye - p, axis=-1, keepdims=True)
    cos = normal @ to_light
    reflected = 2 * cos[..., None] * normal - to_light
    spec = np.where(cos > 0, 0.9 * np.clip((reflected * view).sum(-1), 0, 1) ** 6.0, 0.0)
    image = render(engine, scene, "phong")
    close(image.specular[..., 0], spec, inside, f"{engine} {viewer} viewer")


def test_mismatched_conventions_fail_the_gate(make, tmp_path):
    """An image that was interpolated in screen space, judged as perspective-correct, fails — and
    passes when the conventions it follows are stated (a render of this project states its own)."""
    import shadecheck

    screen = make('interpolation = "screen"')
    test = render_with("raster", screen, shading="gouraud")
    wrong = shadecheck.compare(test.image, make(), shading="gouraud", store=tmp_path / "refs")
    assert not wrong.passed and wrong.attribution.dominant == "interior"
    assert shadecheck.compare(test.image, screen, shading="gouraud", store=tmp_path / "refs").passed
    # The render itself says which conventions it followed: judged by them, whatever the scene says.
    stated = shadecheck.compare(test, make(), store=tmp_path / "refs")
    assert stated.passed and stated.labels["shading"] == "gouraud"
