"""``shadecheck cost``: sweeps, errors against references, slopes, Pareto frontier, JSON and plot."""

from __future__ import annotations

import json

import numpy as np
import pytest

from shadecheck.scenes.loader import LIBRARY, load_scene
from shadecheck.validation.cli.main import main
from shadecheck.validation.performance.cost import CostResult, Measurement, relative_rmse, run_cost


@pytest.fixture(scope="module")
def cornell_cost(tmp_path_factory):
    out = tmp_path_factory.mktemp("cost")
    return run_cost(load_scene("cornell"), ["area-samples"], quick=True, out_dir=out, progress=False)


def test_area_sample_sweep_times_and_errors(cornell_cost):
    r = cornell_cost
    assert (r.width, r.height) == (40, 40)
    for method in ("raytrace sampled", "raytrace analytic"):
        pts = r.of(method)
        assert [m.setting for m in pts] == [1, 4, 16]
        assert all(len(m.runs) >= 3 and m.seconds == sorted(m.runs)[1] and m.seconds > 0 for m in pts)
        errors = [m.error for m in pts]
        assert errors[0] > errors[1] > errors[2] > 0, errors
        # error ~ samples^slope: fitted on the same points, negative, and stratified beats −0.5
        assert -1.5 < r.slopes[method] < -0.5
    sampled, analytic = r.of("raytrace sampled"), r.of("raytrace analytic")
    assert all(a.error < 0.8 * s.error for a, s in zip(analytic, sampled))
    assert list(r.references) == ["raytrace analytic, 256 area samples"]


def test_outputs_json_and_plot(cornell_cost):
    d = json.loads(open(cornell_cost.json_path).read())
    assert d["scene"] == "cornell" and len(d["measurements"]) == 6
    assert set(d["slopes"]) == {"raytrace sampled", "raytrace analytic"}
    assert d["pareto"] and d["analytic_below_sampled"] in (True, False)
    png = open(cornell_cost.plot_path, "rb").read()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_unshadowed_reference_is_exact(scene_from_toml):
    text = (LIBRARY / "cornell.toml").read_text().replace("shadows = true", "shadows = false")
    scene = scene_from_toml(text)
    r = run_cost(scene, ["area-samples"], quick=True, progress=False)
    assert list(r.references) == ["Lambert (exact)"]
    assert all(m.error == 0 for m in r.of("raytrace analytic"))
    assert all(m.error > 0 for m in r.of("raytrace sampled"))
    assert r.analytic_below_sampled() is True


def test_tessellation_error_falls_with_subdivisions():
    r = run_cost(load_scene("spheres"), ["tessellation"], quick=True, progress=False)
    errors = [m.error for m in r.of("raytrace tessellation")]
    assert len(errors) == 3 and errors[0] > errors[1] > errors[2] > 0


def test_pareto_frontier_and_slope_on_synthetic_points():
    pts = [Measurement("k", "a", n, n, t, [t] * 3, e, "ref", "diffuse")
           for n, t, e in ((1, 1.0, 1.0), (4, 2.0, 0.5), (16, 4.0, 0.25))]
    pts.append(Measurement("k", "b", 1, None, 1.5, [1.5] * 3, 2.0, "ref", "diffuse"))  # dominated
    pts.append(Measurement("k", "b", 2, None, 3.0, [3.0] * 3, 0.1, "ref", "diffuse"))
    r = CostResult("s", 8, 8, True, ["k"], pts)
    assert [(m.method, m.setting) for m in r.pareto()] == [("a", 1), ("a", 4), ("b", 2)]
    assert r.slopes == {"a": pytest.approx(-0.5)}


def test_relative_rmse():
    ref = np.full((2, 2, 3), 2.0, np.float32)
    img = ref.copy()
    img[0, 0] = 4.0
    assert relative_rmse(img, ref) == pytest.approx(np.sqrt(4 * 3 / 12) / 2)
    mask = np.array([[False, True], [True, True]])
    assert relative_rmse(img, ref, mask) == 0.0


def test_cli_json_and_bad_knob(tmp_path, capsys):
    assert main(["cost", "cornell", "--knob", "spp", "--quick", "--json", "--out", str(tmp_path)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [m["setting"] for m in d["measurements"]] == [1, 4, 16]
    assert (tmp_path / "cost.png").is_file()
    with pytest.raises(SystemExit) as exc:
        main(["cost", "cornell", "--knob", "bogus"])
    assert exc.value.code == 2
    with pytest.raises(ValueError, match="unknown knob"):
        run_cost(load_scene("cornell"), ["bogus"], quick=True)
