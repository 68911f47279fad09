"""What a validation computes FLIP for, FLIP results kept by content, and the approximation line as
the mode's own (its model reference against the truth, once per scene and mode, whatever the engine)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from shadecheck.validation.cli.main import main
from shadecheck.validation.comparison import metrics
from shadecheck.validation.comparison.flip_cache import FlipCache
from tests.support import need_raster

from .test_validate import broken_shader

pytestmark = pytest.mark.slow  # validate runs computing FLIP: a minute and more

SIZE = ["--width", "96", "--height", "72"]


def run_validate(tmp_path, *args, store=None):
    argv = ["validate", *args, *SIZE, "--report", str(tmp_path / "report"), "--store",
            str(store or tmp_path / "store"), "--workers", "1"]
    code = main(argv)
    return code, json.loads((tmp_path / "report" / "summary.json").read_text())


def by_id(summary: dict) -> dict:
    return {(r["scene"], r["engine"], r["shading"]): r for r in summary["results"]}


@pytest.fixture
def counted_flips(monkeypatch):
    """Every FLIP evaluation that really runs (not served from a cache), with its mode."""
    calls = []
    original = metrics.flip

    def counting(test, ref, mode=None, ppd=None):
        result = original(test, ref, mode, ppd)
        calls.append(result[2])
        return result

    import shadecheck.validation.comparison.compare as compare_module
    import shadecheck.validation.comparison.flip_cache as cache_module

    monkeypatch.setattr(metrics, "flip", counting)
    monkeypatch.setattr(compare_module, "flip", counting)
    monkeypatch.setattr(cache_module, "flip", counting)
    return calls


# --- the FLIP cache ---------------------------------------------------------------------------------

def images(seed=0, hdr=False):
    rng = np.random.default_rng(seed)
    ref = rng.random((24, 32, 3), dtype=np.float32) * (2.5 if hdr else 0.9)
    return (ref * 0.97 + 0.01).astype(np.float32), ref


def test_the_cache_evaluates_the_same_images_once_and_keeps_them_on_disk(tmp_path, counted_flips):
    test, ref = images()
    first = FlipCache(tmp_path / "flip").flip(test, ref)
    again = FlipCache(tmp_path / "flip")  # a later run: memory empty, the folder kept
    second = again.flip(test, ref)
    assert counted_flips == ["LDR"] and again.hits == 1 and again.misses == 0
    assert np.array_equal(first[0], second[0]) and first[1:] == second[1:]
    # another image, another mode or another ppd is another key
    other = test.copy()
    other[3, 4] += np.float32(0.25)
    again.flip(other, ref)
    again.flip(test, ref, "HDR")
    again.flip(test, ref, ppd=30.0)
    assert counted_flips == ["LDR", "LDR", "HDR", "LDR"]
    assert len(list((tmp_path / "flip").glob("*.npz"))) == 4
    direct = metrics.flip(test, ref)  # what the cache serves is exactly FLIP's answer
    assert np.array_equal(direct[0], second[0]) and direct[1:] == second[1:]


def test_a_damaged_entry_is_recomputed_and_a_read_only_cache_writes_nothing(tmp_path, counted_flips):
    test, ref = images(1, hdr=True)
    cache = FlipCache(tmp_path / "flip")
    mean = cache.flip(test, ref)[1]
    (entry,) = (tmp_path / "flip").glob("*.npz")
    entry.write_bytes(b"not a zip file")
    assert FlipCache(tmp_path / "flip").flip(test, ref)[1] == mean
    assert len(counted_flips) == 2 and entry.stat().st_size > 100  # recomputed and rewritten
    reader = FlipCache(tmp_path / "other", write=False)
    reader.flip(test, ref)
    assert not (tmp_path / "other").exists()
    assert not [p for p in (tmp_path / "flip").iterdir() if p.name.startswith(".")]  # no temporaries left


# --- which comparisons compute FLIP -----------------------------------------------------------------

def test_auto_computes_flip_for_the_approximation_and_failing_verdicts_only(tmp_path, counted_flips):
    need_raster()
    code, s = run_validate(tmp_path, "spheres", "lowpoly", "--engines", "raster")
    assert code == 0
    for r in s["results"]:
        c = r["comparison"]
        assert c["passed"] and c["beauty"]["flip_mean"] is None  # a passing verdict: no FLIP
        assert all(m["flip_mean"] is None for m in c["terms"].values())
        a = c["approximation"]
        assert a["beauty"]["flip_mode"] == "LDR" and a["beauty"]["flip_mean"] is not None
        if r["shading"] != "phong":  # flat and Gouraud are visibly far from the truth
            assert a["beauty"]["flip_mean"] > 0.01
        assert all(m["flip_mean"] is None for m in a["terms"].values())
    assert counted_flips == ["LDR"] * 6  # one per scene and mode
    html = (tmp_path / "report" / "index.html").read_text()
    assert html.count("No FLIP map: not computed") == 6 and "approximation-flip" in html


def test_a_failing_verdict_gets_its_flip(tmp_path, monkeypatch, counted_flips):
    need_raster()
    import shadecheck.raster.software as raster_software

    monkeypatch.setattr(raster_software, "Shader", broken_shader())
    code, s = run_validate(tmp_path, "spheres", "--engines", "raster", "--shading", "phong")
    (r,) = s["results"]
    assert code == 1 and r["status"] == "fail"
    c = r["comparison"]
    assert c["beauty"]["flip_mean"] > 0.001 and c["beauty"]["flip_mode"] == "LDR"
    assert "FLIP" in r["message"].split(" | ")[0]
    assert "flip.png" in " ".join(os.listdir(tmp_path / "report" / "images"))


def test_all_computes_every_flip_in_hdr_where_the_reference_is_hdr_and_none_computes_none(tmp_path, counted_flips):
    need_raster()
    code, s = run_validate(tmp_path, "spheres", "--engines", "raster", "--shading", "gouraud", "--flip", "all")
    (r,) = s["results"]
    c = r["comparison"]
    assert code == 0 and c["beauty"]["flip_mean"] is not None
    assert all(m["flip_mean"] is not None for m in c["terms"].values())
    assert c["approximation"]["beauty"]["flip_mode"] == "HDR"  # spheres' highlights exceed 1
    assert all(m["flip_mean"] is not None for m in c["approximation"]["terms"].values())
    del counted_flips[:]
    code, s = run_validate(tmp_path, "spheres", "--engines", "raster", "--shading", "gouraud", "--flip", "none",
                           store=tmp_path / "store")
    c = s["results"][0]["comparison"]
    assert c["beauty"]["flip_mean"] is None and c["approximation"]["beauty"]["flip_mean"] is None
    assert counted_flips == []


@pytest.mark.parametrize("command", [["validate", "spheres", "--no-report"], ["compare", "x.exr", "spheres"]])
def test_an_unknown_flip_policy_is_one_line(tmp_path, capsys, command):
    # The choices come from the registry (validation.engines.FLIP_POLICIES), through argparse.
    with pytest.raises(SystemExit) as exit_info:
        main([*command, "--flip", "sometimes", "--store", str(tmp_path)])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and err.count("\n") == 1
    assert "--flip: invalid choice: 'sometimes' (choose from 'auto', 'all', 'none')" in err


def test_a_second_run_reuses_the_stored_flips(tmp_path, counted_flips):
    need_raster()
    store = tmp_path / "store"
    run_validate(tmp_path, "lowpoly", "--engines", "raster", store=store)
    assert len(counted_flips) == 3
    run_validate(tmp_path, "lowpoly", "--engines", "raster", store=store)
    assert len(counted_flips) == 3  # the approximations' FLIPs came from the store's .flip/
    assert len(list((store / ".flip").glob("*.npz"))) == 3


# --- the approximation is the mode's ---------------------------------------------------------------

def test_the_approximation_is_the_modes_shared_by_engines_and_untouched_by_a_bug(tmp_path, monkeypatch):
    need_raster()
    from shadecheck.validation.engines import engine_names

    engines = "raster,gl" if "gl" in engine_names() else "raster"
    # The numpy rasterizer set to llvmpipe's sub-pixel conventions (what gl states there), so both are
    # judged under the same conventions and share the mode's approximation.
    code, s = run_validate(tmp_path, "spheres", "--engines", engines, "--shading", "gouraud,phong",
                           "--subpixel-bits", "8", "--subpixel-weights", "exact")
    rows = by_id(s)
    keys = ("rmse", "max_abs", "percent_over_fail", "flip_mean")
    for mode in ("gouraud", "phong"):
        first = rows[("spheres", "raster", mode)]["comparison"]["approximation"]
        assert first["labels"]["test"] == f"model reference ({mode})"
        same = engines == "raster,gl" and (rows[("spheres", "gl", mode)]["test"]["settings"]["raster"]
                                           == rows[("spheres", "raster", mode)]["test"]["settings"]["raster"])
        if same:
            shared = rows[("spheres", "gl", mode)]["comparison"]["approximation"]
            assert {k: shared["beauty"][k] for k in keys} == {k: first["beauty"][k] for k in keys}
            assert shared["seconds"] == 0.0 and shared["labels"]["engine"] == "gl"  # computed once, counted once
    # A bug in the test is the verdict's business: the mode's cost stays what the mode costs.
    import shadecheck.raster.software as raster_software

    monkeypatch.setattr(raster_software, "Shader", broken_shader())
    code, broken = run_validate(tmp_path / "b", "spheres", "--engines", "raster", "--shading", "phong",
                                "--subpixel-bits", "8", "--subpixel-weights", "exact", store=tmp_path / "store")
    bad = by_id(broken)[("spheres", "raster", "phong")]["comparison"]
    assert code == 1 and not bad["passed"]
    good = rows[("spheres", "raster", "phong")]["comparison"]["approximation"]["beauty"]
    assert {k: bad["approximation"]["beauty"][k] for k in keys} == {k: good[k] for k in keys}
