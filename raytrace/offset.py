"""Shadow-ray ends that neither self-intersect (acne) nor tunnel through walls (leaks).

A hit point computed in float32 is off its triangle's plane by a few units in the last place
(ulp) of the triangle's largest coordinate, whatever the scene's scale or position. So the
origin moves along the geometric normal, on the side being shaded, by a fixed number of
those ulps: scale-free (the same at 1e-4 and at 1e6) and far thinner than any wall.
The far end stops a few ulps short of the light, so a surface the light sits
on does not shadow it, while a wall just in front of the light still does.
"""

from __future__ import annotations

import numpy as np

from shadecheck.scenes.geometry import TriangleGeometry

OFFSET_ULPS = 32  # hit-point error is a few ulps; 32 leaves a wide margin and is still ~4e-6 relative
# The light's end needs less: its position is exact, only Embree's t (a few ulps) is uncertain.
# A wall nearer the light than this is indistinguishable from a surface the light sits on.
TFAR_ULPS = 8


def face_offsets(geometry: TriangleGeometry) -> np.ndarray:
    """Per-triangle offset distance: (F,) float32, ``OFFSET_ULPS`` ulps of its largest coordinate."""
    if geometry.triangle_count == 0:
        return np.zeros(0, np.float32)
    # The largest coordinate of a triangle is the largest of its corners' largest: one max per vertex,
    # then three gathers (exact, like any max), not nine columns per face.
    a = np.abs(geometry.vertices)
    per_vertex = np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])
    f = geometry.faces
    largest = np.maximum(np.maximum(np.take(per_vertex, f[:, 0]), np.take(per_vertex, f[:, 1])),
                         np.take(per_vertex, f[:, 2]))
    return _ulps(largest)


def _ulps(largest: np.ndarray) -> np.ndarray:
    return (OFFSET_ULPS * np.spacing(np.maximum(largest, np.float32(1e-30)))).astype(np.float32)


def offset_origins(points: np.ndarray, geometric_normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Move points (M, 3) along unit geometric normals (M, 3), facing the shaded side, by offsets (M,)."""
    return (points + geometric_normals * offsets[:, None]).astype(np.float32)


def shadow_gap(reach: np.ndarray) -> np.ndarray:
    """How far short of the light a shadow ray stops: ``TFAR_ULPS`` ulps of ``reach``, (N,) float64.

    ``reach`` (N,) bounds the coordinates of the light sample (|origin|∞ + distance will do).
    """
    return TFAR_ULPS * np.spacing(np.asarray(reach, np.float64).astype(np.float32)).astype(np.float64)


def shadow_tfar(origins: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """Shadow-ray lengths that stop :func:`shadow_gap` short of the light: (N,) float32.

    Parameters
    ----------
    origins : (N, 3) float32
        Shadow-ray origins.
    distance : (N,) float
        Distance to the light sample along the (unit) ray direction; ``inf`` for directional lights.
    """
    distance = np.asarray(distance, np.float32)
    finite = np.isfinite(distance)
    if not finite.any():  # directional lights: rays to infinity
        return np.full(len(distance), np.inf, np.float32)
    o = np.abs(origins)
    # Column-wise max and float32 throughout: this runs for every shadow ray.
    reach = np.maximum(np.maximum(o[:, 0], o[:, 1]), o[:, 2]) + np.where(finite, distance, np.float32(0))
    gap = np.float32(TFAR_ULPS) * np.spacing(reach)
    return np.where(finite, np.maximum(distance - gap, np.float32(0)), np.float32(np.inf)).astype(np.float32)
