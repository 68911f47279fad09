"""The public API at ``shadecheck``: load, render, compare, validate, and the result types."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import shadecheck

pytestmark = pytest.mark.subprocess


def test_import_is_cheap_and_names_resolve_lazily():
    code = ("import sys, shadecheck; heavy = [m for m in ('numpy', 'shadecheck.validation', 'embreex') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    for name in shadecheck.__all__:
        assert getattr(shadecheck, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        shadecheck.nope  # noqa: B018


def test_load_render_compare():
    scene = shadecheck.load_scene("lowpoly", width=32, height=24)
    assert (scene.camera.width, scene.camera.height) == (32, 24)
    assert isinstance(scene, shadecheck.Scene)
    reference = shadecheck.render(scene, local_only=True)
    phong = shadecheck.render(scene, engine="raster", shading="phong")
    assert isinstance(phong, shadecheck.RenderResult) and phong.engine == "raster"
    same = shadecheck.compare(phong, reference)
    assert isinstance(same, shadecheck.ComparisonResult) and same.passed
    assert same.labels["shading"] == "phong"  # read from the result
    broken = phong.image.beauty * np.float32(0.5)
    assert not shadecheck.compare(broken, reference, tolerances={"fail": 0.01}).passed


def test_compare_with_a_scene_uses_the_store(tmp_path):
    scene = shadecheck.load_scene("spheres", width=40, height=30)
    gouraud = shadecheck.render(scene, engine="raster", shading="gouraud")
    result = shadecheck.compare(gouraud, scene, store=tmp_path / "refs")
    assert result.passed and not result.reference_has_shadows and result.labels["shading"] == "gouraud"
    # Beside the verdict: how far Gouraud is from the truth, with what the missing shadows cost.
    a = result.approximation
    assert a is not None and not a.gated and a.reference_has_shadows and a.beauty.rmse > 0.01
    assert a.shadow_effect is not None and a.shadow_effect.shadowed_pixels > 0
    stored = sorted(p.name.split("-")[0] for p in (tmp_path / "refs").rglob("*.exr"))
    assert stored == ["gouraud", "local", "shadows"]  # the model reference, the truth and its local twin


def test_validate_runs_a_suite_and_writes_the_report(tmp_path):
    lines = []
    run = shadecheck.validate(["lowpoly"], engines=["raster"], shadings=["phong"],
                              overrides={"width": 32, "height": 24}, store=tmp_path / "refs",
                              report=tmp_path / "report", log=lines.append)
    assert isinstance(run, shadecheck.ValidationRun)
    assert run.passed and run.exit_code == 0 and len(run.results) == 1
    assert isinstance(run.results[0], shadecheck.TaskResult) and run.results[0].status == "pass"
    assert run.report == tmp_path / "report" / "index.html" and run.report.is_file()
    assert run.summary["counts"]["pass"] == 1
    assert any("missing, rendered" in line for line in lines)


def test_bad_input_is_one_clear_error():
    with pytest.raises(shadecheck.SceneError, match="no such scene file"):
        shadecheck.load_scene("no/such/scene")
    with pytest.raises(ValueError, match="unknown engine 'nope'"):
        shadecheck.validate(["lowpoly"], engines=["nope"])
    with pytest.raises(KeyError, match="unknown engine"):
        shadecheck.render("lowpoly", engine="nope")
