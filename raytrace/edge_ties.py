"""Where a rasterizer may rightly show either side of an edge: the model reference's ``edge_distance``.

A pixel centre that lies on a projected edge is a tie: the triangle on either side (or the
background, or the surface behind a silhouette) is a correct answer, whichever side the
reference's ray went. So the distance is measured in screen space from every pixel centre to
every projected edge of the triangles that can show — those the reference's primary rays hit,
and those too small or thin to hold a pixel centre — on both sides of each edge, whatever the
reference hit there (silhouettes and occlusion edges included, internal mesh edges too).

* **Grid known** (``subpixel_bits = N``): the edges are those of the snapped triangles, whose
  corners lie on the 2^−N grid; the edge function at a pixel centre is then computed exactly in
  float64, and its distance is exactly 0 only at an exact tie (a centre on an edge in fixed
  point, or a vertex on a centre). An edge that leaves the viewport (an endpoint outside the
  image or behind the near plane) may be cut by the GPU's clipper, whose new vertex on it is
  snapped where the ray tracer cannot follow it (see :mod:`raytrace.snapping`; llvmpipe clips
  at the viewport: hard/leak_box); centres within 2^−N px of those edges get 0 too.
* **No grid**: the exact projected edges; the judge exempts centres closer than its band.

Distances are recorded up to :data:`REACH_PX`; farther centres read as infinite. Work is
vectorized over edges and the pixel centres near them (each edge walks its major axis with a
few centres across it), never over pixels or triangles one by one.
"""

from __future__ import annotations

import numpy as np

from shadecheck.raytrace.snapping import MIN_DEPTH_FRACTION, snap, window_positions
from shadecheck.shading.camera import PinholeCamera

REACH_PX = 1.0  # distances beyond this many pixels are not recorded (inf)
# Rows (along the minor axis) tried per step of the major axis, relative to floor(line − 0.5): with
# a slope of at most 1 the band reaches REACH_PX·√2 ≤ 1.42 px across, which rows −1 … 2 cover.
ACROSS = np.arange(-1, 3)
CHUNK_CANDIDATES = 1 << 19  # candidate centres per vectorized chunk
SMALL_AREA_PX2 = 2.0  # triangles this small in the image may hold no centre yet tie at one


def tie_candidates(camera: PinholeCamera, vertices: np.ndarray, faces: np.ndarray, hit_faces: np.ndarray,
                   extent: float) -> np.ndarray:
    """The triangles whose edges can decide a pixel: ``hit_faces`` and the small ones in front: (T,) int64."""
    px, py, z = window_positions(camera, vertices)
    f = faces.astype(np.int64)
    front = (z[f] > MIN_DEPTH_FRACTION * extent).all(axis=1)
    x, y = px[f], py[f]
    area = 0.5 * np.abs((x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (y[:, 1] - y[:, 0]) * (x[:, 2] - x[:, 0]))
    small = np.flatnonzero(front & (area < SMALL_AREA_PX2))
    return np.union1d(np.unique(hit_faces[hit_faces >= 0]).astype(np.int64), small)


def edge_distance_image(camera: PinholeCamera, vertices: np.ndarray, faces: np.ndarray, bits: int | None,
                        extent: float) -> np.ndarray:
    """Pixels from each pixel centre to the nearest projected edge of ``faces``: (H·W,) float32, row-major.

    Parameters
    ----------
    camera : PinholeCamera
    vertices : (V, 3) world vertices, unsnapped (snapping is done here when ``bits`` is set)
    faces : (T, 3) int vertex indices of the triangles whose edges count
    bits : int or None, the sub-pixel grid (2^−bits px) or None for exact projection
    extent : float, the scene's size (what "at the eye plane" means)
    """
    w, h = camera.width, camera.height
    out = np.full(w * h, np.inf)
    if len(faces) == 0:
        return out.astype(np.float32)
    f = np.asarray(faces, np.int64)
    edges = np.unique(np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1), axis=0)
    v = np.asarray(vertices, np.float64)
    px, py, z = window_positions(camera, v)
    if bits is not None:
        px, py = snap(px, bits), snap(py, bits)
    near = MIN_DEPTH_FRACTION * extent
    front = z > near
    a, b = edges[:, 0], edges[:, 1]
    keep = front[a] | front[b]
    a, b = a[keep], b[keep]
    cut = ~(front[a] & front[b])
    # An endpoint off the image: the GPU may clip the edge there and snap the vertex it creates.
    off = ~front | ~((px >= 0) & (px <= w) & (py >= 0) & (py <= h))
    may_be_cut = off[a] | off[b]
    ax, ay, bx, by = px[a], py[a], px[b], py[b]
    if cut.any():  # the behind endpoint becomes where the edge crosses the near depth (unsnapped)
        inside = np.where(front[a], a, b)[cut]
        outside = np.where(front[a], b, a)[cut]
        t = (near - z[inside]) / (z[outside] - z[inside])
        cx, cy, _ = window_positions(camera, v[inside] + t[:, None] * (v[outside] - v[inside]))
        behind_a = ~front[a][cut]
        ax[cut] = np.where(behind_a, cx, ax[cut])
        ay[cut] = np.where(behind_a, cy, ay[cut])
        bx[cut] = np.where(behind_a, bx[cut], cx)
        by[cut] = np.where(behind_a, by[cut], cy)
    band = np.where(may_be_cut, 2.0 ** -bits if bits is not None else 0.0, 0.0)
    seg = _clip_to_image(ax, ay, bx, by, w, h)
    if seg is None:
        return out.astype(np.float32)
    k, cx0, cy0, cx1, cy1 = seg
    ax, ay, bx, by, band = ax[k], ay[k], bx[k], by[k], band[k]
    x_major = np.abs(bx - ax) >= np.abs(by - ay)
    for major in (True, False):
        sel = np.flatnonzero(x_major == major)
        if sel.size == 0:
            continue
        if major:
            args = (ax, ay, bx, by, cx0, cy0, cx1, cy1, w, h)
        else:  # the same walk with the axes swapped
            args = (ay, ax, by, bx, cy0, cx0, cy1, cx1, h, w)
        a = [arr[sel] if isinstance(arr, np.ndarray) else arr for arr in args]
        for edge, u, s in _walk(a[0:4], a[4:8], (a[8], a[9])):
            e = sel[edge]
            pxc, pyc = (u, s) if major else (s, u)
            dist = _segment_distance(ax[e], ay[e], bx[e], by[e], pxc + 0.5, pyc + 0.5)
            dist = np.where(dist < band[e], 0.0, dist)
            np.minimum.at(out, pyc * w + pxc, dist)
    out[out > REACH_PX] = np.inf
    return out.astype(np.float32)


def _clip_to_image(ax, ay, bx, by, w, h):
    """Liang–Barsky: the part of each segment within REACH_PX of the image.

    Returns (kept edge indices, x0, y0, x1, y1 of the kept parts) or None when nothing is left.
    """
    dx, dy = bx - ax, by - ay
    t0, t1 = np.zeros(len(ax)), np.ones(len(ax))
    ok = np.isfinite(ax) & np.isfinite(ay) & np.isfinite(bx) & np.isfinite(by)
    r = REACH_PX
    with np.errstate(divide="ignore", invalid="ignore"):
        for p, q in ((-dx, ax + r), (dx, w + r - ax), (-dy, ay + r), (dy, h + r - ay)):
            ok &= ~((p == 0) & (q < 0))
            ratio = q / p
            t0 = np.where(p < 0, np.maximum(t0, ratio), t0)
            t1 = np.where(p > 0, np.minimum(t1, ratio), t1)
    ok &= t0 <= t1
    k = np.flatnonzero(ok)
    if k.size == 0:
        return None
    t0, t1 = t0[k], t1[k]
    return k, ax[k] + t0 * dx[k], ay[k] + t0 * dy[k], ax[k] + t1 * dx[k], ay[k] + t1 * dy[k]


def _walk(segments, clipped, size):
    """Candidate centres of edges whose major axis is u (the first coordinate), chunk by chunk.

    ``segments`` are the edges' ends ``(au, as, bu, bs)``, ``clipped`` the ends of their part within reach of the
    image ``(cu0, cs0, cu1, cs1)`` (each an (E,) array) and ``size`` the image's ``(nu, ns)`` in pixels.

    Yields (edge row, u index, s index) int64 arrays: every centre column u within REACH_PX of
    the clipped part, and the ACROSS rows around the edge's line there.
    """
    ax, ay, bx, by = segments
    cx0, cy0, cx1, cy1 = clipped
    nu, ns = size
    lo = np.clip(np.ceil(np.minimum(cx0, cx1) - REACH_PX - 0.5), 0, nu)
    hi = np.clip(np.floor(np.maximum(cx0, cx1) + REACH_PX - 0.5), -1, nu - 1)
    count = np.maximum(0, hi - lo + 1).astype(np.int64)
    per = count * len(ACROSS)
    ends = np.cumsum(per)
    start = 0
    while start < len(ax):
        stop = int(np.searchsorted(ends, (ends[start - 1] if start else 0) + CHUNK_CANDIDATES, side="right"))
        stop = max(stop, start + 1)
        rows = np.arange(start, stop)
        n = count[rows]
        edge = np.repeat(rows, n)
        first = np.cumsum(n) - n
        u = (lo[rows].astype(np.int64)[np.repeat(np.arange(len(rows)), n)]
             + np.arange(int(n.sum())) - np.repeat(first, n))
        uc = u + 0.5
        du = bx[edge] - ax[edge]
        with np.errstate(divide="ignore", invalid="ignore"):
            line = np.where(du != 0, ay[edge] + (uc - ax[edge]) * (by[edge] - ay[edge]) / du, ay[edge])
        line = np.clip(line, np.minimum(cy0[edge], cy1[edge]), np.maximum(cy0[edge], cy1[edge]))
        base = np.floor(line - 0.5).astype(np.int64)
        s = (base[:, None] + ACROSS).reshape(-1)
        edge = np.repeat(edge, len(ACROSS))
        u = np.repeat(u, len(ACROSS))
        inside = (s >= 0) & (s < ns)
        yield edge[inside], u[inside], s[inside]
        start = stop


def _segment_distance(ax, ay, bx, by, px, py) -> np.ndarray:
    """Distance from points p to segments a–b (all (N,) float64); exactly 0 where the edge function is.

    Along the segment it is |E|/|b − a| with E = (a − p) × (b − p) (exact for corners on a
    sub-pixel grid), beyond its ends the distance to the nearer corner.
    """
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((px - ax) * dx + (py - ay) * dy) / length2
        e = (ax - px) * (by - py) - (ay - py) * (bx - px)
        perp = np.abs(e) / np.sqrt(length2)
    to_a = np.hypot(px - ax, py - ay)
    to_b = np.hypot(px - bx, py - by)
    return np.where((length2 > 0) & (t >= 0) & (t <= 1), perp, np.where(t > 1, to_b, to_a))
