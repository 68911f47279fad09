"""The threejs engine judged as a user's pipeline is: by the validate path, against the model reference of
the profile it states (three.js r171's own materials in headless Chromium, SwiftShader's 1/16 px grid).

The correct engine passes; each planted set-up mistake (``SHADECHECK_THREEJS_MISTAKE``: the light
intensity off by π, the wrong decay, ``flatShading`` off, the wrong shininess) fails its verdict
wherever the mistake changes what the scene shows in that mode, and the identification says what the
image is where a model reference explains it (``flatShading`` off: phong; the intensity off by π in
Gouraud: diffuse = kd, the π that BRDF_Lambert divides by put back). Where a mistake cannot show (no
highlight in MeshGouraudMaterial, no ``flatShading`` outside flat mode), the verdict still passes.

One browser for the module (``browser.close`` at its end); references in one store for the module.
"""

from __future__ import annotations

import numpy as np
import pytest

import shadecheck
from shadecheck.validation.interop.threejs import browser
from shadecheck.validation.interop.threejs.engine import MISTAKE_VARIABLE, threejs
from tests.conftest import skip_optional

pytestmark = pytest.mark.browser

SIZE = {"width": 64, "height": 48}
# lowpoly: a faceted mesh under a point light with quadratic attenuation (decay 2); spheres: curved
# meshes, two point lights without attenuation (decay 0) and sharp highlights.
SCENES = ("lowpoly", "spheres")


@pytest.fixture(scope="module")
def threejs_here():
    reason = browser.missing()
    if reason is not None:
        skip_optional(f"threejs engine unavailable: {reason}")
    yield
    browser.close()


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return tmp_path_factory.mktemp("threejs-references")


@pytest.fixture(scope="module")
def scenes():
    return {name: shadecheck.load_scene(name, **SIZE) for name in SCENES}


def judged(scene, mode, store, mistake=None):
    """A threejs render (with ``mistake`` planted) and its verdict against the scene, as ``compare`` gives it."""
    result = threejs(scene, shading=mode, mistake=mistake)
    assert result.stats["mistake"] == mistake
    return result, shadecheck.compare(result, scene, store=store)


@pytest.mark.parametrize("name", SCENES)
@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong"])
def test_the_correct_engine_passes_with_no_matches(threejs_here, scenes, store, name, mode):
    result, c = judged(scenes[name], mode, store)
    assert result.settings["raster"]["profile"] == ("threejs-gouraud" if mode == "gouraud" else "threejs-phong")
    assert c.passed, c.summary()
    assert c.beauty.pixels_over_fail == 0  # not merely within the 0.2 % share: every judged pixel agrees
    assert c.matches is None and "matches" not in c.to_dict()
    assert c.attribution.cause.startswith("nothing is wrong")
    print(f"\n{name} {mode}: max error {c.beauty.max_error:.2e}, {c.exempt_pixels} tie pixels")


# (scene, mode, mistake) where the mistake shows, and the match the identification finds (None: none).
VISIBLE = [
    ("lowpoly", "phong", "intensity-pi", None),
    ("lowpoly", "gouraud", "intensity-pi", ("gouraud", (("diffuse", "kd"),))),
    ("spheres", "gouraud", "intensity-pi", ("gouraud", (("diffuse", "kd"),))),
    ("lowpoly", "phong", "decay", None),  # decay 2 → 1
    ("spheres", "gouraud", "decay", None),  # decay 0 → 2
    ("lowpoly", "flat", "flat-shading-off", ("phong", ())),
    ("spheres", "flat", "flat-shading-off", ("phong", ())),
    ("lowpoly", "phong", "shininess", None),
    ("spheres", "flat", "shininess", None),
]


@pytest.mark.parametrize("name,mode,mistake,match", VISIBLE)
def test_a_planted_setup_mistake_fails_its_verdict(threejs_here, scenes, store, name, mode, mistake, match):
    _, c = judged(scenes[name], mode, store, mistake)
    assert not c.passed, f"{mistake} in {name}/{mode} passed: {c.summary()}"
    exact = [m for m in c.matches or [] if m["passed"]]
    if match is None:
        # Nothing shadecheck can compute explains the image: the verdict's cause stands alone.
        assert not exact, exact
    else:
        shading, conventions = match
        best = exact[0]
        assert (best["shading"], tuple(best["conventions"].items())) == (shading, conventions)
        assert best["passed"]  # within the verdict's own gate (the image × π scales its edge noise too)
        assert f"matches {best['name']}" in c.summary()
        if conventions:  # the line says which option judges it so
            assert all(f"--{k} {v}" in c.summary() for k, v in conventions)
    print(f"\n{mistake} {name}/{mode}: {c.beauty.percent_over_fail:.1f} % over fail, max {c.beauty.max_error:.3g}"
          + (f"; matches {exact[0]['shading']} {exact[0]['conventions']}" if exact else ""))


@pytest.mark.parametrize("name,mode,mistake", [("lowpoly", "gouraud", "shininess"),
                                                ("spheres", "gouraud", "flat-shading-off"),
                                                ("spheres", "phong", "flat-shading-off")])
def test_a_mistake_the_mode_cannot_show_leaves_the_verdict_passing(threejs_here, scenes, store, name, mode,
                                                                   mistake):
    # MeshGouraudMaterial has no highlight (no shininess); flatShading is set only in flat mode.
    correct, _ = judged(scenes[name], mode, store)
    planted, c = judged(scenes[name], mode, store, mistake)
    assert np.array_equal(planted.image.beauty, correct.image.beauty)
    assert c.passed and c.matches is None


def test_validate_runs_the_engine_and_fails_a_planted_mistake(threejs_here, store, tmp_path, monkeypatch):
    run = shadecheck.validate(["lowpoly"], engines=["threejs"], shadings=["phong"], overrides=SIZE, store=store,
                              report=None, workers=1)
    assert [r.status for r in run.results] == ["pass"]
    monkeypatch.setenv(MISTAKE_VARIABLE, "intensity-pi")
    run = shadecheck.validate(["lowpoly"], engines=["threejs"], shadings=["phong"], overrides=SIZE, store=store,
                              report=None, workers=1)
    assert [r.status for r in run.results] == ["fail"] and not run.passed


def test_a_per_fragment_gouraud_image_from_threejs_is_identified_as_phong(threejs_here, store):
    # MeshLambertMaterial (threejs-lambert) lights per fragment; judged as MeshGouraudMaterial's Gouraud (the
    # same Lambert equation per vertex), as a bare image with the pipeline's grid and side rule stated.
    lambert = shadecheck.load_scene("spheres", profile="threejs-lambert", **SIZE)
    result = threejs(lambert, shading="phong")
    assert result.stats["material"] == "MeshLambertMaterial"
    gouraud = shadecheck.load_scene("spheres", profile="threejs-gouraud", **SIZE).with_overrides(
        raster={"subpixel_bits": result.settings["raster"]["subpixel_bits"]})
    c = shadecheck.compare(result.image.beauty, gouraud, shading="gouraud", store=store)
    assert not c.passed
    best = [m for m in c.matches if m["passed"]][0]
    assert (best["shading"], best["profile"], best["conventions"]) == ("phong", None, {})
    assert best["max_error"] < c.tolerances.fail / 10  # silhouette pixels only (64 × 48: 1.6e-4)
    assert "lights per fragment" in c.summary() and "gouraud mode" in c.summary()


@pytest.mark.library
def test_validate_passes_every_built_in_scene_three_js_can_express(threejs_here, library_store):
    """The issue's bar: ``validate --engines threejs`` over the built-in library, flat, gouraud and phong
    under the engine's profiles: every row passes, or is unavailable with the reason three.js cannot
    express the scene (an area light, attenuation by the viewer distance) — never a failure."""
    from shadecheck.scenes.loader import builtin_names

    run = shadecheck.validate(None, engines=["threejs"], overrides=SIZE, store=library_store, report=None, workers=1)
    rows = {(r.scene_name, r.task.shading): r for r in run.results}
    assert len(rows) == 3 * len(builtin_names())
    bad = {k: r.message for k, r in rows.items() if r.status not in ("pass", "unavailable")}
    assert bad == {}
    unavailable = {name for (name, _), r in rows.items() if r.status == "unavailable"}
    assert unavailable == {"cornell", "fog"}  # the area light; attenuation by the viewer distance
    assert all("emitter" in rows[("cornell", m)].message and "distance to the viewer" in rows[("fog", m)].message
               for m in ("flat", "gouraud", "phong"))
    passed = {name for (name, _), r in rows.items() if r.status == "pass"}
    assert passed == set(builtin_names()) - unavailable and run.passed
