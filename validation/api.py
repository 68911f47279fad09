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
from shadecheck.validation.engines import DEFAULT_ENGINES, DEFAULT_STORE, check_flip, check_identify

if TYPE_CHECKING:
    from shadecheck.shading.result import RenderResult
    from shadecheck.validation.comparison.compare import ComparisonResult
    from shadecheck.validation.suite.runner import TaskResult


def profiles(name: str | None = None, *, all_conventions: bool = False) -> dict[str, dict]:
    """The pipeline profiles (``shadecheck profiles``) as data: name → description and conventions.

    Parameters
    ----------
    name : str, optional
        One profile (default: every one).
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
    """
    from shadecheck.scenes.conventions import PROFILES, unknown_profile
    from shadecheck.scenes.profiles import profile_table
    from shadecheck.validation.engines import InvalidArgument

    if name is not None and name not in PROFILES:
        raise InvalidArgument("name", unknown_profile(name))
    return profile_table(name, all_conventions=all_conventions)


def check_store(store: str | Path) -> str:
    """``store`` as a string, if the system can name the folders and files in it (a path thousands of folders
    deep cannot be); else :class:`InvalidArgument` naming ``store``, before anything renders."""
    from shadecheck.shading.folders import check_path_length
    from shadecheck.validation.engines import InvalidArgument

    try:  # a stored reference is STORE/SCENE/VARIANT-HASH.exr: leave room for that below it
        check_path_length(Path(store) / ("x" * 64) / ("x" * 64))
    except OSError as exc:
        raise InvalidArgument("store", f"{store if len(str(store)) <= 120 else exc.filename}: {exc.strerror} "
                                       "(give a shorter path)") from None
    return str(store)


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
    return compare_detailed(test, reference, shading=shading, scene=scene, tolerances=tolerances, store=store,
                            update=update, labels=labels, flip=flip, encoding=encoding,
                            edge_tolerance_px=edge_tolerance_px, profile=profile, identify=identify).comparison


def compare_detailed(test, reference, *, shading: str | None = None, scene: Scene | None = None, tolerances=None,
                     store: str | Path = DEFAULT_STORE, update: bool = False, labels: dict | None = None,
                     flip: str = "auto", encoding: str = "srgb", edge_tolerance_px: float | None = None,
                     profile: str | None = None, identify: str = "auto"):
    """:func:`compare`, also returning the reference image and how each reference was obtained.

    Returns
    -------
    Judgement
        ``comparison`` (ComparisonResult), ``reference`` and ``truth`` (RenderImage, the latter
        None when ``reference`` was an image) and ``records`` (how each reference was obtained).
    """
    from shadecheck.validation.comparison.compare import as_inputs
    from shadecheck.validation.comparison.compare import compare as compare_images
    from shadecheck.validation.suite.judge import FLIP_SETTINGS, Judgement
    from shadecheck.validation.suite.runner import SuiteOptions, compare_with_scene

    check_flip(flip)
    check_identify(identify)

    from shadecheck.shading.result import RenderResult

    if isinstance(test, RenderResult):
        shading = shading or (test.settings or {}).get("shading")
    if shading is not None and shading not in SHADING_MODES:  # a misspelt mode, in the user's words
        from shadecheck.validation.comparison.compare import ComparisonError

        raise ComparisonError(f"shading: unknown shading mode {shading!r} (expected one of: "
                              f"{', '.join(SHADING_MODES)})")
    target = as_scene(reference)
    if profile is not None:
        if target is None:
            raise ValueError(f"profile {profile!r}: a profile applies when the reference is a scene, "
                             "not an image")
        target = load_scene(target, profile=profile)
    if target is not None:
        options = SuiteOptions(store=check_store(store), update=update, flip=flip, identify=identify)
        return compare_with_scene(test, target, shading=shading, options=options, tolerances=tolerances,
                                  labels=labels, edge_tolerance_px=edge_tolerance_px, encoding=encoding)
    ref = as_inputs(reference, "reference")
    result = compare_images(as_inputs(test, "test", encoding), ref, scene=scene, shading=shading,
                            tolerances=tolerances, labels={"shading": shading, **(labels or {})},
                            with_flip=FLIP_SETTINGS[flip].verdict, flip_terms=FLIP_SETTINGS[flip].verdict_terms,
                            flip_hdr=FLIP_SETTINGS[flip].hdr)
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
    from shadecheck.scenes.loader import builtin_names
    from shadecheck.validation.engines import (CROSSCHECK_MAX_SPP, MAX_EXTERNAL_TIMEOUT, MAX_TURNTABLE_FRAMES, Engine,
                                               InvalidArgument, check_count, check_seconds, engine_names, register)

    from shadecheck.validation.interop.external import DEFAULT_TIMEOUT, ExternalEngine, parse_external

    start = time.perf_counter()
    if external_timeout is not None:
        external_timeout = check_seconds("external_timeout", external_timeout, MAX_EXTERNAL_TIMEOUT)
    if crosscheck_spp is not None:
        crosscheck_spp = check_count("crosscheck_spp", crosscheck_spp, 1, CROSSCHECK_MAX_SPP, "samples per pixel")
    parsed = []
    for n, c in (externals or {}).items():
        try:
            parsed.append(parse_external(f"{n}={c}"))
        except ValueError as exc:
            raise InvalidArgument("external", str(exc)) from None
    # External programs are engines like any other: one record each, registered here and, through
    # the suite options, in every worker. A user who brings programs validates those by default.
    external = tuple(register(Engine(name, ExternalEngine(name, command, external_timeout or DEFAULT_TIMEOUT),
                                     origin="external program")) for name, command in parsed)
    engines = list(dict.fromkeys(engines if engines is not None else () if external else DEFAULT_ENGINES))
    known = engine_names()
    for e in engines:
        if e not in known:
            raise InvalidArgument("engines", f"unknown engine {e!r} (expected one of: {', '.join(known)})")
    engines += [e.name for e in external if e.name not in engines]
    check_flip(flip)
    check_identify(identify)
    shadings = list(dict.fromkeys(shadings))
    for s in shadings:
        if s not in SHADING_MODES:
            raise InvalidArgument("shadings", f"unknown shading mode {s!r} "
                                              f"(expected one of: {', '.join(SHADING_MODES)})")
    if turntable is not None:
        turntable = check_count("turntable", turntable, 2, MAX_TURNTABLE_FRAMES, "frames")
    scene_args = [str(s) for s in scenes] if scenes else builtin_names(include_hard=hard)
    overrides = with_profile({k: v for k, v in (overrides or {}).items() if v is not None}, profile)
    for arg in scene_args:  # bad input fails here, before anything is rendered
        check_scene(load_scene(arg, **overrides))
    notes: list[str] = []

    def say(line: str) -> None:
        notes.append(line)
        if log is not None:
            log(line)

    staged = None
    if report is not None:  # its folder is checked, and its temporary sibling made, before any work
        from shadecheck.validation.report.staging import ReportFolderError, StagedReport

        try:
            staged = StagedReport(report)
        except ReportFolderError as exc:
            raise InvalidArgument("report", str(exc)) from None
    from shadecheck.validation.suite.runner import SuiteOptions

    suite_options = SuiteOptions(store=check_store(store), update=update, threads=threads, engines=external, flip=flip,
                                 identify=identify)
    try:
        return _validate(scene_args, engines, shadings, overrides, suite_options, staged, workers, scheduler,
                         crosscheck, crosscheck_spp, cost, cost_quick, turntable, show_progress, say, notes,
                         on_result, on_crosscheck, on_cost, options, start)
    except BaseException:
        if staged is not None:
            staged.discard()
        raise


def _validate(scene_args, engines, shadings, overrides, suite_options, staged, workers, scheduler, crosscheck,
              crosscheck_spp, cost, cost_quick, turntable, show_progress, say, notes, on_result, on_crosscheck,
              on_cost, options, start) -> ValidationRun:
    """The run itself (see :func:`validate`), the report written into ``staged`` and then published."""
    from shadecheck.validation.parallel.distributed import run_tasks
    from shadecheck.validation.suite.runner import make_tasks, run_crosscheck, summary

    tasks = make_tasks(scene_args, engines, shadings, overrides)
    threads = suite_options.threads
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
            if on_result is not None:
                on_result(result)
        else:  # a later frame: only its errors are kept, not its images
            result.test_image = result.reference_image = result.truth_image = None

    from shadecheck.validation.engines import InvalidArgument
    from shadecheck.validation.parallel.executors import ExecutorError

    try:
        everything = run_tasks(tasks + frame_tasks, suite_options, workers=workers, scheduler=scheduler, log=say,
                               show_progress=show_progress, on_result=arrived)
    except ExecutorError as exc:  # found by the handshake, before any job started
        raise InvalidArgument("scheduler", str(exc)) from None
    results, frame_results = everything[:len(tasks)], everything[len(tasks):]
    crosschecks = []
    for arg in scene_args if crosscheck else ():
        outcome = run_crosscheck(arg, spp=crosscheck_spp, overrides=overrides)
        crosschecks.append(outcome)
        if on_crosscheck is not None:
            on_crosscheck(outcome)
    costs = _cost_sweeps(scene_args, staged and staged.folder, cost_quick, threads, say, on_cost,
                         raster=overrides.get("raster")) if cost else []
    seconds = time.perf_counter() - start
    data = summary(results, crosschecks, seconds=seconds, store=suite_options.store, options=options)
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
        from shadecheck.validation.report.html import write_report

        try:
            write_report(staged.folder, results, crosschecks, data=data, notes=notes, costs=costs,
                         turntable=series)
            run.report = staged.publish() / "index.html"
        except OSError as exc:  # a full disk, a folder that changed: the results are still returned
            staged.discard()
            where = Path(str(exc.filename)) if exc.filename else None
            if where is not None and staged.folder in where.parents:  # the file as it would have been named
                where = Path(staged.given) / where.relative_to(staged.folder)
            run.report_error = data["report_error"] = (
                f"could not write the report: {where or staged.given}: {exc.strerror or exc} (the results are in "
                "the summary; any previous report is unchanged)")
    return run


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


def _cost_sweeps(scene_args, report, quick, threads, say, on_cost, raster=None) -> list:
    """One accuracy-versus-time sweep per scene (under the run's pipeline conventions ``raster``), plots beside
    the report; one that cannot run is a note."""
    import tempfile

    from shadecheck.validation.performance.cost import run_cost

    base = Path(report) if report is not None else Path(tempfile.mkdtemp(prefix="shadecheck-cost-"))
    out = []
    for arg in scene_args:
        scene = load_scene(arg, raster=raster) if raster else load_scene(arg)
        folder = base / "cost" / scene.name.replace("/", "_")
        try:
            result = run_cost(scene, quick=quick, out_dir=folder, threads=threads)
        except Exception as exc:  # a missing optional engine or a crash in one knob must not hide the rest
            say(f"cost {scene.name}: not measured ({type(exc).__name__}: {exc})")
            continue
        if on_cost is not None:
            on_cost(result)
        out.append(result)
    return out
