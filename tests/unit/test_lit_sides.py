"""``lit_sides``: two-sided lighting (``both``, the normal turned toward the viewer) or one-sided (``front``:
the normal as given, back faces too — OpenGL's GL_LIGHT_MODEL_TWO_SIDE = GL_FALSE).

Closed form: a plane (normal +y) seen from below, so every pixel shows its back face, lit by a directional
light shining down onto its front (L = +y), ks = 0. One-sided, the given normal faces the light: every
covered pixel centre is ka·Ia + kd·I. Two-sided, the normal is turned toward the viewer (−y), away from the
light: ka·Ia alone. The same in every mode (a constant normal, a directional light).
"""

from __future__ import annotations

import numpy as np
import pytest

from shadecheck.raytrace.renderer import render as trace
from shadecheck.scenes.conventions import CONVENTIONS
from tests.support import need_fixed_function, need_gl

KA, IA, KD, I = 0.5, 0.2, 0.8, 0.6
LIT, UNLIT = KA * IA + KD * I, KA * IA

SCENE = """
name = "underside"
[camera]
position = [0.0, -3.0, 2.0]
look_at = [0.0, 0.0, 0.0]
fov = 40.0
width = 32
height = 24
[ambient]
intensity = {IA}
[materials.m]
ka = {KA}
kd = {KD}
ks = 0.0
[[objects]]
shape = "plane"
size = [40.0, 40.0]
material = "m"
[[lights]]
type = "directional"
direction = [0.0, -1.0, 0.0]
intensity = {I}
[raster]
{raster}
"""

# (mode, flat rule): every way a mode picks the normal it lights
MODES = [("phong", "centroid"), ("gouraud", "centroid"), ("flat", "centroid"), ("flat", "fragment"),
         ("flat", "provoking")]


def underside(scene_from_toml, sides: str | None, flat: str = "centroid"):
    raster = f'flat = "{flat}"' + (f'\nlit_sides = "{sides}"' if sides else "")
    return scene_from_toml(SCENE.format(IA=IA, KA=KA, KD=KD, I=I, raster=raster))


def check(image, expected: float, what: str) -> None:
    covered = image.alpha == 1.0
    assert covered.mean() > 0.5, what  # the plane fills most of the view
    np.testing.assert_allclose(image.beauty[covered], expected, rtol=1e-5, err_msg=what)


def test_the_row():
    c = CONVENTIONS["lit_sides"]
    assert c.default == "both" and c.choices == ("both", "front") and c.stage == "evaluation"
    assert "GL_LIGHT_MODEL_TWO_SIDE" in c.help


@pytest.mark.parametrize("mode,flat", MODES)
def test_the_model_reference_lights_the_given_side(scene_from_toml, mode, flat):
    check(trace(underside(scene_from_toml, "front", flat), shading=mode, threads=1).image, LIT,
          f"model {mode} front")
    check(trace(underside(scene_from_toml, "both", flat), shading=mode, threads=1).image, UNLIT,
          f"model {mode} both")


@pytest.mark.parametrize("mode,flat", MODES)
def test_the_numpy_rasterizer_lights_the_given_side(scene_from_toml, mode, flat):
    import shadecheck

    for sides, want in (("front", LIT), ("both", UNLIT)):
        image = shadecheck.render(underside(scene_from_toml, sides, flat), engine="raster", shading=mode).image
        check(image, want, f"raster {mode} {sides}")


@pytest.mark.parametrize("mode,flat", MODES)
def test_the_gl_engine_lights_the_given_side(scene_from_toml, mode, flat):
    import shadecheck

    need_gl()
    for sides, want in (("front", LIT), ("both", UNLIT)):
        image = shadecheck.render(underside(scene_from_toml, sides, flat), engine="gl", shading=mode).image
        check(image, want, f"gl {mode} {sides}")


@pytest.mark.parametrize("mode", ["flat", "gouraud"])
def test_the_fixed_function_engine_sets_two_side(scene_from_toml, mode):
    import shadecheck

    need_fixed_function()
    for sides, want in (("front", LIT), ("both", UNLIT)):  # GL_LIGHT_MODEL_TWO_SIDE = GL_FALSE / GL_TRUE
        image = shadecheck.render(underside(scene_from_toml, sides, "provoking"), engine="opengl",
                                  shading=mode).image
        check(image, want, f"opengl {mode} {sides}")


@pytest.mark.parametrize("engine", ["model", "raster"])
def test_front_faces_are_bit_identical(scene_from_toml, engine):
    """Where only front faces show (the built-in spheres), one-sided lighting changes no bit; and the
    default is ``both``, also bit for bit."""
    import shadecheck

    base = shadecheck.load_scene("spheres", width=48, height=36)
    images = {}
    for sides in (None, "both", "front"):
        scene = base if sides is None else shadecheck.load_scene("spheres", width=48, height=36,
                                                                    raster={"lit_sides": sides})
        images[sides] = (trace(scene, shading="phong", threads=1) if engine == "model"
                         else shadecheck.render(scene, engine="raster", shading="phong")).image.beauty
    assert np.array_equal(images[None], images["both"])
    assert np.array_equal(images["both"], images["front"])
