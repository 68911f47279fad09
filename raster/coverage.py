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
    x, y : (3, T) float64
        Vertex pixel coordinates (one row per corner, so each corner is a contiguous array),
        reordered so that every triangle has positive signed area: ``E > 0`` is the inside
        of every edge.
    threshold : (3, T) float64
        Per edge k (corner k → corner k+1): covered where ``E_k > threshold``; ``−tiny``
        for top-left edges (centres exactly on the edge count), 0 otherwise.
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


def _first_centre(lo: np.ndarray, size: int) -> np.ndarray:
    """Index of the first pixel centre ≥ lo, clamped to [0, size] (floats, so huge lo is safe)."""
    return np.clip(np.ceil(lo - 0.5), 0, size)


def _last_centre(hi: np.ndarray, size: int) -> np.ndarray:
    """Index of the last pixel centre ≤ hi, clamped to [−1, size − 1]."""
    return np.clip(np.floor(hi - 0.5), -1, size - 1)


def setup_triangles(px: np.ndarray, py: np.ndarray, width: int, height: int) -> ScreenTriangles:
    """Orient triangles, derive edge thresholds and clamp bounding boxes to the image.

    Parameters
    ----------
    px, py : (3, T) float64
        Vertex pixel coordinates (column, row; pixel centres at j + 0.5, i + 0.5), corner-major.
    width, height : int

    Returns
    -------
    ScreenTriangles
        Only triangles with non-zero area whose bounding box holds at least one pixel centre.
    """
    x = [np.asarray(px[k], np.float64) for k in range(3)]
    y = [np.asarray(py[k], np.float64) for k in range(3)]
    area2 = edge_function(x[1], y[1], x[2], y[2], x[0], y[0])
    bx0 = _first_centre(np.minimum(np.minimum(x[0], x[1]), x[2]), width)
    bx1 = _last_centre(np.maximum(np.maximum(x[0], x[1]), x[2]), width)
    by0 = _first_centre(np.minimum(np.minimum(y[0], y[1]), y[2]), height)
    by1 = _last_centre(np.maximum(np.maximum(y[0], y[1]), y[2]), height)
    # NaN area (a vertex at infinity) fails the comparison and is dropped with the rest.
    index = np.flatnonzero((area2 != 0) & np.isfinite(area2) & (bx1 >= bx0) & (by1 >= by0))
    x = [c[index] for c in x]
    y = [c[index] for c in y]
    # Swapping corners 1 and 2 of negatively oriented triangles negates each edge function
    # exactly (see edge_function), so inside is E > 0 for every triangle afterwards.
    flip = area2[index] < 0
    x[1], x[2] = np.where(flip, x[2], x[1]), np.where(flip, x[1], x[2])
    y[1], y[2] = np.where(flip, y[2], y[1]), np.where(flip, y[1], y[2])
    threshold = np.stack([np.where(top_left(x[(k + 1) % 3] - x[k], y[(k + 1) % 3] - y[k]), _INCLUSIVE, 0.0)
                          for k in range(3)])
    x0, y0 = bx0[index].astype(np.int64), by0[index].astype(np.int64)
    return ScreenTriangles(np.stack(x), np.stack(y), threshold, x0, y0,
                           bx1[index].astype(np.int64) - x0 + 1, by1[index].astype(np.int64) - y0 + 1, index)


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
    if (count == 1).all():  # the common case of a fine mesh: skip the index arithmetic
        return Tiles(np.arange(len(tris)), tris.x0, tris.y0, tris.nx, tris.ny)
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
    """Covered pixel centres of one chunk, in no particular order.

    tri : (N,) int64 row of ScreenTriangles; pixel : (N,) int64 ``i·W + j``;
    value : (N,) float64 the affine attribute ``A·px + B·py + C`` there (None if none asked).
    """

    tri: np.ndarray
    pixel: np.ndarray
    value: np.ndarray | None


def fragments(tris: ScreenTriangles, width: int, height: int, planes: np.ndarray | None = None,
              ids: np.ndarray | None = None) -> Iterator[Fragments]:
    """Yield the covered pixel centres of all triangles, bin by bin, chunk by chunk.

    Parameters
    ----------
    tris : ScreenTriangles
    width, height : int
    planes : (3, T) float64, optional
        Coefficients (A, B, C) of an attribute affine in pixel coordinates (such as 1/depth),
        evaluated at every covered centre.
    ids : (T,) int64, optional
        Labels to report in ``Fragments.tri`` instead of the rows of ``tris``.

    Yields
    ------
    Fragments
        In a fixed order (so results are reproducible), each chunk at most
        ``CHUNK_CANDIDATES`` candidates.
    """
    if len(tris) == 0:
        return
    tiles = make_tiles(tris)
    state = classify_tiles(tris, tiles) if TRIVIAL_TILES else np.zeros(len(tiles.tri), np.int8)
    keep = state != _EMPTY
    if not keep.all():
        tiles = Tiles(*(a[keep] for a in (tiles.tri, tiles.x0, tiles.y0, tiles.nx, tiles.ny)))
        state = state[keep]
    # Bin each tile by the smallest padded size that holds it, columns and rows separately,
    # and by whether it needs edge tests at all; then gather everything a tile needs once,
    # in bin order, so that each bin is a plain slice.
    bx = np.searchsorted(BIN_SIZES, tiles.nx)
    by = np.searchsorted(BIN_SIZES, tiles.ny)
    nb = len(BIN_SIZES)
    bin_id = (state.astype(np.int64) * nb + by) * nb + bx
    order = np.argsort(bin_id, kind="stable")
    t = tiles.tri[order]
    x0, y0 = tiles.x0[order], tiles.y0[order]
    if planes is None:
        slope = base_value = None
    else:
        pl = np.take(planes, t, axis=1)
        slope = pl[:2]
        base_value = pl[0] * (x0 + 0.5) + pl[1] * (y0 + 0.5) + pl[2]  # at the tile's first centre
    blk = _Block(
        tri=t if ids is None else ids[t], x=np.take(tris.x, t, axis=1), y=np.take(tris.y, t, axis=1),
        threshold=np.take(tris.threshold, t, axis=1),
        x0=x0, y0=y0, nx=tiles.nx[order], ny=tiles.ny[order],
        base_pixel=y0 * width + x0, base_value=base_value, slope=slope,
    )
    sorted_bins = bin_id[order]
    starts = np.concatenate([[0], np.flatnonzero(np.diff(sorted_bins)) + 1, [len(order)]])
    for a, b in zip(starts[:-1], starts[1:]):
        full_tiles, rest = divmod(int(sorted_bins[a]), nb * nb)
        sy, sx = (int(BIN_SIZES[i]) for i in divmod(rest, nb))
        step = max(1, CHUNK_CANDIDATES // (sx * sy))
        for c in range(a, b, step):
            yield blk.evaluate(slice(c, min(c + step, b)), sx, sy, width, full=full_tiles == _FULL)


# Tiles of at least this many centres are first tested as a whole, at their four corners.
TRIVIAL_MIN_CENTRES = 64
TRIVIAL_TILES = True  # switch for tests: the result must not depend on it
_PARTIAL, _FULL, _EMPTY = 0, 1, 2
_EPS = np.finfo(np.float64).eps


def classify_tiles(tris: ScreenTriangles, tiles: Tiles) -> np.ndarray:
    """Which big tiles lie wholly inside (FULL) or wholly outside (EMPTY) their triangle: (N,) int8.

    The edge function is affine, so over a tile it is bounded by its values at the four
    corner centres. A tile is FULL when at every edge all four exceed a rounding margin,
    EMPTY when at some edge all four are below minus the margin; the margin (8 ε times the
    size of the products) exceeds any rounding of the per-centre test, so the verdict is
    exactly the one the per-centre test would give, only cheaper. Other tiles are PARTIAL.
    """
    state = np.zeros(len(tiles.tri), np.int8)
    big = np.flatnonzero(tiles.nx * tiles.ny >= TRIVIAL_MIN_CENTRES)
    if big.size == 0:
        return state
    t = tiles.tri[big]
    x0, y0 = tiles.x0[big] + 0.5, tiles.y0[big] + 0.5
    cx = np.stack([x0, x0, x0 + tiles.nx[big] - 1, x0 + tiles.nx[big] - 1])  # (4, n) corner centres
    cy = np.stack([y0, y0 + tiles.ny[big] - 1, y0, y0 + tiles.ny[big] - 1])
    rx = [tris.x[k, t] - cx for k in range(3)]
    ry = [tris.y[k, t] - cy for k in range(3)]
    inside = np.ones(big.size, bool)
    outside = np.zeros(big.size, bool)
    for k in range(3):
        k1 = (k + 1) % 3
        e = rx[k] * ry[k1] - ry[k] * rx[k1]  # (4, n)
        ax, ay = np.abs(rx[k]).max(axis=0), np.abs(ry[k]).max(axis=0)
        bx, by = np.abs(rx[k1]).max(axis=0), np.abs(ry[k1]).max(axis=0)
        margin = 8 * _EPS * (ax * by + ay * bx)
        inside &= e.min(axis=0) > margin
        outside |= e.max(axis=0) < -margin
    state[big[inside]] = _FULL
    state[big[outside]] = _EMPTY
    return state


@dataclass
class _Block:
    """Per-tile data in bin order.

    tri (N,) labels; x, y, threshold (3, N) the triangle's corners and edge thresholds;
    x0, y0, nx, ny (N,) the tile; base_pixel (N,) index of its first centre; base_value
    (N,) and slope (2, N) the affine attribute there and its per-column and per-row steps.
    """

    tri: np.ndarray
    x: np.ndarray
    y: np.ndarray
    threshold: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    nx: np.ndarray
    ny: np.ndarray
    base_pixel: np.ndarray
    base_value: np.ndarray | None
    slope: np.ndarray | None

    def evaluate(self, s: slice, sx: int, sy: int, width: int, full: bool = False) -> Fragments:
        """Edge functions of a (sy, sx, tiles) block of candidate centres, all tiles at once.

        The tile axis is last so that every broadcast operation runs long contiguous inner
        loops; the row and column axes are only a few elements each. ``full`` tiles are
        known to be covered everywhere (see :func:`classify_tiles`) and skip the edge tests.
        """
        cols = np.arange(sx)[:, None]
        rows = np.arange(sy)[:, None]
        if full:
            covered = (rows < self.ny[s])[:, None, :] & (cols < self.nx[s])[None]
            return self._fragments(covered, s, sx, width)
        # Candidates past a tile's own width or height get NaN coordinates: every comparison
        # with NaN is False, so padding can never be covered and needs no separate mask.
        cx = np.where(cols < self.nx[s], self.x0[s] + cols + 0.5, np.nan)  # (sx, n)
        cy = np.where(rows < self.ny[s], self.y0[s] + rows + 0.5, np.nan)  # (sy, n)
        rx = [self.x[k, s] - cx for k in range(3)]  # corner k relative to the centres
        ry = [(self.y[k, s] - cy)[:, None, :] for k in range(3)]
        covered = None
        for k in range(3):  # the three edges, not a loop over triangles
            k1 = (k + 1) % 3
            e = rx[k] * ry[k1]
            e -= ry[k] * rx[k1]
            inside = e > self.threshold[k, s]
            covered = inside if covered is None else np.logical_and(covered, inside, out=covered)
        return self._fragments(covered, s, sx, width)

    def _fragments(self, covered: np.ndarray, s: slice, sx: int, width: int) -> Fragments:
        """Pixel indices and attribute values of the covered cells of a (sy, sx, tiles) block."""
        n = s.stop - s.start
        sy = covered.shape[0]
        flat = np.flatnonzero(covered)
        cell, tile = np.divmod(flat, n)  # flat = (row·sx + col)·n + tile
        tile += s.start
        r, c = np.divmod(np.arange(sy * sx), sx)  # row and column of each cell: tiny tables
        pixel = self.base_pixel[tile] + (r * width + c)[cell]
        value = None
        if self.slope is not None:
            value = self.base_value[tile] + self.slope[0, tile] * c[cell] + self.slope[1, tile] * r[cell]
        return Fragments(self.tri[tile], pixel, value)
