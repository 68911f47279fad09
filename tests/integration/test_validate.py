"""``shadecheck validate``: the built-in library passes, a broken shader fails with the right attribution,
missing engines are rows, bad input exits 2, references are reused or re-rendered saying so."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from shadecheck.scenes.loader import builtin_names, load_scene
from shadecheck.validation.cli.main import main
from shadecheck.validation.engines import ENGINES, EngineUnavailable, engine_names, render_with
from tests.support import need_raster


@pytest.fixture(autouse=True)
def registered_engines():
    """Import the optional engines now, so a test's stand-in for one is not re-registered over."""
    engine_names()


def validate(tmp_path, *args, store=None):
    """Run validate in this process (one worker, so monkeypatches apply) into tmp_path/report."""
    argv = ["validate", *args, "--report", str(tmp_path / "report"), "--store", str(store or tmp_path / "store"),
            "--workers", "1"]
    return main(argv)


def summary(tmp_path) -> dict:
    return json.loads((tmp_path / "report" / "summary.json").read_text())


@pytest.mark.library
def test_the_built_in_library_passes_with_the_software_rasterizer(tmp_path, capsys, library_store):
    need_raster()
    # a quarter of each scene's size in each direction: ties and rounding only, at any size
    code = validate(tmp_path, "--engines", "raster", "--json", "--width", "80", "--height", "60",
                    store=library_store)
    out = capsys.readouterr().out
    data = json.loads(out)
    assert code == 0, [r["message"] for r in data["results"] if r["status"] != "pass"]
    assert data == summary(tmp_path)  # --json prints exactly what summary.json holds
    rows = data["results"]
    assert [(r["scene"], r["shading"]) for r in rows] == [
        (s, m) for s in builtin_names() for m in ("flat", "gouraud", "phong")]
    for r in rows:
        c = r["comparison"]
        # One tight gate for every mode, from the defaults (no scene documents an envelope any more).
        assert c["tolerances"]["fail"] == 0.005 and c["tolerances"]["failpercent"] == 0.2
        assert set(c["tolerances"]["origin"].values()) == {f"default {r['shading']}"}
        assert c["beauty"]["max_error"] < 1e-3 or c["beauty"]["percent_over_fail"] == 0, r["id"]
        assert c["terms"]["diffuse"]["negative_pixels"] == 0
        # and beside it, always, the approximation: how far the mode is from the truth
        a = c["approximation"]
        assert a is not None and a["gated"] is False and a["labels"]["role"] == "approximation"
    by = {(r["scene"], r["shading"]): r["comparison"] for r in rows}
    g = by[("lowpoly", "gouraud")]
    assert g["beauty"]["max_error"] < 1e-4  # Gouraud computed correctly …
    assert g["approximation"]["beauty"]["max_abs"] > 0.5  # … misses the highlight: the approximation's cost
    assert g["approximation"]["attribution"]["dominant"] == "interior"
    assert g["approximation"]["attribution"]["cause"].startswith("Gouraud interpolation")
    assert by[("lowpoly", "flat")]["approximation"]["attribution"]["cause"].startswith("flat shading: facets")
    assert by[("lowpoly", "phong")]["approximation"]["beauty"]["max_abs"] < 1e-3
    # shadows are part of the approximation: spheres casts them, its verdicts are judged without them
    spheres = by[("spheres", "phong")]
    assert not spheres["reference_has_shadows"] and spheres["approximation"]["reference_has_shadows"]
    assert spheres["approximation"]["shadow_effect"]["shadowed_pixels"] > 0
    assert spheres["approximation"]["attribution"]["dominant"] == "shadowed"


def broken_direct_terms(normal, to_viewer, to_light, incident, surface, specular=True, blinn=False):
    """The shared equation with the max(0, ·) on N·L dropped: light from behind the surface subtracts."""
    from shadecheck.shading.illumination import direct_terms, n_dot_l

    cos_theta = n_dot_l(normal, to_light)
    diffuse = (incident * surface.kd * cos_theta[..., None]).astype(np.float32)
    _, spec = direct_terms(normal, to_viewer, to_light, incident, surface, specular=specular, blinn=blinn)
    return diffuse, spec


def broken_shader():
    """The numpy rasterizer's Shader with :func:`broken_direct_terms` (the reference keeps the real one)."""
    from shadecheck.shading.shade import Shader

    class BrokenShader(Shader):
        direct_terms = staticmethod(broken_direct_terms)

    return BrokenShader


def test_a_broken_shader_fails_validation_with_interior_diffuse_attribution(tmp_path, monkeypatch, capsys):
    need_raster()
    import shadecheck.raster.software as raster_software

    monkeypatch.setattr(raster_software, "Shader", broken_shader())
    code = validate(tmp_path, "spheres", "--engines", "raster", "--width", "96", "--height", "72")
    out = capsys.readouterr().out
    assert code == 1
    rows = {r["shading"]: r for r in summary(tmp_path)["results"]}
    assert {m: r["status"] for m, r in rows.items()} == {"flat": "fail", "gouraud": "fail", "phong": "fail"}
    phong = rows["phong"]["comparison"]
    a = phong["attribution"]
    assert a["dominant"] == "interior" and a["term"] == "diffuse"
    assert a["negative_pixels"]["diffuse"] > 50
    assert "missing max(0, N·L)" in a["cause"]
    assert phong["terms"]["specular"]["rmse"] < 1e-5  # the specular term is still right
    assert any("negative diffuse values" in f for f in phong["failures"])
    assert "FAIL        spheres    raster   phong" in out
    assert "1 fail" not in out and "3 fail" in out


def test_an_unavailable_engine_is_a_row_not_a_crash(tmp_path, monkeypatch, capsys):
    need_raster()

    def no_egl(scene, **kwargs):
        raise EngineUnavailable("no EGL display (libEGL missing)")

    monkeypatch.setitem(ENGINES, "gl", no_egl)
    code = validate(tmp_path, "lowpoly", "--engines", "raster,gl", "--shading", "phong",
                    "--width", "48", "--height", "48")
    out = capsys.readouterr().out
    assert code == 0
    data = summary(tmp_path)
    assert data["counts"] == {"pass": 1, "fail": 0, "unavailable": 1, "error": 0}
    gl = data["results"][1]
    assert gl["status"] == "unavailable" and gl["message"] == "engine gl unavailable: no EGL display (libEGL missing)"
    assert "UNAVAILABLE lowpoly    gl" in out
    page = (tmp_path / "report" / "index.html").read_text()
    assert '<tr class="unavailable"' in page and "no EGL display" in page

    # nothing at all could run: that is not a pass
    code = validate(tmp_path, "lowpoly", "--engines", "gl", "--shading", "phong", "--width", "48", "--height", "48")
    assert code == 1 and "no comparison could run" in capsys.readouterr().out


def test_a_crashing_engine_is_an_error_row(tmp_path, monkeypatch):
    def crash(scene, **kwargs):
        raise ZeroDivisionError("bug in the engine")

    monkeypatch.setitem(ENGINES, "gl", crash)
    code = validate(tmp_path, "lowpoly", "--engines", "gl,raytrace", "--shading", "phong",
                    "--width", "32", "--height", "32")
    assert code == 1
    rows = summary(tmp_path)["results"]
    assert [r["status"] for r in rows] == ["error", "pass"]
    assert rows[0]["message"] == "gl render failed: ZeroDivisionError: bug in the engine"
    assert "ZeroDivisionError" in rows[0]["traceback"]


@pytest.mark.parametrize("args, message", [
    (["--engines", "raster,vulkan"], "--engines: unknown engine 'vulkan'"),
    (["--shading", "phong,blinn"], "--shading: unknown shading mode 'blinn'"),
    (["--engines", ","], "--engines: expected a comma-separated list"),
    (["no-such-scene"], "no-such-scene: no such scene file or built-in scene"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, args, message):
    code = validate(tmp_path, *args)
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith(f"shadecheck: {message}") and err.count("\n") == 1
    assert not (tmp_path / "report").exists()  # nothing rendered, nothing written


def test_a_bad_validation_table_exits_2_naming_the_field(tmp_path, capsys, scene_file):
    text = (load_scene("lowpoly").path.read_text() + "\n[validation.phong]\nfailpercent = 150\n")
    path = scene_file(text, "lowpoly.toml")
    code = validate(tmp_path, str(path))
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip() == (f"shadecheck: {path}: validation.phong.failpercent: "
                           "expected a number in [0, 100], got 150")


def test_references_are_reused_and_a_stale_one_is_re_rendered_saying_so(tmp_path, capsys, scene_file):
    text = load_scene("lowpoly").path.read_text()
    path = scene_file(text, "lowpoly.toml")
    store = tmp_path / "refs"
    args = (str(path), "--engines", "raytrace", "--width", "40", "--height", "40")
    assert validate(tmp_path, *args, store=store) == 0
    assert "reference lowpoly/local: missing, rendered" in capsys.readouterr().err
    assert validate(tmp_path, *args, store=store) == 0
    assert "reference" not in capsys.readouterr().err  # reused silently ...
    refs = summary(tmp_path)["results"][0]["references"]
    assert [(r["variant"], r["state"]) for r in refs] == [("local", "current")]  # ... but recorded
    stored = next(store.rglob("*.exr")).read_bytes()

    path.write_text(text.replace("intensity = 1.0", "intensity = 0.9"))
    assert validate(tmp_path, *args, store=store) == 0
    err = capsys.readouterr().err
    assert "reference lowpoly/local: STALE (the scene file or its meshes changed" in err
    assert "run with --update to rewrite it" in err
    assert next(store.rglob("*.exr")).read_bytes() == stored
    assert validate(tmp_path, *args, "--update", store=store) == 0
    assert "re-rendered" in capsys.readouterr().err and "rewritten" in summary(tmp_path)["results"][0][
        "references"][0]["message"]
    assert next(store.rglob("*.exr")).read_bytes() != stored


def test_crosscheck_missing_is_reported_not_fatal(tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "shadecheck.validation.groundtruth.crosscheck", None)
    code = validate(tmp_path, "lowpoly", "--engines", "raytrace", "--crosscheck", "--width", "32", "--height", "32")
    out = capsys.readouterr().out
    assert code == 0
    xc = summary(tmp_path)["crosschecks"]
    assert [(x["scene"], x["status"]) for x in xc] == [("lowpoly", "unavailable")]
    assert "UNAVAILABLE lowpoly    crosscheck" in out
    assert "Mitsuba cross-check" in (tmp_path / "report" / "index.html").read_text()


@pytest.mark.parametrize("name", ["spheres", "cornell"])
def test_raster_phong_equals_the_reference_through_the_plugin(shadecheck_compare, name):
    need_raster()
    scene = load_scene(name)
    scene = scene.with_overrides(width=scene.camera.width // 4, height=scene.camera.height // 4)
    result = shadecheck_compare(render_with("raster", scene, shading="phong"), reference=scene)
    assert result.labels["shading"] == "phong" and result.tolerances.fail == 0.005
    assert result.attribution.regions["interior"].failing_pixels == 0


def test_a_broken_gl_shader_fails_validation_too(tmp_path, monkeypatch):
    from pathlib import Path

    import shadecheck.raster.gl as raster_gl

    source = (Path(raster_gl.__file__).parent / "shaders" / "phong_lighting.glsl").read_text()
    assert "max(cos_theta, 0.0)" in source
    broken = {"phong_lighting.glsl": source.replace("max(cos_theta, 0.0)", "cos_theta")}

    def gl_broken(scene, *, shading=None, progress=None, **kwargs):
        return raster_gl.render(scene, shading=shading or "phong", progress=progress, shader_overrides=broken)

    try:
        gl_broken(load_scene("lowpoly").with_overrides(width=8, height=8))
    except EngineUnavailable as exc:
        from tests.support import skip_optional

        skip_optional(f"OpenGL through EGL is unavailable: {exc}")
    monkeypatch.setitem(ENGINES, "gl", gl_broken)
    code = validate(tmp_path, "spheres", "--engines", "gl", "--shading", "phong", "--width", "96", "--height", "72")
    assert code == 1
    row = summary(tmp_path)["results"][0]
    a = row["comparison"]["attribution"]
    assert row["status"] == "fail" and a["dominant"] == "interior" and a["term"] == "diffuse"
    assert "missing max(0, N·L)" in a["cause"]


def test_cost_sweep_goes_into_the_report_and_the_summary(tmp_path, capsys):
    code = validate(tmp_path, "cornell", "--engines", "raytrace", "--shading", "phong", "--cost", "--cost-quick",
                    "--width", "24", "--height", "24")
    assert code == 0
    costs = summary(tmp_path)["costs"]
    assert [c["scene"] for c in costs] == ["cornell"]
    methods = {m["method"] for m in costs[0]["measurements"]}
    assert {"raytrace sampled", "raytrace analytic"} <= methods
    assert all(m["seconds"] > 0 and np.isfinite(m["error"]) for m in costs[0]["measurements"])
    assert costs[0]["slopes"]["raytrace sampled"] < -0.3  # converges
    page = (tmp_path / "report" / "index.html").read_text()
    assert "What accuracy costs in time" in page and "cost/cornell/cost.png" in page
    assert (tmp_path / "report" / "cost" / "cornell" / "cost.png").stat().st_size > 1000
    assert Path(costs[0]["plot"]) == (tmp_path / "report" / "cost" / "cornell" / "cost.png").resolve()
