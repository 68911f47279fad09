"""Blinn-Phong highlights, viewer-distance attenuation and depth cueing against closed forms.

Each option is rendered on a plane facing the camera (or a tilted floor, for depth cue) and
compared at every pixel centre with the formula evaluated here in float64 from the README's
camera convention — independent of the renderers' own code — for the ray tracer, the numpy
rasterizer and GL (Phong shading: per pixel), to 1e-4 relative to the image's peak.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from shadecheck.raster import gl_context
from shadecheck.validation.engines import render_with
from tests.support import need_gl

TOLERANCE = 1e-4  # relative to the peak of the compared layer

CAMERA = """
[camera]
position = [0.0, 0.0, 4.0]
look_at = [0.0, 0.0, 0.0]
fov = 40.0
width = 48
height = 36
"""
WALL = """
[[objects]]
shape = "plane"
size = [8.0, 8.0]
rotate = [90.0, 0.0, 0.0]
material = "m"
"""
FLOOR = """
[[objects]]
shape = "plane"
size = [40.0, 40.0]
translate = [0.0, -1.0, 0.0]
material = "m"
"""


def engines():
    out = ["raytrace", "raster"]
    ok, _ = gl_context.probe()
    if ok:
        out.append("gl")
    return out


@pytest.fixture(params=["raytrace", "raster", "gl"])
def engine(request):
    if request.param == "gl":
        need_gl()
    return request.param


def render(engine: str, scene):
    if engine == "raytrace":
        return render_with("raytrace", scene, local_only=True)
    return render_with(engine, scene, shading="phong")


def pixel_rays(scene):
    """Eye (3,) and unit ray directions (H, W, 3) through the pixel centres, in float64 (README convention)."""
    cam = scene.camera
    eye = np.array(cam.position, float)
    f = np.array(cam.look_at, float) - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, cam.up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    tan = math.tan(math.radians(cam.fov) / 2)
    j, i = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
    x = (2 * j / cam.width - 1) * tan * cam.width / cam.height
    y = (1 - 2 * i / cam.height) * tan
    d = f + x[..., None] * r + y[..., None] * u
    return eye, d / np.linalg.norm(d, axis=-1, keepdims=True)


def plane_hits(scene, point, normal):
    """Hit points (H, W, 3) of the pixel rays with the plane through ``point`` with ``normal``."""
    eye, d = pixel_rays(scene)
    normal = np.asarray(normal, float)
    t = ((np.asarray(point, float) - eye) @ normal) / (d @ normal)
    return eye, eye + t[..., None] * d


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def f_att(d, c):
    return 1.0 / (c[0] + c[1] * d + c[2] * d * d)


def assert_close(got, want, what):
    peak = float(np.abs(want).max())
    assert peak > 0, what
    err = float(np.abs(got.astype(np.float64) - want).max()) / peak
    assert err <= TOLERANCE, f"{what}: max error {err:.3g} of the peak {peak:.3g}"
    return err


@pytest.mark.parametrize("model, n", [("phong", 20.0), ("blinn-phong", 20.0), ("blinn-phong", 0.0),
                                      ("blinn-phong", 1.0)])
def test_highlight_models(engine, scene_from_toml, model, n):
    light = np.array([1.0, 1.2, 2.0])
    scene = scene_from_toml(CAMERA + f"""
[materials.m]
kd = 0.3
ks = 0.8
n = {n}
specular_model = "{model}"
[[lights]]
type = "point"
position = {light.tolist()}
intensity = 2.0
attenuation = [1.0, 0.0, 0.1]
""" + WALL)
    eye, p = plane_hits(scene, (0, 0, 0), (0, 0, 1))
    normal = np.array([0.0, 0.0, 1.0])
    to_l = light - p
    dist = np.linalg.norm(to_l, axis=-1)
    L, V = to_l / dist[..., None], unit(eye - p)
    cos = L @ normal
    incident = 2.0 * f_att(dist, (1.0, 0.0, 0.1))
    if model == "phong":
        lobe = np.clip(((2 * cos[..., None] * normal - L) * V).sum(-1), 0, 1)
    else:
        lobe = np.clip(unit(L + V) @ normal, 0, 1)
    spec = np.where(cos > 0, 0.8 * incident * lobe ** n, 0.0)
    image = render(engine, scene).image
    assert_close(image.specular[..., 0], spec, f"{engine} {model} n={n} specular")
    assert_close(image.diffuse[..., 0], 0.3 * incident * np.maximum(cos, 0), f"{engine} diffuse")
    assert list(render(engine, scene).plan["specular_models"]) == [model]


def test_blinn_and_phong_differ_where_they_should(scene_from_toml):
    """The two lobes agree at the mirror point and nowhere else (a test of the test, too)."""
    text = CAMERA + """
[materials.m]
ks = 1.0
n = 30.0
specular_model = "{model}"
[[lights]]
type = "point"
position = [0.0, 0.0, 3.0]
""" + WALL
    phong = render("raytrace", scene_from_toml(text.format(model="phong"))).image.specular
    blinn = render("raytrace", scene_from_toml(text.format(model="blinn-phong"))).image.specular
    assert abs(phong.max() - blinn.max()) < 0.02 * blinn.max()  # both peak at the mirror point
    assert np.abs(phong - blinn).max() > 0.1  # the Blinn lobe is wider at the same n
    assert (blinn > 0.01).sum() > 2 * (phong > 0.01).sum()


@pytest.mark.parametrize("kind", ["point", "directional"])
def test_attenuation_by_the_viewer_distance(engine, scene_from_toml, kind):
    c = (1.0, 0.3, 0.1)
    light = ('type = "point"\nposition = [0.5, 0.8, 1.5]' if kind == "point"
             else 'type = "directional"\ndirection = [-0.3, -0.4, -1.0]')
    scene = scene_from_toml(CAMERA + f"""
[materials.m]
kd = 0.7
[[lights]]
{light}
intensity = 3.0
attenuation = {list(c)}
attenuation_distance = "viewer"
shadows = false
""" + WALL)
    eye, p = plane_hits(scene, (0, 0, 0), (0, 0, 1))
    L = unit(np.array([0.5, 0.8, 1.5]) - p) if kind == "point" else -unit(np.array([-0.3, -0.4, -1.0]))
    cos = np.maximum(L @ np.array([0.0, 0.0, 1.0]), 0)
    want = 0.7 * 3.0 * cos * f_att(np.linalg.norm(p - eye, axis=-1), c)
    result = render(engine, scene)
    assert_close(result.image.diffuse[..., 1], want, f"{engine} {kind} viewer attenuation")
    assert result.plan["lights"][0]["attenuation_distance"] == "viewer"


def test_area_light_samples_share_the_viewer_attenuation(engine, scene_from_toml):
    """Each sample is attenuated by the same viewer distance: the image is the unattenuated one times f_att."""
    text = CAMERA + """
[materials.m]
kd = 0.6
[[lights]]
type = "area"
corner = [-0.5, 0.6, 1.0]
edge1 = [1.0, 0.0, 0.0]
edge2 = [0.0, -0.3, 0.4]
radiance = 5.0
samples = 8
attenuation = {att}
{distance}
""" + WALL
    c = (0.5, 0.25, 0.2)
    viewer = render(engine, scene_from_toml(text.format(att=list(c), distance='attenuation_distance = "viewer"')))
    plain_scene = scene_from_toml(text.format(att='"none"', distance=""))
    plain = render(engine, plain_scene)
    eye, p = plane_hits(plain_scene, (0, 0, 0), (0, 0, 1))
    want = plain.image.diffuse.astype(np.float64) * f_att(np.linalg.norm(p - eye, axis=-1), c)[..., None]
    assert_close(viewer.image.diffuse, want, f"{engine} area light, viewer attenuation")


@pytest.mark.parametrize("mode, params", [("linear", "near = 3.5\nfar = 9.0"), ("exponential", "density = 0.15"),
                                          ("exponential2", "density = 0.12")])
def test_depth_cue(engine, scene_from_toml, mode, params):
    colour = np.array([0.5, 0.6, 0.7])
    cam = CAMERA.replace("position = [0.0, 0.0, 4.0]", "position = [0.0, 0.5, 4.0]").replace(
        "look_at = [0.0, 0.0, 0.0]", "look_at = [0.0, -0.5, -3.0]")
    base = cam + """
[ambient]
intensity = 0.2
[materials.m]
ka = 0.5
kd = 0.6
ks = 0.3
n = 8.0
[[lights]]
type = "point"
position = [1.0, 2.0, 1.0]
intensity = 4.0
attenuation = "quadratic"
""" + FLOOR
    fogged = scene_from_toml(base + f"""
[depth_cue]
mode = "{mode}"
color = {colour.tolist()}
{params}
""")
    clear = render(engine, scene_from_toml(base)).image
    image = render(engine, fogged).image
    eye, p = plane_hits(fogged, (0, -1, 0), (0, 1, 0))
    seen = (image.alpha > 0) & ((p - eye)[..., 2] < 0)  # floor pixels (the sky above the horizon is empty)
    assert seen.sum() > 0.4 * seen.size
    d = np.linalg.norm(p - eye, axis=-1)
    if mode == "linear":
        f = np.clip((9.0 - d) / (9.0 - 3.5), 0, 1)
    elif mode == "exponential":
        f = np.exp(-0.15 * d)
    else:
        f = np.exp(-(0.12 * d) ** 2)
    f = f[seen]
    assert f.min() < 0.3 and f.max() > 0.6 and ((f > 0.05) & (f < 0.95)).mean() > 0.3, "the fog must vary"
    for name in ("ambient", "diffuse", "specular"):
        assert_close(image.layer(name)[seen], clear.layer(name)[seen] * f[..., None], f"{engine} {mode} {name}")
    assert_close(image.depth_cue[seen], (1 - f)[..., None] * colour, f"{engine} {mode} depth_cue layer")
    assert not image.depth_cue[~seen & (image.alpha == 0)].any()  # the background is not fogged
    np.testing.assert_allclose(image.beauty, image.ambient + image.diffuse + image.specular + image.depth_cue,
                               rtol=1e-6, atol=1e-7)
    assert render(engine, fogged).plan["depth_cue"]["mode"] == mode


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_gl_and_numpy_rasterizers_agree_with_every_option(scene_from_toml, shading):
    """The GLSL mirror of the new options, in every mode, against the numpy rasterizer."""
    need_gl()
    scene = scene_from_toml("""
[camera]
position = [0.5, 1.5, 5.0]
look_at = [0.0, 0.5, 0.0]
width = 64
height = 48
[ambient]
intensity = 0.1
[materials.blinn]
ka = 0.3
kd = 0.6
ks = 0.5
n = 40.0
specular_model = "blinn-phong"
[materials.phong]
kd = 0.5
ks = 0.4
n = 10.0
[[objects]]
shape = "sphere"
radius = 1.0
subdivisions = 2
translate = [-0.8, 1.0, 0.0]
material = "blinn"
[[objects]]
shape = "sphere"
radius = 0.8
subdivisions = 2
translate = [1.2, 0.8, -0.5]
material = "phong"
[[objects]]
shape = "plane"
size = [10.0, 10.0]
material = "phong"
[[lights]]
type = "point"
position = [2.0, 3.0, 2.0]
intensity = 3.0
attenuation = [1.0, 0.1, 0.05]
attenuation_distance = "viewer"
[[lights]]
type = "directional"
direction = [0.3, -1.0, -0.2]
intensity = 0.5
attenuation = "linear"
attenuation_distance = "viewer"
[[lights]]
type = "area"
corner = [-1.0, 3.0, -1.0]
edge1 = [2.0, 0.0, 0.0]
edge2 = [0.0, 0.0, 2.0]
radiance = [2.0, 2.0, 1.5]
samples = 4
[depth_cue]
mode = "exponential"
density = 0.08
color = [0.4, 0.45, 0.5]
""")
    from .test_raster_gl import compare

    gl = render_with("gl", scene, shading=shading)
    numpy_ = render_with("raster", scene, shading=shading).image
    reference = {name: numpy_.layer(name) for name in ("beauty", "ambient", "diffuse", "specular", "depth_cue")}
    reference["alpha"] = numpy_.alpha
    # Only centres within GL's sub-pixel snapping of an edge may differ (they may show the other triangle).
    m = compare(scene, reference, gl, layers=("beauty", "ambient", "diffuse", "specular", "depth_cue"))
    assert m["compared"] > 0.9 * (numpy_.alpha > 0).sum()
