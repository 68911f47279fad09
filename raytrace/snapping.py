"""Sub-pixel vertex snapping as a GPU rasterizer does it, for the model reference.

A GPU projects each vertex to window coordinates and rounds them to a fixed-point grid of
2^−N pixel (``GL_SUBPIXEL_BITS`` = N) before it sets up edge functions: coverage and the
perspective-correct weights come from the snapped triangle, while the vertex shader's outputs
(the attributes) stay what they were. The ray tracer reproduces that by moving each vertex
along the eye's rays, at its own camera depth, to the point that projects onto its snapped
window position, and casting against that geometry: a hit's barycentrics on the moved triangle
are then the GPU's perspective-correct weights (the depth, and so 1/w, is the original), and
the original attributes are interpolated with them. Snapping is per vertex in screen space, so
a vertex shared by several triangles moves to the same point in all of them (one moved vertex
array; the mesh stays watertight).

Vertices at or behind the eye plane have no window position and are not moved. A triangle
that reaches behind the near plane is clipped by a GPU, and the vertices clipping creates are
snapped too; the ray tracer has no near plane, so along such a triangle's cut edges the
reference is exact rather than snapped — :mod:`raytrace.edge_ties` exempts a 2^−N px band
there instead of only exact ties.

This module is the reference's own (nothing here is shared with :mod:`shadecheck.raster`).
"""

from __future__ import annotations

import numpy as np

from shadecheck.shading.camera import PinholeCamera

# Vertices closer than this fraction of the scene's extent to the eye plane (or behind it) have
# no usable window position: they are left where they are.
MIN_DEPTH_FRACTION = 1e-9


def window_positions(camera: PinholeCamera, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous pixel coordinates (px, py) and camera depth z of world points (N, 3): three (N,) float64.

    px = j + 0.5, py = i + 0.5 at pixel centres (row 0 at the top); meaningless where z ≤ 0.
    """
    rel = np.asarray(points, np.float64) - camera.position
    x, y, z = rel @ camera.right, rel @ camera.up, rel @ camera.forward
    with np.errstate(divide="ignore", invalid="ignore"):
        px = (x / z / (camera.tan_half_fov * camera.aspect) + 1.0) * 0.5 * camera.width
        py = (1.0 - y / z / camera.tan_half_fov) * 0.5 * camera.height
    return px, py, z


def snap(coordinate: np.ndarray, bits: int) -> np.ndarray:
    """Window coordinates rounded to the nearest multiple of 2^−bits pixel (float64, exact)."""
    scale = float(2 ** bits)
    return np.round(np.asarray(coordinate, np.float64) * scale) / scale


def snapped_vertices(camera: PinholeCamera, vertices: np.ndarray, bits: int, extent: float) -> np.ndarray:
    """World vertices (V, 3) moved so that each projects onto its snapped window position: (V, 3) float64.

    Each vertex keeps its camera depth (so the GPU's 1/w, and with it the perspective-correct
    weights, are the snapped triangle's); vertices at or behind the eye plane stay put.
    """
    v = np.asarray(vertices, np.float64)
    px, py, z = window_positions(camera, v)
    front = z > MIN_DEPTH_FRACTION * extent
    sx, sy = snap(px, bits), snap(py, bits)
    x = (2.0 * sx / camera.width - 1.0) * camera.tan_half_fov * camera.aspect * z
    y = (1.0 - 2.0 * sy / camera.height) * camera.tan_half_fov * z
    moved = camera.position + x[:, None] * camera.right + y[:, None] * camera.up + z[:, None] * camera.forward
    return np.where(front[:, None], moved, v)


def window_front(camera: PinholeCamera, vertices: np.ndarray, faces: np.ndarray, face_normals: np.ndarray,
                 bits: int, extent: float) -> np.ndarray:
    """Whether each triangle is front-facing by its winding on the snapped window grid: (T,) bool.

    A GPU takes a triangle's side (gl_FrontFacing) from the sign of its area in window coordinates
    (OpenGL 4.6 §14.6.1), i.e. of the snapped vertices; the ray tracer's rule, the face normal against
    the view ray, is the unsnapped triangle's. The two differ where snapping turns a sliver's winding
    over (silhouettes of curved meshes). The area is exact: the corners lie on the 2^−bits grid.
    Triangles with a corner at or behind the eye plane (clipped by a GPU), or whose snapped area is 0
    (they cover nothing), keep the face normal's side toward the eye.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    px, py, z = window_positions(camera, v)
    sx, sy = snap(px, bits)[f], snap(py, bits)[f]
    area = (sx[:, 1] - sx[:, 0]) * (sy[:, 2] - sy[:, 0]) - (sy[:, 1] - sy[:, 0]) * (sx[:, 2] - sx[:, 0])
    # Window y runs down; with right × up = −forward a triangle wound counter-clockwise about a normal
    # toward the eye has a negative area here. The camera's handedness decides the sign, not a constant.
    handed = float(np.dot(np.cross(camera.right, camera.up), camera.forward))
    winding = np.where(handed < 0, area < 0, area > 0)
    # the face normal's side toward the eye (from the first corner: the plane's side is the same anywhere)
    normal_side = np.einsum("ij,ij->i", np.asarray(face_normals, np.float64), camera.position - v[f[:, 0]]) >= 0
    usable = (z[f] > MIN_DEPTH_FRACTION * extent).all(axis=1) & (area != 0)
    return np.where(usable, winding, normal_side)


def exact_barycentrics(vertices: np.ndarray, faces: np.ndarray, face: np.ndarray, origin: np.ndarray,
                       dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Embree-style (u, v) float32 of rays (M, 3) on the planes of the original triangles ``face`` (M,).

    For ``subpixel_weights = "exact"``: coverage from the snapped triangle that was hit, the weights
    from the unsnapped one at the same ray (they may lie a little outside [0, 1] near its edges, as
    an interpolator set up from float window positions extrapolates).
    """
    tri = np.asarray(vertices, np.float64)[np.asarray(faces, np.int64)[face]]  # (M, 3, 3)
    a, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    d = np.asarray(dirs, np.float64)
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    t = np.asarray(origin, np.float64) - a
    q = np.cross(t, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(det != 0, 1.0 / det, 0.0)
        u = np.einsum("ij,ij->i", t, p) * inv
        v = np.einsum("ij,ij->i", d, q) * inv
    return u.astype(np.float32), v.astype(np.float32)
