"""The conventions of Babylon.js's StandardMaterial and OpenGL's GL_SEPARATE_SPECULAR_COLOR against closed forms.

The triangle of tests/test_pipeline_conventions.py, lit by one point light; in float64, from the
formulas alone: the highlight not gated by N·L (``specular_gate = "none"``), the exponent floored at 1
and capped at 128, Babylon's linear range falloff max(0, 1 − d/range), and the colour clamped per
fragment with the highlight added unclamped (``clamp = "fragment"``, ``clamp_terms = "ambient-diffuse"``).
The model reference, the numpy rasterizer and GL must match it to 1e-4 of its peak, and each closed
form must differ from the textbook's there (so the test can fail). Per vertex, GL_SEPARATE_SPECULAR_COLOR
(``clamp_terms = "separate-specular"``) is held to the model reference in every engine, the fixed-function
``opengl`` engine included, and to differ from the clamped sum.
"""

from __future__ import annotations

import numpy as np
import pytest

from shadecheck.scenes.errors import SceneError
from shadecheck.scenes.loader import loads_scene
from tests.support import PLY
from tests.unit.test_pipeline_conventions import (AMBIENT, KA, KD, LIGHT_POSITION, SCENE, available, close, geometry,
                                             render, unit)

ENGINES = ("model", "raster", "gl")


@pytest.fixture(params=ENGINES)
def engine(request):
    return available(request.param)


@pytest.fixture
def make(tmp_path):
    (tmp_path / "tri.ply").write_text(PLY)

    def scene(raster="", ks=0.4, n=12.0, attenuation="[0.0, 0.0, 1.0]", light=LIGHT_POSITION, intensity=6.0,
              light_range=None, ambient=AMBIENT):
        return loads_scene(SCENE.format(
            ambient=ambient, ka=KA, kd=KD, ks=ks, n=n, model="blinn-phong", light=[float(x) for x in light],
            intensity=intensity, attenuation=attenuation,
            range="" if light_range is None else f"range = {light_range}", fog="", raster=raster),
            source="tri.toml", base=tmp_path)

    return scene


def closed_form(scene, *, ks=0.4, n=12.0, gated=True, floor=0.0, cap=None, attenuation=(0.0, 0.0, 1.0),
                linear_range=None, intensity=6.0, light=LIGHT_POSITION, ambient=AMBIENT):
    """ambient, diffuse, specular (H, W) of the one-channel Blinn-Phong closed form, and the pixels inside."""
    p, normal, v, l, d, inside, _ = geometry(scene, light=light)
    cos = (normal * l).sum(-1)
    c = np.asarray(attenuation, float)
    att = 1 / (c[0] + c[1] * d + c[2] * d * d)
    if linear_range is not None:
        att = att * np.maximum(0.0, 1 - d / linear_range)
    incident = intensity * att
    exponent = max(n, floor) if cap is None else min(max(n, floor), cap)
    lobe = np.clip((normal * unit(l + v)).sum(-1), 0, 1) ** exponent
    specular = ks * lobe * incident
    if gated:
        specular = np.where(cos > 0, specular, 0.0)
    return np.full(cos.shape, ambient * KA), KD * incident * np.maximum(cos, 0), specular, inside, cos


# Behind the triangle, off to the side: N·L < 0 at every pixel centre, N·H > 0.3 at 80 % of them.
BEHIND_LIGHT = np.array([2.37, -1.64, -2.8])


def test_the_ungated_highlight(engine, make):
    light = BEHIND_LIGHT
    scene = make('specular_gate = "none"', light=light, n=2.0)
    _, _, specular, inside, cos = closed_form(scene, gated=False, light=light, n=2.0)
    assert (inside & (cos < 0) & (specular > 1e-3)).sum() > 20  # the light is behind, the highlight is not zero
    close(render(engine, scene).specular[..., 0], specular, inside, f"{engine} ungated highlight")
    gated = render(engine, make(light=light, n=2.0)).specular[..., 0]
    assert np.abs(gated[inside]).max() == 0.0  # the textbook gate: nothing


@pytest.mark.parametrize("raster, n, floor, cap", [('exponent_floor = "1"', 0.25, 1.0, None),
                                                   ('exponent_cap = "128"', 400.0, 0.0, 128.0)])
def test_the_exponent_bounds(engine, make, raster, n, floor, cap):
    scene = make(raster, n=n)
    _, _, specular, inside, _ = closed_form(scene, n=n, floor=floor, cap=cap)
    close(render(engine, scene).specular[..., 0], specular, inside, f"{engine} {raster}")
    plain = closed_form(scene, n=n)[2]
    assert np.abs(plain - specular)[inside].max() > 1e-2 * np.abs(specular)[inside].max()  # it differs


def test_the_linear_range_falloff(engine, make):
    scene = make('falloff = "linear-range"', attenuation="[1.0, 0.0, 0.0]", light_range=4.5, intensity=1.5)
    _, diffuse, specular, inside, _ = closed_form(scene, attenuation=(1.0, 0.0, 0.0), linear_range=4.5,
                                                  intensity=1.5)
    d = geometry(scene)[4]
    assert np.ptp(d[inside]) > 0.5  # the falloff varies over the triangle
    image = render(engine, scene)
    close(image.diffuse[..., 0], diffuse, inside, f"{engine} linear range")
    close(image.specular[..., 0], specular, inside, f"{engine} linear range (highlight)")
    windowed = closed_form(scene, attenuation=(1.0, 0.0, 0.0), intensity=1.5)[1] * np.clip(1 - (d / 4.5) ** 4, 0, 1) ** 2
    assert np.abs(windowed - diffuse)[inside].max() > 0.05 * diffuse[inside].max()  # not three.js's window


def test_the_linear_range_falloff_takes_no_other_attenuation(make):
    with pytest.raises(SceneError, match=r"lights\[0\]\.attenuation.*linear-range"):
        make('falloff = "linear-range"', light_range=4.5)


def test_diffuse_and_ambient_clamped_per_fragment_with_the_highlight_unclamped(engine, make):
    scene = make('clamp = "fragment"\nclamp_terms = "ambient-diffuse"', intensity=40.0, ks=0.9, ambient=0.6)
    ambient, diffuse, specular, inside, _ = closed_form(scene, intensity=40.0, ks=0.9, ambient=0.6)
    assert (inside & (ambient + diffuse > 1) & (specular > 0.2)).any()  # both parts overflow somewhere
    want = np.clip(ambient + diffuse, 0, 1) + specular
    image = render(engine, scene)
    close(image.beauty[..., 0], want, inside, f"{engine} clamp(ambient + diffuse) + specular per fragment")
    close(image.diffuse[..., 0], diffuse, inside, f"{engine} the layers stay unclamped")
    summed = np.clip(ambient + diffuse + specular, 0, 1)
    assert np.abs(summed - want)[inside].max() > 0.1  # clamping the sum would show


def test_separate_specular_per_vertex(make, mode="gouraud"):
    scene = make('clamp = "vertex"\nclamp_terms = "separate-specular"\nflat = "provoking"\nexponent_cap = "128"',
                 intensity=40.0, ks=0.9, ambient=0.6)
    inside = closed_form(scene)[3]
    model = render("model", scene, mode).beauty
    engines = ["raster"] + [e for e in ("gl", "opengl") if _runs(e)]
    for e in engines:
        close(render(e, scene, mode).beauty[..., 0], model[..., 0], inside, f"{e} {mode} separate specular")
    summed = render("model", make('clamp = "vertex"\nflat = "provoking"', intensity=40.0, ks=0.9, ambient=0.6),
                    mode).beauty
    assert np.abs(summed - model)[inside].max() > 0.1  # GL_SINGLE_COLOR's clamp(sum) differs


def _runs(engine: str) -> bool:
    from shadecheck.raster import gl_context
    from tests.conftest import skip_optional

    if engine == "opengl":
        try:
            from shadecheck.raster import fixed_function

            ok, detail = fixed_function.probe()
        except Exception as exc:  # PyOpenGL missing: the engine is optional
            ok, detail = False, str(exc)
        if not ok:
            skip_optional(f"no fixed-function OpenGL context: {detail}")
        return ok
    ok, _ = gl_context.probe()
    return ok


@pytest.mark.parametrize("mode", ["gouraud", "flat"])
def test_the_fragment_clamp_after_interpolation(make, mode):
    # Babylon's clamp in a mode with vertex (or triangle) colours: the interpolated colour clamped at each pixel.
    scene = make('clamp = "fragment"\nclamp_terms = "ambient-diffuse"', intensity=40.0, ks=0.9, ambient=0.6)
    inside = closed_form(scene)[3]
    model = render("model", scene, mode)
    want = np.clip(model.ambient + model.diffuse, 0, 1) + model.specular
    close(model.beauty[..., 0], want[..., 0], inside, f"model {mode}: clamp(ambient + diffuse) + specular")
    assert np.abs(np.clip(model.ambient + model.diffuse + model.specular, 0, 1) - want)[inside].max() > 0.03
    for e in ["raster"] + (["gl"] if _runs("gl") else []):
        close(render(e, scene, mode).beauty[..., 0], model.beauty[..., 0], inside, f"{e} {mode} fragment clamp")
