"""``shadecheck bench --quick``: every row is there, says its target, and its numbers are sane (never timed)."""

from __future__ import annotations

import json
import math

import pytest

from shadecheck.validation.performance.bench import ROWS, time_at_error
from shadecheck.validation.cli.main import main

pytestmark = [pytest.mark.mitsuba, pytest.mark.subprocess]


@pytest.fixture(scope="module")
def bench():
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["bench", "--quick", "--json"])
    assert code == 0
    return json.loads(buf.getvalue())


def test_every_row_reports_a_target_and_a_verdict(bench):
    rows = bench["rows"]
    assert bench["quick"] is True and len(rows) == len(ROWS)
    for r in rows:
        assert r["name"] and r["detail"]
        if r["value"] is None:
            assert r["met"] is None and r["detail"].startswith("unavailable: ")
        else:
            assert math.isfinite(r["value"]) and r["value"] > 0 and r["target"]
            assert isinstance(r["met"], bool)


def test_numbers_are_sane(bench):
    rows = {r["name"].split(",")[0]: r for r in bench["rows"]}
    rt = rows["ray tracer end-to-end / embreex reading"]
    # The render does everything embreex does (read the PLY, build the BVH, cast) and more; both cast the
    # same 16 384 primary rays and the same shadow rays.
    assert rt["value"] > 1 and rt["data"]["rays"] > 128 * 128 and "WARNING" not in rt["detail"]
    assert rt["data"]["read_s"] < rt["data"]["embree_s"] < rt["data"]["render_s"]
    start = rows["start-up: --help and a bad-input exit / python -c 'import numpy'"]
    assert start["value"] > 0.2 and start["data"]["numpy_s"] > 0
    val = rows["validate: comparing's share of the worker time"]
    for run in ("empty store", "store filled"):
        share, seconds = val["data"][run]["share"], val["data"][run]["seconds"]
        assert 0 < share < 1 and seconds["compare"] < seconds["total"]
    # the second run reuses the store: no reference rendered, no FLIP evaluated again
    assert val["data"]["store filled"]["seconds"]["references"] < val["data"]["empty store"]["seconds"]["references"]
    assert 0.2 < rows["ray casting speed-up"]["value"] < 4
    mem = next(r for r in bench["rows"] if r["name"].startswith("peak memory"))
    if mem["value"] is not None:
        assert 0 < mem["data"]["imports_gib"] < mem["value"] < 2
    tri = next(r for r in bench["rows"] if r["name"].startswith("time per ray") and "triangles" in r["name"])
    assert 0.1 < tri["value"] < 20
    mi = next(r for r in bench["rows"] if r["name"].startswith("project / Mitsuba"))
    if mi["value"] is not None:
        d = mi["data"]
        assert 0 < d["error_level"] < 1 and d["project_s"] > 0 and d["mitsuba_s"] > 0
        # both engines converge toward the same image (diffuse, shadows): far closer than noise at 1 spp
        assert d["agreement_of_converged_images"] < 0.5


def test_time_at_error_interpolates_in_log_log():
    pts = [(1.0, 0.1), (4.0, 0.05), (16.0, 0.025)]  # error ∝ time^-0.5
    assert time_at_error(pts, 0.05) == pytest.approx(4.0)
    assert time_at_error(pts, 0.0707106781) == pytest.approx(2.0, rel=1e-6)
    assert time_at_error(pts, 0.0125) == pytest.approx(64.0)  # extended along the last segment
    assert time_at_error(pts[:1], 0.05) is None


def test_text_table_lists_every_row(capsys):
    from shadecheck.validation.performance.bench import Row, format_table

    rows = [Row("a row", 1.25, "x", "<= 1.5", True, "detail a"),
            Row("b row", None, "x", "<= 5", None, "unavailable: no GL")]
    text = format_table(rows, quick=True)
    assert "a row" in text and "1.25 x" in text and "yes" in text
    assert "b row" in text and "n/a" in text and "unavailable: no GL" in text


def test_the_identify_row_finds_the_fingerprint_and_reuses_the_store(bench):
    row = next(r for r in bench["rows"] if r["name"].startswith("identify: "))
    first, stored = row["data"]["first_run"], row["data"]["stored"]
    assert first["found"] == {"flat": "fragment", "highlight": "blinn-phong", "diffuse": "kd-over-pi"}
    assert first["rendered"] > 0 and first["greedy_steps"] >= 2 and stored["rendered"] == 0
    assert stored["found"] == first["found"] and stored["candidates"] == first["candidates"]
    assert row["data"]["reference_s"] > 0 and row["value"] > 0
