"""Sub-pixel vertex snapping in the numpy rasterizer's screen-space setup (``subpixel_bits = N``).

A GPU rounds each projected vertex to a 2^−N pixel grid before it sets up the edge functions,
and takes coverage, depth and the perspective-correct weights from that snapped triangle, while
the attributes it interpolates stay the vertex shader's outputs. This rasterizer does the same:
the camera-space corners that the weights and depth planes are built from are moved, each at
its own depth, onto the rays through their snapped window positions (:func:`snapped_corners`),
and the window coordinates that coverage is computed from — the clipped polygon's, so vertices
that near-plane clipping creates are snapped too, as on a GPU — are rounded to the grid
(:func:`snap_window`). Corners behind the near plane are not moved (clipping replaces them).

The rasterizer's own code: nothing here is shared with the model reference.
"""

from __future__ import annotations

import numpy as np

from shadecheck.shading.camera import PinholeCamera


def snap_window(coordinate: np.ndarray, bits: int) -> np.ndarray:
    """Window (pixel) coordinates rounded to the nearest multiple of 2^−bits: float64, exact."""
    scale = float(1 << bits)
    return np.rint(np.asarray(coordinate, np.float64) * scale) / scale


def snapped_corners(cam: np.ndarray, camera: PinholeCamera, bits: int, near: float) -> np.ndarray:
    """Camera-space corners (3 components, 3 corners, F) moved onto their snapped window positions.

    Each corner keeps its forward depth (the GPU's w); corners with depth below ``near`` stay put.
    """
    x, y, z = cam[0], cam[1], cam[2]
    front = z >= near
    safe = np.where(front, z, 1.0)
    px, py = camera.camera_to_pixels(np.stack([x, y, safe], axis=-1).reshape(-1, 3))
    sx = snap_window(px, bits).reshape(z.shape)
    sy = snap_window(py, bits).reshape(z.shape)
    mx = (2.0 * sx / camera.width - 1.0) * camera.tan_half_fov * camera.aspect * safe
    my = (1.0 - 2.0 * sy / camera.height) * camera.tan_half_fov * safe
    return np.stack([np.where(front, mx, x), np.where(front, my, y), z])
