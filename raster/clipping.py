"""Near-plane clipping of camera-space triangles (vectorized, crack-free along shared edges).

A triangle that crosses the plane ``forward = near`` would project through the camera's
centre and come out inverted; it is cut at the plane instead. Triangles entirely in front
pass untouched, triangles entirely behind are dropped. A new vertex on an edge is always
computed from the edge's inside endpoint toward its outside endpoint, so the two triangles
that share the edge compute bit-identical points and the clipped mesh stays watertight.

Vertices are component-major, ``(component, corner, triangle)``, so that every arithmetic
operation runs over one long contiguous array of triangles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ClippedTriangles:
    """Camera-space triangles all in front of the near plane.

    vertices : (3, 3, T) float64, (component: right, up, forward; corner; triangle), forward ≥ near;
    source : (T,) int64, the input triangle each came from (a clipped one gives one or two).
    """

    vertices: np.ndarray
    source: np.ndarray


def _cut(inside: np.ndarray, outside: np.ndarray, near: float) -> np.ndarray:
    """Points (3, N) where edges from ``inside`` to ``outside`` (3, N) cross ``forward = near``."""
    t = (near - inside[2]) / (outside[2] - inside[2])
    p = inside + t * (outside - inside)
    p[2] = near  # exactly on the plane, not a rounding error behind it
    return p


def _rotated(cam: np.ndarray, tris: np.ndarray, first: np.ndarray) -> np.ndarray:
    """Corners of ``tris`` cyclically shifted to start at corner ``first`` (keeps the winding): (3, 3, N)."""
    order = (first[None, :] + np.arange(3)[:, None]) % 3  # (corner, N)
    return cam[:, order, tris[None, :]]


def clip_near(cam: np.ndarray, near: float) -> ClippedTriangles:
    """Clip triangles against the near plane.

    Parameters
    ----------
    cam : (3, 3, F) float64
        Camera-space vertices, component-major.
    near : float
        Forward distance of the clipping plane (> 0).

    Returns
    -------
    ClippedTriangles
        Untouched triangles first (in input order), then the pieces of clipped ones. When
        nothing needs clipping the input array itself is returned, without a copy.
    """
    inside = cam[2] >= near  # (corner, F)
    count = inside.sum(axis=0)
    if (count == 3).all():
        return ClippedTriangles(cam, np.arange(cam.shape[2], dtype=np.int64))
    whole = np.flatnonzero(count == 3)
    parts = [cam[:, :, whole]]
    sources = [whole]

    # One corner inside: rotate it to the front and keep the tip of the triangle.
    one = np.flatnonzero(count == 1)
    if one.size:
        v = _rotated(cam, one, np.argmax(inside[:, one], axis=0))
        a, b, c = v[:, 0], v[:, 1], v[:, 2]  # a inside, b and c outside
        parts.append(np.stack([a, _cut(a, b, near), _cut(a, c, near)], axis=1))
        sources.append(one)

    # Two corners inside: rotate the outside one to the back; the quad a, b, bc, ac is two triangles.
    two = np.flatnonzero(count == 2)
    if two.size:
        v = _rotated(cam, two, (np.argmin(inside[:, two], axis=0) + 1) % 3)
        a, b, c = v[:, 0], v[:, 1], v[:, 2]  # a, b inside, c outside
        bc, ac = _cut(b, c, near), _cut(a, c, near)
        parts.append(np.stack([a, b, bc], axis=1))
        parts.append(np.stack([a, bc, ac], axis=1))
        sources += [two, two]
    return ClippedTriangles(np.concatenate(parts, axis=2), np.concatenate(sources).astype(np.int64))
