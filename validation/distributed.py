"""Run many renders at once: a local process pool or a Dask cluster, with bounded retries and clean Ctrl-C.

An :class:`Executor` runs :class:`Job` s — an importable function and its arguments — and yields
one :class:`Outcome` per job as soon as it finishes, in completion order, so the caller can store
each result the moment it arrives. Two back ends, one behaviour:

- :class:`LocalExecutor`: ``concurrent.futures.ProcessPoolExecutor`` with N spawned processes
  (``--workers N``, default the number of cores). At most N jobs are in the pool at a time, so a
  worker that dies takes down only the jobs that were really running; the pool is rebuilt and
  those jobs retried.
- :class:`DaskExecutor`: ``dask.distributed.Client(ADDRESS)`` (``--scheduler ADDRESS``). A worker
  that dies is rescheduled by the Dask scheduler itself (its ``allowed-failures`` setting) and only
  reported here as ``KilledWorker`` once the scheduler gives up.

A job that raises is resubmitted up to ``max_attempts`` times in all; after the last failure it
becomes an error outcome and every other job still runs to completion. Input errors that would fail
identically again (:class:`scenes.errors.SceneError`, :class:`validation.engines.EngineUnavailable`)
are not retried. Ctrl-C (or a consumer that stops iterating) cancels what is queued, stops the
local worker processes and re-raises; every outcome already yielded is the caller's to keep.

:func:`render_all` builds on it: one job per (scene, engine, setting), and ray-traced references
big enough to matter split into tiles (:mod:`raytrace.tiles`) that are assembled bit-identically.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import multiprocessing
import os
import re
import signal
import time
import traceback
import uuid
from collections import deque
from contextlib import closing
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Iterator, Mapping

from scenes.errors import SceneError
from scenes.model import AreaLight, Scene

from .engines import EngineUnavailable

MAX_ATTEMPTS = 3  # first run + 2 retries
POLL_SECONDS = 0.25  # how often a wait wakes up, so Ctrl-C is seen promptly on every platform
NOT_RETRIED = (SceneError, EngineUnavailable)  # bad input or a missing engine: the same again next time


@dataclass(frozen=True)
class Job:
    """One unit of work: ``fn(*args, **kwargs)`` on some worker.

    ``fn`` must be importable by the workers (a module-level function of an installed package),
    since it travels by reference. ``key`` names the job in outcomes and error rows.
    """

    key: str
    fn: Callable
    args: tuple = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)


@dataclass
class Outcome:
    """What became of one job.

    Attributes
    ----------
    key : str, the job's key
    value : the function's return value (None on error)
    error : str or None, ``"ExceptionType: message"`` of the last failed attempt
    attempts : int, submissions made (Dask may also have rerun it after worker deaths)
    seconds : float, time the successful attempt ran on its worker (0 on error)
    """

    key: str
    value: Any = None
    error: str | None = None
    attempts: int = 1
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.error is None


class WorkerDied(RuntimeError):
    """A local worker process died (killed, out of memory, a crash in native code) while running the job."""


class JobFailed(Exception):
    """A job raised on its worker: the original error as text, since not every exception pickles.

    (``SceneError(source, field, message)`` for one cannot be rebuilt from its ``args``.)

    Attributes
    ----------
    error : str, ``"ExceptionType: message"``
    final : bool, whether retrying is pointless (bad input, engine unavailable)
    trace : str, the worker's traceback
    """

    def __init__(self, error: str, final: bool = False, trace: str = ""):
        super().__init__(error, final, trace)
        self.error, self.final, self.trace = error, final, trace

    def __str__(self) -> str:
        return self.error


# --- what runs on the worker -------------------------------------------------------------------

_worker_threads: int | None = None


def worker_threads() -> int:
    """Threads a render inside a job should use: this worker's share of the machine's cores.

    Set per job by the executor (cores ÷ concurrent jobs on that machine); outside a job, all
    cores. Renders are bit-identical whatever the thread count, so this only affects speed.
    """
    return _worker_threads or os.cpu_count() or 1


def _dask_share() -> int | None:
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        return None
    slots = getattr(getattr(worker, "state", None), "nthreads", None) or getattr(worker, "nthreads", 1)
    return max(1, (os.cpu_count() or 1) // max(1, slots))


def _invoke(fn: Callable, args: tuple, kwargs: Mapping, threads: int | None) -> tuple[Any, float]:
    """Run one job on the worker; returns ``(value, seconds)``."""
    global _worker_threads
    _worker_threads = threads or _dask_share()
    t0 = time.perf_counter()
    try:
        value = fn(*args, **dict(kwargs))
    except Exception as exc:
        raise JobFailed(describe(exc), isinstance(exc, NOT_RETRIED), traceback.format_exc()) from None
    return value, time.perf_counter() - t0


def _ignore_sigint() -> None:
    # Ctrl-C reaches the whole process group; only the parent decides what to stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def describe(exc: BaseException) -> str:
    """One line for an error row: ``ExceptionType: message``."""
    if isinstance(exc, JobFailed):
        return exc.error
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


# --- executors ---------------------------------------------------------------------------------

class Executor:
    """Runs jobs on some workers with bounded retries; see the module docstring."""

    name = "executor"
    workers = 1

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:  # Ctrl-C or an error in the caller: don't wait for the running jobs
            self._abort([])

    def close(self) -> None:
        """Release the workers once they are idle (idempotent)."""

    # back-end hooks
    def _capacity(self) -> int:
        raise NotImplementedError

    def _submit(self, job: Job, attempt: int):
        raise NotImplementedError

    def _wait(self, futures: list) -> list:
        raise NotImplementedError

    def _result(self, future) -> tuple[Any, float]:
        raise NotImplementedError

    def _final(self, exc: BaseException) -> bool:
        """Whether a failure must not be retried here."""
        return isinstance(exc, NOT_RETRIED) or (isinstance(exc, JobFailed) and exc.final)

    def _recover(self) -> None:
        """Called after a batch of outcomes in which a worker died."""

    def _ensure(self) -> None:
        """Make the workers ready (again, after an aborted run)."""

    def _abort(self, futures: list) -> None:
        raise NotImplementedError

    def run(self, jobs: Iterable[Job], *, max_attempts: int = MAX_ATTEMPTS) -> Iterator[Outcome]:
        """Run every job; yield one :class:`Outcome` each, in completion order.

        Parameters
        ----------
        jobs : iterable of Job
            Keys must be unique. Submitted in the given order (put the longest first).
        max_attempts : int
            Submissions per job before it is reported as an error.
        """
        queue = deque(jobs)
        keys = [j.key for j in queue]
        if len(set(keys)) != len(keys):
            raise ValueError("job keys must be unique")
        attempts = {k: 0 for k in keys}
        inflight: dict = {}
        self._ensure()
        try:
            while queue or inflight:
                while queue and len(inflight) < self._capacity():
                    job = queue.popleft()
                    attempts[job.key] += 1
                    inflight[self._submit(job, attempts[job.key])] = job
                died = False
                for future in self._wait(list(inflight)):
                    job = inflight.pop(future)
                    try:
                        value, seconds = self._result(future)
                    except Exception as exc:  # noqa: BLE001 - any failure of the job becomes a row
                        died |= isinstance(exc, WorkerDied)
                        if self._final(exc) or attempts[job.key] >= max_attempts:
                            yield Outcome(job.key, error=describe(exc), attempts=attempts[job.key])
                        else:
                            queue.appendleft(job)  # retry before starting new work
                    else:
                        yield Outcome(job.key, value, attempts=attempts[job.key], seconds=seconds)
                if died:
                    self._recover()
        except BaseException:  # Ctrl-C, or the consumer closed the generator
            self._abort(list(inflight))
            raise


def _spawn_context():
    # Not fork: the parent may hold threads (render pools, Dask's event loop) and Embree state.
    # The forkserver imports the renderer once, so each worker starts from a warm copy.
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["numpy", "raytrace.renderer", "validation.distributed"])
    return ctx


class LocalExecutor(Executor):
    """``workers`` processes on this machine (``--workers N``)."""

    def __init__(self, workers: int | None = None):
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.name = f"local ({self.workers} worker{'s' if self.workers > 1 else ''})"
        # Each job's renders get this process's share of the cores: no oversubscription.
        self._threads = max(1, (os.cpu_count() or 1) // self.workers)
        self._pool: cf.ProcessPoolExecutor | None = None
        self._start()

    def _start(self) -> None:
        self._pool = cf.ProcessPoolExecutor(self.workers, mp_context=_spawn_context(),
                                            initializer=_ignore_sigint)

    def _capacity(self) -> int:
        return self.workers

    def _submit(self, job: Job, attempt: int):
        return self._pool.submit(_invoke, job.fn, job.args, job.kwargs, self._threads)

    def _wait(self, futures: list) -> list:
        done, _ = cf.wait(futures, timeout=POLL_SECONDS, return_when=cf.FIRST_COMPLETED)
        return list(done)

    def _result(self, future):
        try:
            return future.result()
        except cf.process.BrokenProcessPool as exc:
            raise WorkerDied("a worker process died while running it") from exc

    def _recover(self) -> None:
        # A broken pool fails every job in it at once; those still in the in-flight set fail the
        # same way on the next wait (and are retried on the new pool), so rebuild only once.
        if self._pool is not None and getattr(self._pool, "_broken", True):
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._start()

    def _ensure(self) -> None:
        if self._pool is None:
            self._start()

    def _terminate(self) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:  # running renders would otherwise finish before the pool lets go
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(5)

    def _abort(self, futures: list) -> None:
        for f in futures:
            f.cancel()
        self._terminate()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None


class DaskExecutor(Executor):
    """A Dask distributed scheduler (``--scheduler ADDRESS``) or an existing ``Client``."""

    def __init__(self, address: str | None = None, *, client=None, timeout: float = 10.0):
        from distributed import Client

        if client is None and not address:
            raise ValueError("a scheduler address or a client is needed")
        self._own = client is None
        try:
            self._client = client or Client(address, timeout=timeout, set_as_default=False)
        except OSError as exc:  # unreachable scheduler: a usage error, not a traceback
            raise ConnectionError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        self.workers = max(1, sum(self._client.nthreads().values()))
        self.name = f"dask ({self._client.scheduler.address}, {self.workers} threads)"

    def _ensure(self) -> None:
        if self._client is None:
            raise RuntimeError("this Dask executor was closed (after an interrupted run)")

    def _capacity(self) -> int:
        # Everything goes to the scheduler at once: it balances, and workers may join later.
        return 1 << 30

    def _submit(self, job: Job, attempt: int):
        key = f"{re.sub(r'[^A-Za-z0-9_.-]+', '_', job.key)}-{attempt}-{uuid.uuid4().hex[:8]}"
        return self._client.submit(_invoke, job.fn, job.args, job.kwargs, None, key=key, pure=False)

    def _wait(self, futures: list) -> list:
        from distributed import wait

        try:
            with self._client.as_current():  # wait() asks for "the" client; ours isn't the default
                return list(wait(futures, timeout=POLL_SECONDS, return_when="FIRST_COMPLETED").done)
        except TimeoutError:
            return []

    def _result(self, future):
        try:
            return future.result()
        finally:
            future.release()  # the value now lives here; free the worker's copy

    def _final(self, exc: BaseException) -> bool:
        from distributed import KilledWorker

        # The scheduler already retried it on other workers (allowed-failures) before giving up.
        return super()._final(exc) or isinstance(exc, KilledWorker)

    def _abort(self, futures: list) -> None:
        try:
            self._client.cancel(futures, force=True)
        finally:
            self.close()

    def close(self) -> None:
        if self._own and self._client is not None:
            self._client.close()
        self._client = None if self._own else self._client


# --- command-line plumbing ---------------------------------------------------------------------

def add_parallel_options(parser: argparse.ArgumentParser) -> None:
    """``--workers N`` / ``--scheduler ADDRESS`` (mutually exclusive) for any command that runs a suite."""
    from .commands.render import positive_int

    group = parser.add_mutually_exclusive_group()
    group.add_argument("--workers", type=positive_int, metavar="N",
                       help="local worker processes (default: the number of cores)")
    group.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on a Dask distributed scheduler, e.g. tcp://127.0.0.1:8786")


def executor_from_args(args) -> Executor:
    """The executor the options ask for (a :class:`DaskExecutor` when ``--scheduler`` is given)."""
    from .cli import UsageError

    if getattr(args, "scheduler", None):
        try:
            return DaskExecutor(args.scheduler)
        except (ConnectionError, ValueError) as exc:
            raise UsageError(f"--scheduler: {exc}") from None
    return LocalExecutor(getattr(args, "workers", None))


# --- renders as jobs ---------------------------------------------------------------------------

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
    from .engines import render_with

    return render_with(engine, scene, shading=shading, local_only=local_only, threads=worker_threads())


def tile_job(scene: Scene, index: int, count: int, local_only: bool):
    """Worker side: one tile of a ray-traced reference → :class:`raytrace.tiles.Tile`."""
    from raytrace.tiles import render_tile

    return render_tile(scene, index, count, local_only=local_only, threads=worker_threads())


def work_estimate(scene: Scene) -> int:
    """Rays a render costs, roughly: W·H·spp·(1 + light samples per hit); orders the jobs, longest first."""
    samples = sum(l.samples if isinstance(l, AreaLight) else 1 for l in scene.lights)
    return scene.camera.width * scene.camera.height * scene.render.spp * (1 + samples)


def render_jobs(requests: list[RenderRequest], *, tiles: bool = True,
                tile_work: int | None = None) -> tuple[list[Job], dict[str, int]]:
    """Jobs for the requests, longest first, and the number of tiles of each tiled request.

    ``tile_work`` overrides :data:`raytrace.tiles.TILE_WORK` (rays per tile).
    """
    from raytrace.tiles import TILE_WORK, tile_count

    jobs: list[tuple[float, Job]] = []
    counts: dict[str, int] = {}
    for r in requests:
        work = work_estimate(r.scene)
        n = tile_count(r.scene, tile_work or TILE_WORK) if tiles and r.engine == "raytrace" else 1
        if n > 1:
            counts[r.key] = n
            jobs += [(work / n, Job(f"{r.key}#tile{k}", tile_job, (r.scene, k, n, r.local_only)))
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
    from raytrace.tiles import assemble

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
                              threads=workers, wall=seconds)
            yield request, Outcome(key, result, attempts=max(o.attempts for o in done), seconds=seconds)
