"""Shadecheck's validation suites as jobs on an :mod:`validation.parallel.executors` back end.

:func:`run_suite_on` / :func:`run_tasks` run ``validate``'s comparisons, after
:func:`validation.parallel.references.fill_references` has rendered the references they need
(as :mod:`validation.parallel.render_jobs`, tiled where big).
"""

from __future__ import annotations

import os
import uuid
from contextlib import closing
from typing import Any

from shadecheck.validation.parallel.executors import Executor, Job, make_executor, worker_threads
from shadecheck.validation.parallel.references import fill_references


# --- the validation suite on an executor --------------------------------------------------------

_run_cache: tuple[str, Any] | None = None


def _cache_for(run_id: str):
    """One :class:`validation.suite.runner.SuiteCache` per run and worker process (scenes, references).

    Keyed by the run so a long-lived Dask worker never serves a scene or reference from an
    earlier run, whose files may have changed since; only the latest run's cache is kept.
    """
    global _run_cache
    from shadecheck.validation.suite.runner import SuiteCache

    if _run_cache is None or _run_cache[0] != run_id:
        _run_cache = (run_id, SuiteCache())
    return _run_cache[1]


def suite_job(task, options, run_id: str):
    """Worker side: :func:`validation.suite.runner.run_task` with this worker's share of the cores."""
    from dataclasses import replace

    from shadecheck.validation.suite.runner import run_task

    return run_task(task, replace(options, threads=options.threads or worker_threads()), _cache_for(run_id))


def _reference_variants(scene, tasks: set[tuple[str, str | None]]) -> list[str]:
    """The references the suite's tasks (engine, shading) will ask for (:func:`judge.reference_variants`)."""
    from shadecheck.scenes.conventions import DEFAULT_SHADING
    from shadecheck.validation.engines import engine_modes
    from shadecheck.validation.suite.judge import reference_variants

    wanted = set()
    for name, shading in tasks:
        # Ray tracers under test cast shadows where lights do; rasterizers are judged by their mode.
        mode = (shading or DEFAULT_SHADING) if engine_modes(name) else None
        wanted |= set(reference_variants(scene, mode, casts_shadows=True).values())
    from shadecheck.validation.suite.store import VARIANTS

    return [v for v in VARIANTS if v in wanted]


def run_suite_on(tasks: list, options, executor: Executor, *, log=None, show_progress: bool = True,
                 on_result=None) -> list:
    """:func:`validation.suite.runner.run_suite` on ``executor``: same results, in task order.

    First every reference the tasks need that the store lacks is rendered (tiled when large)
    and stored, so no two workers render the same one; then one job per task. A task whose
    worker died or raised on every attempt becomes an ``error`` result; the others still arrive.

    Parameters
    ----------
    tasks : list of validation.suite.runner.Task
    options : validation.suite.runner.SuiteOptions
        ``threads=None`` gives each job its worker's share of the cores.
    log, on_result : callable, optional
        As for :func:`validation.suite.runner.run_suite`; ``on_result`` sees completion order.
    """
    from shadecheck.validation.progress import progress_bar
    from shadecheck.validation.suite.store import ReferenceStore
    from shadecheck.validation.suite.runner import SuiteCache, TaskResult, task_pixels

    log = log or (lambda line: None)
    cache = SuiteCache()  # client side: scenes only, to size the jobs
    sizes = [task_pixels(t, cache) for t in tasks]
    if options.write:
        scenes, engines = {}, {}
        for t in tasks:
            key = (t.scene, t.overrides)
            try:
                scenes.setdefault(key, cache.scene(t))
            except Exception:  # noqa: BLE001 - the task itself reports a scene that cannot load
                continue
            engines.setdefault(key, set()).add((t.engine, t.shading))

        def on_row(row):
            if row.state in ("rendered", "error"):
                label = f"reference {row.scene}/{row.variant}: "
                log(row.message if row.message.startswith("reference ") else label + row.message)

        # One label per (scene, overrides): the same scene at several turntable frames (or sizes) is several.
        labels = {k: k[0] + "".join(f" {name}={value}" for name, value in k[1] if name == "turntable")
                  for k in scenes}
        wanted = [(labels[k], s) for k, s in scenes.items()]
        variants = {labels[k]: _reference_variants(s, engines[k]) for k, s in scenes.items()}
        from shadecheck.validation.suite.judge import textbook_truths

        for label, textbook, variant in textbook_truths(wanted):  # a profile's truth is measured against it
            wanted.append((label, textbook))
            variants[label] = [variant]
        fill_references(wanted, ReferenceStore(options.store), executor, update=options.update, on_row=on_row,
                        variants=variants)
    run_id = uuid.uuid4().hex
    jobs = [Job(f"{i}:{t.id}", suite_job, (t, options, run_id)) for i, t in enumerate(tasks)]
    order = sorted(range(len(jobs)), key=lambda i: -sizes[i])  # biggest renders first
    results: list = [None] * len(tasks)
    logged: set[str] = set()
    with progress_bar(sum(sizes), "validate", enabled=show_progress) as advance:
        with closing(executor.run([jobs[i] for i in order])) as outcomes:
            for out in outcomes:
                i = int(out.key.split(":", 1)[0])
                if out.ok:
                    result = out.value
                    for record in result.references:
                        if record.state != "current" and record.path not in logged:
                            logged.add(record.path)
                            log(record.message)
                else:
                    result = TaskResult(tasks[i], "error",
                                        f"worker failed {out.attempts} time{'s' if out.attempts > 1 else ''}: "
                                        f"{out.error}")
                results[i] = result
                advance(sizes[i])
                if on_result is not None:
                    on_result(result)
    return results


def run_tasks(tasks: list, options, *, workers: int | None = None, scheduler: str | None = None, log=None,
              show_progress: bool = True, on_result=None) -> list:
    """What ``validate`` calls instead of :func:`validation.suite.runner.run_suite`: the same, in parallel.

    ``scheduler`` (a Dask address) runs the suite on that cluster; otherwise ``workers``
    processes (default: the number of cores). One worker (or a single task) runs in this
    process through :func:`run_suite` itself: nothing to gain from a pool.

    Raises
    ------
    ExecutorError
        The scheduler cannot be reached, or its address is malformed.
    """
    from shadecheck.validation.suite.runner import run_suite

    workers = min(workers or os.cpu_count() or 1, max(1, len(tasks)))  # no process without a task
    if not scheduler and workers == 1:
        return run_suite(tasks, options, log=log, show_progress=show_progress, on_result=on_result)
    with make_executor(workers=workers, scheduler=scheduler) as executor:
        return run_suite_on(tasks, options, executor, log=log, show_progress=show_progress, on_result=on_result)
