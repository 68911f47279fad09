"""The exported near and far planes: from what the camera can see, not from the vertices.

Half the nearest vertex depth clips visible geometry wherever a large triangle reaches closer
to the camera than any of its vertices (``hard/grazing``: a 40 × 40 plane of two triangles).
The depth range that matters is that of the triangles clipped to the view frustum — every
pixel's whole footprint, not only its centre: the nearest and farthest points of that clipped
geometry are the nearest and farthest points any pixel can show (a hidden point is behind a
visible one at the same pixel, so the nearest is visible). The planes keep a margin around them.

The extremes of a linear function (depth) over a triangle cut by the five frustum planes lie at
vertices of the cut polygon: the triangle's own vertices inside the frustum, the points where
its edges cross a frustum plane, and the points where the frustum's four corner rays pierce it
(vectorized over all triangles at once).
"""

from __future__ import annotations

import numpy as np

from shadecheck.scenes.geometry import TriangleGeometry
from shadecheck.shading.camera import PinholeCamera
from shadecheck.shading.illumination import MIN_DISTANCE_FRACTION

NEAR_MARGIN = 0.95  # the near plane at this fraction of the nearest visible depth
FAR_MARGIN = 1.05  # the far plane at this multiple of the farthest
_INSIDE_SLACK = 1e-9  # relative slack of the inside test for points computed on a plane


def frustum_depth_range(camera: PinholeCamera, vertices: np.ndarray, faces: np.ndarray,
                        floor: float) -> tuple[float, float] | None:
    """Nearest and farthest camera depth of the triangles within the view frustum (depth ≥ ``floor``).

    Parameters
    ----------
    camera : PinholeCamera
    vertices : (V, 3) world vertices; faces : (F, 3) vertex indices
    floor : float, the smallest depth counted (the frustum's own near limit)

    Returns None when no triangle reaches into the frustum.
    """
    if len(faces) == 0:
        return None
    cam = camera.to_camera_space(np.asarray(vertices, np.float64))[np.asarray(faces, np.int64)]  # (F, 3, 3)
    tx, ty = camera.tan_half_fov * camera.aspect, camera.tan_half_fov

    def planes(p: np.ndarray) -> np.ndarray:  # (..., 3) → (..., 5): ≥ 0 inside each plane
        x, y, z = p[..., 0], p[..., 1], p[..., 2]
        return np.stack([z * tx - x, z * tx + x, z * ty - y, z * ty + y, z - floor], axis=-1)

    def inside(p: np.ndarray) -> np.ndarray:
        scale = np.abs(p).max(axis=-1, keepdims=True) + floor
        return (planes(p) >= -_INSIDE_SLACK * scale).all(axis=-1)

    candidates = [cam.reshape(-1, 3)]
    s = planes(cam)  # (F, 3 corners, 5)
    for k in range(3):  # edge k → k+1 crossing each plane
        a, b = cam[:, k], cam[:, (k + 1) % 3]
        sa, sb = s[:, k], s[:, (k + 1) % 3]  # (F, 5)
        crosses = (sa > 0) != (sb > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(crosses, sa / (sa - sb), np.nan)  # (F, 5)
        candidates.append((a[:, None, :] + t[..., None] * (b - a)[:, None, :]).reshape(-1, 3))
    for sx in (-1.0, 1.0):  # the frustum's corner rays through the triangles
        for sy in (-1.0, 1.0):
            candidates.append(_ray_hits(cam, np.array([sx * tx, sy * ty, 1.0])))
    points = np.concatenate(candidates)
    points = points[np.isfinite(points).all(axis=1)]
    points = points[inside(points)]
    if len(points) == 0:
        return None
    return float(points[:, 2].min()), float(points[:, 2].max())


def _ray_hits(tris: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Points (F, 3) where the ray from the eye along ``direction`` meets each triangle (NaN where it misses)."""
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    e1, e2 = b - a, c - a
    pvec = np.cross(np.broadcast_to(direction, e2.shape), e2)
    det = np.einsum("ij,ij->i", e1, pvec)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        tvec = -a
        u = np.einsum("ij,ij->i", tvec, pvec) * inv
        qvec = np.cross(tvec, e1)
        v = (qvec @ direction) * inv
        t = np.einsum("ij,ij->i", e2, qvec) * inv
    hit = (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return np.where(hit[:, None], t[:, None] * direction, np.nan)


def clip_range(camera: PinholeCamera, geometry: TriangleGeometry) -> tuple[float, float]:
    """Near and far planes that clip nothing the camera can see: the frustum-clipped geometry's depth
    range (:func:`frustum_depth_range`) with a margin; the near plane never below 1e-6 of the extent."""
    floor = MIN_DISTANCE_FRACTION * geometry.extent
    found = frustum_depth_range(camera, geometry.vertices, geometry.faces, floor)
    if found is None:
        return 0.1, 100.0
    nearest, farthest = found
    near = max(NEAR_MARGIN * nearest, floor)
    return near, max(FAR_MARGIN * farthest, 10 * near)
