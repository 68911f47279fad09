"""The pipeline conventions against closed forms, on the ray tracer's model reference and on both rasterizers.

One triangle with three different vertex normals, lit by a directional light, seen at a slant
so that perspective-correct and screen-space interpolation differ. The test computes, in float64
and from the README's camera convention alone, what each convention must give at every pixel
centre well inside the triangle — perspective weights from the ray–plane hit, screen weights from
the projected vertices, the clamped vertex colours, the provoking vertex's colour, the highlight
with V = −forward — and each renderer must match it to 1e-4 of its peak.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from shadecheck.raster import gl_context
from shadecheck.scenes.loader import loads_scene
from shadecheck.validation.engines import render_with
from tests.conftest import skip_optional

VERTICES = np.array([[-2.2, -1.4, -1.0], [2.0, -1.6, 1.6], [0.3, 1.7, -3.5]])
NORMALS = np.array([[0.3, 0.4, 0.87], [0.9, -0.3, 0.3], [-0.8, -0.3, 0.5]])  # N·L ≈ 1, 0.43, 0.03
NORMALS = NORMALS / np.linalg.norm(NORMALS, axis=1, keepdims=True)
LIGHT = np.array([-0.4, -0.5, -1.0])  # travel direction
TOLERANCE = 1e-4

PLY = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n" \
      "property float nx\nproperty float ny\nproperty float nz\nelement face 1\n" \
      "property list uchar int vertex_indices\nend_header\n" + "".join(
          " ".join(f"{c:.9g}" for c in (*v, *n)) + "\n" for v, n in zip(VERTICES, NORMALS)) + "3 0 1 2\n"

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
        ok, detail = gl_context.probe()
        if not ok:
            skip_optional(f"no headless OpenGL (EGL) context: {detail}")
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


def camera_frame(scene):
    cam = scene.camera
    eye = np.array(cam.position, float)
    f = np.array(cam.look_at, float) - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, cam.up)
    r /= np.linalg.norm(r)
    return eye, f, r, np.cross(r, f), math.tan(math.radians(cam.fov) / 2)


def weights(scene):
    """Perspective and screen weights (H, W, 3) of every pixel centre, and a mask of centres at
    least 1.5 pixels inside the triangle."""
    cam = scene.camera
    eye, f, r, u, tan = camera_frame(scene)
    j, i = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
    x = (2 * j / cam.width - 1) * tan * cam.width / cam.height
    y = (1 - 2 * i / cam.height) * tan
    d = f + x[..., None] * r + y[..., None] * u
    a, b, c = VERTICES
    n = np.cross(b - a, c - a)
    t = ((a - eye) @ n) / (d @ n)
    p = eye + t[..., None] * d
    area = n @ n

    def bary(q):
        return np.stack([np.cross(c - b, q - b) @ n, np.cross(a - c, q - c) @ n, np.cross(b - a, q - a) @ n],
                        -1) / area

    perspective = bary(p)
    # Screen: the vertices projected with the same convention, 2-D barycentrics of the centre.
    rel = VERTICES - eye
    px = ((rel @ r) / (rel @ f) / (tan * cam.width / cam.height) + 1) * cam.width / 2
    py = (1 - (rel @ u) / (rel @ f) / tan) * cam.height / 2
    (x0, x1, x2), (y0, y1, y2) = px, py
    det = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    l1 = ((j - x0) * (y2 - y0) - (x2 - x0) * (i - y0)) / det
    l2 = ((x1 - x0) * (i - y0) - (j - x0) * (y1 - y0)) / det
    screen = np.stack([1 - l1 - l2, l1, l2], -1)
    # Distance in pixels to the nearest edge line, from the screen weights and the edge heights.
    heights = [abs(det) / math.hypot(px[(k + 2) % 3] - px[(k + 1) % 3], py[(k + 2) % 3] - py[(k + 1) % 3])
               for k in range(3)]
    inside = np.min(screen * np.array(heights), axis=-1) > 1.5
    assert inside.sum() > 300
    return perspective, screen, inside, p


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
