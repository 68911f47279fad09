"""One tight gate for every mode: the unmodified rasterizers pass every built-in and hard-case scene
and a freshly written scene with no [validation] table, under every pipeline convention; the
approximation is reported beside the verdict and gates only with an [approximation_budget];
``--turntable`` measures the transformation dependence."""

from __future__ import annotations

import json

import pytest

import shadecheck
from shadecheck.scenes.loader import builtin_names
from tests.support import need_gl

FRESH = """
[camera]
position = [0.4, 1.6, 5.0]
look_at = [0.0, 0.6, 0.0]
width = 96
height = 72
[ambient]
intensity = 0.05
[materials.floor]
ka = 0.2
kd = [0.6, 0.55, 0.5]
[materials.ball]
ka = 0.2
kd = [0.2, 0.4, 0.8]
ks = 0.6
n = 30.0
[[objects]]
shape = "plane"
size = [8.0, 8.0]
material = "floor"
[[objects]]
shape = "sphere"
radius = 0.8
subdivisions = 2
translate = [0.0, 0.8, 0.0]
material = "ball"
[[lights]]
type = "point"
position = [2.0, 3.0, 2.0]
intensity = 1.5
attenuation = [1.0, 0.2, 0.05]
[[lights]]
type = "directional"
direction = [-0.5, -1.0, -0.3]
intensity = 0.4
"""


def engines() -> list[str]:
    need_gl()
    return ["raster", "gl"]


@pytest.mark.library
def test_every_built_in_and_hard_case_scene_passes_the_one_gate(library_store):
    run = shadecheck.validate(builtin_names(include_hard=True), engines=engines(),
                              overrides={"width": 64, "height": 48}, store=library_store)
    bad = [r.message for r in run.results if r.status != "pass"]
    assert run.passed and not bad, bad
    assert len(run.results) == len(builtin_names(include_hard=True)) * 2 * 3
    for r in run.results:
        assert r.comparison.tolerances.fail == 0.005 and r.comparison.tolerances.failpercent == 0.2


@pytest.mark.parametrize("raster", [{}, {"interpolation": "screen"}, {"clamp": "vertex"}, {"viewer": "infinite"},
                                    {"flat": "provoking"}], ids=lambda r: "-".join(r.values()) or "default")
def test_a_fresh_scene_without_a_validation_table_passes(tmp_path, raster):
    """The issue's example: a smooth sphere (subdivisions 2) on a plane, a point light with
    attenuation [1, 0.2, 0.05] and a sun. Judged against what each mode should compute, a correct
    rasterizer passes; the approximation says how far each mode is from the truth."""
    path = tmp_path / "fresh.toml"
    path.write_text(FRESH)
    run = shadecheck.validate([path], engines=engines(), overrides={"raster": raster} if raster else None,
                              store=tmp_path / "refs")
    assert run.passed, [r.message for r in run.results if r.status != "pass"]
    by = {(r.task.engine, r.task.shading): r.comparison for r in run.results}
    for engine in ("raster", "gl"):
        # Gouraud and flat are far from the truth here (this is what failed before, 23 % and 14.5 %
        # of pixels over the old envelopes): information now, not a verdict.
        assert by[(engine, "gouraud")].approximation.beauty.percent_over_fail > 5
        assert by[(engine, "flat")].approximation.beauty.percent_over_fail > 5
        assert by[(engine, "phong")].approximation.attribution.dominant in ("shadowed", "edge", "interior")


def test_the_approximation_budget_is_an_opt_in_gate(tmp_path):
    path = tmp_path / "budget.toml"
    path.write_text(FRESH + "\n[approximation_budget.gouraud]\nfail = 0.05\nfailpercent = 2.0\n")
    run = shadecheck.validate([path], engines=["raster"], store=tmp_path / "refs")
    status = {r.task.shading: r.status for r in run.results}
    assert status == {"flat": "pass", "gouraud": "fail", "phong": "pass"}
    gouraud = next(r for r in run.results if r.task.shading == "gouraud")
    assert gouraud.comparison.passed  # the implementation is right …
    assert gouraud.comparison.approximation.gated and not gouraud.comparison.approximation.passed  # … the mode is not
    assert "OVER the approximation budget" in gouraud.message
    assert not run.passed and run.exit_code == 1


def test_a_bad_budget_value_names_the_field(tmp_path, capsys):
    from shadecheck.validation.cli.main import main

    path = tmp_path / "bad.toml"
    path.write_text(FRESH + "\n[approximation_budget.gouraud]\nfailpercent = 120\n")
    assert main(["validate", str(path), "--engines", "raster", "--no-report", "--store", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "approximation_budget.gouraud.failpercent" in err and "[0, 100]" in err


def test_turntable_shows_screen_space_swimming(tmp_path, capsys):
    from shadecheck.validation.cli.main import main

    args = ["validate", "lowpoly", "--engines", "raster", "--shading", "phong", "--turntable", "4",
            "--width", "64", "--height", "48", "--store", str(tmp_path / "refs"), "--json"]
    swim = {}
    for interpolation in ("perspective", "screen"):
        report = tmp_path / f"report-{interpolation}"
        assert main(args + ["--interpolation", interpolation, "--report", str(report)]) == 0
        data = json.loads(capsys.readouterr().out)
        (series,) = data["turntable"]["series"]
        assert series["angles"] == [0.0, 90.0, 180.0, 270.0] and series["status"] == ["pass"] * 4
        assert max(series["implementation"]) < 1e-4  # correct in every frame
        swim[interpolation] = series["swimming"]
        assert (report / "images" / "turntable.png").is_file()
        assert "Turntable: transformation dependence" in (report / "index.html").read_text()
    # Perspective-correct Phong is exact in every frame; screen-space Phong swims as the sphere turns.
    assert swim["perspective"] < 1e-5 and swim["screen"] > 100 * max(swim["perspective"], 1e-7)


def test_a_failing_turntable_frame_fails_the_run(tmp_path, monkeypatch):
    """A bug that shows only once the objects turn still fails validate (frames count, not just frame 0)."""
    import numpy as np

    import shadecheck.raster.software as software

    real = software.render

    def broken_when_turned(scene, shading="phong", progress=None):
        result = real(scene, shading=shading, progress=progress)
        if scene.turntable:
            result.image.beauty = result.image.beauty * np.float32(1.1)
        return result

    monkeypatch.setattr(software, "render", broken_when_turned)
    run = shadecheck.validate(["lowpoly"], engines=["raster"], shadings=["flat"], turntable=3,
                              overrides={"width": 48, "height": 36}, store=tmp_path / "refs")
    assert all(r.status == "pass" for r in run.results)  # frame 0 is fine …
    assert len(run.frame_failures) == 2 and not run.passed  # … the turned frames are not
