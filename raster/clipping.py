"""Near-plane clipping of camera-space triangles (vectorized, crack-free along shared edges).

A triangle that crosses the plane ``forward = near`` would project through the camera's
centre and come out inverted; it is cut at the plane instead. Triangles entirely in front
pass untouched, triangles entirely behind are dropped. A new vertex on an edge is always
computed from the edge's inside endpoint toward its outside endpoint, so the two triangles
that share the edge compute bit-identical points and the clipped mesh stays watertight.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ClippedTriangles:
    """Camera-space triangles all in front of the near plane.

    vertices : (T, 3, 3) float64, (right, up, forward) coordinates, forward ≥ near;
    source : (T,) int64, the input triangle each came from (a clipped one gives one or two).
    """

    vertices: np.ndarray
    source: np.ndarray


def _cut(inside: np.ndarray, outside: np.ndarray, near: float) -> np.ndarray:
    """Points where edges inside → outside (N, 3) cross ``forward = near``: (N, 3) float64."""
    t = (near - inside[:, 2]) / (outside[:, 2] - inside[:, 2])
    p = inside + t[:, None] * (outside - inside)
    p[:, 2] = near  # exactly on the plane, not a rounding error behind it
    return p


def clip_near(cam: np.ndarray, near: float) -> ClippedTriangles:
    """Clip triangles against the near plane.

    Parameters
    ----------
    cam : (F, 3, 3) float64
        Camera-space vertices of F triangles.
    near : float
        Forward distance of the clipping plane (> 0).

    Returns
    -------
    ClippedTriangles
        Untouched triangles first (in input order), then the pieces of clipped ones.
    """
    inside = cam[:, :, 2] >= near
    count = inside.sum(axis=1)
    whole = np.flatnonzero(count == 3)
    parts = [cam[whole]]
    sources = [whole]

    # One vertex inside: rotate it to the front (a cyclic shift keeps the winding), keep the tip.
    one = np.flatnonzero(count == 1)
    if one.size:
        first = np.argmax(inside[one], axis=1)
        order = (first[:, None] + np.arange(3)) % 3
        v = cam[one[:, None], order]  # (N, 3, 3): a inside, b and c outside
        a, b, c = v[:, 0], v[:, 1], v[:, 2]
        parts.append(np.stack([a, _cut(a, b, near), _cut(a, c, near)], axis=1))
        sources.append(one)

    # Two vertices inside: rotate the outside one to the back; the quad a, b, bc, ac is two triangles.
    two = np.flatnonzero(count == 2)
    if two.size:
        last = np.argmin(inside[two], axis=1)
        order = (last[:, None] + 1 + np.arange(3)) % 3
        v = cam[two[:, None], order]  # a, b inside, c outside
        a, b, c = v[:, 0], v[:, 1], v[:, 2]
        bc, ac = _cut(b, c, near), _cut(a, c, near)
        parts.append(np.stack([a, b, bc], axis=1))
        parts.append(np.stack([a, bc, ac], axis=1))
        sources += [two, two]
    return ClippedTriangles(np.concatenate(parts).reshape(-1, 3, 3), np.concatenate(sources).astype(np.int64))
