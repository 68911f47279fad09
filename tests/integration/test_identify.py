"""Images explained: a failing image is matched against the other model references that could have made it."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import shadecheck
from shadecheck.scenes.conventions import CONVENTIONS, PROFILES
from shadecheck.scenes.conventions import SHADING_MODES
from shadecheck.validation.suite.identify import EXACT, MAX_CANDIDATES, candidates, search_bound
from tests.support import cli

pytest_plugins = ["pytester"]

MATCH_KEYS = {"shading", "profile", "conventions", "encoding", "max_error", "passed"}


def small(name="lowpoly", **raster):
    scene = shadecheck.load_scene(name, width=96, height=72)
    return scene.with_overrides(raster=raster) if raster else scene


def passing(matches):
    return [m for m in matches if m["passed"]]


def test_a_per_fragment_gouraud_image_is_identified_as_phong(tmp_path):
    scene = small()
    phong = shadecheck.render(scene, engine="raster", shading="phong")
    c = shadecheck.compare(phong, scene, shading="gouraud", store=tmp_path)
    assert not c.passed
    best = c.matches[0]
    assert set(best) >= MATCH_KEYS
    assert (best["shading"], best["profile"], best["conventions"], best["encoding"]) == ("phong", None, {}, None)
    assert best["passed"] and best["max_error"] <= EXACT
    assert "matches phong" in c.summary() and "lights per fragment" in c.summary() and "gouraud mode" in c.summary()
    assert c.identification["stopped_at_exact_match"] and c.identification["judged"] <= c.identification["bound"]


def test_the_model_reference_of_phong_judged_as_gouraud_is_identified_too(tmp_path):
    # An image nobody rendered with a rasterizer: the phong model reference itself, as a bare array.
    scene = small("spheres")
    image = shadecheck.render(scene, shading="phong", local_only=True).image.beauty
    c = shadecheck.compare(image, scene, shading="gouraud", store=tmp_path)
    assert not c.passed and passing(c.matches)[0]["shading"] == "phong"


def test_a_flat_provoking_image_judged_under_centroid_is_identified_with_its_convention(tmp_path):
    scene = small()
    provoking = shadecheck.render(scene.with_overrides(raster={"flat": "provoking"}), engine="raster", shading="flat")
    # The bare image states no conventions, so it is judged under the scene's (centroid).
    c = shadecheck.compare(provoking.image, scene, shading="flat", store=tmp_path)
    assert not c.passed
    best = passing(c.matches)[0]
    assert best["shading"] == "flat" and best["conventions"] == {"flat": "provoking"} and best["profile"] is None
    assert "--flat provoking" in best["explanation"] and "matches flat = provoking" in c.summary()


def test_a_linear_png_judged_as_srgb_gets_the_encoding_hint(tmp_path, capsys):
    from PIL import Image

    scene = small()
    beauty = shadecheck.render(scene, engine="raster", shading="phong").image.beauty
    codes = np.round(np.clip(beauty, 0, 1) * 255).astype(np.uint8)  # linear values, no sRGB curve
    png = tmp_path / "linear.png"
    Image.fromarray(codes).save(png)
    code, out, err = cli(capsys, "compare", png, "lowpoly", "--width", 96, "--height", 72, "--store", tmp_path / "s")
    assert code == 1 and "matches encoding linear" in out and "--encoding linear" in out
    code, out, _ = cli(capsys, "compare", png, "lowpoly", "--width", 96, "--height", 72, "--store", tmp_path / "s",
                       "--json")
    matches = json.loads(out)["results"][0]["comparison"]["matches"]
    assert matches[0]["encoding"] == "linear" and matches[0]["passed"] and matches[0]["max_error"] == 0
    assert set(matches[0]) >= MATCH_KEYS
    # Judged as linear, it passes and is not searched.
    code, out, _ = cli(capsys, "compare", png, "lowpoly", "--width", 96, "--height", 72, "--store", tmp_path / "s",
                       "--encoding", "linear", "--json")
    assert code == 0 and "matches" not in json.loads(out)["results"][0]["comparison"]


def test_a_passing_image_gets_no_matches_and_its_attribution_says_nothing_is_wrong(tmp_path, capsys):
    scene = small()
    result = shadecheck.render(scene, engine="raster", shading="gouraud")
    c = shadecheck.compare(result, scene, store=tmp_path)
    assert c.passed and c.matches is None and "matches" not in c.to_dict() and "identify" not in c.to_dict()
    assert c.attribution.cause.startswith("nothing is wrong") and "differs" not in c.attribution.cause
    assert "matches" not in c.summary() and "nothing is wrong" not in c.summary()  # no noise on the line
    result.save(tmp_path / "g.exr")
    code, out, _ = cli(capsys, "compare", tmp_path / "g.exr", "lowpoly", "--width", 96, "--height", 72,
                       "--store", tmp_path, "--identify", "--json")
    comparison = json.loads(out)["results"][0]["comparison"]
    assert code == 0 and "matches" not in comparison
    assert comparison["attribution"]["cause"].startswith("nothing is wrong")


def test_a_failing_verdicts_attribution_still_names_the_bug(tmp_path):
    scene = small()
    phong = shadecheck.render(scene, engine="raster", shading="phong")
    c = shadecheck.compare(phong, scene, shading="gouraud", store=tmp_path, identify="none")
    assert "differs inside triangles" in c.attribution.cause and c.matches is None


def test_the_candidates_are_found_in_the_store_on_a_second_run(tmp_path):
    scene = small()
    phong = shadecheck.render(scene, engine="raster", shading="phong")
    first = shadecheck.compare(phong, scene, shading="gouraud", store=tmp_path, identify="all")
    assert first.identification["references_rendered"] > 0
    stored = len(list(tmp_path.rglob("*.exr")))
    second = shadecheck.compare(phong, scene, shading="gouraud", store=tmp_path, identify="all")
    assert second.identification["references_rendered"] == 0
    assert second.identification["references_reused"] == (first.identification["references_rendered"]
                                                          + first.identification["references_reused"])
    assert len(list(tmp_path.rglob("*.exr"))) == stored  # nothing new written
    assert second.matches == first.matches


def test_the_search_is_bounded_and_built_from_the_registry():
    stated = {name: c.default for name, c in CONVENTIONS.items()}
    found = candidates("gouraud", stated, ("linear",))
    kinds = [c.kind for c in found]
    # The cheapest first: the encoding (no render), then the modes, conventions, profiles.
    assert kinds == sorted(kinds, key=["encoding", "mode", "convention", "profile"].index)
    singles = sum(len(c.values) - 1 for c in CONVENTIONS.values())
    assert kinds.count("convention") == singles and kinds.count("mode") == len(SHADING_MODES) - 1
    assert kinds.count("profile") <= len(PROFILES) * len(SHADING_MODES)
    assert len(found) <= 1 + 2 + singles + len(PROFILES) * 3
    # The bound adds the greedy stage's steps of single changes, and is capped.
    assert len(found) < search_bound("gouraud", stated, ("linear",)) <= MAX_CANDIDATES
    # Every convention value is tried, one at a time, from the stated ones.
    for name, c in CONVENTIONS.items():
        for value in c.values:
            if value != c.default:
                assert any(x.conventions == ((name, value),) and x.kind == "convention" for x in found)
    # No candidate is the stated model itself, and none is listed twice.
    keys = [(c.shading, c.conventions, c.encoding) for c in found]
    assert ("gouraud", (), None) not in keys and len(set(keys)) == len(keys)


@pytest.mark.subprocess  # the external program
def test_validate_shows_the_match_in_its_failing_row_summary_and_report(tmp_path, capsys):
    # A program whose "gouraud" is per-fragment lighting: it renders the export it is given in phong.
    command = (f"{sys.executable} -m shadecheck render {{export}} --engine raster --shading phong -o {{output}}")
    report = tmp_path / "report"
    code, out, _ = cli(capsys, "validate", "lowpoly", "--width", 96, "--height", 72, "--shading", "gouraud",
                       "--external", f"perfragment={command}", "--store", tmp_path / "s", "--report", report,
                       "--workers", 1)
    assert code == 1
    row = next(line for line in out.splitlines() if line.startswith("FAIL"))
    assert "matches phong" in row and "lights per fragment" in row
    data = json.loads((report / "summary.json").read_text())
    (result,) = data["results"]
    assert result["comparison"]["matches"][0]["shading"] == "phong" and result["comparison"]["matches"][0]["passed"]
    page = (report / "index.html").read_text()
    assert "Identified:" in page and "lights per fragment" in page


def test_the_pytest_plugin_failure_message_says_what_the_image_matches(pytester, tmp_path):
    pytester.makepyfile(test_match=f"""
        import shadecheck

        def test_gouraud(shadecheck_compare):
            scene = shadecheck.load_scene("lowpoly", width=64, height=48)
            result = shadecheck.render(scene, engine="raster", shading="phong")
            shadecheck_compare(result, reference=scene, shading="gouraud")
    """)
    run = pytester.runpytest("-q", "-p", "no:cacheprovider", "--shadecheck-store", str(tmp_path / "s"))
    run.assert_outcomes(failed=1)
    text = run.stdout.str()
    assert "matches phong" in text and "lights per fragment (interpolated normals) in its gouraud mode" in text


def test_a_candidate_the_scene_cannot_follow_is_left_out_not_the_verdict(tmp_path):
    from shadecheck.validation.comparison.compare import as_inputs
    from shadecheck.validation.suite.identify import identify

    scene = small()
    phong = shadecheck.render(scene, engine="raster", shading="phong")
    stated = shadecheck.render(scene, shading="gouraud", local_only=True).image

    def references(variant, s):
        if variant == "flat":
            raise ValueError("cannot draw this")
        return shadecheck.render(s, shading=variant, local_only=True).image, None

    found = identify(as_inputs(phong, "test"), scene, "gouraud", stated, references=references,
                     tolerances=shadecheck.compare(phong, scene, shading="gouraud", store=tmp_path,
                                                   identify="none").tolerances,
                     ties=lambda image: None, exhaustive=False)
    assert found.matches[0].candidate.shading == "phong" and found.matches[0].passed
    assert any("flat: no reference (ValueError: cannot draw this)" in n for n in found.notes)
