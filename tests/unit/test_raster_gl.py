"""The OpenGL engine against the ray tracer: same equation, same samples, same pixels.

Every comparison allows one thing only: pixel centres that lie on (or within the GL
driver's sub-pixel snapping distance of) a projected triangle edge, where the two engines
may legitimately pick different triangles. Their count is checked to be tiny.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from shadecheck.raster import gl_context
from shadecheck.raytrace.caster import RayCaster
from shadecheck.shading.shade import Shader, SurfacePoints
from shadecheck.scenes.geometry import build_geometry
from shadecheck.shading.camera import PinholeCamera
from shadecheck.shading.illumination import MIN_DISTANCE_FRACTION, ambient_term
from shadecheck.shading.image_io import read_exr
from shadecheck.shading.samplers import light_samplers
from shadecheck.shading.plan import make_plan
from tests.support import need_gl, scene_text, with_object_lines
from shadecheck.validation.engines import EngineUnavailable, render_with

REL = 2e-3  # the required agreement, relative, at every compared pixel and layer
EDGE_BAND = 1e-3  # pixel centres this close to an edge may differ (widened to the driver's snapping)
LAYER_NAMES = ("beauty", "ambient", "diffuse", "specular")


@pytest.fixture(scope="module")
def gl():
    need_gl()
    from shadecheck.raster import gl as engine

    return engine


def raytrace_local(scene):
    from shadecheck.raytrace import render

    return render(scene, local_only=True)


BASE = scene_text("glcheck")  # lights are appended; with_object_lines(BASE, 'normals = "flat"') for flat normals

LIGHTS = """
[[lights]]
type = "point"
position = [2.0, 4.0, 3.0]
intensity = 0.7
[[lights]]
type = "point"
position = [-3.0, 2.0, 2.0]
intensity = 3.0
attenuation = [0.5, 0.2, 0.3]
[[lights]]
type = "directional"
direction = [0.3, -1.0, -0.5]
intensity = 0.3
[[lights]]
type = "area"
corner = [-1.0, 3.5, -1.0]
edge1 = [2.0, 0.0, 0.0]
edge2 = [0.0, 0.5, 2.0]
radiance = 1.5
samples = 8
"""

SUN = """
[[lights]]
type = "directional"
direction = [0.4, -1.0, -0.6]
intensity = 0.9
"""


def edge_distance(scene, pixels: np.ndarray) -> np.ndarray:
    """Distance in pixels from the centres of ``pixels`` (P, 2) (row, column) to the nearest projected edge."""
    geometry = build_geometry(scene)
    camera = PinholeCamera.from_scene(scene.camera)
    cam = camera.to_camera_space(geometry.vertices)
    x, y = camera.camera_to_pixels(np.where(cam[:, 2:] > 0, cam, 1.0))
    edges = np.unique(np.sort(np.concatenate([geometry.faces[:, [0, 1]], geometry.faces[:, [1, 2]],
                                              geometry.faces[:, [2, 0]]]), axis=1), axis=0)
    # Edges reaching behind the camera are left out: that can only make a comparison stricter.
    edges = edges[(cam[edges, 2] > 0).all(axis=1)]
    a = np.stack([x[edges[:, 0]], y[edges[:, 0]]], -1)
    ab = np.stack([x[edges[:, 1]], y[edges[:, 1]]], -1) - a
    centres = pixels[:, None, ::-1] + 0.5
    t = np.clip(((centres - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-300), 0, 1)
    return np.linalg.norm(centres - (a + t[..., None] * ab), axis=-1).min(axis=1)


def compare(scene, reference: dict, result, rel: float = REL, layers=LAYER_NAMES) -> dict:
    """Assert that ``result`` (gl) matches ``reference`` layers everywhere but at edge pixels.

    Returns what was measured: the exempted pixels, the edge band, the worst relative error.
    """
    band = max(EDGE_BAND, 2.0 ** -result.stats["subpixel_bits"])
    ref_cov, gl_cov = reference["alpha"] > 0, result.image.alpha > 0
    both = ref_cov & gl_cov
    assert set(np.unique(result.image.alpha)) <= {0.0, 1.0}
    worst = np.zeros(ref_cov.shape)
    for name in layers:
        ref, got = reference[name], result.image.layer(name)
        worst = np.maximum(worst, (np.abs(got - ref) / (np.abs(ref) + 1e-6)).max(axis=-1))
    suspicious = (ref_cov != gl_cov) | (both & (worst > rel))
    pixels = np.argwhere(suspicious)
    assert len(pixels) <= max(3, 0.01 * both.sum()), f"{len(pixels)} of {both.sum()} pixels differ"
    if len(pixels):
        dist = edge_distance(scene, pixels)
        far = pixels[dist > band]
        assert len(far) == 0, (f"pixels {far.tolist()[:5]} differ although their centres are more than "
                               f"{band:.4f} px from every edge (worst relative error {worst[tuple(far.T)].max():.3g})")
    ok = both & ~suspicious
    return {"exempt": len(pixels), "band": band, "worst": float(worst[ok].max()), "compared": int(ok.sum())}


def layers_of(result) -> dict:
    img = result.image
    return {"beauty": img.beauty, "ambient": img.ambient, "diffuse": img.diffuse, "specular": img.specular,
            "alpha": img.alpha}


def test_probe_reports_the_renderer(gl):
    from shadecheck.validation.tools import CHECKS

    ok, detail = gl_context.probe()
    context = gl_context.get_context()
    assert ok and context.renderer in detail and "OpenGL" in detail
    assert CHECKS["opengl-egl"]() == (True, detail)  # what `shadecheck doctor` prints
    assert gl_context.get_context() is context  # one context per process


def test_phong_equals_the_local_ray_tracer(gl, scene_from_toml):
    # Spheres, a floor, a wall seen from behind; point (two attenuations), directional and area light.
    scene = scene_from_toml(BASE + LIGHTS)
    result = gl.render(scene, "phong")
    m = compare(scene, layers_of(raytrace_local(scene)), result)
    assert m["compared"] > 0.9 * 64 * 48 and m["worst"] < REL
    assert result.image.specular.max() > 0.1 and result.image.diffuse.max() > 0.3  # every term is exercised


def test_geometry_behind_the_camera_is_clipped_at_the_near_plane(gl, scene_from_toml):
    # The floor reaches behind the camera: GL clips it at the near plane, the ray tracer
    # needs no clipping; a wrong near plane or depth mapping would break the agreement.
    # The camera looks down steeply, so the nearest visible floor is ~1.7 units away.
    text = BASE.replace("size = [10.0, 10.0]", "size = [40.0, 40.0]\ntranslate = [0.0, 0.0, 6.0]") \
        .replace("look_at = [0.0, 0.8, 0.0]", "look_at = [-0.3, 0.5, 3.0]")
    scene = scene_from_toml(text + LIGHTS)
    cam = PinholeCamera.from_scene(scene.camera).to_camera_space(build_geometry(scene).vertices)
    assert (cam[:, 2] < 0).any()
    result = gl.render(scene, "phong")
    m = compare(scene, layers_of(raytrace_local(scene)), result)
    assert m["compared"] > 0.9 * 64 * 48 and m["worst"] < REL
    assert result.image.alpha[-1].all()  # the floor right under the camera is there


def test_flat_equals_the_ray_tracers_flat_shading(gl, scene_from_toml):
    # With face normals, a directional light and ks = 0 the equation is constant over each
    # triangle, so evaluating it at the centroid must reproduce the per-pixel ray tracer.
    text = (with_object_lines(BASE, 'normals = "flat"') + SUN).replace("ks = 0.6", "ks = 0.0") \
        .replace("ks = 0.8", "ks = 0.0").replace("ks = 0.2", "ks = 0.0")
    scene = scene_from_toml(text)
    result = gl.render(scene, "flat")
    m = compare(scene, layers_of(raytrace_local(scene)), result)
    assert m["compared"] > 0.9 * 64 * 48 and m["worst"] < REL
    # Faceting is visible: neighbouring triangles of a sphere have clearly different values.
    assert len(np.unique(result.image.diffuse[result.image.alpha > 0][:, 0])) > 50


def vertex_and_face_reference(scene, shading: str) -> dict:
    """Gouraud or flat shading computed with the numpy equation, interpolated by ray-traced barycentrics.

    Gouraud: terms at every vertex (with N and −N, area-light stream id = vertex index),
    blended with the hit's perspective-correct barycentrics. Flat: terms at every face's
    centroid with its face normal (stream id = face index). The side shown is chosen with
    the face normal against the view ray, as the ray tracer does.
    """
    geometry = build_geometry(scene)
    camera = PinholeCamera.from_scene(scene.camera)
    plan = make_plan(scene, geometry, "gl", shadows_supported=False)
    samplers = light_samplers(scene.lights, scene.render.seed, MIN_DISTANCE_FRACTION * geometry.extent,
                              include={lp.index for lp in plan.lights if lp.contributes})
    shader = Shader(scene, geometry, plan, samplers, camera.position)
    w, h = camera.width, camera.height

    def terms(position, normal, material, ids):
        to_viewer = camera.position - position
        to_viewer = (to_viewer / np.linalg.norm(to_viewer, axis=1, keepdims=True)).astype(np.float32)
        pts = SurfacePoints(position, normal.astype(np.float32), normal.astype(np.float32), to_viewer,
                            np.asarray(material, np.intp))
        shaded = shader.shade(pts, ids)
        return np.stack([shaded.ambient, shaded.diffuse, shaded.specular])  # (3, N, 3)

    px, py = camera.sample_positions(0, w * h, 1, 0)
    dirs = camera.directions(px, py)
    hits = RayCaster(geometry).intersect(np.broadcast_to(camera.position.astype(np.float32), dirs.shape), dirs)
    hit = np.flatnonzero(hits.face >= 0)
    face = hits.face[hit]
    facing = np.einsum("ij,ij->i", geometry.face_normals[face], -dirs[hit]) >= 0
    if shading == "flat":
        centroid = geometry.vertices[geometry.faces].astype(np.float64).mean(axis=1)
        to_viewer = camera.position - centroid
        side = np.where(np.einsum("ij,ij->i", geometry.face_normals, to_viewer) >= 0, 1.0, -1.0)[:, None]
        per_face = terms(centroid, geometry.face_normals * side, geometry.face_material,
                         np.arange(len(geometry.faces)))
        shaded = per_face[:, face]
    else:
        material = np.zeros(len(geometry.vertices), np.int64)
        material[geometry.faces] = geometry.face_material[:, None]
        position = geometry.vertices.astype(np.float64)
        ids = np.arange(len(position))
        front = terms(position, geometry.vertex_normals, material, ids)
        back = terms(position, -geometry.vertex_normals, material, ids)
        corners = geometry.faces[face]  # (M, 3)
        bary = np.stack([1 - hits.u[hit].astype(np.float64) - hits.v[hit], hits.u[hit], hits.v[hit]], -1)
        chosen = np.where(facing[None, :, None, None], front[:, corners], back[:, corners])  # (3, M, 3, 3)
        shaded = np.einsum("mk,tmkc->tmc", bary, chosen).astype(np.float32)
    out = {name: np.zeros((h * w, 3), np.float32) for name in ("ambient", "diffuse", "specular")}
    for k, name in enumerate(("ambient", "diffuse", "specular")):
        out[name][hit] = shaded[k]
    out["beauty"] = out["ambient"] + out["diffuse"] + out["specular"]
    out = {k: v.reshape(h, w, 3) for k, v in out.items()}
    out["alpha"] = (hits.face >= 0).astype(np.float32).reshape(h, w)
    return out


@pytest.mark.parametrize("shading", ["gouraud", "flat"])
def test_vertex_and_face_shading_use_the_numpy_equation_and_streams(gl, scene_from_toml, shading):
    # The area light makes every evaluation depend on its stream id (vertex or face index):
    # a wrong id, a missed back side or a wrong interpolation breaks the agreement.
    scene = scene_from_toml(BASE + LIGHTS)
    result = gl.render(scene, shading)
    m = compare(scene, vertex_and_face_reference(scene, shading), result)
    assert m["compared"] > 0.9 * 64 * 48 and m["worst"] < REL
    wrong_seed = gl.render(scene.with_overrides(seed=8), shading)
    assert np.abs(wrong_seed.image.diffuse - result.image.diffuse).max() > 1e-3  # the streams matter


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_agrees_with_the_numpy_rasterizer(gl, scene_from_toml, shading):
    # Two independent rasterizers of the same conventions (pixel-centre coverage, centroid /
    # vertex / pixel evaluation, stream ids): measured worst 1.6e-5, 3.6e-4 and 7.2e-5.
    from shadecheck.raster import software

    scene = scene_from_toml(BASE + LIGHTS)
    m = compare(scene, layers_of(software.render(scene, shading)), gl.render(scene, shading))
    assert m["compared"] > 0.9 * 64 * 48 and m["worst"] < REL


def test_gouraud_misses_the_lowpoly_highlight_that_phong_keeps(gl):
    from shadecheck.scenes.loader import load_scene

    scene = load_scene("lowpoly").with_overrides(width=64, height=64)
    reference = raytrace_local(scene)
    peak = float(reference.image.specular.max())
    phong = gl.render(scene, "phong")
    gouraud = gl.render(scene, "gouraud")
    both = (reference.image.alpha > 0) & (phong.image.alpha > 0) & (gouraud.image.alpha > 0)
    phong_err = np.abs(phong.image.specular - reference.image.specular)[both].max()
    gouraud_err = np.abs(gouraud.image.specular - reference.image.specular)[both].max()
    # Measured on llvmpipe: peak 0.891, Phong error 1.3e-5, Gouraud peak 3.4e-6 (error 0.891).
    assert peak > 0.8
    assert phong_err < REL * peak
    assert gouraud.image.specular.max() < 0.05 * peak
    assert gouraud_err > 0.9 * peak


def test_hdr_survives_into_the_exr(gl, scene_from_toml, tmp_path):
    scene = scene_from_toml(BASE + """
[[lights]]
type = "point"
position = [0.0, 3.0, 3.0]
intensity = 6.0
""")
    result = gl.render(scene, "phong")
    assert result.image.beauty.max() > 2.0  # far above 1: no clamping in the draw buffers
    result.save(tmp_path / "bright.exr")
    image, meta = read_exr(tmp_path / "bright.exr")
    assert meta["engine"] == "gl" and meta["settings"]["shading"] == "phong"
    assert np.array_equal(image.beauty, result.image.beauty)
    assert np.array_equal(image.specular, result.image.specular)
    assert (image.beauty > 1).sum() > 20
    assert result.save(tmp_path / "bright.png")["overflow_pixels"] > 20


def test_a_thousand_point_lights(gl, scene_from_toml):
    rng = np.random.default_rng(3)
    lights = []
    for k in range(1000):
        pos = rng.uniform([-4, 2, -2], [4, 5, 4])
        # 999 red-green lights and one blue one, the last: dropping any tail of the list shows.
        intensity = "[0.0, 0.0, 0.6]" if k == 999 else "[0.0015, 0.001, 0.0]"
        lights.append(f"[[lights]]\ntype = \"point\"\nposition = [{pos[0]:.4f}, {pos[1]:.4f}, {pos[2]:.4f}]\n"
                      f"intensity = {intensity}\nshadows = false\n")
    scene = scene_from_toml(BASE.replace("width = 64", "width = 48")
                            .replace("height = 48", "height = 36") + "\n".join(lights))
    result = gl.render(scene, "phong")
    m = compare(scene, layers_of(raytrace_local(scene)), result)
    assert m["compared"] > 0.9 * 48 * 36 and m["worst"] < REL
    covered = result.image.alpha > 0
    assert result.image.diffuse[covered][:, 2].max() > 0.05  # the 1000th light is there


def test_a_broken_shader_is_caught(gl, scene_from_toml):
    scene = scene_from_toml(BASE + LIGHTS)
    good = gl.render(scene, "phong")
    source = gl.load_shader_sources()["phong_lighting.glsl"]
    broken_text = source.replace("max(cos_theta, 0.0)", "cos_theta")  # drop the clamp of N·L
    assert broken_text != source
    broken = gl.render(scene, "phong", shader_overrides={"phong_lighting.glsl": broken_text})
    assert good.image.diffuse.min() >= 0
    assert broken.image.diffuse.min() < -0.05  # lights behind the surface now subtract
    with pytest.raises(AssertionError):
        compare(scene, layers_of(raytrace_local(scene)), broken)
    with pytest.raises(gl.ShaderError, match="phong"):
        gl.render(scene, "phong", shader_overrides={"phong.frag.glsl": "#version 430\nvoid main() { oops; }\n"})
    with pytest.raises(KeyError):
        gl.load_shader_sources({"nonexistent.glsl": ""})


def test_result_stats_plan_settings_and_determinism(gl, scene_from_toml):
    scene = scene_from_toml(BASE + LIGHTS)
    result = render_with("gl", scene, shading="gouraud")
    again = render_with("gl", scene, shading="gouraud")
    assert result.engine == "gl"
    assert np.array_equal(result.image.beauty, again.image.beauty)
    for name in LAYER_NAMES:
        layer = result.image.layer(name)
        assert layer.shape == (48, 64, 3) and layer.dtype == np.float32
    assert result.image.alpha.shape == (48, 64) and result.image.alpha.dtype == np.float32
    assert np.allclose(result.image.beauty, result.image.ambient + result.image.diffuse + result.image.specular,
                       rtol=1e-6, atol=1e-7)
    stats = result.stats
    assert stats["triangles"] == build_geometry(scene).triangle_count
    assert stats["primary_rays"] == 0 and stats["shadow_rays"] == 0
    assert stats["renderer"] == gl_context.get_context().renderer
    assert {"upload", "draw", "readback"} <= set(stats["seconds"])
    assert result.plan["engine"] == "gl" and not any(lp["shadow_rays"] for lp in result.plan["lights"])
    assert result.settings["shading"] == "gouraud" and result.settings["shadows"] == [False] * 4
    # Row 0 is the top, column 0 the left: the red sphere shows where the camera projects its centre.
    camera = PinholeCamera.from_scene(scene.camera)
    col, row = camera.camera_to_pixels(camera.to_camera_space(np.array([[-1.1, 1.1, 0.0]])))
    amb = result.image.ambient
    rows, cols = np.nonzero(amb[..., 0] > 3 * amb[..., 1])
    assert abs(rows.mean() + 0.5 - row[0]) < 1.0 and abs(cols.mean() + 0.5 - col[0]) < 1.0


def test_cli_renders_a_png_with_the_gl_engine(gl, tmp_path, capsys):
    from PIL import Image

    from shadecheck.validation.cli.main import main

    out = tmp_path / "gl.png"
    assert main(["render", "spheres", "--engine", "gl", "--shading", "phong", "-o", str(out),
                 "--width", "64", "--height", "48"]) == 0
    assert "gl: spheres" in capsys.readouterr().out
    rgb = np.asarray(Image.open(out))
    assert rgb.shape[:2] == (48, 64) and rgb.max() > 200 and rgb.min() < 60


def test_missing_egl_is_reported_not_crashed(monkeypatch, scene_from_toml, capsys):
    # Runs everywhere: it points glcontext and this module at a libEGL that does not exist.
    monkeypatch.setenv("GLCONTEXT_LINUX_LIBEGL", "/nonexistent/libEGL.so.1")
    monkeypatch.setattr(gl_context, "_context", gl_context.PerProcess(gl_context._create))
    ok, detail = gl_context.probe()
    assert not ok and "/nonexistent/libEGL.so.1" in detail
    from shadecheck.raster import gl as engine
    from shadecheck.validation.cli.main import main

    with pytest.raises(EngineUnavailable, match="libEGL"):
        engine.render(scene_from_toml(BASE + SUN), "phong")
    assert main(["render", "spheres", "--engine", "gl", "-o", "/tmp/never.png", "--width", "8", "--height", "8"]) == 2
    assert "libEGL" in capsys.readouterr().err


def test_the_glsl_mirrors_every_function_of_the_illumination_module():
    # Runs without GL: every public function of shading/illumination.py has a GLSL twin of the
    # same name, named in the header comment, so the two cannot silently drift apart.
    import inspect

    import shadecheck.shading.illumination as illumination
    from shadecheck.raster.gl import load_shader_sources

    glsl = load_shader_sources()["phong_lighting.glsl"]
    header = glsl.split("// ---- scene-wide inputs")[0]
    functions = [name for name, f in inspect.getmembers(illumination, inspect.isfunction)
                 if f.__module__ == illumination.__name__ and not name.startswith("_")]
    assert {"attenuation_factor", "ambient_term", "n_dot_l", "direct_terms"} <= set(functions)
    for name in functions:
        assert f"shading/illumination.py  {name}" in header, name
        assert re.search(rf"^\w+ {name}\(", glsl, re.MULTILINE), name
