"""The threejs engine: three.js r171's own materials in headless Chromium, checked against a closed-form
evaluation of three.js's documented shader formulas written here (not shadecheck's equation).

Formulas (three/src/renderers/shaders/ShaderChunk, r171):
- bsdfs BRDF_Lambert = kd/π; BRDF_BlinnPhong = F_Schlick(ks, 1, V·H)·0.25·(1/π)(0.5·n + 1)·(N·H)^n;
- common F_Schlick: f = exp2((−5.55473·v − 6.98316)·v), F = F0·(1 − f) + f;
- lights_phong_pars_fragment: irradiance = saturate(N·L)·color, diffuse += irradiance·BRDF_Lambert,
  specular += irradiance·BRDF_BlinnPhong; lights_fragment_begin: ambient irradiance·BRDF_Lambert;
- lights_pars_begin getDistanceAttenuation = 1/max(d^decay, 0.01)·saturate(1 − (d/distance)^4)^2;
- MeshGouraudMaterial: Σ saturate(N·L)·color per vertex, interpolated, × BRDF_Lambert; no specular;
- fog_fragment: mix(colour, fogColor, smoothstep(near, far, −z_view)).

The engine's image is compared at pixel centres away from edges, with the attributes interpolated as the
rasterizer does after snapping window coordinates to 1/2^GL_SUBPIXEL_BITS pixel (4 bits on SwiftShader:
without the snapping a sharp highlight is off by 4e-3, with it by 2e-5). The measured worst relative
error is printed by each test (``-s``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.support import ROOT, scene_text, skip_optional, with_profile, with_range

from shadecheck.scenes.geometry import build_geometry
from shadecheck.scenes.loader import loads_scene
from shadecheck.validation.comparison.tolerances import TIGHT
from shadecheck.validation.engines import EngineUnavailable, render_with
from shadecheck.validation.interop.threejs import browser

pytestmark = pytest.mark.browser

RELATIVE = 1e-4  # SwiftShader's float32 shading against float64 closed forms (measured: 4e-6 to 2.4e-5)
FLOOR = 1e-3  # values below this are compared absolutely (the relative error of ~0 is meaningless)

PLANE = scene_text("threejs_plane")
FOG = scene_text("fog_linear")


@pytest.fixture(scope="module")
def threejs_here():
    reason = browser.missing()
    if reason is not None:
        skip_optional(f"threejs engine unavailable: {reason}")
    yield
    browser.close()


# ---- the closed form --------------------------------------------------------------------------------

def f_schlick(f0, v):
    fresnel = np.exp2((-5.55473 * v - 6.98316) * v)
    return f0 * (1 - fresnel) + fresnel


def light_terms(scene, p, index):
    """(L (…, 3), colour (…, 3)) of light ``index`` at points ``p`` as three.js's getXLightInfo gives them."""
    light = scene.lights[index]
    if light.type == "directional":
        direction = -np.asarray(light.direction, np.float64)
        direction /= np.linalg.norm(direction)
        return np.broadcast_to(direction, p.shape), np.broadcast_to(np.asarray(light.intensity), p.shape)
    to = np.asarray(light.position) - p
    d = np.linalg.norm(to, axis=-1, keepdims=True)
    k = int(np.flatnonzero(light.attenuation)[0])
    c = float(light.attenuation[k])
    falloff = 1.0 / np.maximum(d**k, 0.01)
    reach = getattr(light, "range", None) or 0.0
    if reach > 0:
        falloff = falloff * np.clip(1 - (d / reach) ** 4, 0, 1) ** 2
    return to / d, np.asarray(light.intensity) / c * falloff


def fog(scene, colour, depth):
    cue = scene.depth_cue
    if cue is None:
        return colour
    t = np.clip((depth - cue.near) / (cue.far - cue.near), 0, 1)[..., None]
    s = t * t * (3 - 2 * t)
    return colour * (1 - s) + np.asarray(cue.color) * s


def camera_frame(scene):
    """Eye, three.js's camera axes (x right, y up, z backwards) and tan(fov/2)."""
    cam = scene.camera
    eye, target, up = (np.asarray(v, np.float64) for v in (cam.position, cam.look_at, cam.up))
    z = (eye - target) / np.linalg.norm(eye - target)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    return eye, x, np.cross(z, x), z, np.tan(np.radians(cam.fov) / 2)


def pixel_faces(scene, geometry) -> np.ndarray:
    """The triangle each pixel centre's ray hits first (Embree), −1 for none: (H·W,)."""
    from shadecheck.raytrace.caster import RayCaster

    cam = scene.camera
    eye, x, y, z, tan = camera_frame(scene)
    j, i = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
    d = ((2 * j / cam.width - 1) * tan * cam.width / cam.height)[..., None] * x \
        + ((1 - 2 * i / cam.height) * tan)[..., None] * y - z
    d = d.reshape(-1, 3).astype(np.float32)
    return RayCaster(geometry).intersect(np.broadcast_to(eye, d.shape).astype(np.float32), d).face.astype(np.int64)


def snapped_barycentrics(scene, geometry, face: np.ndarray, bits: int) -> np.ndarray:
    """Perspective-correct barycentrics at each pixel centre in its triangle ``face`` after the rasterizer
    snaps window coordinates to 1/2**bits pixel (GL_SUBPIXEL_BITS): (N, 3) for the N pixels with face ≥ 0."""
    cam = scene.camera
    eye, x, y, z, tan = camera_frame(scene)
    rel = geometry.vertices.astype(np.float64) - eye
    w = -(rel @ z)
    q = 2.0**bits
    wx = np.round((rel @ x / (w * tan * cam.width / cam.height) + 1) * cam.width / 2 * q) / q
    wy = np.round((1 - rel @ y / (w * tan)) * cam.height / 2 * q) / q  # rows top first
    pixel = np.flatnonzero(face >= 0)
    f = geometry.faces[face[pixel]]
    px, py = pixel % cam.width + 0.5, pixel // cam.width + 0.5
    ax, ay = wx[f], wy[f]
    det = (ax[:, 1] - ax[:, 0]) * (ay[:, 2] - ay[:, 0]) - (ax[:, 2] - ax[:, 0]) * (ay[:, 1] - ay[:, 0])
    l1 = ((px - ax[:, 0]) * (ay[:, 2] - ay[:, 0]) - (ax[:, 2] - ax[:, 0]) * (py - ay[:, 0])) / det
    l2 = ((ax[:, 1] - ax[:, 0]) * (py - ay[:, 0]) - (px - ax[:, 0]) * (ay[:, 1] - ay[:, 0])) / det
    lam = np.stack([1 - l1 - l2, l1, l2], axis=-1) / w[f]
    return lam / lam.sum(axis=-1, keepdims=True)


def threejs_closed_form(scene, mode: str, bits: int, specular: bool = True):
    """three.js's formulas at every pixel centre (see the module docstring): MeshPhongMaterial (phong; flat
    with the face normal, L and V per pixel), MeshLambertMaterial (``specular=False``), MeshGouraudMaterial
    (gouraud: Lambert per vertex, interpolated), with the rasterizer's snapped interpolation.
    Returns (H, W, 3) and the triangle per pixel (H, W), −1 for the background."""
    cam = scene.camera
    geometry = build_geometry(scene)
    face = pixel_faces(scene, geometry)
    hit = face >= 0
    f = geometry.faces[face[hit]]
    bary = snapped_barycentrics(scene, geometry, face, bits)
    v = geometry.vertices.astype(np.float64)
    eye, _, _, z, _ = camera_frame(scene)
    p = np.einsum("nk,nkc->nc", bary, v[f])
    view = eye - p
    view /= np.linalg.norm(view, axis=-1, keepdims=True)
    face_n = geometry.face_normals[face[hit]].astype(np.float64)
    side = np.where(np.sum(face_n * view, axis=-1) < 0, -1.0, 1.0)[:, None]  # the face toward the viewer
    mat = geometry.face_material[face[hit]]
    m = geometry.materials
    kd, ks, n = m.kd[mat].astype(np.float64), m.ks[mat].astype(np.float64), m.n[mat].astype(np.float64)[:, None]
    ambient = np.asarray(scene.ambient, np.float64)
    if mode == "gouraud":
        vn = geometry.vertex_normals.astype(np.float64)
        front, back = ambient + np.zeros_like(v), ambient + np.zeros_like(v)
        for index in range(len(scene.lights)):
            ldir, colour = light_terms(scene, v, index)
            dot = np.sum(vn * ldir, axis=-1)[:, None]
            front, back = front + np.clip(dot, 0, 1) * colour, back + np.clip(-dot, 0, 1) * colour
        # vLightFront or vLightBack by the side the triangle shows (the page winds faces with the normals).
        out = np.einsum("nk,nkc->nc", bary, np.where(side[:, :, None] > 0, front[f], back[f])) * kd / np.pi
    else:
        if mode == "flat":
            normal = face_n * side
        else:
            normal = np.einsum("nk,nkc->nc", bary, geometry.vertex_normals[f].astype(np.float64))
            normal = normal / np.linalg.norm(normal, axis=-1, keepdims=True) * side
        out = ambient * kd / np.pi
        for index in range(len(scene.lights)):
            ldir, colour = light_terms(scene, p, index)
            irradiance = np.clip(np.sum(normal * ldir, axis=-1), 0, 1)[:, None] * colour
            out = out + irradiance * kd / np.pi
            if specular:
                h = ldir + view
                h /= np.linalg.norm(h, axis=-1, keepdims=True)
                nh = np.clip(np.sum(normal * h, axis=-1), 0, 1)[:, None]
                vh = np.clip(np.sum(view * h, axis=-1), 0, 1)[:, None]
                out = out + irradiance * f_schlick(ks, vh) * 0.25 / np.pi * (0.5 * n + 1) * nh**n
    out = fog(scene, out, (p - eye) @ -z)  # vFogDepth = −z_view, interpolated
    image = np.zeros((cam.height * cam.width, 3))
    image[hit] = out
    return image.reshape(cam.height, cam.width, 3), face.reshape(cam.height, cam.width)


def judged(result, face, group=None) -> np.ndarray:
    """Pixels whose 3×3 neighbourhood shows one triangle (or one ``group``), in both images."""
    group = face if group is None else group
    keep = (group >= 0) & (result.image.alpha > 0.5)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            keep &= np.roll(np.roll(group, dy, 0), dx, 1) == group
    keep[[0, -1], :] = keep[:, [0, -1]] = False
    return keep


def worst_error(result, expected, mask) -> float:
    """The largest relative error (absolute below FLOOR) over ``mask``."""
    got = result.image.beauty[mask].astype(np.float64)
    want = expected[mask]
    assert np.isfinite(want).all()
    return float(np.max(np.abs(got - want) / np.maximum(np.abs(want), FLOOR)))


def check_plane(scene, mode, specular=True, label=""):
    result = render_with("threejs", scene, shading=mode)
    bits = result.stats["subpixel_bits"]
    expected, face = threejs_closed_form(scene, mode, bits, specular=specular)
    mask = judged(result, face, np.where(face >= 0, 0, -1))  # the plane's two triangles are one surface
    assert mask.sum() > 2000
    error = worst_error(result, expected, mask)
    print(f"{label or mode}: worst relative error {error:.2e} over {mask.sum()} pixels ({bits} sub-pixel bits)")
    assert error < RELATIVE
    return result


# ---- engine availability ---------------------------------------------------------------------------

def test_missing_chromium_makes_the_engine_unavailable(monkeypatch):
    monkeypatch.setenv("SHADECHECK_CHROMIUM", "/nonexistent/chromium")
    with pytest.raises(EngineUnavailable, match="SHADECHECK_CHROMIUM=/nonexistent/chromium is not an executable"):
        render_with("threejs", loads_scene(PLANE, source="plane.toml"))


def test_missing_three_makes_the_engine_unavailable(monkeypatch, tmp_path):
    monkeypatch.setenv("SHADECHECK_THREE_DIR", str(tmp_path))
    with pytest.raises(EngineUnavailable, match="npm ci"):
        render_with("threejs", loads_scene(PLANE, source="plane.toml"))


# ---- renders ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("fogged", [False, True])
@pytest.mark.parametrize("mode", ["phong", "flat"])
def test_phong_material_matches_threejs_formulas(threejs_here, mode, fogged):
    scene = loads_scene(PLANE + (FOG if fogged else ""), source="plane.toml")
    result = check_plane(scene, mode, label=f"MeshPhongMaterial {mode} fog={fogged}")
    assert result.stats["material"] == "MeshPhongMaterial" and result.stats["flat_shading"] == (mode == "flat")
    assert result.settings["raster"]["profile"] == "threejs-phong"
    assert result.settings["raster"]["subpixel_bits"] == result.stats["subpixel_bits"] >= 1
    assert result.stats["edge_tolerance_px"] == max(1e-3, 2.0 ** -result.stats["subpixel_bits"])
    assert not result.has_layers


def test_sharp_highlight_needs_the_snapped_interpolation(threejs_here):
    """n = 128: within 1e-4 with the context's GL_SUBPIXEL_BITS, not without (the bits are real)."""
    scene = loads_scene(PLANE.replace("n = 20", "n = 128").replace("ks = [0.5, 0.4, 0.3]", "ks = 0.8"), source="p.toml")
    result = check_plane(scene, "phong", label="MeshPhongMaterial n = 128")
    expected, face = threejs_closed_form(scene, "phong", 16)  # nearly unsnapped
    unsnapped = worst_error(result, expected, judged(result, face, np.where(face >= 0, 0, -1)))
    print(f"  the same without snapping: {unsnapped:.2e}")
    assert unsnapped > 10 * RELATIVE


def test_point_light_range_is_the_distance_window(threejs_here):
    check_plane(with_range(loads_scene(PLANE, source="plane.toml"), 1, 1.6), "phong", label="PointLight.distance")


def test_gouraud_material_matches_threejs_formulas(threejs_here):
    result = check_plane(loads_scene(PLANE + FOG, source="plane.toml"), "gouraud", label="MeshGouraudMaterial")
    assert result.settings["raster"]["profile"] == "threejs-gouraud" and result.settings["raster"]["specular"] == "none"


@pytest.mark.parametrize("mode", ["phong", "flat"])
def test_lambert_material_matches_threejs_formulas(threejs_here, mode):
    scene = with_profile(loads_scene(PLANE + FOG, source="plane.toml"), "threejs-lambert")
    result = check_plane(scene, mode, specular=False, label=f"MeshLambertMaterial {mode}")
    assert result.stats["material"] == "MeshLambertMaterial" and result.stats["flat_shading"] == (mode == "flat")
    assert result.settings["raster"]["profile"] == "threejs-lambert"
    with pytest.raises(EngineUnavailable, match="no per-vertex Lambert"):
        render_with("threejs", scene, shading="gouraud")


@pytest.mark.parametrize("mode", ["phong", "flat", "gouraud"])
def test_curved_scene_matches_threejs_formulas(threejs_here, mode):
    """The library's spheres (two point lights, decay 0; exponents 16 to 128) at the pixels whose 3×3
    neighbourhood shows one triangle (the snapped triangles' interpolation planes differ across edges)."""
    import shadecheck

    scene = shadecheck.load_scene("spheres", width=96, height=72)
    result = render_with("threejs", scene, shading=mode)
    expected, face = threejs_closed_form(scene, mode, result.stats["subpixel_bits"])
    mask = judged(result, face)
    assert mask.sum() > 1500
    error = worst_error(result, expected, mask)
    print(f"spheres {mode}: worst relative error {error:.2e} over {mask.sum()} pixels")
    assert error < RELATIVE


def test_renders_are_deterministic(threejs_here):
    import shadecheck

    scene = shadecheck.load_scene("spheres", width=96, height=72)
    first = render_with("threejs", scene, shading="phong")
    second = render_with("threejs", scene, shading="phong")
    assert np.array_equal(first.image.beauty, second.image.beauty)
    assert np.array_equal(first.image.alpha, second.image.alpha)


@pytest.mark.parametrize("mistake,mode", [("intensity-pi", "phong"), ("decay", "phong"),
                                          ("flat-shading-off", "flat"), ("shininess", "phong")])
def test_planted_setup_mistakes_change_the_image(threejs_here, mistake, mode, monkeypatch):
    import shadecheck

    scene = shadecheck.load_scene("torus", width=96, height=72)  # a point light with quadratic attenuation
    clean = render_with("threejs", scene, shading=mode)
    monkeypatch.setenv("SHADECHECK_THREEJS_MISTAKE", mistake)
    planted = render_with("threejs", scene, shading=mode)
    covered = clean.image.alpha > 0.5
    change = np.abs(planted.image.beauty - clean.image.beauty).max(axis=-1)[covered]
    share = 100 * np.mean(change > TIGHT.fail)
    print(f"{mistake} ({mode}): largest change {change.max():.3g}, {share:.1f} % of covered pixels over {TIGHT.fail}")
    # More than the verdict's default allows (TIGHT: failpercent of the pixels over fail): validate fails it.
    assert share > 5 * TIGHT.failpercent, f"{mistake} barely changed the image"
    assert planted.stats["mistake"] == mistake


def test_output_colour_space_does_not_touch_the_render_target(threejs_here, monkeypatch):
    scene = loads_scene(PLANE, source="plane.toml")
    linear = render_with("threejs", scene, shading="phong")
    monkeypatch.setenv("SHADECHECK_THREEJS_MISTAKE", "output-srgb")
    srgb = render_with("threejs", scene, shading="phong")
    assert np.array_equal(linear.image.beauty, srgb.image.beauty)


def test_scene_threejs_cannot_express_is_refused(threejs_here):
    import shadecheck

    with pytest.raises(EngineUnavailable, match="Lambertian emitter"):
        render_with("threejs", shadecheck.load_scene("cornell", width=32, height=24))


def _chromium_children(pid: int) -> list[int]:
    """Chromium processes below ``pid`` (from /proc)."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
                parents[int(entry.name)] = (int(stat.rsplit(")", 1)[1].split()[1]), stat.split("(", 1)[1].rsplit(")", 1)[0])
            except (OSError, IndexError, ValueError):
                pass
    found, frontier = [], {pid}
    while frontier:
        nxt = {p for p, (pp, _) in parents.items() if pp in frontier}
        found += [p for p in nxt if "chrom" in parents[p][1]]
        frontier = nxt
    return found


def test_no_chromium_outlives_its_process(threejs_here):
    code = ("import os, shadecheck\n"
            "from shadecheck.validation.engines import render_with\n"
            f"from {__name__} import _chromium_children\n"
            "render_with('threejs', shadecheck.load_scene('spheres', width=32, height=24))\n"
            "print(' '.join(map(str, _chromium_children(os.getpid()))))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=180,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    pids = [int(p) for p in proc.stdout.split()]
    assert pids, "the render started no chromium?"
    deadline = time.time() + 10
    while time.time() < deadline and any(Path(f"/proc/{p}").exists() for p in pids):
        time.sleep(0.2)
    alive = [p for p in pids if Path(f"/proc/{p}").exists()
             and "chrom" in Path(f"/proc/{p}/stat").read_text(errors="replace")]
    assert not alive, f"chromium processes {alive} outlived the process that started them"
    browser.close()
    assert _chromium_children(os.getpid()) == []


def test_doctor_row(monkeypatch):
    from shadecheck.validation.tools import CHECKS

    def run_checks():  # only the threejs probe: the others start contexts this test does not need
        ok, detail = CHECKS["threejs"]()
        return {"threejs": {"ok": ok, "detail": detail}}

    monkeypatch.setenv("SHADECHECK_CHROMIUM", "/nonexistent/chromium")
    row = run_checks()["threejs"]
    assert row == {"ok": False, "detail": "SHADECHECK_CHROMIUM=/nonexistent/chromium is not an executable"}
    monkeypatch.delenv("SHADECHECK_CHROMIUM")
    if browser.missing() is not None:
        skip_optional(f"threejs engine unavailable: {browser.missing()}")
    row = run_checks()["threejs"]
    assert row["ok"] and "three.js r171" in row["detail"] and "sub-pixel bits" in row["detail"], row


def test_many_lights_are_refused_before_the_browser_starts():
    import shadecheck

    with pytest.raises(EngineUnavailable, match="1000 lights|lights: three.js compiles"):
        render_with("threejs", shadecheck.load_scene("hard/many_lights", width=32, height=24))
