"""Tiled reference renders: one image cut into tiles that any process can trace, reassembled exactly.

A tile is a run of consecutive chunks of the renderer's own fixed chunk grid
(:func:`raytrace.renderer.chunk_ranges`), i.e. a band of whole pixels in row-major order. Every
chunk is traced by the same code with the same pixel bounds as in a single-process render, and
the random streams are keyed by the global ray index, so the assembled image and its counts are
bit-identical to :func:`raytrace.render` whatever the number of tiles or where they ran.

The client never needs the grid: it asks for tile ``k`` of ``n`` and the worker, which builds the
frame anyway, picks the chunks. Tiles of the same frame on one worker share a cached frame
(geometry, plan and BVH), so a worker pays for the BVH once per scene, not once per tile.
"""

from __future__ import annotations

import hashlib
import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from shadecheck.scenes.model import AreaLight, Scene
from shadecheck.shading.result import RenderResult

from shadecheck.raytrace.renderer import (MAX_CHUNK_RAYS, Frame, FrameSummary, PixelBlock, frame_result, prepare_frame,
                                          trace_pixels)

# Primary rays × (1 + light samples per hit) per tile: big enough that a tile's scheduling and
# transfer cost (a few ms, ~40 bytes per pixel back) is small next to its tracing time.
TILE_WORK = 1 << 22


@dataclass
class Tile:
    """One traced tile and what the assembler needs to check that all tiles belong together.

    Attributes
    ----------
    index, count : int, this is tile ``index`` of ``count``
    key : str, digest of the scene and settings the tile was traced for
    block : PixelBlock, the layers of pixels ``block.first … block.stop − 1``
    summary : FrameSummary, the frame's plan, triangles, light samples per hit and notes
    seconds : dict, ``geometry``/``bvh`` (0 when the frame came from the cache) and ``trace``
    """

    index: int
    count: int
    key: str
    block: PixelBlock
    summary: FrameSummary
    seconds: dict = field(default_factory=dict)


def frame_key(scene: Scene, local_only: bool = False, shading: str | None = None) -> str:
    """A digest of everything that determines the pixels: the whole scene (plain frozen data),
    ``local_only`` and the model reference's ``shading``.

    The repr of a scene is the same in every process (floats print round-trip), unlike its pickle.
    """
    return hashlib.sha256(repr((scene, bool(local_only), shading)).encode()).hexdigest()


def tile_count(scene: Scene, tile_work: int = TILE_WORK) -> int:
    """How many tiles ``scene`` is worth splitting into (1 = render it whole).

    An estimate from the scene description alone (the client does not build the geometry):
    work = W·H·spp·(1 + light samples per hit), one tile per ``tile_work``, and never more
    tiles than the coarsest possible chunk grid has chunks, so no tile comes out empty.
    Only scheduling depends on it, never the pixels.
    """
    w, h, spp = scene.camera.width, scene.camera.height, scene.render.spp
    samples = sum(l.samples if isinstance(l, AreaLight) else 1 for l in scene.lights)
    work = w * h * spp * (1 + samples)
    coarsest_chunks = math.ceil(w * h / max(1, MAX_CHUNK_RAYS // spp))
    return max(1, min(math.ceil(work / tile_work), coarsest_chunks))


_cache_lock = threading.Lock()
_cache: dict[str, Frame] = {}


def _frame(scene: Scene, local_only: bool, key: str, shading: str | None = None) -> tuple[Frame, bool]:
    """The frame for ``key``, built once per process (one frame kept: tiles arrive scene by scene)."""
    with _cache_lock:
        frame = _cache.get(key)
        if frame is not None:
            return frame, True
        frame = prepare_frame(scene, local_only, shading)
        _cache.clear()
        _cache[key] = frame
        return frame, False


def tile_chunks(n_chunks: int, index: int, count: int) -> tuple[int, int]:
    """Chunk indices ``[a, b)`` of tile ``index`` of ``count``: an even split of the grid."""
    if not 0 <= index < count:
        raise ValueError(f"tile index {index} outside 0 … {count - 1}")
    return index * n_chunks // count, (index + 1) * n_chunks // count


def render_tile(scene: Scene, index: int, count: int, *, local_only: bool = False,
                threads: int = 1, shading: str | None = None) -> Tile:
    """Trace tile ``index`` of ``count`` of ``scene``'s ray-traced reference.

    Parameters
    ----------
    scene : Scene
        With overrides already applied; must be the same object (by value) for every tile.
    index, count : int
        Which tile; the frame's chunk grid is split evenly into ``count`` runs of chunks.
    local_only, shading : as for :func:`raytrace.render`
    threads : int
        Threads inside this tile; the pixels do not depend on it.

    Returns
    -------
    Tile
        Its block covers pixels ``ranges[a][0] … ranges[b − 1][1] − 1``; empty when the grid
        has fewer chunks than ``count``.
    """
    local_only = local_only or shading is not None
    key = frame_key(scene, local_only, shading)
    t0 = time.perf_counter()
    frame, cached = _frame(scene, local_only, key, shading)
    t1 = time.perf_counter()
    a, b = tile_chunks(len(frame.ranges), index, count)
    first = frame.ranges[a][0] if a < len(frame.ranges) else scene.camera.width * scene.camera.height
    stop = frame.ranges[b - 1][1] if b > a else first
    block = trace_pixels(frame, first, stop, threads)
    seconds = {"geometry": 0.0 if cached else frame.seconds["geometry"],
               "bvh": 0.0 if cached else frame.seconds["bvh"],
               "trace": time.perf_counter() - t1, "setup": t1 - t0}
    return Tile(index, count, key, block, frame.summary(), seconds)


def assemble(scene: Scene, tiles: list[Tile], *, local_only: bool = False, threads: int | None = None,
             wall: float | None = None, shading: str | None = None) -> RenderResult:
    """Put the tiles of one render back together into the :class:`RenderResult` of the whole image.

    Parameters
    ----------
    scene : Scene
        The scene the tiles were traced for (checked against each tile's key).
    tiles : list of Tile
        All ``count`` tiles, in any order.
    threads : int, optional
        Recorded in the stats (default: the number of tiles, the parallelism of the render).
    wall : float, optional
        Wall-clock seconds of the whole tiled render (default: the sum of the tile times).

    Returns
    -------
    RenderResult
        Image and counts (``hits``, ``shadow_rays``, ``chunks`` ...) identical to a single-process
        :func:`raytrace.render`; ``stats["tiles"]`` says how many tiles made it, and the stage
        seconds are summed over the tiles.

    Raises
    ------
    ValueError
        Tiles missing, duplicated, from another scene or settings, or not covering the image.
    """
    if not tiles:
        raise ValueError("no tiles to assemble")
    local_only = local_only or shading is not None
    count = tiles[0].count
    key = frame_key(scene, local_only, shading)
    order = sorted(tiles, key=lambda t: t.index)
    if [t.index for t in order] != list(range(count)) or any(t.count != count for t in order):
        raise ValueError(f"expected tiles 0 … {count - 1} exactly once, got {[t.index for t in order]}")
    if any(t.key != key for t in order):
        raise ValueError("a tile was traced for another scene or other settings")
    n_pix = scene.camera.width * scene.camera.height
    edges = [t.block.first for t in order if t.block.stop > t.block.first] + [n_pix]
    blocks = [t.block for t in order if t.block.stop > t.block.first]
    if edges[0] != 0 or any(b.stop != e for b, e in zip(blocks, edges[1:])):
        raise ValueError("tiles do not cover the image exactly once")
    whole = PixelBlock(
        0, n_pix,
        {name: np.concatenate([b.layers[name] for b in blocks]) for name in blocks[0].layers},
        np.concatenate([b.alpha for b in blocks]),
        sum(b.hits for b in blocks), np.sum([b.shadow_rays for b in blocks], axis=0).astype(np.int64),
        sum(b.chunks for b in blocks),
        {k: sum(b.seconds[k] for b in blocks) for k in ("intersect", "shade", "shadow")},
    )
    seconds = {k: sum(t.seconds[k] for t in order) for k in ("geometry", "bvh", "trace")}
    result = frame_result(scene, order[0].summary, whole, threads=threads or count, seconds=seconds,
                          wall=wall if wall is not None else sum(t.seconds["trace"] + t.seconds["setup"] for t in order),
                          local_only=local_only, shading=shading)
    result.stats["tiles"] = count
    return result


def render_tiled(scene: Scene, count: int, *, local_only: bool = False, threads: int = 1,
                 shading: str | None = None) -> RenderResult:
    """Render ``scene`` as ``count`` tiles in this process, one after the other (the serial reference path)."""
    t0 = time.perf_counter()
    tiles = [render_tile(scene, k, count, local_only=local_only, threads=threads, shading=shading)
             for k in range(count)]
    return assemble(scene, tiles, local_only=local_only, threads=threads, wall=time.perf_counter() - t0,
                    shading=shading)
