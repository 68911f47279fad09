"""The validation suite: a list of tasks (scene, engine, shading) in, a list of results out.

:func:`run_task` is a plain function of one picklable :class:`Task` and picklable
:class:`SuiteOptions`, returning a picklable :class:`TaskResult`, so the same tasks can be
run in a loop (:func:`run_suite`), a process pool or a Dask cluster. Each task renders the
test image, fetches its references from the store and judges it (:mod:`.judge`): against the
model-matched reference of its mode for the verdict, against the truth for the approximation's
cost beside it. An engine this machine cannot run becomes an
``unavailable`` result, a crash an ``error`` result — never an exception out of the suite.
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from shadecheck.scenes.conventions import SHADING_MODES
from shadecheck.shading.image_io import RenderImage

from shadecheck.validation.comparison.compare import ComparisonResult
from shadecheck.validation.engines import DEFAULT_ENGINES, engine_modes
from shadecheck.validation.request import JudgeRequest
from shadecheck.validation.suite.judge import judge
from shadecheck.validation.suite.store import ReferenceRecord, ReferenceStore

DEFAULT_SHADINGS = SHADING_MODES
STATUSES = ("pass", "fail", "unavailable", "error")
FLIP_FOLDER = ".flip"  # inside the reference store: FLIP results kept by content


@dataclass(frozen=True)
class Task:
    """One comparison to run.

    Attributes
    ----------
    scene : str, a scene file path or built-in scene name
    engine : str, the engine under test
    shading : str or None, its shading mode (None for engines without modes)
    overrides : tuple of (name, value), keyword arguments for :meth:`Scene.with_overrides`
    """

    scene: str
    engine: str
    shading: str | None = None
    overrides: tuple[tuple[str, object], ...] = ()

    @property
    def id(self) -> str:
        return f"{self.scene}/{self.engine}/{self.shading or '-'}"

    def to_dict(self) -> dict:
        return {"scene": self.scene, "engine": self.engine, "shading": self.shading,
                "overrides": dict(self.overrides)}


def make_tasks(scenes, engines=DEFAULT_ENGINES, shadings=DEFAULT_SHADINGS, overrides: dict | None = None) -> list[Task]:
    """Every (scene, engine, shading) combination, in that nesting order."""
    # Hashable (the cache keys on it): a mapping value, the pipeline conventions, becomes sorted pairs.
    over = tuple(sorted((k, tuple(sorted(v.items())) if isinstance(v, dict) else v)
                        for k, v in (overrides or {}).items() if v is not None))
    tasks = []
    for scene in scenes:
        for engine in engines:
            # An engine without shading modes (a reference itself) is one task per scene.
            modes = tuple(shadings) if engine_modes(engine) else (None,)
            tasks.extend(Task(str(scene), engine, mode, over) for mode in modes)
    return tasks


@dataclass(frozen=True)
class SuiteOptions:
    """How tasks run (picklable, shared by every task).

    Attributes
    ----------
    store : str, the reference store's root folder
    update : bool, rewrite stale references (``--update``)
    write : bool, store missing references (False: a read-only store)
    threads : int or None, render threads per task
    flip : {"auto", "all", "none"}, which comparisons compute FLIP (:mod:`.judge`)
    engines : tuple of Engine, records of engines a worker's registry may lack (``validate --external``
        programs, engines registered at run time); each worker registers them before it renders
    identify : {"auto", "all", "none"}, whether a failing verdict says which other model reference the image
        matches (:mod:`.identify`)
    """

    store: str
    update: bool = False
    write: bool = True
    threads: int | None = None
    flip: str = "auto"
    engines: tuple = ()
    identify: str = "auto"


@dataclass
class TaskResult:
    """The outcome of one task; ``status`` is one of :data:`STATUSES`.

    ``test`` describes the test render (engine, plan, stats, settings, seconds, notes),
    ``references`` how each reference was obtained, ``timings`` the seconds per step.
    The images are kept for the report but left out of :meth:`to_dict`.
    """

    task: Task
    status: str
    message: str
    scene_name: str = ""
    description: str = ""
    comparison: ComparisonResult | None = None
    references: list[ReferenceRecord] = field(default_factory=list)
    test: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    traceback: str = ""
    test_image: RenderImage | None = field(default=None, repr=False)
    reference_image: RenderImage | None = field(default=None, repr=False)
    truth_image: RenderImage | None = field(default=None, repr=False)

    @property
    def passed(self) -> bool:
        return self.status == "pass"

    def to_dict(self) -> dict:
        return {
            "id": self.task.id, **self.task.to_dict(), "scene_name": self.scene_name,
            "description": self.description, "status": self.status, "message": self.message,
            "comparison": self.comparison.to_dict() if self.comparison else None,
            "references": [r.to_dict() for r in self.references],
            "test": self.test, "timings": self.timings, "traceback": self.traceback,
        }


class SuiteCache:
    """What tasks of one process share: loaded scenes, references, pixel-centre hits, approximation
    lines (one per scene, mode and conventions, whatever the engine) and FLIP results."""

    def __init__(self):
        self.scenes: dict = {}
        self.references: dict = {}
        self.hits: dict = {}
        self.approximations: dict = {}
        self.flips: dict = {}  # store folder → FlipCache
        self.logged: set = set()  # reference messages already shown (several tasks share one)

    def flip_cache(self, options: SuiteOptions):
        """FLIP results by content, kept in the store's ``.flip/`` folder (read-only with ``write=False``)."""
        key = (options.store, options.write)
        if key not in self.flips:
            from shadecheck.validation.comparison.flip_cache import FlipCache

            self.flips[key] = FlipCache(Path(options.store) / FLIP_FOLDER, write=options.write)
        return self.flips[key]

    def scene(self, task: Task):
        key = (task.scene, task.overrides)
        if key not in self.scenes:
            from shadecheck.scenes.loader import load_scene

            self.scenes[key] = load_scene(task.scene).with_overrides(**dict(task.overrides))
        return self.scenes[key]

    def reference(self, task: Task, scene, variant: str, options: SuiteOptions):
        key = (task.scene, task.overrides, variant, scene.raster)
        if key not in self.references:
            store = ReferenceStore(options.store)
            self.references[key] = store.get(scene, variant, update=options.update, write=options.write,
                                             threads=options.threads)
        return self.references[key]

    def pixel_hits(self, task: Task, scene):
        key = (task.scene, task.overrides)
        if key not in self.hits:
            from shadecheck.raytrace.pixel_hits import pixel_center_hits

            self.hits[key] = pixel_center_hits(scene)
        return self.hits[key]


def _unavailable_reason(exc: BaseException, engine: str) -> str | None:
    from shadecheck.validation.engines import EngineUnavailable, optional_modules

    if isinstance(exc, EngineUnavailable):
        return f"engine {engine} unavailable: {exc}"
    if isinstance(exc, ModuleNotFoundError) and exc.name in optional_modules():
        return f"engine {engine} unavailable: module {exc.name} is not installed here"
    return None


def compare_with_scene(test, scene, request: JudgeRequest, options: SuiteOptions, *,
                       cache: "SuiteCache | None" = None, task: "Task | None" = None, log=None):
    """Judge ``test`` against ``scene``'s references from the store (:func:`judge.judge`).

    Parameters
    ----------
    test : RenderResult, RenderImage, EXR path or (H, W, 3) array (see :func:`compare`)
    scene : Scene, with its overrides applied
    request : JudgeRequest, how the test is judged (its mode, tolerances, labels, policies)
    options : SuiteOptions, the store and its policy
    cache : SuiteCache, optional, shares references and pixel-centre hits between calls
    task : Task, optional, the cache key (default: one made from the scene)
    log : callable, optional, ``log(line)`` for references that were not simply reused

    Returns
    -------
    Judgement : the verdict (its ``approximation`` attached), the images and the reference records
    """
    cache = cache or SuiteCache()
    if task is None:
        task = Task(str(scene.path or scene.name), "image", request.shading)
        cache.scenes.setdefault((task.scene, task.overrides), scene)
    store = ReferenceStore(options.store)

    def candidate(variant, s):
        # Candidates of an identification: from the store (kept there under their own keys), not held in
        # memory — a failing task may try thirty of them.
        return store.get(s, variant, update=options.update, write=options.write, threads=options.threads)

    judgement = judge(test, scene, request, references=lambda v, s: cache.reference(task, s, v, options),
                      pixel_hits=cache.pixel_hits(task, scene), flip_cache=cache.flip_cache(options),
                      approximations=cache.approximations, candidate_references=candidate)
    if log is not None:
        for r in judgement.records:
            if r.state != "current" and r.path not in cache.logged:
                log(r.message)
                cache.logged.add(r.path)
    return judgement


def run_task(task: Task, options: SuiteOptions, cache: SuiteCache | None = None, progress=None,
             log=None) -> TaskResult:
    """Render, fetch the reference, compare: one :class:`TaskResult`, whatever happens.

    Parameters
    ----------
    progress : callable, optional
        ``progress(pixels)`` during the test render.
    log : callable, optional
        ``log(line)`` for what the user should see (references re-rendered, stale files).
    """
    from shadecheck.validation.engines import register, render_with

    cache = cache or SuiteCache()
    timings: dict[str, float] = {}
    t_start = time.perf_counter()
    try:
        scene = cache.scene(task)
    except Exception as exc:
        return TaskResult(task, "error", f"cannot load scene {task.scene}: {exc}", traceback=traceback.format_exc())
    base = dict(scene_name=scene.name, description=scene.description)
    try:
        t0 = time.perf_counter()
        for record in options.engines:  # they travel with the options, to any worker
            register(record)
        result = render_with(task.engine, scene, shading=task.shading, threads=options.threads, progress=progress)
        timings["test_render"] = time.perf_counter() - t0
    except Exception as exc:
        reason = _unavailable_reason(exc, task.engine)
        if reason is not None:
            return TaskResult(task, "unavailable", reason, **base)
        return TaskResult(task, "error", f"{task.engine} render failed: {type(exc).__name__}: {exc}", **base,
                          traceback=traceback.format_exc())
    test = {"engine": result.engine, "plan": result.plan, "stats": result.stats, "settings": result.settings,
            "seconds": result.seconds, "notes": list(result.notes)}
    try:
        t0 = time.perf_counter()
        request = JudgeRequest(shading=task.shading, labels={"scene": scene.name, "engine": task.engine},
                               store=options.store, update=options.update, flip=options.flip,
                               identify=options.identify)
        judgement = compare_with_scene(result, scene, request, options, cache=cache, task=task, log=log)
        comparison = judgement.comparison
        compare_seconds = comparison.seconds + (comparison.approximation.seconds if comparison.approximation else 0)
        timings["compare"] = compare_seconds
        timings["references"] = time.perf_counter() - t0 - compare_seconds
    except Exception as exc:
        return TaskResult(task, "error", f"comparison failed: {type(exc).__name__}: {exc}", **base, test=test,
                          timings=timings, traceback=traceback.format_exc(), test_image=result.image)
    timings["total"] = time.perf_counter() - t_start
    status = "pass" if comparison.verdict_passed else "fail"
    return TaskResult(task, status, comparison.summary(), **base, comparison=comparison,
                      references=judgement.records, test=test, timings=timings, test_image=result.image,
                      reference_image=judgement.reference, truth_image=judgement.truth)


def task_pixels(task: Task, cache: SuiteCache) -> int:
    """Pixels of the task's test render (the progress bar's unit); 0 if its scene cannot load."""
    try:
        cam = cache.scene(task).camera
    except Exception:
        return 0
    return cam.width * cam.height


def run_suite(tasks: list[Task], options: SuiteOptions, *, log=None, show_progress: bool = True,
              on_result=None) -> list[TaskResult]:
    """Run every task in order in this process (one shared cache), with a progress bar on stderr.

    Parameters
    ----------
    log : callable, optional, ``log(line)`` for reference messages
    on_result : callable, optional, called with each :class:`TaskResult` as it arrives
    """
    from shadecheck.validation.progress import progress_bar

    cache = SuiteCache()
    sizes = [task_pixels(t, cache) for t in tasks]
    results = []
    with progress_bar(sum(sizes), "validate", enabled=show_progress) as advance:
        for task, size in zip(tasks, sizes):
            done = [0]

            def step(n, done=done):
                done[0] += n
                advance(n)

            result = run_task(task, options, cache, progress=step, log=log)
            advance(max(0, size - done[0]))  # tasks that rendered nothing still finish their share
            results.append(result)
            if on_result is not None:
                on_result(result)
    return results


@dataclass
class CrosscheckOutcome:
    """``validate --crosscheck``: one scene's Mitsuba cross-check, as reported beside the comparisons."""

    scene: str
    status: str  # pass | fail | unavailable | error
    message: str
    result: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"scene": self.scene, "status": self.status, "message": self.message, "result": self.result}


def _as_plain(obj) -> dict:
    import dataclasses

    if hasattr(obj, "to_dict"):
        return obj.to_dict()
    if dataclasses.is_dataclass(obj):
        return dataclasses.asdict(obj)
    if isinstance(obj, dict):
        return dict(obj)
    return {"value": repr(obj)}


def run_crosscheck(scene_arg: str, spp: int | None = None, overrides: dict | None = None) -> CrosscheckOutcome:
    """Call ``validation.groundtruth.crosscheck.crosscheck(scene, spp=...)`` if that module exists here."""
    from shadecheck.scenes.loader import load_scene
    from shadecheck.validation.engines import optional_modules

    try:
        from shadecheck.validation.groundtruth.crosscheck import crosscheck
    except ModuleNotFoundError as exc:
        if exc.name not in optional_modules():
            return CrosscheckOutcome(str(scene_arg), "error", f"cross-check cannot be imported: {exc}")
        return CrosscheckOutcome(str(scene_arg), "unavailable", f"cross-check not installed here: {exc}")
    scene = load_scene(scene_arg).with_overrides(**(overrides or {}))
    try:
        out = crosscheck(scene, spp=spp) if spp is not None else crosscheck(scene)
    except Exception as exc:
        reason = _unavailable_reason(exc, "mitsuba")
        if reason is not None:
            return CrosscheckOutcome(scene.name, "unavailable", reason)
        return CrosscheckOutcome(scene.name, "error", f"{type(exc).__name__}: {exc}")
    data = _as_plain(out)
    passed = getattr(out, "passed", data.get("passed"))
    status = "pass" if passed else ("fail" if passed is not None else "error")
    message = getattr(out, "summary", None)
    message = message() if callable(message) else (message or data.get("verdict") or status)
    return CrosscheckOutcome(scene.name, status, str(message), _json_safe(data))


def _json_safe(x):
    """Replace inf/nan by None and unknown objects by their repr, recursively."""
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, (int, str, bool)) or x is None:
        return x
    if hasattr(x, "tolist"):
        return _json_safe(x.tolist())
    return repr(x)


def counts(results: list[TaskResult]) -> dict[str, int]:
    return {s: sum(r.status == s for r in results) for s in STATUSES}


def exit_code(results: list[TaskResult], crosschecks: list[CrosscheckOutcome] = ()) -> int:
    """0 when every comparison that could run passed (and at least one ran), else 1."""
    c = counts(results)
    bad = c["fail"] + c["error"] + sum(x.status in ("fail", "error") for x in crosschecks)
    if bad:
        return 1
    return 0 if c["pass"] or any(x.status == "pass" for x in crosschecks) else 1


def summary(results: list[TaskResult], crosschecks: list[CrosscheckOutcome] = (), *, seconds: float = 0.0,
            store: str | Path | None = None, options: dict | None = None) -> dict:
    """The whole run as data: what ``summary.json`` and ``validate --json`` hold."""
    import datetime
    import platform

    from shadecheck.validation.comparison.tolerances import DEFAULTS

    code = exit_code(results, crosschecks)
    return _json_safe({
        "tool": "shadecheck validate",
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "host": platform.node(), "python": platform.python_version(),
        "options": dict(options or {}),
        "store": str(store) if store is not None else None,
        "passed": code == 0, "exit_code": code, "counts": counts(results), "seconds": seconds,
        "default_tolerances": {k: v.to_dict() for k, v in DEFAULTS.items()},
        "results": [r.to_dict() for r in results],
        "crosschecks": [c.to_dict() for c in crosschecks],
    })
