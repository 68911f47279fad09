"""Shadecheck's renders as jobs on an :mod:`validation.parallel.executors` back end.

:func:`render_all` makes one job per (scene, engine, setting), and ray-traced references big
enough to matter are split into tiles (:mod:`raytrace.tiles`) that are assembled
bit-identically. The reference store is filled with it (:mod:`.references`).
"""

from __future__ import annotations

from contextlib import closing
from dataclasses import dataclass
from typing import Iterable, Iterator

from shadecheck.scenes.model import AreaLight, Scene

from shadecheck.validation.parallel.executors import MAX_ATTEMPTS, Executor, Job, Outcome, worker_threads


@dataclass(frozen=True, eq=False)  # hashable by identity: a Scene holds dicts
class RenderRequest:
    """One image to make: (scene with its settings applied, engine, shading, local_only)."""

    key: str
    scene: Scene
    engine: str = "raytrace"
    shading: str | None = None
    local_only: bool = False


def render_job(scene: Scene, engine: str, shading: str | None, local_only: bool):
    """Worker side: one whole render with the named engine → RenderResult."""
    from shadecheck.validation.engines import render_with

    return render_with(engine, scene, shading=shading, local_only=local_only, threads=worker_threads())


def tile_job(scene: Scene, index: int, count: int, local_only: bool, shading: str | None = None):
    """Worker side: one tile of a ray-traced reference → :class:`raytrace.tiles.Tile`."""
    from shadecheck.raytrace.tiles import render_tile

    return render_tile(scene, index, count, local_only=local_only, threads=worker_threads(), shading=shading)


def work_estimate(scene: Scene) -> int:
    """Rays a render costs, roughly: W·H·spp·(1 + light samples per hit); orders the jobs, longest first."""
    samples = sum(l.samples if isinstance(l, AreaLight) else 1 for l in scene.lights)
    return scene.camera.width * scene.camera.height * scene.render.spp * (1 + samples)


def render_jobs(requests: list[RenderRequest], *, tiles: bool = True,
                tile_work: int | None = None) -> tuple[list[Job], dict[str, int]]:
    """Jobs for the requests, longest first, and the number of tiles of each tiled request.

    ``tile_work`` overrides :data:`raytrace.tiles.TILE_WORK` (rays per tile).
    """
    from shadecheck.raytrace.tiles import TILE_WORK, tile_count

    jobs: list[tuple[float, Job]] = []
    counts: dict[str, int] = {}
    for r in requests:
        work = work_estimate(r.scene)
        n = tile_count(r.scene, tile_work or TILE_WORK) if tiles and r.engine == "raytrace" else 1
        if n > 1:
            counts[r.key] = n
            jobs += [(work / n, Job(f"{r.key}#tile{k}", tile_job, (r.scene, k, n, r.local_only, r.shading)))
                     for k in range(n)]
        else:
            jobs.append((work, Job(r.key, render_job, (r.scene, r.engine, r.shading, r.local_only))))
    jobs.sort(key=lambda wj: -wj[0])  # stable: equal work keeps the request order
    return [j for _, j in jobs], counts


def render_all(requests: Iterable[RenderRequest], executor: Executor, *, tiles: bool = True,
               tile_work: int | None = None,
               max_attempts: int = MAX_ATTEMPTS) -> Iterator[tuple[RenderRequest, Outcome]]:
    """Render every request on ``executor``; yield ``(request, outcome)`` as each image is complete.

    ``outcome.value`` is the :class:`shading.result.RenderResult` — for tiled references the
    assembled one (bit-identical to a single-process render, ``stats["tiles"]`` set). A request
    whose tile fails after all attempts yields one error outcome; its other tiles are dropped.
    """
    requests = list(requests)
    by_key = {r.key: r for r in requests}
    if len(by_key) != len(requests) or any("#tile" in k for k in by_key):
        raise ValueError("request keys must be unique and free of '#tile'")
    jobs, counts = render_jobs(requests, tiles=tiles, tile_work=tile_work)
    with closing(executor.run(jobs, max_attempts=max_attempts)) as outcomes:  # closing us stops it
        yield from _gather(outcomes, by_key, counts, executor.workers)


def _gather(outcomes, by_key, counts, workers):
    """Pass whole renders through; collect the tiles of each tiled request and assemble them."""
    from shadecheck.raytrace.tiles import assemble

    parts: dict[str, list] = {k: [] for k in counts}
    failed: set[str] = set()
    for out in outcomes:
        key, _, _ = out.key.partition("#tile")
        request = by_key[key]
        if key not in counts:
            yield request, out
            continue
        if key in failed:
            continue
        if not out.ok:
            failed.add(key)
            parts.pop(key, None)
            yield request, Outcome(key, error=f"{out.key}: {out.error}", attempts=out.attempts)
            continue
        parts[key].append(out)
        if len(parts[key]) == counts[key]:
            done = parts.pop(key)
            seconds = sum(o.seconds for o in done)
            result = assemble(request.scene, [o.value for o in done], local_only=request.local_only,
                              threads=workers, wall=seconds,
                              shading=request.shading if request.engine == "raytrace" else None)
            yield request, Outcome(key, result, attempts=max(o.attempts for o in done), seconds=seconds)
