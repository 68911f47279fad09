"""The public API, exported as ``shadecheck.*``: load a scene, render it, judge an image, run a suite.

The CLI and the pytest plugin are thin layers on these functions (and on :mod:`.tools`). Importing
this module costs no numpy: the CLI loads a scene, or exits on bad input, before anything heavy.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterable

from shadecheck.scenes.conventions import SHADING_MODES
from shadecheck.scenes.model import Scene
from shadecheck.validation.engines import DEFAULT_ENGINES, DEFAULT_STORE
from shadecheck.validation.request import (  # noqa: F401 - the front ends build these through this module
    Execution,
    Extras,
    JudgeRequest,
    ValidateRequest,
    check_store,
)

if TYPE_CHECKING:
    from shadecheck.shading.result import RenderResult
    from shadecheck.validation.comparison.compare import ComparisonResult
    from shadecheck.validation.suite.runner import TaskResult


def profiles(name: str | None = None, *, all_conventions: bool = False) -> dict[str, dict]:
    """The pipeline profiles (``shadecheck profiles``) as data: name → description and conventions.

    Parameters
    ----------
    name : str, optional
        One profile (default: every one), or a saved profile file (``FILE.toml``: its row, with its
        ``base``, ``file`` and ``evidence``).
    all_conventions : bool
        Every convention, not only those that differ from the textbook's value.

    Returns
    -------
    dict
        Profile name → ``{"name", "description", "default", "conventions"}``, each convention
        ``{"value", "textbook", "differs", "source", "help", "equation"}``
        (:func:`scenes.profiles.profile_table`).

    Raises
    ------
    InvalidArgument
        Unknown profile (the message lists the names).
    SceneError
        A damaged profile file (one line naming the file and the field).
    """
    from shadecheck.scenes.conventions import PROFILES, unknown_profile
    from shadecheck.scenes.profile_files import is_profile_file, read_profile_file
    from shadecheck.scenes.profiles import profile_table, saved_profile_table
    from shadecheck.validation.engines import InvalidArgument

    if is_profile_file(name):  # a saved profile (compare --save-profile); a damaged one is a SceneError
        return saved_profile_table(read_profile_file(name), all_conventions=all_conventions)
    if name is not None and name not in PROFILES:
        raise InvalidArgument("name", unknown_profile(name))
    return profile_table(name, all_conventions=all_conventions)


def with_profile(overrides: dict, profile: str | None) -> dict:
    """``overrides`` (of :meth:`Scene.with_overrides`) with ``profile`` under their ``raster``: the profile
    replaces the scene's conventions, the single ones in ``overrides["raster"]`` override it."""
    if profile is None:
        return overrides
    return {**overrides, "raster": {"profile": profile, **dict(overrides.get("raster") or {})}}


def load_scene(source: str | Path | Scene, *, profile: str | None = None, **overrides) -> Scene:
    """A scene from a ``.toml`` path or a built-in name (``"spheres"``, ``"hard/grazing"``).

    Parameters
    ----------
    source : str, Path or Scene
    profile : str, optional
        A pipeline profile (:func:`profiles`) replacing the scene's ``[raster]`` conventions; single
        conventions in ``raster`` override it.
    **overrides
        Keyword arguments of :meth:`Scene.with_overrides`: ``width``, ``height``, ``spp``,
        ``seed``, ``area_samples``, ``area_estimator``, ``shadows``, ``raster``.

    Raises
    ------
    SceneError
        Bad input, one line naming the file, the field and what was expected.
    """
    from shadecheck.scenes.loader import check_resolution
    from shadecheck.scenes.loader import load_scene as load

    scene = source if isinstance(source, Scene) else load(source)
    overrides = with_profile(overrides, profile)
    if overrides:
        scene = scene.with_overrides(**overrides)
        check_resolution("overrides", "width", scene.camera.width, scene.camera.height)
    return scene


def render(scene: str | Path | Scene, engine: str = "raytrace", *, shading: str | None = None,
           local_only: bool = False, threads: int | None = None, progress: Callable[[int], None] | None = None,
           profile: str | None = None) -> RenderResult:
    """Render ``scene`` with an engine of :func:`shadecheck.engine_names` (default the ray tracer).

    Parameters
    ----------
    shading : {"flat", "gouraud", "phong"}, optional
        The rasterizers' shading mode (default phong).
    local_only : bool
        Ray tracer: no shadow rays.
    threads : int, optional
        Render threads (default: every core); the pixels do not depend on it.
    progress : callable, optional
        ``progress(pixels)`` as pixels finish.
    profile : str, optional
        Render under this pipeline profile's conventions (:func:`profiles`) instead of the scene's.

    Raises
    ------
    KeyError
        Unknown engine.
    EngineUnavailable
        The engine cannot run on this machine (the message says why).
    """
    from shadecheck.validation.engines import render_with

    if shading is not None and shading not in SHADING_MODES:
        raise ValueError(f"shading: expected one of {', '.join(SHADING_MODES)}, got {shading!r}")
    return render_with(engine, load_scene(scene, profile=profile), shading=shading, local_only=local_only,
                       threads=threads, progress=progress)


IMAGE_SUFFIXES = (".exr", ".png", ".jpg", ".jpeg", ".tif", ".tiff")


def as_scene(x) -> Scene | None:
    """A Scene, or a built-in scene name / ``.toml`` path loaded as one; None for images and image paths."""
    if isinstance(x, Scene):
        return x
    if isinstance(x, (str, Path)) and not str(x).lower().endswith(IMAGE_SUFFIXES):
        return load_scene(x)
    return None


def compare(test, reference, *, shading: str | None = None, scene: Scene | None = None, tolerances=None,
            store: str | Path = DEFAULT_STORE, update: bool = False, labels: dict | None = None,
            flip: str = "auto", encoding: str = "srgb", edge_tolerance_px: float | None = None,
            profile: str | None = None, identify: str = "auto") -> ComparisonResult:
    """Judge ``test`` against ``reference``: the verdict, the metrics and where the error is, as data.

    Parameters
    ----------
    test : RenderResult, RenderImage, image path (EXR; PNG, JPEG or TIFF of 8 or 16 bits) or (H, W, 3)
        linear float array
    reference : Scene, scene name or ``.toml`` path, or an image of the same kinds as ``test``
        A scene means its ray-traced references from the store ``store`` (rendered and stored
        when missing): the verdict is against what the test's shading mode and the scene's
        pipeline conventions should compute, and ``result.approximation`` says how far the
        mode is from the physical truth (its model reference against the ray tracer with shadows).
    shading : str, optional
        The test's shading mode (tolerances, attribution); read from a RenderResult by default.
    scene : Scene, optional
        When ``reference`` is an image: its ``[validation]`` tolerances and edge attribution.
    tolerances : Tolerances or dict, optional
        Over the scene's and the defaults (``fail``, ``failpercent``, ``hardfail``, ``flip``,
        ``nonnegative``).
    update : bool
        Re-render and rewrite a stale stored reference.
    flip : {"auto", "all", "none"}
        Which comparisons compute FLIP: ``auto`` the approximation's beauty and a failing verdict's (LDR-FLIP
        of the images as a preview shows them), ``all`` also a passing verdict's and every term's, with
        HDR-FLIP where the reference exceeds 1, ``none`` none.
    encoding : {"srgb", "linear"}
        How an 8- or 16-bit image file's codes map to values; its quantization (within half a code
        of the encoded reference) is not an error.
    edge_tolerance_px : float, optional
        The test pipeline's sub-pixel precision: centres this close to an edge are not judged
        (default: the test render's own stats, else 1/256 pixel).
    profile : str, optional
        When ``reference`` is a scene: judge under this pipeline profile (:func:`profiles`) instead of
        the scene's ``[raster]`` conventions; the approximation is then against the profile's own
        equation per pixel with shadows, and also says how far that truth is from the textbook's.
    identify : {"auto", "all", "none"}
        With a scene as the reference, a failing verdict tries the other model references that could have
        produced the image (other modes, each convention's values, each profile, the other encoding) and
        lists those it matches in ``result.matches`` (best first): ``auto`` stops at an exact match, ``all``
        judges every candidate, ``none`` never searches. A passing verdict has no ``matches``.
    """
    return compare_detailed(test, reference, JudgeRequest(
        shading=shading, scene=scene, tolerances=tolerances, store=store, update=update, labels=labels, flip=flip,
        encoding=encoding, edge_tolerance_px=edge_tolerance_px, profile=profile, identify=identify)).comparison


def compare_detailed(test, reference, request: JudgeRequest | None = None, /, **fields):
    """:func:`compare`, also returning the reference image and how each reference was obtained.

    Parameters
    ----------
    test, reference : as for :func:`compare`
    request : JudgeRequest, optional
        How to judge; else built from ``fields`` (the keywords of :func:`compare`).

    Returns
    -------
    Judgement
        ``comparison`` (ComparisonResult), ``reference`` and ``truth`` (RenderImage, the latter
        None when ``reference`` was an image) and ``records`` (how each reference was obtained).
    """
    from dataclasses import replace

    from shadecheck.shading.result import RenderResult
    from shadecheck.validation.comparison.compare import as_inputs
    from shadecheck.validation.comparison.compare import compare as compare_images
    from shadecheck.validation.suite.judge import FLIP_SETTINGS, Judgement
    from shadecheck.validation.suite.runner import SuiteOptions, compare_with_scene

    if request is not None and fields:
        raise TypeError(f"compare_detailed: give a request or its fields, not both ({', '.join(fields)})")
    q = request if request is not None else JudgeRequest(**fields)
    if isinstance(test, RenderResult) and q.shading is None and (test.settings or {}).get("shading"):
        q = replace(q, shading=test.settings["shading"])
    target = as_scene(reference)
    if q.profile is not None:
        if target is None:
            raise ValueError(f"profile {q.profile!r}: a profile applies when the reference is a scene, "
                             "not an image")
        target = load_scene(target, profile=q.profile)
    if target is not None:
        options = SuiteOptions(store=q.store, update=q.update, flip=q.flip, identify=q.identify)
        return compare_with_scene(test, target, q, options)
    ref = as_inputs(reference, "reference")
    flip = FLIP_SETTINGS[q.flip]
    result = compare_images(as_inputs(test, "test", q.encoding), ref, scene=q.scene, shading=q.shading,
                            tolerances=q.tolerances, labels={"shading": q.shading, **(q.labels or {})},
                            with_flip=flip.verdict, flip_terms=flip.verdict_terms, flip_hdr=flip.hdr)
    return Judgement(result, ref.image, None, [])


@dataclass
class ValidationRun:
    """The outcome of :func:`validate`.

    Attributes
    ----------
    results : list of TaskResult, one per (scene, engine, shading), in task order
    crosschecks : list of CrosscheckOutcome (``crosscheck=True``)
    costs : list of CostResult (``cost=True``)
    summary : dict, what ``summary.json`` and ``validate --json`` hold
    report : Path or None, the report's ``index.html``
    notes : list of str, what the run said about its references and sweeps
    turntable : list of TurntableSeries (``turntable=N``), one per (scene, engine, mode)
    frame_failures : list of str, the turntable frames (beyond frame 0) that did not pass
    report_error : str or None, why the report could not be written (the previous one, if any, is intact)
    """

    results: list[TaskResult]
    crosschecks: list = field(default_factory=list)
    costs: list = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    report: Path | None = None
    notes: list[str] = field(default_factory=list)
    turntable: list = field(default_factory=list)
    frame_failures: list[str] = field(default_factory=list)
    report_error: str | None = None

    @property
    def exit_code(self) -> int:
        """0 when every comparison that could run passed (and one ran), turntable frames included; else 1."""
        from shadecheck.validation.suite.runner import exit_code

        return exit_code(self.results, self.crosschecks) or (1 if self.frame_failures else 0)

    @property
    def passed(self) -> bool:
        return self.exit_code == 0


def validate(scenes: Iterable[str | Path] | None = None, *, engines: Iterable[str] | None = None,
             shadings: Iterable[str] = SHADING_MODES, overrides: dict | None = None, hard: bool = False,
             store: str | Path = DEFAULT_STORE, update: bool = False, report: str | Path | None = None,
             workers: int | None = 1, scheduler: str | None = None, threads: int | None = None,
             crosscheck: bool = False, crosscheck_spp: int | None = None, cost: bool = False,
             cost_quick: bool = False, turntable: int | None = None, externals: dict | None = None,
             external_timeout: float | None = None, flip: str = "auto", show_progress: bool = False,
             log: Callable[[str], None] | None = None, on_result: Callable[[TaskResult], None] | None = None,
             on_crosscheck=None, on_cost=None, options: dict | None = None,
             profile: str | None = None, identify: str = "auto") -> ValidationRun:
    """Judge every (scene, engine, shading) against its ray-traced reference; optionally write the report.

    Parameters
    ----------
    scenes : scene paths or built-in names (default: the built-in library; ``hard`` adds hard cases)
    engines, shadings : the engines under test (default :data:`DEFAULT_ENGINES`, or only the external
        programs when there are some) and their modes
    overrides : dict, keyword arguments of :meth:`Scene.with_overrides` for every scene
    store : the reference store folder; ``update`` rewrites stale references
    report : folder for ``index.html``, ``summary.json`` and images (None: no report)
    workers, scheduler : local worker processes (1: this process) or a Dask scheduler address
    crosscheck, cost : also cross-check each scene against Mitsuba / sweep its accuracy-versus-time knobs
    externals : dict, name → COMMAND of programs run as engines (:mod:`validation.interop.external`); they
        join ``engines``; ``external_timeout`` is each run's limit in seconds
    flip : {"auto", "all", "none"}, which comparisons compute FLIP (see :func:`compare`)
    turntable : N ≥ 2 frames with every object turned by 360°/N more each time (camera and lights
        fixed): per frame the implementation and approximation errors and their change
        (:mod:`validation.suite.turntable`); a failing frame fails the run
    log, on_result, on_crosscheck, on_cost : callbacks as lines, results, cross-checks and sweeps arrive
    options : dict, recorded in the summary as the options the run was given
    profile : str, optional, a pipeline profile (:func:`profiles`) replacing every scene's ``[raster]``
        conventions (single conventions in ``overrides["raster"]`` override it)
    identify : {"auto", "all", "none"}, whether failing comparisons say which other model reference the test
        matches (see :func:`compare`)

    Raises
    ------
    SceneError
        A scene file or its ``[validation]`` table is bad (before anything renders).
    InvalidArgument
        An unknown engine or shading mode, a bad external program, report folder or scheduler (before
        anything renders).
    """
    request = ValidateRequest(
        scenes=tuple(scenes or ()), hard=hard, engines=None if engines is None else tuple(engines),
        shadings=tuple(shadings), overrides=overrides or {}, profile=profile, store=store, update=update,
        report=report, flip=flip, identify=identify, externals=externals or {}, external_timeout=external_timeout,
        execution=Execution(workers=workers, scheduler=scheduler, threads=threads, show_progress=show_progress),
        extras=Extras(crosscheck=crosscheck, crosscheck_spp=crosscheck_spp, cost=cost, cost_quick=cost_quick,
                      turntable=turntable),
        options=options)
    return run_validation(request, log=log, on_result=on_result, on_crosscheck=on_crosscheck, on_cost=on_cost)


@dataclass(frozen=True)
class _Callbacks:
    """What a run says as it goes: lines (``log``, the notes), results, cross-checks and sweeps."""

    log: Callable[[str], None]
    on_result: Callable | None = None
    on_crosscheck: Callable | None = None
    on_cost: Callable | None = None


@dataclass(frozen=True)
class _Plan:
    """A request resolved against this machine: the scenes to load, every engine (the external programs
    registered), the overrides with the profile, and the suite options every task shares."""

    scene_args: list
    engines: list
    overrides: dict
    suite_options: object


def run_validation(request: ValidateRequest, *, log: Callable[[str], None] | None = None,
                   on_result: Callable | None = None, on_crosscheck=None, on_cost=None) -> ValidationRun:
    """Run ``request`` (:func:`validate` builds it from its keywords; the CLI builds it itself).

    ``log``, ``on_result``, ``on_crosscheck`` and ``on_cost`` are called as lines, results, cross-checks and
    sweeps arrive. Raises as :func:`validate` (bad scenes and report folders before anything renders).
    """
    from shadecheck.scenes.loader import builtin_names
    from shadecheck.validation.engines import Engine, InvalidArgument, register
    from shadecheck.validation.interop.external import DEFAULT_TIMEOUT, ExternalEngine
    from shadecheck.validation.suite.runner import SuiteOptions

    start = time.perf_counter()
    # External programs are engines like any other: one record each, registered here and, through
    # the suite options, in every worker. A user who brings programs validates those by default.
    timeout = request.external_timeout or DEFAULT_TIMEOUT
    external = tuple(register(Engine(name, ExternalEngine(name, command, timeout), origin="external program"))
                     for name, command in request.externals)
    engines = list(request.engines if request.engines is not None else () if external else DEFAULT_ENGINES)
    engines += [e.name for e in external if e.name not in engines]
    scene_args = list(request.scenes) or builtin_names(include_hard=request.hard)
    overrides = with_profile(dict(request.overrides), request.profile)
    for arg in scene_args:  # bad input fails here, before anything is rendered
        check_scene(load_scene(arg, **overrides))
    notes: list[str] = []

    def say(line: str) -> None:
        notes.append(line)
        if log is not None:
            log(line)

    staged = None
    if request.report is not None:  # its folder is checked, and its temporary sibling made, before any work
        from shadecheck.validation.report.staging import ReportFolderError, StagedReport

        try:
            staged = StagedReport(request.report)
        except ReportFolderError as exc:
            raise InvalidArgument("report", str(exc)) from None
    suite_options = SuiteOptions(store=request.store, update=request.update, threads=request.execution.threads,
                                 engines=external, flip=request.flip, identify=request.identify)
    plan = _Plan(scene_args, engines, overrides, suite_options)
    try:
        return _validate(request, plan, staged, _Callbacks(say, on_result, on_crosscheck, on_cost), notes, start)
    except BaseException:
        if staged is not None:
            staged.discard()
        raise


def _validate(request: ValidateRequest, plan: _Plan, staged, calls: _Callbacks, notes: list[str],
              start: float) -> ValidationRun:
    """The run itself (see :func:`validate`), the report written into ``staged`` and then published."""
    from shadecheck.validation.parallel.distributed import run_tasks
    from shadecheck.validation.suite.runner import make_tasks, run_crosscheck, summary

    extras, execution, suite_options = request.extras, request.execution, plan.suite_options
    turntable = extras.turntable
    tasks = make_tasks(plan.scene_args, plan.engines, request.shadings, plan.overrides)
    frame_tasks = []
    if turntable:
        from shadecheck.validation.suite.turntable import turntable_tasks

        frame_tasks = turntable_tasks(tasks, turntable)
    main_ids = {t.id for t in tasks}
    frames: list = []

    def arrived(result) -> None:
        if turntable:
            from shadecheck.validation.suite.turntable import frame_errors

            frames.append(frame_errors(result))
        if result.task.id in main_ids or not turntable:
            if calls.on_result is not None:
                calls.on_result(result)
        else:  # a later frame: only its errors are kept, not its images
            result.test_image = result.reference_image = result.truth_image = None

    from shadecheck.validation.engines import InvalidArgument
    from shadecheck.validation.parallel.executors import ExecutorError

    try:
        everything = run_tasks(tasks + frame_tasks, suite_options, workers=execution.workers,
                               scheduler=execution.scheduler, log=calls.log, show_progress=execution.show_progress,
                               on_result=arrived)
    except ExecutorError as exc:  # found by the handshake, before any job started
        raise InvalidArgument("scheduler", str(exc)) from None
    results, frame_results = everything[:len(tasks)], everything[len(tasks):]
    crosschecks = []
    for arg in plan.scene_args if extras.crosscheck else ():
        outcome = run_crosscheck(arg, spp=extras.crosscheck_spp, overrides=plan.overrides)
        crosschecks.append(outcome)
        if calls.on_crosscheck is not None:
            calls.on_crosscheck(outcome)
    costs = _cost_sweeps(plan.scene_args, staged and staged.folder, request, calls,
                         raster=plan.overrides.get("raster")) if extras.cost else []
    seconds = time.perf_counter() - start
    data = summary(results, crosschecks, seconds=seconds, store=suite_options.store, options=request.options)
    data["costs"] = [c.to_dict() for c in costs]
    for c in data["costs"]:  # the plots are in the staged report: name them where they will be
        if staged is not None and c.get("plot") and Path(c["plot"]).is_relative_to(staged.folder):
            c["plot"] = str(staged.target / Path(c["plot"]).relative_to(staged.folder))
    series = []
    failures = [f"{r.task.id} at {dict(r.task.overrides)['turntable']:g}°: {r.message}"
                for r in frame_results if r.status in ("fail", "error")]
    if turntable:
        from shadecheck.validation.suite.turntable import summarize

        series = summarize(frames)
        data["turntable"] = {"frames": turntable, "series": [s.to_dict() for s in series],
                             "frame_failures": failures}
        if failures:
            data["passed"], data["exit_code"] = False, 1
    run = ValidationRun(results, crosschecks, costs, data, None, notes, series, failures)
    if staged is not None:
        _publish(run, staged, results, crosschecks)
    return run


def _publish(run: ValidationRun, staged, results, crosschecks) -> None:
    """Write the report into ``staged`` and publish it (``run.report``); a failure is ``run.report_error``."""
    from shadecheck.validation.report.html import write_report

    data = run.summary
    try:
        write_report(staged.folder, results, crosschecks, data=data, notes=run.notes, costs=run.costs,
                     turntable=run.turntable)
        run.report = staged.publish() / "index.html"
    except OSError as exc:  # a full disk, a folder that changed: the results are still returned
        staged.discard()
        where = Path(str(exc.filename)) if exc.filename else None
        if where is not None and staged.folder in where.parents:  # the file as it would have been named
            where = Path(staged.given) / where.relative_to(staged.folder)
        run.report_error = data["report_error"] = (
            f"could not write the report: {where or staged.given}: {exc.strerror or exc} (the results are in "
            "the summary; any previous report is unchanged)")


def check_scene(scene: Scene) -> Scene:
    """Everything about ``scene`` that is bad input, checked before anything renders: its ``[validation]``
    and budget tables, and the contents of its mesh files (corrupt, NaN, no triangle of non-zero
    area), which the loader only finds by path. Returns ``scene``.

    Raises
    ------
    SceneError
    """
    from shadecheck.scenes.geometry import build_geometry
    from shadecheck.validation.comparison.tolerances import check_tables

    check_tables(scene)
    if any(o.shape == "mesh" for o in scene.objects):
        build_geometry(scene)
    return scene


def _cost_sweeps(scene_args, report, request: ValidateRequest, calls: _Callbacks, raster=None) -> list:
    """One accuracy-versus-time sweep per scene (under the run's pipeline conventions ``raster``), plots beside
    the report; one that cannot run is a note."""
    import tempfile

    from shadecheck.validation.performance.cost import run_cost
    from shadecheck.validation.suite.store import safe_name

    base = Path(report) if report is not None else Path(tempfile.mkdtemp(prefix="shadecheck-cost-"))
    out = []
    for arg in scene_args:
        scene = load_scene(arg, raster=raster) if raster else load_scene(arg)
        folder = base / "cost" / safe_name(scene.name)  # "..": never outside the report
        try:
            result = run_cost(scene, quick=request.extras.cost_quick, out_dir=folder,
                              threads=request.execution.threads)
        except Exception as exc:  # a missing optional engine or a crash in one knob must not hide the rest
            calls.log(f"cost {scene.name}: not measured ({type(exc).__name__}: {exc})")
            continue
        if calls.on_cost is not None:
            calls.on_cost(result)
        out.append(result)
    return out
