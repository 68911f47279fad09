"""Fingerprinting a pipeline: identification finds combinations of conventions, missing effects, the profile
that has the mode, gives advice only for passing candidates, and judges several images of one pipeline at once."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

import shadecheck
from shadecheck.validation.cli.main import main
from shadecheck.validation.tools import write_exr
from shadecheck.validation.suite.identify import EXACT

pytestmark = pytest.mark.slow


def small(name, width=64, height=48, **raster):
    scene = shadecheck.load_scene(name, width=width, height=height)
    return scene.with_overrides(raster=raster) if raster else scene


def cli(capsys, *args):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def passing(matches):
    return [m for m in matches if m["passed"]]


@pytest.mark.parametrize("conventions", [
    # (blinn-phong with per-fragment flat alone is babylon-standard's reference on this scene: a profile's match)
    {"flat": "fragment", "diffuse": "kd-over-pi"},
    {"highlight": "blinn-phong", "flat": "fragment", "diffuse": "kd-over-pi"},
], ids=["two", "three"])
def test_an_image_that_differs_in_several_conventions_is_explained_by_a_passing_combination(tmp_path, conventions):
    scene = small("spheres")
    image = shadecheck.render(scene.with_overrides(raster=conventions), engine="raster", shading="flat").image
    c = shadecheck.compare(image, scene, shading="flat", store=tmp_path)
    assert not c.passed
    best = passing(c.matches)[0]
    assert best["conventions"] == conventions and best["max_error"] <= EXACT and best["kind"] == "combination"
    # No single convention explains it (what the search found before it took combinations).
    assert not any(m["passed"] for m in c.matches if m["kind"] == "convention")
    # The fingerprint: every convention that differs, and the options that judge the image as it is.
    fp = best["fingerprint"]
    assert fp["differs"] == {k: {"value": v, "stated": scene.raster.values()[k]} for k, v in conventions.items()}
    for k, v in conventions.items():
        assert f"--{k} {v}" in fp["options"] and f"--{k} {v}" in best["explanation"]
    assert f"in {len(conventions)}:" in best["explanation"]
    # The options it gives pass the image.
    judged = shadecheck.compare(image, scene.with_overrides(raster={"profile": fp["profile"], **fp["overrides"]}),
                                shading="flat", store=tmp_path)
    assert judged.passed


def test_a_failing_candidate_gets_no_advice_even_on_an_all_black_image(tmp_path, capsys):
    from PIL import Image

    png = tmp_path / "black.png"
    Image.fromarray(np.zeros((48, 64, 3), np.uint8)).save(png)
    code, out, err = cli(capsys, "compare", png, "lowpoly", "--width", 64, "--height", 48, "--store", tmp_path / "s",
                         "--identify", "--json")
    comparison = json.loads(out)["results"][0]["comparison"]
    assert code == 1 and comparison["matches"] and not passing(comparison["matches"])
    for m in comparison["matches"]:
        assert "judge it with" not in m["explanation"] and "follows" not in m["explanation"]
        assert "fingerprint" not in m
    code, out, err = cli(capsys, "compare", png, "lowpoly", "--width", 64, "--height", 48, "--store", tmp_path / "s",
                         "--identify")
    assert code == 1 and "no other model reference passes" in out
    assert "judge it with" not in out + err and "--profile" not in out + err and "follows" not in out + err


def test_a_gouraud_image_without_its_fog_is_identified_as_the_depth_cue_not_applied(tmp_path):
    scene = small("fog")
    assert scene.depth_cue is not None
    image = shadecheck.render(replace(scene, depth_cue=None), engine="raster", shading="gouraud").image
    c = shadecheck.compare(image, scene, shading="gouraud", store=tmp_path)
    assert not c.passed
    best = passing(c.matches)[0]
    assert best["effects"] == ["depth-cue"] and best["conventions"] == {} and best["max_error"] <= EXACT
    assert "depth cue (fog) is not applied" in best["explanation"] and "judge it with" not in best["explanation"]
    # Its reference was stored apart from the scene's own: the scene's gouraud reference is unchanged.
    again = shadecheck.compare(shadecheck.render(scene, engine="raster", shading="gouraud"), scene, store=tmp_path)
    assert again.passed


def test_a_missing_ambient_light_is_a_candidate_too(tmp_path):
    scene = small("lowpoly")
    image = shadecheck.render(replace(scene, ambient=(0.0, 0.0, 0.0)), engine="raster", shading="phong").image
    c = shadecheck.compare(image, scene, shading="phong", store=tmp_path)
    best = passing(c.matches)[0]
    assert best["effects"] == ["ambient"] and "no ambient light" in best["explanation"]


def test_a_profiles_candidate_is_tried_only_in_the_modes_that_pipeline_has(tmp_path):
    # A correct MeshGouraudMaterial image (threejs-gouraud) of a scene without fog, judged as the textbook:
    # threejs-lambert gives a bit-identical reference in gouraud mode, but MeshLambertMaterial has none.
    scene = small("lowpoly")
    image = shadecheck.render(scene.with_overrides(raster={"profile": "threejs-gouraud"}), engine="raster",
                              shading="gouraud").image
    c = shadecheck.compare(image, scene, shading="gouraud", store=tmp_path, identify="all")
    best = passing(c.matches)[0]
    assert best["profile"] == "threejs-gouraud" and "--profile threejs-gouraud" in best["explanation"]
    assert not any(m["profile"] == "threejs-lambert" and m["shading"] == "gouraud" for m in c.matches)
    assert "threejs-lambert" not in c.matches_line()
    # The modes are the registry's, and shadecheck profiles shows them.
    assert shadecheck.profiles("threejs-lambert")["threejs-lambert"]["modes"] == ["flat", "phong"]
    assert shadecheck.profiles("threejs-gouraud")["threejs-gouraud"]["modes"] == ["gouraud"]


def test_several_images_of_one_pipeline_are_explained_by_the_row_that_fits_them_all(tmp_path, capsys):
    # Blinn-Phong and per-fragment flat shading: the Gouraud image alone is explained by the highlight alone
    # (the flat rule does not show in it), the flat image needs both — judged together, only both pass.
    pipeline = {"highlight": "blinn-phong", "flat": "fragment"}
    scene = small("spheres")
    paths = []
    for mode in ("gouraud", "flat"):
        image = shadecheck.render(scene.with_overrides(raster=pipeline), engine="raster", shading=mode).image
        paths.append(tmp_path / f"{mode}.exr")
        write_exr(paths[-1], image, {"settings": {"shading": mode}})  # its mode, not its conventions
    alone = shadecheck.compare(paths[0], scene, store=tmp_path / "s")
    assert passing(alone.matches)[0]["conventions"] == {"highlight": "blinn-phong"}
    code, out, _ = cli(capsys, "compare", *paths, "spheres", "--width", 64, "--height", 48, "--store", tmp_path / "s",
                       "--json")
    results = json.loads(out)["results"]
    assert code == 1 and [r["shading"] for r in results] == ["gouraud", "flat"]
    for r in results:
        best = passing(r["comparison"]["matches"])[0]
        assert best["conventions"] == pipeline and best["shading"] is None
        assert r["comparison"]["identify"]["images"] == 2
    code, out, _ = cli(capsys, "compare", *paths, "spheres", "--width", 64, "--height", 48, "--store", tmp_path / "s")
    assert sum(line.startswith("FAIL") for line in out.splitlines()) == 2
    assert "judge it with: shadecheck compare" in out and "--flat fragment" in out and "--width 64" in out


def test_the_search_stops_at_its_candidate_bound_and_says_so(tmp_path):
    from shadecheck.validation.comparison.compare import as_inputs
    from shadecheck.validation.suite.identify import Subject, identify_all

    scene = small("spheres")
    image = shadecheck.render(scene.with_overrides(raster={"highlight": "blinn-phong", "flat": "fragment"}),
                              engine="raster", shading="flat")
    stated = shadecheck.render(scene, shading="flat", local_only=True).image
    tolerances = shadecheck.compare(image, scene, shading="flat", store=tmp_path, identify="none").tolerances
    calls = []

    def references(variant, s):
        calls.append(variant)
        return shadecheck.render(s, shading=variant, local_only=True).image, None

    subject = Subject(as_inputs(image.image, "test"), scene, "flat", stated, tolerances, lambda im: None)
    found = identify_all([subject], references=references, max_candidates=4)
    assert len(calls) <= 4 and found.judged + found.identical <= 4
    assert found.stopped == "stopped at the bound of 4 candidates" and found.stats()["stopped"] == found.stopped
    assert not any(m.passed for m in found.matches)  # the combination lies beyond the bound
