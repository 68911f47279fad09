"""Lambert's polygon formula and the exact point/directional irradiance, against independent numbers."""

from __future__ import annotations

import numpy as np
import pytest

from shadecheck.shading.polygon_irradiance import (
    directional_irradiance,
    parallelogram,
    point_irradiance,
    polygon_irradiance,
)

WHITE = np.ones(3)


def brute_force(x, n, corner, e1, e2, radiance=1.0, k=600):
    """∫ L cosθ_r cosθ_l / d² dA over the parallelogram by the midpoint rule (k² cells)."""
    s = (np.arange(k) + 0.5) / k
    u, v = (a.reshape(-1, 1) for a in np.meshgrid(s, s))
    p = corner + u * e1 + v * e2
    cross = np.cross(e1, e2)
    area = np.linalg.norm(cross)
    nl = cross / area
    w = p - x
    d = np.linalg.norm(w, axis=1)
    w = w / d[:, None]
    cos_r = np.maximum(0.0, w @ n)
    cos_l = np.maximum(0.0, -(w @ nl))
    return radiance * np.sum(cos_r * cos_l / d**2) * area / k**2


CEILING = dict(corner=np.array([-0.5, 2.0, -0.5]), e1=np.array([1.0, 0.0, 0.0]), e2=np.array([0.0, 0.0, 1.0]))


def ceiling_polygon():
    return parallelogram(CEILING["corner"], CEILING["e1"], CEILING["e2"])  # normal e1 × e2 = −y


def test_parallelogram_vertex_order_gives_edge1_cross_edge2():
    poly = parallelogram([0, 0, 0], [2, 0, 0], [0, 3, 0])
    np.testing.assert_array_equal(poly, [[0, 0, 0], [2, 0, 0], [2, 3, 0], [0, 3, 0]])
    newell = 0.5 * np.cross(poly, np.roll(poly, -1, axis=0)).sum(axis=0)
    np.testing.assert_allclose(newell, np.cross([2, 0, 0], [0, 3, 0]))


def test_centred_square_matches_closed_form():
    # A square of side 2a at height h straight above the receiver, facing it:
    # E = L · 4·a / sqrt(a²+h²) · atan(a / sqrt(a²+h²))   (classic view-factor closed form ×π)
    a, h = 0.5, 2.0
    x = np.zeros((1, 3))
    e = polygon_irradiance(x, [[0, 1, 0]], ceiling_polygon(), [2.0, 1.0, 0.5])
    r = np.hypot(a, h)
    exact = 4 * a / r * np.arctan(a / r)
    np.testing.assert_allclose(e[0], exact * np.array([2.0, 1.0, 0.5]), rtol=1e-12)


def test_matches_brute_force_integration_for_random_receivers():
    rng = np.random.default_rng(7)
    x = rng.normal(size=(40, 3)) * 1.2
    x[:, 1] = rng.uniform(-1.0, 1.95, size=40)
    n = rng.normal(size=(40, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    e = polygon_irradiance(x, n, ceiling_polygon(), WHITE)[:, 0]
    ref = np.array([brute_force(x[i], n[i], CEILING["corner"], CEILING["e1"], CEILING["e2"]) for i in range(40)])
    assert (ref > 1e-3).sum() >= 10  # the sample really contains lit receivers
    np.testing.assert_allclose(e, ref, rtol=2e-4, atol=2e-6)


def test_receiver_straddling_the_lights_plane_is_clipped_to_its_horizon():
    # A wall receiver (normal +x) at x = 0, the light's plane cuts through its tangent plane:
    # only the half of the square with x > 0 is above the horizon.
    corner, e1, e2 = np.array([-0.5, 1.0, -0.5]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    poly = parallelogram(corner, e1, e2)
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.3, 0.2], [0.0, 0.9, -0.1]])
    nrm = np.tile([1.0, 0.0, 0.0], (3, 1))
    e = polygon_irradiance(pts, nrm, poly, WHITE)[:, 0]
    ref = np.array([brute_force(p, nrm[0], corner, e1, e2, k=1000) for p in pts])
    np.testing.assert_allclose(e, ref, rtol=5e-4)
    # Clipping at the horizon must give exactly the visible half as a polygon of its own
    # (unclipped, Lambert's sum would count the hidden half negatively).
    half = parallelogram([0.0, 1.0, -0.5], [0.5, 0.0, 0.0], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(e, polygon_irradiance(pts, nrm, half, WHITE)[:, 0], rtol=1e-12)


def test_receiver_in_or_behind_the_lights_plane_gets_nothing():
    pts = np.array([[0.0, 2.0, 0.0], [0.2, 2.0, 3.0], [0.0, 2.5, 0.0], [3.0, 4.0, 1.0]])
    normals = np.array([[0, -1, 0], [0, -1, 0], [0, -1, 0], [0, -1, 0]], float)
    np.testing.assert_array_equal(polygon_irradiance(pts, normals, ceiling_polygon(), WHITE), 0.0)


def test_edge_on_light_and_receiver_facing_away_give_zero():
    # The light's plane contains the receiver: it is seen exactly edge-on.
    pts = np.array([[3.0, 2.0, 0.0], [-1.0, 2.0, 2.0]])
    assert np.all(polygon_irradiance(pts, [[-1, 0, 0], [0, 0, -1]], ceiling_polygon(), WHITE) == 0)
    # The receiver's normal points away from the light: the whole polygon is below the horizon.
    assert np.all(polygon_irradiance(np.zeros((1, 3)), [[0, -1, 0]], ceiling_polygon(), WHITE) == 0)
    # Receiver tangent plane containing the light (light edge-on for the receiver): 0 too.
    assert polygon_irradiance([[0.0, 2.0 - 1e-9, 2.0]], [[0, 0, -1]], ceiling_polygon(), WHITE)[0, 0] < 1e-8


def test_small_far_square_tends_to_the_point_light_limit():
    # A square of side s at distance D has intensity I = L·A·cosθ_l; its irradiance → I·cosθ_r/D².
    s, radiance = 1e-3, np.array([3.0, 2.0, 1.0])
    centre = np.array([0.7, 5.0, -0.4])
    normal_dir = np.array([0.0, -1.0, 0.2])
    normal_dir /= np.linalg.norm(normal_dir)
    t1 = np.cross(normal_dir, [1.0, 0.0, 0.0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(normal_dir, t1)  # t1 × t2 = normal_dir
    e1, e2 = s * t1, s * t2
    assert np.allclose(np.cross(e1, e2) / s**2, normal_dir)
    poly = parallelogram(centre - (e1 + e2) / 2, e1, e2)
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.3]])
    n = np.array([[0.0, 1.0, 0.0], [0.3, 0.9, -0.2]])
    e = polygon_irradiance(x, n, poly, radiance)
    to_light = centre - x
    cos_l = -(to_light / np.linalg.norm(to_light, axis=1, keepdims=True)) @ normal_dir
    intensity = radiance[None] * (s * s * cos_l)[:, None]
    limit = np.stack([point_irradiance(x[i:i + 1], n[i:i + 1], centre, intensity[i])[0] for i in range(2)])
    np.testing.assert_allclose(e, limit, rtol=1e-6)


def test_vertex_order_selects_the_emitting_side():
    poly = ceiling_polygon()
    below = polygon_irradiance(np.zeros((1, 3)), [[0, 1, 0]], poly, WHITE)[0, 0]
    assert below > 0.1
    # Reversed order: it now emits upward, so the same receiver is behind it.
    assert polygon_irradiance(np.zeros((1, 3)), [[0, 1, 0]], poly[::-1], WHITE)[0, 0] == 0
    above = polygon_irradiance([[0.0, 4.0, 0.0]], [[0, -1, 0]], poly[::-1], WHITE)[0, 0]
    np.testing.assert_allclose(above, below, rtol=1e-12)  # symmetric placement, same value


def test_vectorized_equals_one_point_at_a_time_and_normals_are_normalized():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(25, 3))
    n = rng.normal(size=(25, 3))
    batch = polygon_irradiance(x, n * 3.0, ceiling_polygon(), WHITE)
    single = np.concatenate([polygon_irradiance(x[i:i + 1], n[i:i + 1], ceiling_polygon(), WHITE) for i in range(25)])
    np.testing.assert_allclose(batch, single, rtol=1e-13, atol=0)


def test_a_triangle_and_its_halves_add_up():
    tri = np.array([[0.0, 2.0, 0.0], [1.0, 2.0, 0.0], [0.0, 2.0, 1.0]])  # (v1−v0)×(v2−v0) = −y
    mid = (tri[1] + tri[2]) / 2
    x = np.array([[0.2, 0.0, 0.3], [2.0, 1.0, -1.0]])
    n = np.array([[0.0, 1.0, 0.0], [-0.6, 0.8, 0.0]])
    whole = polygon_irradiance(x, n, tri, WHITE)
    parts = polygon_irradiance(x, n, np.stack([tri[0], tri[1], mid]), WHITE) + \
        polygon_irradiance(x, n, np.stack([tri[0], mid, tri[2]]), WHITE)
    assert whole[0, 0] > 0
    np.testing.assert_allclose(whole, parts, rtol=1e-12)


def test_point_irradiance_is_inverse_square_cosine_and_one_sided():
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    n = np.tile([0.0, 1.0, 0.0], (3, 1))
    e = point_irradiance(x, n, [0.0, 2.0, 0.0], [4.0, 2.0, 1.0])
    np.testing.assert_allclose(e[0], [1.0, 0.5, 0.25])
    d2 = 1 + 4
    np.testing.assert_allclose(e[1], np.array([4.0, 2.0, 1.0]) * (2 / np.sqrt(d2)) / d2)
    np.testing.assert_allclose(e[2], np.array([4.0, 2.0, 1.0]) / 9)
    assert np.all(point_irradiance(x, -n, [0.0, 2.0, 0.0], WHITE) == 0)
    np.testing.assert_allclose(point_irradiance(x[:1], n[:1], [0, 2, 0], WHITE, (1.0, 0.0, 0.0)), [[1, 1, 1]])


def test_directional_irradiance_is_cosine_and_one_sided():
    n = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    e = directional_irradiance(n, [0.0, -2.0, -2.0], [1.0, 2.0, 3.0])  # normalized inside
    np.testing.assert_allclose(e, [[np.sqrt(0.5) * c for c in (1, 2, 3)], [0, 0, 0], [0, 0, 0]])


def test_rejects_a_degenerate_polygon_shape():
    with pytest.raises(ValueError):
        polygon_irradiance(np.zeros((1, 3)), [[0, 1, 0]], np.zeros((2, 3)), WHITE)
