"""Run many jobs at once: a local process pool or a Dask cluster, with bounded retries and clean Ctrl-C.

An :class:`Executor` runs :class:`Job` s — an importable function and its arguments — and yields
one :class:`Outcome` per job as soon as it finishes, in completion order, so the caller can store
each result the moment it arrives. Two back ends, one behaviour:

- :class:`LocalExecutor`: ``concurrent.futures.ProcessPoolExecutor`` with N processes forked
  from a forkserver that has the renderer imported (``--workers N``, default the number of
  cores). At most 2N jobs are in the pool at a time (one running and one waiting per worker), so
  a worker that dies takes down only those; the pool is rebuilt and those jobs retried. The
  workers run OpenBLAS single-threaded (:mod:`.blas`).
- :class:`DaskExecutor`: ``dask.distributed.Client(ADDRESS)`` (``--scheduler ADDRESS``). A worker
  that dies is rescheduled by the Dask scheduler itself (its ``allowed-failures`` setting) and only
  reported here as ``KilledWorker`` once the scheduler gives up.

A job that raises is resubmitted up to ``max_attempts`` times in all; after the last failure it
becomes an error outcome and every other job still runs to completion. Input errors that would fail
identically again (:class:`scenes.errors.SceneError`, :class:`shading.engine.EngineUnavailable`)
are not retried. Ctrl-C (or a consumer that stops iterating) cancels what is queued, stops the
local worker processes and re-raises; every outcome already yielded is the caller's to keep.

:mod:`shadecheck.validation.parallel.distributed` builds shadecheck's renders and suites on it.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import re
import signal
import time
import traceback
import uuid
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Iterator, Mapping

from shadecheck.scenes.errors import SceneError

from shadecheck.shading.engine import EngineUnavailable

from shadecheck.validation.parallel.blas import BLAS_ENVIRONMENT, environment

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


def _dask_share(shares: Mapping[str, int]) -> int | None:
    """Threads for a job on this Dask worker: its host's cores over the threads of all workers there."""
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        return None
    if worker.address in shares:
        return shares[worker.address]
    # A worker that joined after the run started: assume it is alone on its machine.
    slots = getattr(getattr(worker, "state", None), "nthreads", None) or getattr(worker, "nthreads", 1)
    return max(1, (os.cpu_count() or 1) // max(1, slots))


def host_shares(workers: Mapping[str, dict], cores: Mapping[str, int]) -> dict[str, int]:
    """Worker address → threads per job, sharing each machine's cores among all its workers' threads.

    ``workers`` is the scheduler's ``{address: {"host": ..., "nthreads": ...}}``, ``cores`` the
    ``os.cpu_count()`` each worker reported. ``dask worker --nworkers 4 --nthreads 1`` on 16
    cores gives every job 4 threads; on 4 cores, 1.
    """
    per_host: dict[str, int] = {}
    for info in workers.values():
        per_host[info["host"]] = per_host.get(info["host"], 0) + max(1, info.get("nthreads", 1))
    return {addr: max(1, cores.get(addr, 1) // per_host[info["host"]]) for addr, info in workers.items()}


def _invoke(fn: Callable, args: tuple, kwargs: Mapping, threads: int | Mapping[str, int]) -> tuple[Any, float]:
    """Run one job on the worker; returns ``(value, seconds)``.

    ``threads``: the job's thread count, or for Dask the :func:`host_shares` map.
    """
    global _worker_threads
    _worker_threads = _dask_share(threads) if isinstance(threads, Mapping) else threads
    t0 = time.perf_counter()
    try:
        value = fn(*args, **dict(kwargs))
    except Exception as exc:
        raise JobFailed(describe(exc), isinstance(exc, NOT_RETRIED), traceback.format_exc()) from None
    return value, time.perf_counter() - t0


def _worker_init(threads: int) -> None:
    """Start of a local worker process."""
    from shadecheck.validation.parallel.orphans import guard_worker

    guard_worker()  # it dies with its parent: no worker outlives a killed validate
    # Ctrl-C reaches the whole process group; only the parent decides what to stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # OpenMP libraries (FLIP) read this when first loaded, after this point: N workers × all
    # cores each would oversubscribe the machine. An explicit setting by the user wins.
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))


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
    # (Not FLIP: its OpenMP runtime must load after _worker_init has set OMP_NUM_THREADS.)
    ctx.set_forkserver_preload(["numpy", "shadecheck.raytrace.renderer", "shadecheck.raytrace.tiles", "shadecheck.raster.software",
                                "shadecheck.validation.suite.runner", "shadecheck.validation.parallel.executors", "shadecheck.validation.parallel.distributed",
                                "shadecheck.validation.parallel.orphans"])
    # The forkserver (and so every worker) takes this process's environment when it starts, here;
    # a forkserver already running keeps the one it started with.
    from multiprocessing import forkserver

    from shadecheck.validation.parallel.orphans import PARENT_ENV

    previous = os.environ.get(PARENT_ENV)
    os.environ[PARENT_ENV] = str(os.getpid())  # the forkserver watches this process (orphans)
    try:
        with environment(BLAS_ENVIRONMENT):
            forkserver.ensure_running()
    finally:
        if previous is None:
            os.environ.pop(PARENT_ENV, None)
        else:
            os.environ[PARENT_ENV] = previous
    return ctx


class LocalExecutor(Executor):
    """``workers`` processes on this machine (``--workers N``).

    ``threads``: threads per job (renders, OpenMP); default the cores divided among the workers.
    """

    def __init__(self, workers: int | None = None, *, threads: int | None = None):
        from shadecheck.validation.engines import MAX_WORKERS

        self.workers = max(1, min(workers or os.cpu_count() or 1, MAX_WORKERS))
        self.name = f"local ({self.workers} worker{'s' if self.workers > 1 else ''})"
        # Each job's renders get this process's share of the cores: no oversubscription.
        self._threads = threads or max(1, (os.cpu_count() or 1) // self.workers)
        self._pool: cf.ProcessPoolExecutor | None = None
        self._start()

    def _start(self) -> None:
        self._pool = cf.ProcessPoolExecutor(self.workers, mp_context=_spawn_context(),
                                            initializer=_worker_init, initargs=(self._threads,))

    def _capacity(self) -> int:
        # One job waiting per worker besides the one it runs: a worker that finishes starts its
        # next job at once, instead of idling while its result travels back and this process
        # handles it (with jobs of a few tens of milliseconds, that idling was half the time).
        return 2 * self.workers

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
        if client is None:
            from shadecheck.validation.parallel.dask_probe import probe_scheduler

            # A few seconds' handshake first: Client would hang on a service that is not Dask, or
            # allocate what its bytes ask for, and a failed Client complains again when collected.
            probe_scheduler(address)
        try:
            self._client = client or Client(address, timeout=timeout, set_as_default=False)
        except (OSError, ValueError, TypeError) as exc:  # unreachable or malformed: a usage error
            raise ConnectionError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        self.workers = max(1, sum(self._client.nthreads().values()))
        self.name = f"dask ({self._client.scheduler.address}, {self.workers} threads)"
        try:
            info = self._client.scheduler_info()["workers"]
            self._shares = host_shares(info, self._client.run(os.cpu_count))
        except Exception:  # noqa: BLE001 - no workers yet, or one left meanwhile: each job decides alone
            self._shares = {}

    def _ensure(self) -> None:
        if self._client is None:
            raise RuntimeError("this Dask executor was closed (after an interrupted run)")

    def _capacity(self) -> int:
        # Everything goes to the scheduler at once: it balances, and workers may join later.
        return 1 << 30

    def _submit(self, job: Job, attempt: int):
        key = f"{re.sub(r'[^A-Za-z0-9_.-]+', '_', job.key)}-{attempt}-{uuid.uuid4().hex[:8]}"
        return self._client.submit(_invoke, job.fn, job.args, job.kwargs, self._shares, key=key, pure=False)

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


def make_executor(workers: int | None = None, scheduler: str | None = None) -> Executor:
    """A :class:`DaskExecutor` on ``scheduler`` when given, else a :class:`LocalExecutor` of ``workers``.

    Raises
    ------
    ExecutorError
        The scheduler cannot be reached or its address is malformed (the message says which).
    """
    if scheduler:
        try:
            return DaskExecutor(scheduler)
        except (ConnectionError, ValueError) as exc:
            raise ExecutorError(str(exc)) from None
    return LocalExecutor(workers)


class ExecutorError(ValueError):
    """An executor that cannot be made as asked (an unreachable or malformed scheduler address)."""
