"""The depth test: keep, per pixel, the nearest fragment, with a deterministic tie-break.

Depth and triangle index are packed into one int64 key per fragment, so the z-buffer is a
single ``np.minimum.at`` scatter per chunk: independent of the order in which chunks
arrive, and on a depth tie the lower triangle index wins, so the result is reproducible.
"""

from __future__ import annotations

import numpy as np

from shadecheck.shading.camera import PinholeCamera

from shadecheck.raster.interpolation import RaySetup

EMPTY = np.iinfo(np.int64).max
_INF_BITS = np.float64(np.inf).view(np.int64)  # bit patterns of positive floats sort like the floats


def depth_planes(rays: RaySetup, camera: PinholeCamera) -> np.ndarray:
    """Coefficients of 1/depth as an affine function of pixel coordinates, per triangle.

    A triangle's plane ``n·P = c`` (camera space, ``n = ΣC_k``, ``c = det(P0, P1, P2)``)
    meets the ray ``P = z·D`` through pixel (px, py), ``D = (x, y, 1)`` with x, y affine in
    px, py, at ``1/z = n·D / c``. Taken from the original triangle, so its near-clipped
    pieces share the exact same depth.

    Returns
    -------
    (3, T) float64
        (A, B, C) with ``1/depth = A·px + B·py + C``.
    """
    with np.errstate(divide="ignore", invalid="ignore"):  # c = 0: seen edge-on, never covers
        m = rays.total / rays.volume
    sx = camera.tan_half_fov * camera.aspect
    sy = camera.tan_half_fov
    # x = sx·(2·px/W − 1), y = sy·(1 − 2·py/H): collect the px, py and constant parts.
    return np.stack([m[0] * (2 * sx / camera.width), -m[1] * (2 * sy / camera.height),
                     -m[0] * sx + m[1] * sy + m[2]])


class DepthBuffer:
    """Nearest-fragment keys for ``n_pixels`` pixels and triangle ids below ``n_ids``."""

    def __init__(self, n_pixels: int, n_ids: int):
        self.key = np.full(n_pixels, EMPTY, np.int64)
        # Low bits carry the triangle id; the high bits keep 52 − log2(ids) of float64's
        # mantissa bits of 1/depth (35 for 100k triangles, 30 for 4M): far finer than the
        # float32 geometry (23) whose depth they order.
        self.shift = max(1, int(max(n_ids - 1, 1)).bit_length())
        self.mask = (1 << self.shift) - 1

    def add(self, pixel: np.ndarray, inverse_depth: np.ndarray, ids: np.ndarray) -> None:
        """Depth-test fragments: (N,) pixel indices, 1/depth (float64, larger is nearer) and ids."""
        inv = np.where(inverse_depth > 0, inverse_depth, np.float64(np.finfo(np.float64).tiny))
        far = (_INF_BITS - inv.view(np.int64)) >> self.shift  # ascending in depth
        np.minimum.at(self.key, pixel, (far << self.shift) | ids.astype(np.int64))

    def owner(self) -> np.ndarray:
        """The winning id of every pixel, −1 where nothing was drawn: (n_pixels,) int64."""
        return np.where(self.key == EMPTY, -1, self.key & self.mask)
