"""compare(): the verdict under two-stage tolerances, per-term errors, attribution, like for like."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from shadecheck.scenes.errors import SceneError
from shadecheck.validation.comparison.compare import ComparisonError, compare
from shadecheck.validation.engines import render_with
from shadecheck.validation.comparison.tolerances import DEFAULTS, Tolerances, tolerances_for

BALL = """
name = "ball"
[camera]
position = [0, 1.2, 4]
look_at = [0, 0.4, 0]
width = 64
height = 48
[ambient]
intensity = 0.1
[materials.m]
ka = 0.2
kd = 0.7
ks = 0.4
n = 24
[[objects]]
shape = "plane"
size = [6, 6]
material = "m"
[[objects]]
shape = "sphere"
radius = 0.5
subdivisions = 3
translate = [0, 0.5, 0]
material = "m"
[[lights]]
type = "point"
position = [2, 4, 2]
intensity = 1.0
"""


@pytest.fixture
def ball(scene_from_toml):
    scene = scene_from_toml(BALL, "ball.toml")
    local = render_with("raytrace", scene, local_only=True)
    full = render_with("raytrace", scene)
    return scene, local, full


def rebuilt(result, **scale):
    """A copy of a render with some layers scaled and the beauty rebuilt from the layers."""
    out = copy.deepcopy(result)
    img = out.image
    for name, factor in scale.items():
        setattr(img, name, (img.layer(name) * np.float32(factor)).astype(np.float32))
    img.beauty = img.ambient + img.diffuse + img.specular
    return out


def test_identical_images_pass_with_zero_error(ball):
    scene, local, full = ball
    r = compare(local, local, scene=scene, shading="phong", shadow_reference=full)
    assert r.passed and r.failures == []
    assert r.beauty.rmse == 0 and r.beauty.max_error == 0 and r.beauty.flip_mean == 0
    assert set(r.terms) == {"ambient", "diffuse", "specular"}
    assert not r.attribution.significant
    data = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    assert data["beauty"]["psnr"] is None  # inf in JSON is null
    assert data["passed"] is True and data["width"] == 64 and data["height"] == 48


def test_a_wrong_diffuse_term_fails_and_is_attributed_to_interior_diffuse(ball):
    scene, local, full = ball
    r = compare(rebuilt(local, diffuse=0.8), local, scene=scene, shading="phong", shadow_reference=full)
    assert not r.passed
    assert any("have error > fail 0.005" in f for f in r.failures)
    assert r.terms["diffuse"].rmse > 0 and r.terms["specular"].rmse == 0 and r.terms["ambient"].rmse == 0
    a = r.attribution
    assert a.dominant == "interior" and a.term == "diffuse" and a.significant
    # Judged against what the mode should compute, an interior error is a bug, said as one.
    assert a.cause.startswith("the phong shading differs inside triangles (diffuse term)")
    assert a.regions["interior"].failing_share > 0.5
    assert a.regions["background"].error_share == 0
    assert a.worst["region"] in ("interior", "shadowed", "edge") and a.worst["term"] == "diffuse"
    assert "mostly interior" in r.summary() and "worst pixel" in r.message()


def test_two_stage_tolerances_failpercent_then_hardfail(ball):
    scene, local, _ = ball
    test = copy.deepcopy(local)
    test.image.beauty[:3, :10] += np.float32(0.05)   # 30 of 3072 pixels = 0.98 %
    loose = Tolerances(fail=0.01, failpercent=1.0, hardfail=1.0)
    assert compare(test, local, tolerances=loose, with_flip=False).passed
    tight = Tolerances(fail=0.01, failpercent=0.9, hardfail=1.0)
    r = compare(test, local, tolerances=tight, with_flip=False)
    assert not r.passed and r.failures == ["0.977 % of pixels (30) have error > fail 0.01; at most 0.9 % allowed"]
    test.image.beauty[1, 5] += np.float32(1.5)      # one of them far off
    r = compare(test, local, tolerances=loose, with_flip=False)
    assert r.failures == ["max error 1.55 > hardfail 1"]  # 0.05 + 1.5, absolute below 1


def test_negative_values_fail_even_within_loose_tolerances(ball):
    scene, local, _ = ball
    test = copy.deepcopy(local)
    test.image.diffuse[10:12, 30:32] = np.float32(-1e-3)   # tiny, but no term can be negative
    test.image.beauty = test.image.ambient + test.image.diffuse + test.image.specular
    loose = Tolerances(fail=0.5, failpercent=50.0, hardfail=1.0)
    r = compare(test, local, tolerances=loose, with_flip=False)
    assert r.failures == ["4 pixels have negative diffuse values (no term of the Phong model can be negative)"]
    assert r.attribution.negative_pixels == {"diffuse": 4}
    assert "missing max(0, N·L)" in r.attribution.cause
    allowed = Tolerances(fail=0.5, failpercent=50.0, hardfail=1.0, nonnegative=False)
    assert compare(test, local, tolerances=allowed, with_flip=False).passed


def test_moved_silhouettes_are_attributed_to_edges(scene_from_toml):
    # Ambient only: every surface has one constant colour, so moving the sphere by a third of
    # a pixel changes nothing but the pixels its outline crosses.
    text = BALL.replace("kd = 0.7", "kd = 0.0").replace("ks = 0.4", "ks = 0.0").replace(
        "[materials.m]", "[materials.s]\nka = 0.9\n[materials.m]").replace(
        'translate = [0, 0.5, 0]\nmaterial = "m"', 'translate = [0, 0.5, 0]\nmaterial = "s"')
    scene = scene_from_toml(text, "ball.toml")
    moved = scene_from_toml(text.replace("translate = [0, 0.5, 0]", "translate = [0.02, 0.5, 0]"), "ball.toml")
    ref = render_with("raytrace", scene, local_only=True)
    test = render_with("raytrace", moved, local_only=True)
    r = compare(test, ref, scene=scene, shading="phong", with_flip=False)
    assert not r.passed and r.beauty.pixels_over_fail > 5
    assert r.attribution.dominant == "edge" and r.attribution.regions["edge"].failing_share == 1.0
    assert r.attribution.cause.startswith("visibility at silhouette edges")
    assert r.attribution.term == "ambient"


def test_missing_shadows_are_a_separate_line_not_part_of_the_verdict(ball):
    scene, local, full = ball
    r = compare(local, local, scene=scene, shading="phong", shadow_reference=full)
    assert r.passed and not r.reference_has_shadows
    e = r.shadow_effect
    shadowed = r.attribution.regions["shadowed"].pixels
    assert e.shadowed_pixels > 20 and shadowed > 0 and shadowed <= e.shadowed_pixels
    assert e.rmse > 0.01 and e.pixels_over_fail > 0
    assert "not part of the verdict" in e.describe()


def test_judging_a_rasterizer_against_the_shadowed_reference_names_the_shadows(ball):
    scene, local, full = ball
    # not like for like: the local render against the reference with shadow rays
    r = compare(local, full, scene=scene, shading="phong", local_reference=local, role="approximation")
    assert not r.passed and r.reference_has_shadows
    assert r.attribution.dominant == "shadowed"
    assert r.attribution.cause.startswith("shadows the rasterizer does not simulate")
    # What the missing shadows cost: the full reference against the local one.
    # (the shadowed region leaves out silhouette pixels, which are edges first)
    assert r.shadow_effect is not None and r.shadow_effect.shadowed_pixels >= r.attribution.regions["shadowed"].pixels > 0


def test_inputs_exr_paths_and_bare_arrays(ball, tmp_path):
    scene, local, _ = ball
    path = tmp_path / "local.exr"
    local.save(path)
    r = compare(str(path), local, with_flip=False)
    assert r.passed and r.beauty.max_error == 0 and set(r.terms) == {"ambient", "diffuse", "specular"}
    bare = compare(local.image.beauty + np.float32(0.2), local.image.beauty, with_flip=False)
    assert bare.terms == {} and not bare.passed and bare.beauty.max_error == pytest.approx(0.2, rel=1e-5)
    with pytest.raises(ComparisonError, match="64×48 pixels but the reference is 32×48"):
        compare(local.image.beauty, local.image.beauty[:, :32])
    with pytest.raises(ComparisonError, match="missing.exr: no such image file"):
        compare(tmp_path / "missing.exr", local)
    with pytest.raises(ComparisonError, match="expected a RenderResult"):
        compare(np.zeros((4, 4)), local)


def test_tolerance_precedence_defaults_scene_mode_table_overrides(scene_from_toml):
    text = BALL + "\n[validation]\nfail = 0.02\n[validation.gouraud]\nfailpercent = 12.5\n"
    scene = scene_from_toml(text, "ball.toml")
    phong = tolerances_for(scene, "phong")
    assert (phong.fail, phong.failpercent, phong.hardfail) == (0.02, DEFAULTS["phong"].failpercent, 1.0)
    assert phong.origin["fail"] == "scene [validation]" and phong.origin["failpercent"] == "default phong"
    g = tolerances_for(scene, "gouraud", overrides={"hardfail": 0.9})
    assert (g.fail, g.failpercent, g.hardfail) == (0.02, 12.5, 0.9)
    assert g.origin == {"fail": "scene [validation]", "failpercent": "scene [validation.gouraud]",
                        "hardfail": "argument", "flip": "default gouraud", "nonnegative": "default gouraud"}
    assert tolerances_for(None, None) == DEFAULTS["phong"]


@pytest.mark.parametrize("table, field, message", [
    ("[validation]\nfial = 0.1", "validation.fial", "unknown tolerance"),
    ("[validation.gouraud]\nfailpercent = 120", "validation.gouraud.failpercent", "in [0, 100]"),
    ("[validation.phong]\nfail = -1", "validation.phong.fail", "expected a number"),
    ("[validation]\nfail = nan", "validation.fail", "expected a number"),
    ("[validation.flat]\nhardfail = 0.001", "validation.flat.hardfail", "hardfail ≥ fail"),
    ("[validation.blinn]\nfail = 0.1", "validation.blinn", "unknown shading mode"),
    ("[validation]\nnonnegative = 1", "validation.nonnegative", "true or false"),
])
def test_bad_validation_values_name_the_field(scene_from_toml, table, field, message):
    scene = scene_from_toml(BALL + "\n" + table + "\n", "ball.toml")
    with pytest.raises(SceneError) as info:
        tolerances_for(scene, "flat")
    assert info.value.field == field and message in info.value.message
