"""Perspective-correct interpolation at pixel centres from per-triangle ray coefficients.

A pixel's primary ray is ``P = z·D`` in camera space with ``D = (dx, dy, 1)``. The ray meets
triangle (P0, P1, P2) at barycentric weights proportional to the volumes
``D·C_k``, ``C_k = P_{k+1} × P_{k+2}``, at forward depth ``z = det(P0, P1, P2) / (D·ΣC_k)``.
Every such quantity is ``X·D = X_x·dx + X_y·dy + X_z`` for a per-triangle vector X, so the
triangles seen in the image are set up once and each pixel costs a few multiply-adds —
and, being exact ray–plane weights, they are the weights of the *original* triangle even
where only a near-clipped piece of it was drawn. The same holds for anything linear in the
weights, such as the interpolated normal ``Σ w_k n_k = (Σ n_k ⊗ C_k)·D / (D·ΣC_k)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def toward_viewer(d: list[np.ndarray]) -> np.ndarray:
    """Unit vectors (M, 3) float32 opposite to ray directions ``d`` (:meth:`PinholeCamera.ray_components`)."""
    inv = -1.0 / np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    out = np.empty((len(inv), 3), np.float32)
    for c in range(3):
        out[:, c] = d[c] * inv
    return out


def dot_ray(coeff: np.ndarray, rows: np.ndarray, dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """``X·D`` for per-triangle vectors X (..., 3, T) at rows (M,) and rays (dx, dy, 1): (..., M)."""
    x = coeff[..., rows]
    return x[..., 0, :] * dx + x[..., 1, :] * dy + x[..., 2, :]


@dataclass
class RaySetup:
    """Ray coefficients of a set of triangles (camera space, float64).

    cones : (3, 3, T) ``C_k`` (corner k, component); total : (3, T) ``ΣC_k``;
    volume : (T,) ``det(P0, P1, P2)``.
    """

    cones: np.ndarray
    total: np.ndarray
    volume: np.ndarray

    @classmethod
    def from_vertices(cls, cam: np.ndarray) -> "RaySetup":
        """From camera-space vertices (3, 3, T) (component, corner, triangle)."""
        p = [cam[:, k] for k in range(3)]  # corner k: (component, T)
        cones = np.stack([_cross(p[(k + 1) % 3], p[(k + 2) % 3]) for k in range(3)])
        volume = (p[0] * cones[0]).sum(axis=0)  # P0·(P1 × P2)
        return cls(cones, cones[0] + cones[1] + cones[2], volume)

    def weights(self, rows: np.ndarray, dx: np.ndarray, dy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Barycentric weights (3, M) and the denominator ``D·ΣC_k`` (M,) of each pixel's ray."""
        denom = dot_ray(self.total, rows, dx, dy)
        return dot_ray(self.cones, rows, dx, dy) / denom, denom

    def depth(self, rows: np.ndarray, denom: np.ndarray) -> np.ndarray:
        """Forward depth z (M,) of the ray–plane hit, from :meth:`weights`' denominator."""
        return self.volume[rows] / denom

    def linear_map(self, values: np.ndarray) -> np.ndarray:
        """``Σ_k v_k ⊗ C_k`` (C, 3, T) for per-corner values (C, 3, T) (channel, corner, triangle).

        ``dot_ray`` of the result divided by the denominator interpolates v perspective-correctly.
        """
        return sum(values[:, k, None, :] * self.cones[k][None] for k in range(3))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of (3, T) component-major vectors: (3, T)."""
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
