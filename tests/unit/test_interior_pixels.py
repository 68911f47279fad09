"""No interior pixel excused (issue 24.5): the ``failpercent`` allowance covers only pixels at an edge, a
silhouette or a tie; one interior pixel over ``fail`` fails the verdict, and the line says how many and where."""

from __future__ import annotations

import numpy as np
import pytest

import shadecheck
from shadecheck.shading.image_io import RenderImage
from shadecheck.validation.comparison.compare import as_inputs, compare, gate
from shadecheck.validation.comparison.tolerances import Tolerances

W, H = 32, 24
EDGE_X = 10  # the column whose centres lie within a pixel of a (mesh-internal) triangle edge
TOL = Tolerances(fail=0.005, failpercent=0.2, hardfail=1.0)


def image(beauty: np.ndarray, edges: bool = True) -> RenderImage:
    zeros = np.zeros_like(beauty)
    distance = np.full((H, W), np.inf, np.float32)
    distance[:, EDGE_X] = 0.3
    return RenderImage(beauty, beauty.copy(), zeros, zeros.copy(), np.ones((H, W), np.float32),
                       edge_distance=distance if edges else None)


IDS = np.zeros((H, W), np.int32)  # one object everywhere: what the pixel centres see


def pair(x: int, y: int, edges: bool = True) -> tuple[RenderImage, RenderImage]:
    reference = np.full((H, W, 3), 0.5, np.float32)
    test = reference.copy()
    test[y, x] += 0.05  # one pixel over fail: 1/768 = 0.13 % of the image, inside the 0.2 % allowance
    return image(test, edges=False), image(reference, edges)


def test_an_interior_pixel_over_fail_fails_and_the_line_says_where():
    test, reference = pair(20, 5)
    result = compare(test, reference, tolerances=TOL, object_ids=IDS)
    assert not result.passed
    assert result.beauty.percent_over_fail < TOL.failpercent  # the share alone would have passed
    assert result.interior_over_fail["pixels"] == 1
    assert result.interior_over_fail["first"] == [[20, 5]] and result.interior_over_fail["box"] == [20, 5, 20, 5]
    assert any("1 interior pixel" in f and "x 20, y 5" in f for f in result.failures)
    assert "1 interior pixel over fail" in result.summary() and "first x 20, y 5" in result.summary()
    assert result.to_dict()["interior_over_fail"]["pixels"] == 1


def test_near_a_mesh_internal_edge_is_still_interior():
    # a centre within a pixel of a triangle edge shows a decided triangle: no tie, no silhouette, no excuse
    test, reference = pair(EDGE_X, 5)
    result = compare(test, reference, tolerances=TOL, object_ids=IDS)
    assert not result.passed and result.interior_over_fail["first"] == [[EDGE_X, 5]]


def test_an_object_silhouette_is_within_the_allowance():
    test, reference = pair(20, 5)
    ids = np.zeros((H, W), np.int32)
    ids[:, 21:] = 1  # another object seen from the next column on
    result = compare(test, reference, tolerances=TOL, object_ids=ids)
    assert result.passed and result.interior_over_fail is None
    assert result.beauty.pixels_over_fail == 1


def test_a_tie_pixel_is_excused():
    test, reference = pair(20, 5)
    ties = np.zeros((H, W), bool)
    ties[5, 20] = True
    assert compare(test, reference, tolerances=TOL, exempt=ties, object_ids=IDS).passed


def test_a_coverage_silhouette_is_excused():
    test, reference = pair(20, 5)
    reference.alpha[5:, 21:] = 0.0  # the reference's coverage ends next to the pixel: a silhouette
    assert compare(test, reference, tolerances=TOL, object_ids=IDS).interior_over_fail is None


def test_without_the_references_geometry_the_allowance_is_as_before():
    test, reference = pair(20, 5, edges=False)
    assert compare(test, reference, tolerances=TOL, object_ids=IDS).passed


def test_an_approximation_is_not_held_to_the_rule():
    test, reference = pair(20, 5)
    assert compare(test, reference, tolerances=TOL, role="approximation", object_ids=IDS).interior_over_fail is None


def test_without_the_objects_at_the_centres_the_allowance_is_as_before():
    test, reference = pair(20, 5)
    assert compare(test, reference, tolerances=TOL).passed  # no object ids, no scene: silhouettes unknown


def test_the_cheap_gate_of_identification_holds_the_same_rule():
    test, reference = pair(20, 5)
    failures, _ = gate(as_inputs(test, "test"), reference, TOL, silhouettes=np.zeros((H, W), bool))
    assert any("interior pixel" in f for f in failures)
    assert gate(as_inputs(test, "test"), reference, TOL)[0] == []  # silhouettes unknown
    silhouettes = np.zeros((H, W), bool)
    silhouettes[5, 20] = True  # what the verdict's edge region says
    assert gate(as_inputs(test, "test"), reference, TOL, silhouettes=silhouettes)[0] == []


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    scene = shadecheck.load_scene("spheres", width=64, height=48)
    return scene, shadecheck.render(scene, "raster", shading="phong"), tmp_path_factory.mktemp("store")


def test_a_planted_interior_error_in_a_real_render_fails(rendered):
    scene, result, store = rendered
    clean = shadecheck.compare(result, scene, store=store, identify="none")
    assert clean.passed and clean.interior_over_fail is None
    from shadecheck.validation.api import compare_detailed  # its model reference's edge distances: the interior

    model = compare_detailed(result, scene, store=store, identify="none").reference
    interior = np.isinf(model.edge_distance) & (model.alpha == 1)
    ys, xs = np.nonzero(interior)
    y, x = int(ys[len(ys) // 2]), int(xs[len(xs) // 2])
    planted = result.image.beauty.copy()
    planted[y, x] += 0.02
    verdict = shadecheck.compare(planted, scene, shading="phong", store=store, identify="none")
    assert not verdict.passed and verdict.interior_over_fail["first"] == [[x, y]]
