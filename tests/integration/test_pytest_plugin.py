"""The pytest plugin, run on generated test files through pytester (the plugin loads via its entry point)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest_plugins = ["pytester"]
pytestmark = pytest.mark.slow  # whole pytest sessions (pytester) that render and judge scenes

# A test module the pytester runs: images built from numbers, so each outcome is known.
IMAGES = '''
import numpy as np
import pytest

def gradient(offset=0.0):
    x = np.linspace(0, 1, 40, dtype=np.float32)
    img = np.stack(np.broadcast_arrays(x[None, :], x[:, None] * 0.5, np.float32(0.25)), -1).astype(np.float32)
    img = np.ascontiguousarray(img[:30])
    img[:10, :10] += np.float32(offset)   # 100 of 1200 pixels = 8.3 %
    return img
'''


@pytest.fixture
def images(pytester):
    pytester.makepyfile(images=IMAGES)
    return pytester


def test_identical_images_pass_and_a_difference_fails_with_the_metrics(images):
    images.makepyfile(test_cmp="""
        from images import gradient

        def test_same(shadecheck_compare):
            r = shadecheck_compare(gradient(), reference=gradient())
            assert r.passed and r.beauty.rmse == 0

        def test_off(shadecheck_compare):
            shadecheck_compare(gradient(0.2), reference=gradient())
    """)
    result = images.runpytest("-q")
    result.assert_outcomes(passed=1, failed=1)
    # the failure message carries the numbers, not a traceback
    result.stdout.fnmatch_lines(["shadecheck: test_cmp.test_off: FAIL*RMSE 0.0577, PSNR 24.8 dB*",
                                 "*8.33 % of pixels (100) have error > fail 0.005*"])
    assert "Traceback" not in result.stdout.str()


def test_marker_and_keyword_tolerances(images):
    images.makepyfile(test_tol="""
        import pytest
        from images import gradient

        @pytest.mark.shadecheck(failpercent=10.0)
        def test_marker_allows_it(shadecheck_compare):
            r = shadecheck_compare(gradient(0.2), reference=gradient())
            assert r.tolerances.failpercent == 10.0 and r.tolerances.origin["failpercent"] == "argument"

        @pytest.mark.shadecheck(failpercent=10.0)
        def test_keyword_beats_marker(shadecheck_compare):
            shadecheck_compare(gradient(0.2), reference=gradient(), failpercent=5.0)

        def test_hardfail(shadecheck_compare):
            shadecheck_compare(gradient(0.2), reference=gradient(), failpercent=50.0, hardfail=0.1)
    """)
    result = images.runpytest("-q")
    result.assert_outcomes(passed=1, failed=2)
    result.stdout.fnmatch_lines(["*at most 5 % allowed*", "*max error 0.2 > hardfail 0.1*"])


def test_baseline_generate_compare_update(images, tmp_path, monkeypatch):
    base = tmp_path / "baselines"
    images.makepyfile(test_base="""
        import os
        from images import gradient

        def test_picture(shadecheck_compare):
            shadecheck_compare(gradient(float(os.environ.get("OFFSET", "0"))))
    """)
    missing = images.runpytest("-q", f"--shadecheck-baseline={base}")
    missing.assert_outcomes(failed=1)
    missing.stdout.fnmatch_lines(["*baseline*test_base.test_picture.exr is missing*--shadecheck-generate*"])

    images.runpytest("-q", f"--shadecheck-baseline={base}", "--shadecheck-generate").assert_outcomes(passed=1)
    baseline = base / "test_base.test_picture.exr"
    assert baseline.is_file()
    written = baseline.read_bytes()
    images.runpytest("-q", f"--shadecheck-baseline={base}").assert_outcomes(passed=1)

    monkeypatch.setenv("OFFSET", "0.2")
    # --shadecheck-generate leaves an existing baseline alone, so the changed picture fails
    images.runpytest("-q", f"--shadecheck-baseline={base}", "--shadecheck-generate").assert_outcomes(failed=1)
    assert baseline.read_bytes() == written
    # --shadecheck-update rewrites only a failing baseline ...
    images.runpytest("-q", f"--shadecheck-baseline={base}", "--shadecheck-update").assert_outcomes(passed=1)
    assert baseline.read_bytes() != written
    images.runpytest("-q", f"--shadecheck-baseline={base}").assert_outcomes(passed=1)
    # ... and leaves a passing one untouched
    rewritten = baseline.stat().st_mtime_ns
    images.runpytest("-q", f"--shadecheck-baseline={base}", "--shadecheck-update").assert_outcomes(passed=1)
    assert baseline.stat().st_mtime_ns == rewritten


def test_results_folder_holds_images_of_failures_only(images, tmp_path):
    out = tmp_path / "results"
    images.makepyfile(test_res="""
        from images import gradient

        def test_good(shadecheck_compare):
            shadecheck_compare(gradient(), reference=gradient())

        def test_bad(shadecheck_compare):
            shadecheck_compare(gradient(0.3), reference=gradient())
    """)
    images.runpytest("-q", f"--shadecheck-results={out}").assert_outcomes(passed=1, failed=1)
    folders = sorted(p.name for p in out.iterdir())
    assert folders == ["test_res.test_bad"]
    files = sorted(p.name for p in (out / "test_res.test_bad").iterdir())
    assert files == ["diff.png", "flip.png", "reference.png", "test.exr", "test.png"]
    from PIL import Image

    diff = np.asarray(Image.open(out / "test_res.test_bad" / "diff.png"))
    assert diff.shape == (30, 40, 3)
    # the heat map is bright exactly where the images differ
    assert diff[:10, :10].mean() > 3 * diff[15:, 15:].mean()


def test_html_summary_of_the_session(images, tmp_path):
    report = tmp_path / "report"
    images.makepyfile(test_rep="""
        from images import gradient

        def test_a(shadecheck_compare):
            shadecheck_compare(gradient(), reference=gradient())
            shadecheck_compare(gradient(0.001), reference=gradient())

        def test_b(shadecheck_compare):
            shadecheck_compare(gradient(0.5), reference=gradient())
    """)
    result = images.runpytest("-q", f"--shadecheck-report={report}")
    result.assert_outcomes(passed=1, failed=1)
    result.stdout.fnmatch_lines([f"shadecheck report: {report}*index.html"])
    data = json.loads((report / "summary.json").read_text())
    assert [r["id"] for r in data["results"]] == ["test_rep.test_a/image/-", "test_rep.test_a-2/image/-",
                                                 "test_rep.test_b/image/-"]
    assert [r["status"] for r in data["results"]] == ["pass", "pass", "fail"]
    page = (report / "index.html").read_text()
    assert page.count('<tr class="pass"') == 2 and page.count('<tr class="fail"') == 1


def test_scene_reference_is_like_for_like_and_attributes_the_error(pytester, tmp_path):
    pytester.makepyfile(test_scene="""
        import dataclasses
        import numpy as np
        from shadecheck.scenes.loader import loads_scene
        from shadecheck.validation.engines import render_with

        SCENE = '''
        [camera]
        position = [0, 1.2, 4]
        look_at = [0, 0.4, 0]
        width = 48
        height = 36
        [ambient]
        intensity = 0.1
        [materials.m]
        ka = 0.2
        kd = 0.7
        ks = 0.3
        n = 20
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
        '''

        def scene():
            return loads_scene(SCENE, source="ball.toml")

        def test_local_render_matches(shadecheck_compare):
            s = scene()
            r = shadecheck_compare(render_with("raytrace", s, local_only=True), reference=s, shading="phong")
            assert r.passed and r.beauty.max_error == 0
            # the verdict is local (like for like); the approximation line has the shadows it misses
            assert not r.reference_has_shadows and r.approximation.shadow_effect.shadowed_pixels > 0

        def test_darker_diffuse_fails(shadecheck_compare):
            s = scene()
            res = render_with("raytrace", s, local_only=True)
            img = res.image
            img.diffuse *= np.float32(0.8)
            img.beauty = img.ambient + img.diffuse + img.specular
            shadecheck_compare(res, reference=s, shading="phong")
    """)
    result = pytester.runpytest("-q", f"--shadecheck-baseline={tmp_path / 'b'}")
    result.assert_outcomes(passed=1, failed=1)
    result.stdout.fnmatch_lines(["*mostly interior: the phong shading differs inside triangles (diffuse term)*",
                                 "*approximation: * from the truth*", "*shadows: missing shadows would add*"])
    # the scene references went into the baseline folder's store: the model reference, the truth
    # and its local twin — and the model references the failing image's identification tried
    variants = {p.name.split("-")[0] for p in (tmp_path / "b" / "references" / "ball").iterdir()}
    assert {"local", "phong", "shadows"} <= variants <= {"local", "shadows", "flat", "gouraud", "phong"}


def test_unknown_tolerance_names_are_rejected(images):
    images.makepyfile(test_bad="""
        import pytest
        from images import gradient

        def test_kw(shadecheck_compare):
            shadecheck_compare(gradient(), reference=gradient(), failpct=3)

        @pytest.mark.shadecheck(hard_fail=1)
        def test_marker(shadecheck_compare):
            shadecheck_compare(gradient(), reference=gradient())
    """)
    result = images.runpytest("-q")
    result.assert_outcomes(failed=1, errors=1)
    out = result.stdout.str()
    assert "unknown tolerance(s) failpct" in out and "@pytest.mark.shadecheck: unknown tolerance(s) hard_fail" in out
