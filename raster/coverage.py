"""Watertight triangle coverage of pixel centres: edge functions, a top-left rule, binned tiles.

A pixel centre (j + 0.5, i + 0.5) is covered by a screen triangle when it lies strictly
inside all three edges, or exactly on an edge that the top-left rule assigns to this
triangle. Two properties make a mesh watertight (no cracks, no pixel covered twice):

* the edge function ``E_ab(p) = (a − p) × (b − p)`` is computed so that swapping the
  endpoints negates it *exactly* in floating point (the two products only trade places),
  so the two triangles on either side of a shared edge always disagree about its sign;
* a centre with ``E = 0`` goes to the triangle for which the edge is a top or left edge;
  that rule is antisymmetric in the edge direction, so exactly one of the two takes it.

Work is vectorized over triangles and candidate pixels without a Python loop per triangle:
bounding boxes are cut into tiles of at most ``TILE`` × ``TILE`` pixels, tiles are binned
by their (padded) width and height, and each bin is evaluated as one broadcast
(tiles, rows, columns) array, chunked so that memory stays bounded on large meshes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

TILE = 32  # largest tile side; bigger bounding boxes are split into tiles
# Padded tile sides: a bounding box of w pixels is evaluated in the smallest size ≥ w, so
# at most a third of the candidates of a small triangle are padding.
BIN_SIZES = np.array([1, 2, 3, 4, 6, 8, 12, 16, 24, 32])
CHUNK_CANDIDATES = 1 << 18  # candidate pixel centres per broadcast chunk (a few MiB each)

# The largest negative float64: ``E > −tiny`` is ``E ≥ 0`` exactly, so one comparison per
# edge handles both the strict (not top-left) and the inclusive (top-left) case.
_INCLUSIVE = -np.nextafter(0.0, 1.0)


@dataclass
class ScreenTriangles:
    """Positively oriented screen triangles with their edge thresholds and clamped bounding boxes.

    Attributes
    ----------
    x, y : (T, 3) float64
        Vertex pixel coordinates, reordered so that every triangle has positive signed area
        (``E > 0`` is the inside of every edge).
    threshold : (T, 3) float64
        Per edge k (vertex k → vertex k+1): covered where ``E_k > threshold``; ``−tiny`` for
        top-left edges (centres on the edge count), 0 otherwise.
    x0, y0, nx, ny : (T,) int64
        First column and row and the number of columns and rows of pixel centres in the
        bounding box, clamped to the image (≥ 1 for every kept triangle).
    index : (T,) int64
        Index of each kept triangle in the caller's input arrays.
    """

    x: np.ndarray
    y: np.ndarray
    threshold: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    nx: np.ndarray
    ny: np.ndarray
    index: np.ndarray

    def __len__(self) -> int:
        return len(self.index)


def edge_function(ax, ay, bx, by, px, py):
    """``E_ab(p) = (a − p) × (b − p)``: > 0 left of a → b in y-down pixel space; broadcasts.

    Written on the vertices relative to ``p`` so that ``edge_function(b, a, p)`` is exactly
    ``−edge_function(a, b, p)``: IEEE multiplication is commutative, so the two products
    are the same numbers, only subtracted the other way round.
    """
    xa, ya, xb, yb = ax - px, ay - py, bx - px, by - py
    return xa * yb - ya * xb


def top_left(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """Whether an edge of direction (dx, dy) of a positively oriented triangle is top or left.

    With y pointing down and the inside on the side where ``E > 0``, a left edge runs upward
    (dy < 0) and a top edge runs horizontally to the right (dy = 0, dx > 0). The rule gives
    opposite answers for d and −d, which is what makes a shared edge covered exactly once.
    """
    return (dy < 0) | ((dy == 0) & (dx > 0))


def setup_triangles(px: np.ndarray, py: np.ndarray, width: int, height: int) -> ScreenTriangles:
    """Orient triangles, derive edge thresholds and clamp bounding boxes to the image.

    Parameters
    ----------
    px, py : (T, 3) float64
        Vertex pixel coordinates (column, row; pixel centres at j + 0.5, i + 0.5).
    width, height : int

    Returns
    -------
    ScreenTriangles
        Only triangles with non-zero area whose bounding box holds at least one pixel centre.
    """
    px = np.asarray(px, np.float64)
    py = np.asarray(py, np.float64)
    area2 = edge_function(px[:, 1], py[:, 1], px[:, 2], py[:, 2], px[:, 0], py[:, 0])
    lo_x, hi_x = px.min(axis=1), px.max(axis=1)
    lo_y, hi_y = py.min(axis=1), py.max(axis=1)
    # Centres j + 0.5 inside [lo, hi]: j from ceil(lo − 0.5) to floor(hi − 0.5); clipping the
    # floats to the image first keeps huge near-plane coordinates out of the integer cast.
    x0 = np.ceil(np.clip(lo_x - 0.5, -1, width)).astype(np.int64)
    x1 = np.floor(np.clip(hi_x - 0.5, -1, width)).astype(np.int64)
    y0 = np.ceil(np.clip(lo_y - 0.5, -1, height)).astype(np.int64)
    y1 = np.floor(np.clip(hi_y - 0.5, -1, height)).astype(np.int64)
    x0, y0 = np.maximum(x0, 0), np.maximum(y0, 0)
    x1, y1 = np.minimum(x1, width - 1), np.minimum(y1, height - 1)
    keep = np.isfinite(area2) & (area2 != 0) & (x1 >= x0) & (y1 >= y0)
    index = np.flatnonzero(keep)
    x, y, area2 = px[index], py[index], area2[index]
    # Swapping vertices 1 and 2 of negatively oriented triangles negates each edge function
    # exactly (see edge_function), so inside is E > 0 for every triangle afterwards.
    flip = area2 < 0
    x[flip] = x[flip][:, [0, 2, 1]]
    y[flip] = y[flip][:, [0, 2, 1]]
    dx = np.roll(x, -1, axis=1) - x
    dy = np.roll(y, -1, axis=1) - y
    threshold = np.where(top_left(dx, dy), _INCLUSIVE, 0.0)
    return ScreenTriangles(x, y, threshold, x0[index], y0[index],
                           (x1 - x0 + 1)[index], (y1 - y0 + 1)[index], index)


@dataclass
class Tiles:
    """Rectangles of at most TILE × TILE pixel centres, each belonging to one triangle.

    tri : (N,) int64 row of ScreenTriangles; x0, y0, nx, ny : (N,) int64.
    """

    tri: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    nx: np.ndarray
    ny: np.ndarray


def make_tiles(tris: ScreenTriangles) -> Tiles:
    """Cut every bounding box into a grid of tiles (index arithmetic, no per-triangle loop)."""
    tx = -(-tris.nx // TILE)  # tiles across and down each bounding box
    ty = -(-tris.ny // TILE)
    count = tx * ty
    tri = np.repeat(np.arange(len(tris)), count)
    start = np.cumsum(count) - count
    local = np.arange(len(tri)) - np.repeat(start, count)  # tile number inside its box
    row, col = np.divmod(local, tx[tri])
    x0 = tris.x0[tri] + col * TILE
    y0 = tris.y0[tri] + row * TILE
    nx = np.minimum(TILE, tris.x0[tri] + tris.nx[tri] - x0)
    ny = np.minimum(TILE, tris.y0[tri] + tris.ny[tri] - y0)
    return Tiles(tri, x0, y0, nx, ny)


@dataclass
class Fragments:
    """Covered pixel centres of one chunk.

    tri : (N,) int64 row of ScreenTriangles; pixel : (N,) int64 ``i·W + j``;
    value : (N,) float64 the affine attribute ``A·px + B·py + C`` there (None if none asked).
    """

    tri: np.ndarray
    pixel: np.ndarray
    value: np.ndarray | None


def fragments(tris: ScreenTriangles, width: int, height: int,
              planes: np.ndarray | None = None) -> Iterator[Fragments]:
    """Yield the covered pixel centres of all triangles, bin by bin, chunk by chunk.

    Parameters
    ----------
    tris : ScreenTriangles
    width, height : int
    planes : (T, 3) float64, optional
        Coefficients (A, B, C) of an attribute affine in pixel coordinates (such as 1/depth),
        evaluated at every covered centre.

    Yields
    ------
    Fragments
        In a fixed order (bins, then tiles in triangle order), so results are deterministic.
    """
    if len(tris) == 0:
        return
    tiles = make_tiles(tris)
    # Bin each tile by the smallest padded size that holds it, columns and rows separately.
    bx = np.searchsorted(BIN_SIZES, tiles.nx)
    by = np.searchsorted(BIN_SIZES, tiles.ny)
    bin_id = by * len(BIN_SIZES) + bx
    order = np.argsort(bin_id, kind="stable")
    bounds = np.flatnonzero(np.diff(bin_id[order])) + 1
    for group in np.split(order, bounds):
        sy = int(BIN_SIZES[by[group[0]]])
        sx = int(BIN_SIZES[bx[group[0]]])
        step = max(1, CHUNK_CANDIDATES // (sx * sy))
        for a in range(0, len(group), step):
            yield _evaluate_bin(tris, tiles, group[a:a + step], sx, sy, width, planes)


def _evaluate_bin(tris: ScreenTriangles, tiles: Tiles, sel: np.ndarray, sx: int, sy: int,
                  width: int, planes: np.ndarray | None) -> Fragments:
    """Edge functions of a (tiles, sy, sx) block of candidate centres, all tiles at once."""
    t = tiles.tri[sel]
    cols = np.arange(sx)
    rows = np.arange(sy)
    # Candidates past a tile's own width or height get NaN coordinates: every comparison
    # with NaN is False, so padding can never be covered and needs no separate mask.
    px = np.where(cols < tiles.nx[sel, None], tiles.x0[sel, None] + cols + 0.5, np.nan)[:, None, :]
    py = np.where(rows < tiles.ny[sel, None], tiles.y0[sel, None] + rows + 0.5, np.nan)[:, :, None]
    x = tris.x[t][:, None, None, :]  # (N, 1, 1, 3)
    y = tris.y[t][:, None, None, :]
    thr = tris.threshold[t]
    rel_x = [x[..., k] - px for k in range(3)]  # (N, 1, sx) each
    rel_y = [y[..., k] - py for k in range(3)]  # (N, sy, 1) each
    covered = None
    for k in range(3):  # the three edges, not a loop over triangles
        k1 = (k + 1) % 3
        e = rel_x[k] * rel_y[k1] - rel_y[k] * rel_x[k1]
        inside = e > thr[:, k, None, None]
        covered = inside if covered is None else covered & inside
    flat = np.flatnonzero(covered)
    tile, rem = np.divmod(flat, sx * sy)
    r, c = np.divmod(rem, sx)
    sel_t = sel[tile]
    pixel = (tiles.y0[sel_t] + r) * width + tiles.x0[sel_t] + c
    tri = t[tile]
    value = None
    if planes is not None:
        pl = planes[tri]
        value = pl[:, 0] * (tiles.x0[sel_t] + c + 0.5) + pl[:, 1] * (tiles.y0[sel_t] + r + 0.5) + pl[:, 2]
    return Fragments(tri, pixel, value)
