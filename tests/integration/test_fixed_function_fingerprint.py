"""Issue 24's done-when for GL_SEPARATE_SPECULAR_COLOR, end to end through the CLI on the fixed-function engine.

A fixed-function image drawn with GL_SEPARATE_SPECULAR_COLOR fails under ``opengl-fixed-function``;
``--identify`` finds a passing fingerprint that names the separate-specular rule; ``--save-profile`` writes it;
the file passes the pipeline's other mode (flat) and another scene, and fails a planted mistake. On a scene
whose vertex colours never exceed 1 in the parts (highlights), ``clamp = none`` ties with the rule exactly:
identification must say so and prefer the documented pipeline, never fingerprint it as "no clamp".
"""

from __future__ import annotations

import contextlib
import io
import tomllib

import pytest

from tests.support import SCENES, need_fixed_function
from shadecheck.validation.cli.main import main

pytestmark = pytest.mark.slow

SCENE = SCENES / "separate_specular.toml"  # vertex colours over 1 in ambient + diffuse, and only in the sum
SIZE = ("--width", 96, "--height", 72)
SMALL = ("--width", 64, "--height", 48)
PIPELINE = "opengl-fixed-function-separate-specular"  # what the "game engine" draws
STATED = "opengl-fixed-function"  # what its user states


def run(*args) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def render(scene, mode: str, path, size=SIZE):
    code, _, err = run("render", scene, "--engine", "opengl", "--shading", mode, "--profile", PIPELINE, *size,
                       "-o", path)
    assert code == 0, err
    return path


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    need_fixed_function()
    return tmp_path_factory.mktemp("separate_specular")


@pytest.fixture(scope="module")
def saved(folder):
    """The gouraud image judged as stated, identified and saved: (exit status, stdout, stderr, the file)."""
    image = render(SCENE, "gouraud", folder / "gouraud.png")
    code, out, err = run("compare", image, SCENE, *SIZE, "--shading", "gouraud", "--profile", STATED,
                         "--store", folder / "store", "--identify", "--save-profile", folder / "mine.toml")
    return code, out, err, folder / "mine.toml"


def test_the_separate_specular_image_fails_as_stated_and_its_fingerprint_names_the_rule(saved):
    code, out, err, path = saved
    assert code == 1 and out.startswith("FAIL"), out
    best = out.splitlines()[1]
    assert "passes" in best and ("separate-specular" in best), best
    assert "undetermined:" not in out  # this scene tells the rule from clamp none / fragment / the sum
    doc = tomllib.loads(path.read_text())
    assert doc["profile"]["base"] == STATED and doc["conventions"] == {"clamp_terms": "separate-specular"}
    (evidence,) = doc["evidence"]
    assert evidence["shading"] == "gouraud" and evidence["max_error"] <= 1e-4


def test_the_saved_file_passes_the_other_mode_and_another_scene(saved, folder):
    path = saved[3]
    flat = render(SCENE, "flat", folder / "flat.png")
    code, out, _ = run("compare", flat, SCENE, *SIZE, "--shading", "flat", "--store", folder / "store",
                       "--profile", path)
    assert code == 0 and out.startswith("PASS"), out
    # (In flat mode an 8-bit image cannot show the rule: a triangle's one colour is clamp(a + s) or
    # clamp(a) + clamp(s), equal below 1 and both at least 1 otherwise, where the file clamps them to 1.)
    other = render("highlights", "gouraud", folder / "highlights.png", SMALL)
    code, out, _ = run("compare", other, "highlights", *SMALL, "--shading", "gouraud", "--store", folder / "store",
                       "--profile", path)
    assert code == 0 and out.startswith("PASS"), out


def test_the_saved_file_fails_a_planted_mistake(saved, folder):
    path = saved[3]
    text = SCENE.read_text()
    assert "intensity = 1.35" in text
    planted = folder / "planted.toml"  # the engine set up with a wrong light intensity
    planted.write_text(text.replace("intensity = 1.35", "intensity = 1.2"))
    image = render(planted, "gouraud", folder / "planted.png")
    code, out, _ = run("compare", image, SCENE, *SIZE, "--shading", "gouraud", "--store", folder / "store",
                       "--profile", path, "--no-identify")
    assert code == 1 and out.startswith("FAIL"), out


def test_where_the_images_cannot_tell_the_rule_from_no_clamp_the_profile_is_advised_and_the_tie_said(folder):
    # highlights: no vertex's ambient + diffuse or highlight exceeds 1 alone, so clamp = none, clamp = fragment
    # and clamp_terms = separate-specular all match exactly; the old search saved "clamp = none".
    image = render("highlights", "gouraud", folder / "tie.png", SMALL)
    code, out, err = run("compare", image, "highlights", *SMALL, "--shading", "gouraud", "--profile", STATED,
                         "--store", folder / "store", "--identify", "--save-profile", folder / "tie.toml")
    assert code == 1, out
    best = out.splitlines()[1]
    # The rule the documented pipeline computes, first, and named with that pipeline.
    assert best.startswith("  clamp_terms = separate-specular: ") and "passes" in best, best
    assert f"that is the {PIPELINE} profile" in best
    (line,) = [x for x in out.splitlines() if x.startswith("  undetermined: ")]
    assert "clamp_terms = separate-specular; clamp = none; clamp = fragment" in line, line
    assert "a profile computes it" in line
    assert "judge it with: " in out and "--clamp none" not in out.split("judge it with: ")[1]
    doc = tomllib.loads((folder / "tie.toml").read_text())
    assert doc["conventions"] == {"clamp_terms": "separate-specular"} and doc["profile"]["base"] == STATED
    assert "clamp = none" in doc["profile"]["description"]  # the alternative recorded, not silently dropped
    assert "do not tell clamp_terms = separate-specular from clamp = none" in err, err
    # The default (auto) search stops at its first exact match, clamp = none, but still judges the profiles:
    # the advice is the documented pipeline's rule there too.
    code, out, _ = run("compare", image, "highlights", *SMALL, "--shading", "gouraud", "--profile", STATED,
                       "--store", folder / "store")
    assert code == 1 and "undetermined: " in out, out
    advice = out.split("judge it with: ")[1]
    assert "--clamp-terms separate-specular" in advice and "--clamp none" not in advice, advice
