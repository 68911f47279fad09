"""Exact irradiance from point, directional and uniform polygonal (Lambertian) lights.

Lambert's formula gives the irradiance that a one-sided Lambertian polygon of radiance L_e
casts onto a point x with unit normal n:

    E(x) = L_e / 2 · Σ_edges Θ_i · (n · Γ_i)

where, for the edge from vertex v_i to v_{i+1}, Θ_i is the angle the edge subtends at x and
Γ_i is the unit normal of the plane through x and the edge, oriented so that a polygon seen
from its emitting side contributes positively. The formula holds only for the part of the
polygon above the receiver's tangent plane, so the polygon is clipped against that plane
first (Sutherland–Hodgman against one plane: at most one extra vertex for a convex polygon).

These are the ground truth for the ray tracer's estimators (:mod:`validation.groundtruth.analytic`) and
the basis of the analytic area-light estimator. All arithmetic is float64.
"""

from __future__ import annotations

import numpy as np

# Below this |a × b| the edge's angle/sin ratio is taken from its limit (Θ/sin Θ → 1),
# which avoids 0/0 for a vertex seen along (almost) the same direction as the next one.
_TINY_SIN = 1e-12


def parallelogram(corner, edge1, edge2) -> np.ndarray:
    """The vertices ``corner, corner+e1, corner+e1+e2, corner+e2``: (4, 3) float64.

    In this order the right-hand rule gives the normal ``edge1 × edge2``, the side an
    :class:`scenes.model.AreaLight` emits on.
    """
    c, e1, e2 = (np.asarray(v, np.float64) for v in (corner, edge1, edge2))
    return np.stack([c, c + e1, c + e1 + e2, c + e2])


def _length(v: np.ndarray) -> np.ndarray:
    """|v| of rows (..., 3), x² + y² + z² summed left to right as np.linalg.norm does (same bits),
    without numpy's slow reduction over a length-3 axis."""
    return np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1] + v[..., 2] * v[..., 2])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a × b of (M, 3) arrays with np.cross's arithmetic, without its generic-axis overhead."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _unit_rows(v: np.ndarray) -> np.ndarray:
    length = _length(v)[..., None]
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def _edge_term(a: np.ndarray, b: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Θ·(n·Γ) of the edges from direction a to direction b seen from each point: (M,).

    ``a``, ``b`` (M, 3) are vectors from the receiver to the edge's ends (any length),
    ``n`` (M, 3) unit normals. Γ = (b × a)/|b × a| makes an edge of a polygon that is
    counter-clockwise when seen from the receiver (its normal pointing at the receiver)
    contribute positively.
    """
    a, b = _unit_rows(a), _unit_rows(b)
    cross = _cross(b, a)
    sin = _length(cross)
    cos = np.einsum("ij,ij->i", a, b)
    angle = np.arctan2(sin, cos)
    # Θ/sinΘ is smooth in sin for cos > 0; for cos < 0 with sin → 0 the point lies on the
    # edge itself, where the polygon subtends no solid angle from this side: contribute 0.
    ratio = np.where(sin > _TINY_SIN, angle / np.maximum(sin, _TINY_SIN), np.where(cos > 0, 1.0, 0.0))
    return ratio * np.einsum("ij,ij->i", cross, n)


def polygon_irradiance(points: np.ndarray, normals: np.ndarray, polygon: np.ndarray,
                       radiance) -> np.ndarray:
    """Irradiance from a one-sided, uniform Lambertian convex planar polygon.

    The polygon emits on the side of its normal given by the right-hand rule over the
    vertex order (for :func:`parallelogram` that is ``edge1 × edge2``). Points on or behind
    its plane receive 0; the part of the polygon below a receiver's tangent plane is clipped
    away, so a receiver that the light's plane cuts through gets only what it can see.
    Visibility (occluders) is not considered.

    Parameters
    ----------
    points : (M, 3) float
        Receiver positions.
    normals : (M, 3) float
        Receiver normals (normalized here); the side they point to is the lit side.
    polygon : (P, 3) float
        Vertices in order, P ≥ 3, convex and planar.
    radiance : (3,) float
        Emitted radiance L_e per RGB channel.

    Returns
    -------
    (M, 3) float64
        Irradiance E = ∫ L_e · max(0, n·ω) dω over the polygon's solid angle.
    """
    x = np.asarray(points, np.float64).reshape(-1, 3)
    n = _unit_rows(np.asarray(normals, np.float64).reshape(-1, 3))
    poly = np.asarray(polygon, np.float64)
    if poly.ndim != 2 or poly.shape[1] != 3 or len(poly) < 3:
        raise ValueError(f"expected a (P ≥ 3, 3) polygon, got shape {poly.shape}")
    m, p = len(x), len(poly)
    # Newell's normal: robust for any planar polygon, sign from the vertex order.
    light_normal = 0.5 * np.cross(poly, np.roll(poly, -1, axis=0)).sum(axis=0)
    front = (x - poly[0]) @ light_normal > 0  # one-sided: strictly in front of its plane

    rel = poly[None, :, :] - x[:, None, :]  # (M, P, 3) vertices relative to the receivers
    height = np.einsum("mpc,mc->mp", rel, n)  # signed height above the tangent plane
    total = np.zeros(m)
    exit_point = np.zeros((m, 3))
    entry_point = np.zeros((m, 3))
    crosses = np.zeros(m, bool)
    for i in range(p):  # edges of the polygon; the work inside is vectorized over points
        a, b = rel[:, i], rel[:, (i + 1) % p]
        ha, hb = height[:, i], height[:, (i + 1) % p]
        a_up, b_up = ha > 0, hb > 0
        denom = np.where(a_up != b_up, ha - hb, 1.0)
        crossing = a + (ha / denom)[:, None] * (b - a)  # where the edge meets the tangent plane
        start = np.where(a_up[:, None], a, crossing)
        end = np.where(b_up[:, None], b, crossing)
        visible = a_up | b_up
        total += np.where(visible, _edge_term(start, end, n), 0.0)
        leaving, entering = a_up & ~b_up, ~a_up & b_up
        exit_point = np.where(leaving[:, None], crossing, exit_point)
        entry_point = np.where(entering[:, None], crossing, entry_point)
        crosses |= leaving
    # The clipped polygon closes along the horizon, from where it left to where it re-entered.
    total += np.where(crosses, _edge_term(exit_point, entry_point, n), 0.0)
    e = np.where(front, np.maximum(total, 0.0) * 0.5, 0.0)  # max: rounding on a sliver can go −1e-17
    return e[:, None] * np.asarray(radiance, np.float64).reshape(1, 3)


def point_irradiance(points: np.ndarray, normals: np.ndarray, position, intensity,
                     attenuation=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Irradiance from an isotropic point light: I · max(0, n·l) / (c0 + c1·d + c2·d²).

    Parameters
    ----------
    points, normals : (M, 3) float
    position : (3,) float
    intensity : (3,) float, radiant intensity I per RGB channel
    attenuation : (c0, c1, c2); the default (0, 0, 1) is the physical inverse square law

    Returns
    -------
    (M, 3) float64
    """
    x = np.asarray(points, np.float64).reshape(-1, 3)
    n = _unit_rows(np.asarray(normals, np.float64).reshape(-1, 3))
    to_light = np.asarray(position, np.float64) - x
    d = np.linalg.norm(to_light, axis=-1)
    cos = np.maximum(0.0, np.einsum("ij,ij->i", _unit_rows(to_light), n))
    c0, c1, c2 = (float(c) for c in attenuation)
    denom = c0 + c1 * d + c2 * d * d
    factor = np.divide(cos, denom, out=np.zeros_like(d), where=denom > 0)
    return factor[:, None] * np.asarray(intensity, np.float64).reshape(1, 3)


def directional_irradiance(normals: np.ndarray, direction, intensity) -> np.ndarray:
    """Irradiance from a directional light travelling along ``direction``: E · max(0, −n·dir).

    Parameters
    ----------
    normals : (M, 3) float
    direction : (3,) float, the way the light travels (normalized here)
    intensity : (3,) float, irradiance E on a surface facing the light

    Returns
    -------
    (M, 3) float64
    """
    n = _unit_rows(np.asarray(normals, np.float64).reshape(-1, 3))
    d = np.asarray(direction, np.float64)
    d = d / np.linalg.norm(d)
    cos = np.maximum(0.0, -(n @ d))
    return cos[:, None] * np.asarray(intensity, np.float64).reshape(1, 3)
