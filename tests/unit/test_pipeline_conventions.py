"""The conventions of real pipelines (three.js and the like) against closed forms and a transcription of three.js.

One triangle with three different vertex normals (tests/unit/test_conventions.py's), lit by a point
light, seen at a slant. The test computes in float64, from the formulas alone, what each convention
must give at every pixel centre well inside the triangle — the highlight's N·L factor, its
(n + 2)/(8π) normalization, Schlick's and three.js's Fresnel, kd/π diffuse and ambient, the floored
inverse-power falloff, the range window, smoothstep fog by view depth, per-pixel flat shading,
fog per fragment on Gouraud colours — and the truth (the ray tracer), the model reference, the numpy
rasterizer and GL must match it to 1e-4 of its peak. Under the whole ``threejs-phong`` profile a
transcription of three.js's shader chunks (BRDF_BlinnPhong, getDistanceAttenuation, fog) must
match too, and GL must agree with the numpy rasterizer in every mode under every new convention.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from shadecheck.scenes.conventions import PROFILES
from shadecheck.scenes.errors import SceneError
from shadecheck.scenes.loader import loads_scene
from shadecheck.validation.engines import render_with
from tests.support import NORMALS, PLY, VERTICES, camera_frame, need_gl, weights

TOLERANCE = 1e-4
LIGHT_POSITION = np.array([0.6, 1.2, 2.4])
KA, KD, KS, N = 0.5, 0.8, 0.4, 12.0
AMBIENT = 0.1
FOG = (0.3, 0.5, 0.7)

SCENE = """
[camera]
position = [0.0, 0.0, 4.0]
look_at = [0.0, 0.0, 0.0]
fov = 50.0
width = 64
height = 48
[ambient]
intensity = {ambient}
[materials.m]
ka = {ka}
kd = {kd}
ks = {ks}
n = {n}
specular_model = "{model}"
[[objects]]
shape = "mesh"
path = "tri.ply"
material = "m"
[[lights]]
type = "point"
position = {light}
intensity = {intensity}
attenuation = {attenuation}
{range}
{fog}
[raster]
{raster}
"""


ENGINES = ("truth", "model", "raster", "gl")
MODE_ENGINES = ENGINES[1:]  # the truth has no shading mode


def available(engine: str) -> str:
    if engine == "gl":
        need_gl()
    return engine


@pytest.fixture(params=ENGINES)
def engine(request):
    return available(request.param)


@pytest.fixture(params=MODE_ENGINES)
def mode_engine(request):
    return available(request.param)


# (engine, mode) pairs: every mode of every engine, and the truth (whose one "mode" is per pixel)
ENGINE_MODES = [("truth", "phong")] + [(e, m) for e in MODE_ENGINES for m in ("flat", "gouraud", "phong")]


@pytest.fixture
def make(tmp_path):
    (tmp_path / "tri.ply").write_text(PLY)

    def scene(raster="", ks=KS, model="blinn-phong", attenuation="[0.0, 0.0, 1.0]", light=LIGHT_POSITION,
              intensity=6.0, light_range=None, fog=None):
        fog_table = "" if fog is None else (
            f'[depth_cue]\nmode = "linear"\nnear = {fog[0]}\nfar = {fog[1]}\ncolor = {list(FOG)}\n')
        return loads_scene(SCENE.format(
            ambient=AMBIENT, ka=KA, kd=KD, ks=ks, n=N, model=model, light=[float(x) for x in light],
            intensity=intensity,
            attenuation=attenuation, range="" if light_range is None else f"range = {light_range}", fog=fog_table,
            raster=raster), source="tri.toml", base=tmp_path)

    return scene


def render(engine, scene, mode="phong"):
    """The image ``engine`` makes: the truth (shading None, with shadows), a mode's model reference, a rasterizer."""
    if engine == "truth":
        from shadecheck.raytrace import renderer

        return renderer.render(scene, threads=1).image
    return render_with("raytrace" if engine == "model" else engine, scene, shading=mode).image


def close(got, want, inside, what, tolerance=TOLERANCE) -> float:
    got, want = got[inside].astype(np.float64), np.asarray(want)[inside]
    err = float(np.abs(got - want).max()) / float(np.abs(want).max())
    assert err <= tolerance, f"{what}: max error {err:.3g} of the peak"
    return err


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def geometry(scene, face_normal=False, light=LIGHT_POSITION):
    """Per pixel centre: the hit P, the shading normal N (interpolated, or the face normal), V, L and d."""
    perspective, _, inside, p = weights(scene)
    eye, f, _, _, _ = camera_frame(scene)
    if face_normal:
        a, b, c = VERTICES
        n = np.broadcast_to(unit(np.cross(b - a, c - a)), p.shape)
        n = np.where(((eye - p) * n).sum(-1, keepdims=True) >= 0, n, -n)  # facing the viewer
    else:
        n = unit(perspective @ NORMALS)
    view = unit(eye - p)
    to_light = light - p
    d = np.linalg.norm(to_light, axis=-1)
    return p, n, view, to_light / d[..., None], d, inside, perspective


def closed_form(scene, *, cosine=False, normalized=False, fresnel="none", diffuse_pi=False, ambient_kd=False,
                falloff="polynomial", coefficients=(0.0, 0.0, 1.0), light_range=None, intensity=6.0,
                face_normal=False, blinn=True, ks=KS, light=LIGHT_POSITION):
    """ambient, diffuse, specular (H, W) of the one-channel closed form at every pixel centre (no fog)."""
    p, n, v, l, d, inside, _ = geometry(scene, face_normal, light)
    cos = (n * l).sum(-1)
    c = np.asarray(coefficients, float)
    if falloff == "polynomial":
        att = 1 / (c[0] + c[1] * d + c[2] * d * d)
    else:
        k = int(np.flatnonzero(c)[0])
        att = 1 / (c[k] * np.maximum(d ** k, 0.01))
    if light_range is not None:
        att = att * np.clip(1 - (d / light_range) ** 4, 0, 1) ** 2
    incident = intensity * att
    kd = KD / math.pi if diffuse_pi else KD
    diffuse = kd * incident * np.maximum(cos, 0)
    h = unit(l + v)
    if blinn:
        lobe = np.clip((n * h).sum(-1), 0, 1) ** N
    else:
        r = 2 * cos[..., None] * n - l
        lobe = np.clip((r * v).sum(-1), 0, 1) ** N
    if normalized:
        lobe = lobe * (N + 2) / (8 * math.pi)
    if cosine:
        lobe = lobe * np.maximum(cos, 0)
    vh = np.clip((v * h).sum(-1), 0, 1)
    if fresnel == "schlick":
        ks = ks + (1 - ks) * (1 - vh) ** 5
    elif fresnel == "schlick-sg":
        ks = ks + (1 - ks) * 2.0 ** ((-5.55473 * vh - 6.98316) * vh)
    specular = np.where(cos > 0, ks * lobe * incident, 0.0)
    ambient = np.full(cos.shape, AMBIENT * (KD / math.pi if ambient_kd else KA))
    return ambient, diffuse, specular, inside


# Fresnel shows where V·H is small: a light far to the side (V·H from 0.59 to 0.84 over the triangle), dull ks.
SIDE_LIGHT = {"light": np.array([3.5, 2.5, -1.0]), "ks": 0.1}
HIGHLIGHTS = {
    "n-dot-l": ('specular_cosine = "n-dot-l"', {"cosine": True}),
    "normalized": ('specular_normalization = "normalized"', {"normalized": True}),
    "schlick": ('fresnel = "schlick"', {"fresnel": "schlick", **SIDE_LIGHT}),
    "schlick-sg": ('fresnel = "schlick-sg"', {"fresnel": "schlick-sg", **SIDE_LIGHT}),
    "all, phong lobe": ('specular_cosine = "n-dot-l"\nspecular_normalization = "normalized"\nfresnel = "schlick-sg"',
                        {"cosine": True, "normalized": True, "fresnel": "schlick-sg", "blinn": False, **SIDE_LIGHT}),
}


@pytest.mark.parametrize("form", list(HIGHLIGHTS))
def test_the_highlight_forms(engine, make, form):
    raster, kwargs = HIGHLIGHTS[form]
    light, ks = kwargs.get("light", LIGHT_POSITION), kwargs.get("ks", KS)
    scene = make(raster, model="phong" if kwargs.get("blinn") is False else "blinn-phong", light=light, ks=ks)
    _, _, specular, inside = closed_form(scene, **kwargs)
    image = render(engine, scene)
    close(image.specular[..., 0], specular, inside, f"{engine} {form}")
    plain = closed_form(scene, blinn=kwargs.get("blinn", True), light=light, ks=ks)[2]
    assert np.abs(plain - specular)[inside].max() > 10 * TOLERANCE * np.abs(specular)[inside].max()  # it differs


def test_diffuse_and_ambient_over_pi(engine, make):
    scene = make('diffuse = "kd-over-pi"\nambient = "kd-over-pi"')
    ambient, diffuse, _, inside = closed_form(scene, diffuse_pi=True, ambient_kd=True)
    image = render(engine, scene)
    close(image.diffuse[..., 0], diffuse, inside, f"{engine} kd/π diffuse")
    close(image.ambient[..., 0], ambient, inside, f"{engine} kd/π ambient")


@pytest.mark.parametrize("coefficients", [(2.0, 0.0, 0.0), (0.0, 0.7, 0.0), (0.0, 0.0, 1.3)])
def test_inverse_power_falloff(engine, make, coefficients):
    scene = make('falloff = "inverse-power"', attenuation=list(coefficients))
    _, diffuse, specular, inside = closed_form(scene, falloff="inverse-power", coefficients=coefficients)
    image = render(engine, scene)
    close(image.diffuse[..., 0], diffuse, inside, f"{engine} inverse power {coefficients}")
    close(image.specular[..., 0], specular, inside, f"{engine} inverse power {coefficients} (highlight)")


def test_the_inverse_power_floor_near_the_light(engine, make):
    # A light 0.04 above the triangle's plane: d² < 0.01 over a few pixels, where f = 1/(c2·0.01).
    a, b, c = VERTICES
    normal = unit(np.cross(b - a, c - a))
    centre = VERTICES.mean(axis=0)
    light = centre + 0.04 * normal * np.sign(normal @ (np.array([0.0, 0.0, 4.0]) - centre))
    scene = make('falloff = "inverse-power"', light=light, intensity=0.05, ks=0.0)
    _, diffuse, _, inside = closed_form(scene, falloff="inverse-power", intensity=0.05, ks=0.0, light=light)
    d = geometry(scene, light=light)[4]
    assert (inside & (d < 0.1)).sum() >= 2  # the floor is reached at pixel centres
    close(render(engine, scene).diffuse[..., 0], diffuse, inside, f"{engine} inverse-power floor")


@pytest.mark.parametrize("falloff", ["polynomial", "inverse-power"])
def test_the_range_window(engine, make, falloff):
    scene = make(f'falloff = "{falloff}"', light_range=4.5)
    _, diffuse, specular, inside = closed_form(scene, falloff=falloff, light_range=4.5)
    d = geometry(scene)[4]
    assert (inside & (d > 4.5)).any() and (inside & (d < 3.5)).any()  # cut off inside the triangle
    image = render(engine, scene)
    close(image.diffuse[..., 0], diffuse, inside, f"{engine} range under {falloff}")
    close(image.specular[..., 0], specular, inside, f"{engine} range under {falloff} (highlight)")


FOGS = {
    "smoothstep": ('depth_cue_curve = "smoothstep"', "smoothstep", "eye"),
    "view-depth": ('depth_cue_distance = "view-depth"', "linear", "view"),
    "smoothstep by view depth": ('depth_cue_curve = "smoothstep"\ndepth_cue_distance = "view-depth"',
                                 "smoothstep", "view"),
}


def fog_weight(scene, p, curve, distance, near, far):
    eye, f, _, _, _ = camera_frame(scene)
    d = (p - eye) @ f if distance == "view" else np.linalg.norm(p - eye, axis=-1)
    t = np.clip((d - near) / (far - near), 0, 1)
    return 1 - t * t * (3 - 2 * t) if curve == "smoothstep" else np.clip((far - d) / (far - near), 0, 1)


@pytest.mark.parametrize("fog", list(FOGS))
def test_the_depth_cue_curve_and_distance(engine, make, fog):
    raster, curve, distance = FOGS[fog]
    near, far = 3.0, 8.0  # eye distances 3.6 … 6.9, view depths 2.9 … 6.8 over the triangle
    scene = make(raster, fog=(near, far))
    ambient, diffuse, specular, inside = closed_form(scene)
    p = geometry(scene)[0]
    f = fog_weight(scene, p, curve, distance, near, far)
    assert f[inside].max() - f[inside].min() > 0.3
    image = render(engine, scene)
    close(image.beauty[..., 0], f * (ambient + diffuse + specular) + (1 - f) * FOG[0], inside, f"{engine} {fog}")
    close(image.depth_cue[..., 2], (1 - f) * FOG[2], inside, f"{engine} {fog} (fog layer)")
    textbook = fog_weight(scene, p, "linear", "eye", near, far)
    assert np.abs(textbook - f)[inside].max() > 0.01  # the test can tell them apart


def test_flat_per_fragment(mode_engine, make):
    scene = make('flat = "fragment"')
    ambient, diffuse, specular, inside = closed_form(scene, face_normal=True)
    image = render(mode_engine, scene, "flat")
    close(image.diffuse[..., 0], diffuse, inside, f"{mode_engine} flat = fragment")
    close(image.specular[..., 0], specular, inside, f"{mode_engine} flat = fragment (highlight)")
    close(image.beauty[..., 0], ambient + diffuse + specular, inside, f"{mode_engine} flat = fragment (beauty)")
    assert np.ptp(diffuse[inside]) > 0.05  # L and d vary over the face: not one colour


def test_flat_per_fragment_fogs_per_pixel(mode_engine, make):
    near, far = 3.0, 8.0
    scene = make('flat = "fragment"\ndepth_cue_curve = "smoothstep"', fog=(near, far))
    ambient, diffuse, specular, inside = closed_form(scene, face_normal=True)
    f = fog_weight(scene, geometry(scene)[0], "smoothstep", "eye", near, far)
    image = render(mode_engine, scene, "flat")
    close(image.beauty[..., 0], f * (ambient + diffuse + specular) + (1 - f) * FOG[0], inside,
          f"{mode_engine} flat = fragment, fog")


@pytest.mark.parametrize("mode", ["flat", "gouraud"])
def test_the_depth_cue_per_fragment(mode_engine, make, mode):
    """depth_cue_at = fragment: the vertex (or provoking-vertex) colours interpolated un-fogged, the fog per pixel."""
    near, far = 3.0, 8.0
    conventions = 'depth_cue_at = "fragment"\ndepth_cue_curve = "smoothstep"\ndepth_cue_distance = "view-depth"'
    if mode == "flat":
        conventions += '\nflat = "provoking"'
    scene = make(conventions, ks=0.0, fog=(near, far))
    p, _, _, _, _, inside, perspective = geometry(scene)
    to_light = LIGHT_POSITION - VERTICES
    d = np.linalg.norm(to_light, axis=-1)
    vertex = KD * 6.0 / (d * d) * np.maximum((NORMALS * to_light / d[:, None]).sum(-1), 0) + AMBIENT * KA
    colour = perspective @ vertex if mode == "gouraud" else np.full(inside.shape, vertex[2])
    f = fog_weight(scene, p, "smoothstep", "view", near, far)
    image = render(mode_engine, scene, mode)
    close(image.beauty[..., 0], f * colour + (1 - f) * FOG[0], inside, f"{mode_engine} {mode} fog per fragment")
    # at the shaded points instead (the default) the image differs
    at_vertices = render(mode_engine, make(conventions.replace('depth_cue_at = "fragment"', ""), ks=0.0,
                                           fog=(near, far)), mode)
    assert np.abs(at_vertices.beauty[..., 0] - image.beauty[..., 0])[inside].max() > 1e-3


@pytest.mark.parametrize(("engine", "mode"), ENGINE_MODES)
def test_specular_none_schedules_no_highlight(make, engine, mode):
    available(engine)
    scene = make('specular = "none"')
    if engine == "truth":
        from shadecheck.raytrace import renderer

        result = renderer.render(scene, threads=1)
    else:
        result = render_with("raytrace" if engine == "model" else engine, scene, shading=mode)
    assert result.plan["specular"] is False and not result.plan["specular_models"]
    assert float(np.abs(result.image.specular).max()) == 0.0
    without = render(engine, make(ks=0.0), mode)
    np.testing.assert_array_equal(result.image.beauty, without.beauty)  # exactly the ks = 0 image


def three_js_phong(scene, distance, decay_c, fog, face_normal=False):
    """three.js r171 MeshPhongMaterial, transcribed from its shader chunks (not from shadecheck's conventions).

    bsdfs.glsl.js: BRDF_Lambert = diffuseColor·RECIPROCAL_PI; F_Schlick(f0, f90, dotVH) =
    f0·(1 − fresnel) + f90·fresnel, fresnel = exp2((−5.55473·dotVH − 6.98316)·dotVH);
    BRDF_BlinnPhong = F·(G·D), G = 0.25, D = RECIPROCAL_PI·(shininess·0.5 + 1)·pow(dotNH, shininess).
    lights_pars_begin.glsl.js getDistanceAttenuation = 1/max(pow(d, decay), 0.01)·pow2(saturate(1 − pow4(d/cutoff))).
    lights_phong_pars_fragment.glsl.js RE_Direct_BlinnPhong: irradiance = saturate(dot(N, L))·color,
    directDiffuse += irradiance·BRDF_Lambert, directSpecular += irradiance·BRDF_BlinnPhong·specularStrength;
    indirect: ambientLightColor·BRDF_Lambert. fog_fragment: mix(colour, fogColor, smoothstep(near, far, −z_view)).
    """
    recip_pi = 0.3183098861837907
    p, n, v, l, d, inside, _ = geometry(scene, face_normal)
    eye, fwd, _, _, _ = camera_frame(scene)
    color = 6.0 / decay_c  # the scene's intensity over the one coefficient: three's light intensity
    att = 1 / np.maximum(d ** 2, 0.01) * np.clip(1 - (d / distance) ** 4, 0, 1) ** 2
    dot_nl = np.clip((n * l).sum(-1), 0, 1)
    irradiance = dot_nl * color * att
    h = unit(l + v)
    dot_nh = np.clip((n * h).sum(-1), 0, 1)
    dot_vh = np.clip((v * h).sum(-1), 0, 1)
    fresnel = 2.0 ** ((-5.55473 * dot_vh - 6.98316) * dot_vh)
    f = KS * (1 - fresnel) + 1.0 * fresnel
    brdf = f * (0.25 * (recip_pi * (N * 0.5 + 1) * dot_nh ** N))
    lit = irradiance * KD * recip_pi + irradiance * brdf + AMBIENT * KD * recip_pi
    t = np.clip((((p - eye) @ fwd) - fog[0]) / (fog[1] - fog[0]), 0, 1)
    fog_factor = t * t * (3 - 2 * t)
    return lit * (1 - fog_factor) + FOG[0] * fog_factor, inside


@pytest.mark.parametrize(("engine", "mode"), [(e, m) for e, m in ENGINE_MODES if m != "gouraud"])
def test_threejs_phong_profile_is_three_js_brdf_blinn_phong(make, engine, mode):
    available(engine)
    profile = PROFILES["threejs-phong"].conventions
    raster = "\n".join(f'{k} = "{v}"' for k, v in profile.items())
    fog = (3.0, 8.0)
    scene = make(raster, attenuation="[0.0, 0.0, 1.5]", light_range=4.2, fog=fog)
    want, inside = three_js_phong(scene, 4.2, 1.5, fog, face_normal=mode == "flat")
    image = render(engine, scene, mode)
    err = close(image.beauty[..., 0], want, inside, f"{engine} {mode} under threejs-phong")
    # a few points, as three.js would report them: the brightest, the darkest, the middle of the triangle
    idx = np.argwhere(inside)
    values = want[inside]
    for i, j in (idx[np.argmax(values)], idx[np.argmin(values)], idx[len(idx) // 2]):
        assert abs(float(image.beauty[i, j, 0]) - want[i, j]) <= TOLERANCE * values.max(), (i, j, err)


def test_an_inverse_power_falloff_needs_a_one_term_attenuation(make, tmp_path):
    with pytest.raises(SceneError, match=r"lights\[0\]\.attenuation: expected one non-zero term .*inverse-power"):
        make('falloff = "inverse-power"', attenuation="[1.0, 0.0, 0.5]")
    scene = make(attenuation="[1.0, 0.0, 0.5]")
    with pytest.raises(SceneError, match=r"lights\[0\]\.attenuation") as err:
        scene.with_overrides(raster={"falloff": "inverse-power"})
    assert "\n" not in str(err.value)
    for bad, expected in (("-1.0", "lights[0].range: expected a number > 0"),
                          ('"far"', "lights[0].range: expected a number > 0")):
        with pytest.raises(SceneError, match=re_escape(expected)):
            make(light_range=bad)


def re_escape(text):
    import re

    return re.escape(text)


def test_the_cli_refuses_an_inverse_power_of_two_terms_in_one_line(tmp_path, capsys):
    from shadecheck.validation.cli.main import main

    (tmp_path / "tri.ply").write_text(PLY)
    path = tmp_path / "tri.toml"
    path.write_text(SCENE.format(ambient=AMBIENT, ka=KA, kd=KD, ks=KS, n=N, model="phong", light=[0.6, 1.2, 2.4],
                                 intensity=1.0, attenuation="[1.0, 0.1, 0.0]", range="", fog="", raster=""))
    code = main(["render", str(path), "--engine", "raster", "--falloff", "inverse-power", "-o",
                 str(tmp_path / "out.exr"), "--width", "8", "--height", "6"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "lights[0].attenuation" in err and "inverse-power" in err
    assert not (tmp_path / "out.exr").exists()


def test_the_truth_is_keyed_by_its_equation(make):
    from shadecheck.raytrace.renderer import render_settings

    assert "equation" not in render_settings(make())
    key = render_settings(make('diffuse = "kd-over-pi"\nflat = "fragment"'))
    assert key["equation"] == {"diffuse": "kd-over-pi"}  # flat is a mode's convention, not the equation's


def test_the_opengl_engine_refuses_what_glLight_cannot_compute(make):
    from shadecheck.raster.fixed_function import refusal
    from shadecheck.scenes.geometry import build_geometry
    from shadecheck.validation.engines import EngineUnavailable, render_with, unsupported

    # What it cannot compute is its registry record's data: one place, asked before the engine runs.
    for raster, expected in (('diffuse = "kd-over-pi"', "diffuse = kd-over-pi"),
                             ('fresnel = "schlick"', "fresnel = schlick"),
                             ('specular = "none"', "specular = none"),
                             ('falloff = "inverse-power"', "falloff = inverse-power"),
                             ('interpolation = "screen"', "interpolation = screen")):
        scene = make(raster)
        assert expected in unsupported("opengl", scene)
        assert unsupported("raster", scene) is None
    with pytest.raises(EngineUnavailable, match="cannot render .*diffuse = kd-over-pi"):
        render_with("opengl", make('diffuse = "kd-over-pi"'), shading="gouraud")
    assert unsupported("opengl", make()) is None
    scene = make(light_range=3.0)
    assert "lights[0].range" in refusal(scene, build_geometry(scene), "gouraud", 8)
    assert refusal(make(), build_geometry(make()), "gouraud", 8) is None


def test_the_mitsuba_cross_check_forces_the_textbook_diffuse(make):
    from shadecheck.validation.groundtruth.crosscheck import physical_scene

    scene, notes = physical_scene(make('diffuse = "kd-over-pi"\nfalloff = "inverse-power"', light_range=3.0))
    assert scene.raster.diffuse == "kd" and scene.raster.falloff == "polynomial" and scene.lights[0].range is None
    assert any("diffuse = kd-over-pi forced to kd" in n for n in notes)
    assert any("range" in n for n in notes)


# ---- GL against the numpy rasterizer, in every mode, under the new conventions -------------------------

GL_LIGHTS = """
[[lights]]
type = "point"
position = [2.0, 4.0, 3.0]
intensity = 9.0
attenuation = "quadratic"
range = 7.5
[[lights]]
type = "point"
position = [-3.0, 2.0, 2.0]
intensity = 3.0
attenuation = [0.0, 0.8, 0.0]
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
[depth_cue]
mode = "linear"
near = 4.0
far = 14.0
color = [0.3, 0.5, 0.7]
"""

GL_CONVENTIONS = {
    "threejs-phong": PROFILES["threejs-phong"].conventions,
    "threejs-lambert": PROFILES["threejs-lambert"].conventions,
    "threejs-gouraud": PROFILES["threejs-gouraud"].conventions,
    "schlick, phong lobe": {"fresnel": "schlick", "specular_cosine": "n-dot-l", "highlight": "phong"},
    "fog per fragment, vertex clamp": {"depth_cue_at": "fragment", "clamp": "vertex", "flat": "provoking",
                                       "depth_cue_curve": "smoothstep"},
    "screen-space, infinite viewer": {"interpolation": "screen", "viewer": "infinite", "flat": "fragment",
                                      "depth_cue_at": "fragment", "depth_cue_distance": "view-depth",
                                      "fresnel": "schlick-sg", "diffuse": "kd-over-pi", "falloff": "inverse-power"},
}


@pytest.mark.parametrize("conventions", list(GL_CONVENTIONS))
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_gl_agrees_with_the_numpy_rasterizer(scene_from_toml, conventions, shading):
    need_gl()
    from shadecheck.raster import gl, software
    from .test_raster_gl import BASE, compare, layers_of

    scene = scene_from_toml(BASE + GL_LIGHTS).with_overrides(raster=GL_CONVENTIONS[conventions])
    reference = layers_of(software.render(scene, shading))
    reference["depth_cue"] = software.render(scene, shading).image.depth_cue
    m = compare(scene, reference, gl.render(scene, shading), layers=("beauty", "ambient", "diffuse", "specular",
                                                                      "depth_cue"))
    assert m["compared"] > 0.9 * 64 * 48 and m["worst"] < 2e-3, m
