"""GLSL conformance per function: each GLSL function that mirrors numpy, run on the GL driver over
hard inputs, stays within its ulp bound of the numpy function (the table: tests/glsl_conformance.py).
"""

from __future__ import annotations

import re

import pytest

from shadecheck.raster.gl import load_shader_sources
from tests.support import need_gl
from tests.glsl_conformance import MIRRORS, NOT_MIRRORED, measure
from tests.glsl_harness import LIGHTING, functions


@pytest.fixture(scope="module")
def gl():
    need_gl()


@pytest.mark.parametrize("mirror", MIRRORS, ids=lambda m: m.glsl)
def test_the_glsl_function_matches_numpy_within_its_ulp_bound(gl, mirror):
    worst, failures = measure(mirror)
    assert not failures, f"{len(failures)} rows outside {mirror.why!r}:\n" + "\n".join(failures[:10])


def coverage_problems(sources: dict[str, str]) -> list[str]:
    """What the table lacks for these shader sources: one line per problem (none: complete)."""
    defined = {name for text in sources.values() for name in functions(text)}
    covered, reasons = {m.glsl for m in MIRRORS}, set(NOT_MIRRORED)
    header = sources[LIGHTING].split("// ---- scene-wide inputs")[0]
    mirrored = set(re.findall(r"^//   (\w+)\s+shading/\w+\.py", header, re.MULTILINE))
    problems = [] if mirrored else ["the header table of phong_lighting.glsl was not found"]
    problems += [f"{n}: mirrored in the header but no conformance row" for n in sorted(mirrored - covered - reasons)]
    problems += [f"{n}: neither a conformance row nor a reason in NOT_MIRRORED"
                 for n in sorted(defined - covered - reasons - mirrored)]
    problems += [f"{n}: a row for a function the shaders no longer define" for n in sorted(covered - defined)]
    problems += [f"{n}: a reason for a function the shaders no longer define" for n in sorted(reasons - defined)]
    problems += [f"{n}: both a row and a reason" for n in sorted(covered & reasons)]
    return problems


def test_every_glsl_function_has_a_conformance_row_or_a_reason():
    """Runs without GL: a new GLSL function (say, a Fresnel term mirroring shading/illumination.py)
    fails here until MIRRORS has its row, or NOT_MIRRORED says why it mirrors nothing."""
    problems = coverage_problems(load_shader_sources())
    assert not problems, "\n".join(problems)


def test_a_new_mirrored_function_without_a_row_fails_the_completeness_check():
    sources = load_shader_sources()
    text = sources[LIGHTING].replace("//   hash_u32 ", "//   fresnel_schlick     shading/illumination.py  fresnel_schlick\n//   hash_u32 ", 1)
    text += "\nfloat fresnel_schlick(float f0, float c)\n{\n    return f0 + (1.0 - f0) * pow(1.0 - c, 5.0);\n}\n"
    text += "\nfloat unlisted_helper(float x)\n{\n    return x;\n}\n"
    problems = coverage_problems({**sources, LIGHTING: text})
    assert problems == ["fresnel_schlick: mirrored in the header but no conformance row",
                        "unlisted_helper: neither a conformance row nor a reason in NOT_MIRRORED"], problems


PLANTED = [
    # the drift this test was written for: the clamp of attenuation_factor's denominator removed
    ("attenuation_factor", "return 1.0 / max(denom, 1.17549435e-38);", "return 1.0 / denom;"),
    ("hash_u32", "x = x * 0x7FEB352Du;", "x = x * 0x7FEB352Cu;"),
    ("lattice_2d", "(double(k) + 0.5LF)", "(double(k) + 0.5000001LF)"),
    ("reflection_cosine", "2.0 * cos_theta * normal", "2.0001 * cos_theta * normal"),
    ("depth_cue_factor", "f = (float(far) - distance) / float(far - near);",
     "f = (float(far) - distance) / float(far - near + 1e-5);"),
    # the drift the new rows found: near and far rounded to float32 before their difference
    ("depth_cue_factor", "f = (float(far) - distance) / float(far - near);",
     "f = (float(far) - distance) / (float(far) - float(near));"),
    ("smoothstep_curve", "/ float(edge1 - edge0)", "/ (float(edge1) - float(edge0))"),
    ("fresnel_reflectance", "exp2((-5.55473 * cos_vh - 6.98316) * cos_vh)", "exp((-5.55473 * cos_vh - 6.98316) * cos_vh)"),
    ("specular_normalization", "(shininess * 0.5 + 1.0)", "(shininess * 0.5 + 2.0)"),
    ("range_window", "float w = clamp(1.0 - x2 * x2, 0.0, 1.0);", "float w = clamp(1.0 - x2 * x, 0.0, 1.0);"),
    ("inverse_power_factor", "max(power, 0.01)", "max(power, 0.001)"),
    ("view_depth", "d.z * f.z", "d.z * f.y"),
    ("unit_vector", "d = length(v);", "d = length(v) * 1.000001;"),
]


@pytest.mark.parametrize("name, right, wrong", PLANTED, ids=[p[0] for p in PLANTED])
def test_a_planted_drift_fails_naming_the_function(gl, name, right, wrong):
    sources = load_shader_sources()
    assert sources[LIGHTING].count(right) == 1, f"the planted line is no longer in {LIGHTING}: {right}"
    planted = {**sources, LIGHTING: sources[LIGHTING].replace(right, wrong)}
    rows = [m for m in MIRRORS if m.glsl == name]
    failures = [f for m in rows for f in measure(m, planted)[1]]
    assert failures, f"a wrong {name} passed its conformance rows"
    assert all(f.startswith(f"{name} ") for f in failures), failures[:3]


TINY_C2 = """
[camera]
position = [0.0, 1.0, 3.0]
look_at = [0.0, 0.0, 0.0]
fov = 40.0
width = 16
height = 12
[materials.m]
kd = 0.5
[[objects]]
shape = "plane"
size = [4.0, 4.0]
material = "m"
[[lights]]
type = "point"
position = [0.0, 0.5, 0.0]
intensity = 1.0
attenuation = [0.0, 0.0, 1e-40]
shadows = false
"""


def test_a_light_with_c2_1e_40_renders_finite_and_as_numpy(gl, scene_from_toml):
    """The drift the table found, end to end: c2·d² is subnormal or 0 (flushed), 1/denominator
    overflows; numpy stops at the smallest normal float, and so must GL (it gave inf)."""
    import numpy as np

    from shadecheck.validation.engines import render_with

    scene = scene_from_toml(TINY_C2)
    gl_image = render_with("gl", scene, shading="phong").image.beauty
    numpy_image = render_with("raster", scene, shading="phong").image.beauty
    assert np.isfinite(gl_image).all() and np.isfinite(numpy_image).all()
    assert gl_image.max() > 1e30  # the clamp's 8.5e37 times kd·N·L: finite, and as numpy gives it
    np.testing.assert_allclose(gl_image, numpy_image, rtol=2e-3)


CLOSE_FOG = """
[camera]
position = [0.0, 1.00000011920928955078125, 0.0]
up = [0.0, 0.0, -1.0]
look_at = [0.0, 0.0, 0.0]
fov = 40.0
width = 16
height = 12
[raster]
depth_cue_distance = "view-depth"
[materials.m]
kd = 0.5
[[objects]]
shape = "plane"
size = [4.0, 4.0]
material = "m"
[[lights]]
type = "point"
position = [0.0, 2.0, 0.5]
intensity = 1.0
[depth_cue]
mode = "linear"
near = 1.0
far = 1.000000178813934326171875
color = [0.6, 0.65, 0.7]
"""


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_a_fog_whose_near_and_far_are_a_float32_apart_renders_as_numpy(gl, scene_from_toml, shading):
    """The drift the depth-cue rows found, end to end: far − near = 1.5 ulp of 1 (the loader takes it:
    far > near) is 2 ulps once near and far are float32 uniforms; the plane's view depth 1 + 2^−23 then
    weighs (far − d)/(far − near) = 1/2 in GL instead of numpy's 2/3 (0.07 of the beauty)."""
    import numpy as np

    from shadecheck.validation.engines import render_with

    scene = scene_from_toml(CLOSE_FOG)
    gl_image = render_with("gl", scene, shading=shading).image
    numpy_image = render_with("raster", scene, shading=shading).image
    np.testing.assert_allclose(gl_image.depth_cue, numpy_image.depth_cue, rtol=0, atol=1e-6)
    np.testing.assert_allclose(gl_image.depth_cue[6, 8], [0.2, 0.65 / 3, 0.7 / 3], rtol=1e-6)  # (1 − 2/3)·colour
    np.testing.assert_allclose(gl_image.beauty, numpy_image.beauty, rtol=0, atol=1e-6)
