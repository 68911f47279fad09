"""One frozen request per run (issue 27.2): checked once, built alike by the CLI and the API's keyword wrappers."""

from __future__ import annotations

import dataclasses

import pytest

import shadecheck
from shadecheck.validation import api
from shadecheck.validation.api import Execution, Extras, JudgeRequest, ValidateRequest
from shadecheck.validation.cli.main import main
from shadecheck.validation.engines import InvalidArgument


@pytest.mark.parametrize("fields, argument", [
    ({"engines": ("raster", "nope")}, "engines"),
    ({"shadings": ("phong", "phongg")}, "shadings"),
    ({"flip": "some"}, "flip"),
    ({"identify": "maybe"}, "identify"),
    ({"extras": Extras(turntable=1)}, "turntable"),
    ({"external_timeout": 0}, "external_timeout"),
    ({"externals": {"bad name": "prog {output}"}}, "external"),
    ({"externals": {"mine": "prog {outptu}"}}, "external"),
])
def test_a_bad_field_is_one_invalid_argument_naming_it(fields, argument):
    with pytest.raises(InvalidArgument) as err:
        ValidateRequest(**fields)
    assert err.value.argument == argument


def test_the_request_is_frozen_and_normalized():
    r = ValidateRequest(scenes=["spheres"], engines=["raster", "raster", "gl"], shadings=["phong", "phong"],
                        overrides={"width": 32, "spp": None}, externals={"mine": "prog {output}"})
    assert r.scenes == ("spheres",) and r.engines == ("raster", "gl") and r.shadings == ("phong",)
    assert r.overrides == {"width": 32} and r.externals == (("mine", "prog {output}"),)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.engines = ("gl",)
    # an external program's name is an engine the request may name
    assert ValidateRequest(engines=("mine",), externals={"mine": "prog {output}"}).engines == ("mine",)


def test_a_judge_request_checks_its_policies():
    with pytest.raises(InvalidArgument, match="flip"):
        JudgeRequest(flip="sometimes")
    with pytest.raises(InvalidArgument, match="edge_tolerance_px"):
        JudgeRequest(edge_tolerance_px=-1)
    with pytest.raises(TypeError, match="not both"):
        api.compare_detailed("a.exr", "spheres", JudgeRequest(), shading="phong")


def test_the_cli_and_the_api_build_the_same_request(monkeypatch, tmp_path):
    seen = []

    def capture(request, **callbacks):
        seen.append(request)
        return api.ValidationRun([], summary={"counts": {"pass": 0, "fail": 0, "unavailable": 0, "error": 0},
                                              "seconds": 0.0})

    monkeypatch.setattr(api, "run_validation", capture)
    store = str(tmp_path / "store")
    main(["validate", "spheres", "--engines", "raster", "--shading", "phong,flat", "--width", "40", "--store", store,
          "--no-report", "--flip", "none", "--turntable", "3", "--threads", "2"])
    shadecheck.validate(["spheres"], engines=["raster"], shadings=["phong", "flat"], overrides={"width": 40},
                        store=store, flip="none", turntable=3, threads=2, workers=None, show_progress=True)
    cli, called = seen
    assert cli.engines == ("raster",) and cli.extras == Extras(turntable=3)
    # the CLI leaves the number of workers to run_tasks
    assert cli.execution == Execution(workers=None, threads=2, show_progress=True)
    assert dataclasses.replace(cli, options=None) == called
