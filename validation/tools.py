"""The public functions behind the other commands: compare with its report, identify, export,
cross-check, cost, bench, references, doctor and the list of built-in scenes.

Each returns data (a dataclass with ``to_dict``, or plain dicts and lists); ``shadecheck.*`` exports
them, and the CLI only parses its options, calls one of them and prints what it returns. Arguments
are checked here, once: a bad value is an :class:`InvalidArgument` (or a :class:`SceneError`) whose
message names the argument, never a traceback further down.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Iterable

from shadecheck.scenes.conventions import SHADING_MODES
from shadecheck.scenes.model import Scene
from shadecheck.validation.api import (JudgeRequest, ValidationRun, check_scene, check_store, compare_detailed,
                                       load_scene)
from shadecheck.validation.engines import DEFAULT_STORE, InvalidArgument

ENCODINGS = ("srgb", "linear")  # how an integer image's codes map to values


def compare_image(image: str | Path | list, scene: str | Path | Scene, *, shading: str | None = None,
                  encoding: str = "srgb", edge_tolerance_px: float | None = None, store: str | Path = DEFAULT_STORE,
                  update: bool = False, flip: str = "auto", identify: str = "auto",
                  report: str | Path | None = None, profile: str | None = None,
                  save_profile: str | Path | None = None, **overrides) -> ValidationRun:
    """Judge an image file rendered elsewhere (or several, of one pipeline) against ``scene``, as ``validate``
    judges an engine's render.

    The verdict against the model-matched reference of ``shading`` (default: the image's own header,
    else phong), the approximation's cost beside it, the summary and, with ``report``, an HTML report
    (its folder checked before anything is compared; written into a temporary sibling and renamed
    into place). ``overrides`` as for :func:`load_scene`; ``profile`` a profile's name or a saved profile
    file. With several images, a failing one is identified against *all* of them at once
    (:func:`validation.suite.identify.identify_all`): a candidate passes only where it passes every image.
    ``save_profile`` (``FILE.toml``): write the pipeline's fingerprint — the best candidate that passes every
    image, or the stated conventions when they pass — as a saved profile (:mod:`scenes.profile_files`),
    atomically; ``run.summary["saved_profile"]`` is its path, else ``["save_profile_error"]`` says why not.

    Returns
    -------
    ValidationRun, with one result per image (engine ``"image"``); ``report_error`` says why a report could
    not be written (the summary is complete all the same).

    Raises
    ------
    InvalidArgument
        An unreadable image, the wrong size, NaN, a bad option, report folder or profile destination (one line
        each).
    SceneError
    """
    from shadecheck.validation.report.staging import ReportFolderError, StagedReport
    from shadecheck.validation.suite.runner import summary

    images = list(image) if isinstance(image, (list, tuple)) else [image]
    if not images:
        raise InvalidArgument("image", "expected at least one image")
    if encoding not in ENCODINGS:
        raise InvalidArgument("encoding", f"expected one of {', '.join(ENCODINGS)}, got {encoding!r}")
    request = JudgeRequest(store=store, update=update, encoding=encoding,
                           edge_tolerance_px=edge_tolerance_px, flip=flip, identify=identify)
    if save_profile is not None:
        from shadecheck.scenes.profile_files import check_destination

        try:
            check_destination(save_profile)
        except ValueError as exc:
            raise InvalidArgument("save_profile", str(exc)) from None
    staged = None
    if report is not None:  # checked, and its temporary sibling made, before the comparison
        try:
            staged = StagedReport(report)
        except ReportFolderError as exc:
            raise InvalidArgument("report", str(exc)) from None
    try:
        loaded = load_scene(scene, profile=profile, **overrides)
        # The scene as the user named it: its path or name, never a Scene's repr.
        named = str(scene) if isinstance(scene, (str, Path)) else str(loaded.path or loaded.name)
        judged = [_judge_image(one, loaded, replace(request, shading=shading, identify="none"))
                  for one in images]  # (test inputs, judgement)
        judgements = [j for _, j in judged]
        if identify != "none":
            _identify_together(judgements, store, update, exhaustive=identify == "all")
        results = [_image_result(one, named, loaded, j, encoding, test.image)
                   for one, (test, j) in zip(images, judged)]
        data = summary(results, options={"image": ", ".join(map(str, images)), "scene": named})
        data["tool"] = "shadecheck compare"
        run = ValidationRun(results, summary=data)
        if save_profile is not None:
            _save_fingerprint(run, save_profile, images, named, loaded, judgements)
        if staged is not None:
            from shadecheck.validation.report.html import write_report

            try:
                write_report(staged.folder, results, data=data,
                             title=f"shadecheck compare: {', '.join(map(str, images))}")
                run.report = staged.publish() / "index.html"
                data["report"] = str(run.report)
            except OSError as exc:
                run.report_error = data["report_error"] = (f"could not write the report: {report}: "
                                                           f"{exc.strerror or exc}")
        return run
    finally:
        if staged is not None:
            staged.discard()  # nothing, once published


def _judge_image(image, loaded: Scene, request: JudgeRequest):
    """One image's judgement (no identification yet: :func:`_identify_together` does that for all)."""
    from shadecheck.validation.comparison.compare import ComparisonError, as_inputs

    try:
        test = as_inputs(image, "test", request.encoding)
        labels = {"scene": loaded.name, "engine": "image", "image": str(image)}
        return test, compare_detailed(test, loaded, replace(request, labels=labels))
    except ComparisonError as exc:
        text = str(exc).removeprefix("test: ")
        raise InvalidArgument(str(image), text.removeprefix(f"{image}: ") if str(image) in text else
                              f"{text} (render it at the scene's size or give the size it was rendered "
                              f"at: --width/--height)") from None


def _identify_together(judgements: list, store, update: bool, exhaustive: bool) -> None:
    """Attach to each failing verdict what every image (passing ones too) matches at once."""
    from shadecheck.validation.suite.judge import explain_verdicts
    from shadecheck.validation.suite.store import ReferenceStore

    verdicts = [j.comparison for j in judgements]
    subjects = [j.subject for j in judgements if j.subject is not None]
    if not subjects or all(v.passed for v in verdicts):
        return
    reference_store = ReferenceStore(store)

    def references(variant, s):  # from the store, under their own keys: a second search renders nothing
        return reference_store.get(s, variant, update=update)

    explain_verdicts(verdicts, subjects, references, exhaustive=exhaustive)


def _image_result(image, named: str, loaded: Scene, judgement, encoding: str, test_image):
    from shadecheck.validation.suite.runner import Task, TaskResult

    c = judgement.comparison
    mode = c.labels.get("shading")
    return TaskResult(Task(named, "image", mode), "pass" if c.verdict_passed else "fail", c.summary(),
                      scene_name=loaded.name, description=f"{image} judged as {mode}", comparison=c,
                      references=judgement.records, test={"image": str(Path(image)), "encoding": encoding},
                      timings={"compare": c.seconds}, test_image=test_image, reference_image=judgement.reference, truth_image=judgement.truth)


def _save_fingerprint(run: ValidationRun, path, images: list, named: str, loaded: Scene, judgements: list) -> None:
    """Write the fingerprint of ``judgements`` as a saved profile at ``path`` (or say why not in the summary)."""
    from shadecheck.scenes.profile_files import SavedProfile, write_profile_file
    from shadecheck.validation.suite.identify import closest_profile

    verdicts = [j.comparison for j in judgements]
    stated = loaded.raster.values()
    notes, ties = [], []
    if all(v.passed for v in verdicts):
        conventions, best = stated, None
        errors = [float(v.beauty.max_error) for v in verdicts]
        modes = [v.labels.get("shading") for v in verdicts]
    else:
        failing = verdicts[[v.passed for v in verdicts].index(False)]
        best = next((m for m in failing.matches or () if m["passed"]), None)
        if best is None:
            run.summary["save_profile_error"] = (f"{path}: not saved: no candidate passes every image "
                                                 "(the fingerprint is unknown)")
            return
        ties = (failing.identification or {}).get("undetermined") or []
        if ties and not best.get("profiles"):  # saving one of them would be a guess the images do not support
            run.summary["save_profile_error"] = (
                f"{path}: not saved: the images do not tell apart {'; '.join(ties)} (each matches every image "
                "exactly); add an image of a scene where they differ (compare IMG1 IMG2 … SCENE --save-profile FILE)")
            return
        if ties:
            notes.append(f"the images do not tell {ties[0]} from {'; '.join(ties[1:])}: saved the first, what the "
                         f"{best['profiles'][0]} profile computes (a documented pipeline), the alternatives in its "
                         "description")
        conventions = {**stated, **best["conventions"]}
        errors = [float(best["max_error"])] * len(images)
        modes = [best["shading"] or v.labels.get("shading") for v in verdicts]
        if best["effects"]:
            notes.append(f"not saved: {', '.join(best['effects'])} missing (a set-up mistake, not a convention)")
        if best["encoding"]:
            notes.append(f"not saved: the encoding {best['encoding']} (judge the images with --encoding "
                         f"{best['encoding']})")
    base, overrides = closest_profile(conventions, modes[0] if len(set(modes)) == 1 else None)
    evidence = [{"image": str(i), "scene": loaded.name, "shading": str(m), "max_error": e}
                for i, m, e in zip(images, modes, errors)]
    description = (f"fingerprinted by shadecheck compare from {', '.join(map(str, images))} on {named}"
                   + (f" ({best['name']})" if best else " (the stated conventions pass)")
                   + (f"; these images match {'; '.join(ties[1:])} as exactly" if best and ties else ""))
    saved = SavedProfile(Path(path).stem, description, base, overrides, evidence)
    try:
        run.summary["saved_profile"] = str(write_profile_file(path, saved))
    except (OSError, ValueError) as exc:
        run.summary["save_profile_error"] = f"{path}: not saved: {getattr(exc, 'strerror', None) or exc}"
    if notes:
        run.summary["save_profile_notes"] = notes


def identify(image: str | Path, scene: str | Path | Scene, **options) -> list[dict]:
    """Which model references ``image`` matches when it fails its verdict: every candidate judged.

    The other shading modes, each profile, each value of each convention and, for an integer image,
    the other encoding (:mod:`validation.suite.identify`), best first: ``[{"shading", "profile",
    "conventions", "encoding", "max_error", "passed", "explanation", …}]``. Empty when the image
    passes as it is (nothing to explain). ``options`` as for :func:`compare_image`.
    """
    options.pop("identify", None)
    run = compare_image(image, scene, identify="all", **options)
    return list(run.results[0].comparison.matches or [])


def list_scenes(*, hard: bool = False) -> list[dict]:
    """The built-in scenes: ``[{"name", "description"}, ...]``; with ``hard`` the hard-case library too."""
    from shadecheck.scenes.loader import builtin_names

    return [{"name": n, "description": load_scene(n).description} for n in builtin_names(include_hard=hard)]


@dataclass
class ExportSummary:
    """What :func:`export` wrote: ``scene.json``'s path, how many meshes and lights it has, and
    ``cannot_render``: pipeline (a ``pipelines.*`` section, e.g. ``threejs``) → the one line saying which
    lights, settings or modes of the scene it cannot render as exported, and why (absent: it can)."""

    scene: str
    scene_json: Path
    objects: int
    lights: int
    cannot_render: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"scene": self.scene, "scene_json": str(self.scene_json), "objects": self.objects,
                "lights": self.lights, "cannot_render": dict(self.cannot_render)}


def export(scene: str | Path | Scene, output: str | Path, *, profile: str | None = None,
           **overrides) -> ExportSummary:
    """Write ``output/scene.json``, ``output/meshes/*.ply`` and ``output/scene.glb`` for another renderer.

    ``output`` must be absent, empty or a previous export (a user's files are never deleted); it is
    checked before the scene's geometry is built. ``overrides`` as for :func:`load_scene`.

    Raises
    ------
    InvalidArgument
        ``output`` holds other files, or a file is in the way.
    SceneError
    """
    import json

    from shadecheck.validation.interop.export import ExportFolderError, check_output_folder, pipeline_refusals
    from shadecheck.validation.interop.export import export as write_export

    try:
        check_output_folder(output)  # before the scene's geometry is built
        loaded = load_scene(scene, profile=profile, **overrides)
        path = write_export(loaded, output)
    except ExportFolderError as exc:
        raise InvalidArgument("output", str(exc)) from None
    data = json.loads(path.read_text(encoding="utf-8"))
    return ExportSummary(loaded.name, path, len(data["objects"]), len(data["lights"]),
                         pipeline_refusals(data.get("pipelines", {})))


def crosscheck(scene: str | Path | Scene, *, spp: int | None = None, seeds: int | None = None,
               raytrace_spp: int | None = None, width: int | None = None, height: int | None = None,
               threads: int | None = None):
    """The ray tracer's diffuse term against Mitsuba 3 (:mod:`validation.groundtruth.crosscheck`).

    Defaults are the cross-check's own (64 Mitsuba spp, 16 seeds, 16 ray-tracer spp); a scene is
    checked at ≤ 3072 pixels unless ``width``/``height`` are given.

    Returns
    -------
    CrosscheckResult (``passed``, ``to_dict()``)

    Raises
    ------
    InvalidArgument
        ``seeds`` < 2 (the noise is estimated from them), or a count over its cap (``spp`` and ``raytrace_spp``
        ≤ 4096, ``seeds`` ≤ 256: :mod:`validation.engines`).
    EngineUnavailable
        Mitsuba cannot run here.
    """
    from shadecheck.validation.groundtruth import crosscheck as cc

    from shadecheck.validation.engines import CROSSCHECK_MAX_SEEDS, CROSSCHECK_MAX_SPP, MAX_SPP, check_count

    seeds = cc.DEFAULT_SEEDS if seeds is None else seeds
    if isinstance(seeds, int) and seeds < 2:
        raise InvalidArgument("seeds", f"expected at least 2 (the noise is estimated from them), got {seeds}")
    seeds = check_count("seeds", seeds, 2, CROSSCHECK_MAX_SEEDS, "renders per engine")
    spp = check_count("spp", cc.DEFAULT_SPP if spp is None else spp, 1, CROSSCHECK_MAX_SPP,
                      "Mitsuba samples per pixel")
    raytrace_spp = check_count("raytrace_spp", cc.DEFAULT_RAYTRACE_SPP if raytrace_spp is None else raytrace_spp,
                               1, MAX_SPP, "ray-tracer samples per pixel")
    loaded = load_scene(scene)
    max_pixels = cc.DEFAULT_MAX_PIXELS
    if width or height:
        loaded = load_scene(loaded, width=width, height=height)
        max_pixels = loaded.camera.width * loaded.camera.height
    return cc.crosscheck(loaded, spp=spp, seeds=seeds, raytrace_spp=raytrace_spp, max_pixels=max_pixels,
                         threads=threads)


def cost(scene: str | Path | Scene, knobs: Iterable[str] | None = None, *, quick: bool = False,
         out: str | Path | None = None, threads: int | None = None, profile: str | None = None, **overrides):
    """What accuracy costs in time: sweep ``knobs`` (default every one that applies) of ``scene``.

    Writes ``out/cost.json`` and ``out/cost.png`` (default ``cost-SCENE``).

    Returns
    -------
    CostResult (``measurements``, ``slopes``, ``pareto()``, ``to_dict()``)

    Raises
    ------
    InvalidArgument
        An unknown knob.
    """
    from shadecheck.validation.performance.cost import KNOBS, run_cost

    knobs = list(knobs) if knobs else None
    for k in knobs or ():
        if k not in KNOBS:
            raise InvalidArgument("knobs", f"unknown knob {k!r} (expected one of: {', '.join(KNOBS)})")
    loaded = load_scene(scene, profile=profile, **overrides)
    return run_cost(loaded, knobs, quick, out_dir=out or f"cost-{loaded.name}", threads=threads)


@dataclass
class BenchRun:
    """``shadecheck bench``'s rows (each a ratio against a baseline measured in the same run)."""

    rows: list
    quick: bool

    def to_dict(self) -> dict:
        from shadecheck.validation.performance.bench import to_dict

        return to_dict(self.rows, self.quick)

    def table(self) -> str:
        from shadecheck.validation.performance.bench import format_table

        return format_table(self.rows, self.quick)


def bench(*, quick: bool = False, threads: int | None = None, rows: Iterable[str] | None = None,
          progress: bool = False) -> BenchRun:
    """Measure the performance table (``rows``: default every row; ``quick``: reduced sizes).

    Raises
    ------
    InvalidArgument
        An unknown row name.
    """
    from shadecheck.validation.performance.bench import ROWS, run_bench

    rows = tuple(rows) if rows else ROWS
    for r in rows:
        if r not in ROWS:
            raise InvalidArgument("rows", f"unknown bench row {r!r} (expected some of: {', '.join(ROWS)})")
    return BenchRun(run_bench(quick=quick, threads=threads, rows=rows, progress=progress), quick)


@dataclass
class ReferencesRun:
    """What :func:`references` did: one row per reference (``rendered``, ``current``, ``stale``, ``error``)."""

    store: str
    executor: str
    seconds: float
    rows: list
    interrupted: bool = False
    unfinished: int = 0

    @property
    def counts(self) -> dict[str, int]:
        counts = {s: sum(r.state == s for r in self.rows) for s in ("rendered", "current", "stale", "error")}
        if self.interrupted:
            counts["unfinished"] = self.unfinished
        return counts

    @property
    def exit_code(self) -> int:
        return 130 if self.interrupted else 1 if self.counts["error"] else 0

    def to_dict(self) -> dict:
        return {"store": self.store, "executor": self.executor, "seconds": self.seconds,
                "interrupted": self.interrupted, "counts": self.counts, "rows": [r.to_dict() for r in self.rows]}


def references(scene_args: Iterable[str | Path] | None = None, *, store: str | Path = DEFAULT_STORE,
               update: bool = False, shadings: Iterable[str] = SHADING_MODES, workers: int | None = None,
               scheduler: str | None = None, profile: str | None = None, overrides: dict | None = None,
               on_row: Callable | None = None, show_progress: bool = False) -> ReferencesRun:
    """Render every reference the store lacks (with ``update`` also the stale ones) for ``scene_args``.

    ``shadings``: the modes whose model references to render (empty: only the truth references).
    Each reference is stored the moment it is complete, so an interrupted run (Ctrl-C) loses none:
    the result then has ``interrupted`` set. ``on_row(row)`` is called as each row arrives.

    Raises
    ------
    SceneError
        A scene or its meshes cannot be loaded (before anything renders).
    InvalidArgument
        An unknown shading mode; a scheduler that cannot be reached.
    """
    from shadecheck.scenes.loader import builtin_names
    from shadecheck.validation.parallel.executors import ExecutorError, make_executor
    from shadecheck.validation.parallel.references import fill_references, variants_for
    from shadecheck.validation.progress import progress_bar
    from shadecheck.validation.suite.judge import textbook_truths
    from shadecheck.validation.suite.store import ReferenceStore

    start = time.perf_counter()
    modes = list(dict.fromkeys(shadings))
    for m in modes:
        if m not in SHADING_MODES:
            raise InvalidArgument("shadings", f"unknown shading mode {m!r} (expected some of: "
                                              f"{', '.join(SHADING_MODES)}, or none)")
    over = {k: v for k, v in (overrides or {}).items() if v is not None}
    loaded = [(str(arg), check_scene(load_scene(arg, profile=profile, **over)))
              for arg in (list(scene_args) if scene_args else builtin_names())]
    reference_store = ReferenceStore(check_store(store))
    rows, interrupted = [], False
    try:
        executor = make_executor(workers, scheduler)
    except ExecutorError as exc:
        raise InvalidArgument("scheduler", str(exc)) from None
    with executor:
        wanted = {arg: variants_for(s, modes) for arg, s in loaded}
        if modes:  # a profile's truth is measured against the textbook's: render that one too
            for label, textbook, variant in textbook_truths(loaded):
                loaded.append((label, textbook))
                wanted[label] = [variant]
        total = sum(s.camera.width * s.camera.height * len(wanted[arg]) for arg, s in loaded)
        try:
            with progress_bar(total, "references", enabled=show_progress) as advance:
                rows += fill_references(loaded, reference_store, executor, update=update, on_row=on_row,
                                        progress=advance, variants=wanted)
        except KeyboardInterrupt as exc:
            rows += getattr(exc, "rows", [])
            interrupted = True
        name = executor.name
    unfinished = sum(len(wanted[arg]) for arg, _ in loaded) - sum(r.variant != "-" for r in rows)
    return ReferencesRun(str(reference_store.root), name, time.perf_counter() - start, rows, interrupted,
                         unfinished if interrupted else 0)


def _check_embree() -> tuple[bool, str]:
    import numpy as np
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene, np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32), np.array([[0, 1, 2]], np.int32))
    hit = scene.run(np.array([[0.2, 0.2, 1]], np.float32), np.array([[0, 0, -1]], np.float32))
    import embreex

    return bool(hit[0] == 0), f"embreex {getattr(embreex, '__version__', '?')}: a test ray hit its triangle"


def _optional(module: str, func: str) -> Callable[[], tuple[bool, str]]:
    def check():
        import importlib

        return getattr(importlib.import_module(module), func)()

    return check


# The machine's optional parts: name → a probe returning (ok, detail). A probe never crashes the doctor.
CHECKS: dict[str, Callable[[], tuple[bool, str]]] = {
    "embree": _check_embree,
    "opengl-egl": _optional("shadecheck.raster.gl_context", "probe"),
    "opengl-ff": _optional("shadecheck.raster.fixed_function", "probe"),
    "mitsuba": _optional("shadecheck.validation.groundtruth.mitsuba_variant", "probe"),
    "threejs": _optional("shadecheck.validation.interop.threejs.engine", "probe"),
    "vtk": _optional("shadecheck.validation.interop.vtk.engine", "probe"),
    "babylon": _optional("shadecheck.validation.interop.babylon.engine", "probe"),
}


def _engine_checks() -> dict[str, dict]:
    from shadecheck.validation.engines import EngineUnavailable, engine, engine_names, resolve

    out = {}
    for name in engine_names():
        record = engine(name)
        try:
            fn = resolve(name)
            ok, detail = True, f"{record.origin}: {getattr(fn, '__module__', '?')}.{getattr(fn, '__name__', '?')}"
        except EngineUnavailable as exc:
            ok, detail = False, f"{record.origin}: {exc}"
        out[name] = {"ok": ok, "detail": detail, "modes": list(record.modes), "reference": record.reference,
                     "conventions": list(record.conventions), "subpixel": record.subpixel}
    return out


@dataclass
class DoctorReport:
    """Which optional parts work here (``checks``: name → {ok, detail}) and every engine of the registry."""

    checks: dict = field(default_factory=dict)
    engines: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """The ray tracer works (everything else is optional)."""
        return bool(self.checks.get("embree", {}).get("ok"))

    def to_dict(self) -> dict:
        return {**self.checks, "engines": self.engines}


def doctor() -> DoctorReport:
    """Probe every optional part of this machine (EGL, the fixed-function context, Mitsuba, each engine)."""
    checks = {}
    for name, check in CHECKS.items():
        try:
            ok, detail = check()
        except Exception as exc:  # a probe's failure is information, not a crash
            ok, detail = False, f"{type(exc).__name__}: {exc}"
        checks[name] = {"ok": bool(ok), "detail": detail}
    return DoctorReport(checks, _engine_checks())


# What the pytest plugin (and any other test harness) builds on: images in, records and reports out.

def image_inputs(image, role: str = "test", encoding: str = "srgb"):
    """An image to judge as the comparison reads it: a RenderResult, RenderImage, EXR/PNG/TIFF/JPEG path
    or (H, W, 3) linear array → its ``image`` (RenderImage), ``metadata`` and ``has_layers``.

    Raises
    ------
    ComparisonError
        An unreadable file, NaN, the wrong shape (one line naming ``role`` and the file).
    """
    from shadecheck.validation.comparison.compare import as_inputs

    return as_inputs(image, role, encoding)


def compare_images(test, reference, **options):
    """Judge ``test`` against a reference *image* (:func:`validation.comparison.compare.compare`; the inputs
    as :func:`image_inputs` returns them); ``options``: ``scene``, ``shading``, ``tolerances``, ``labels``,
    ``reference_has_shadows``. Returns a ComparisonResult."""
    from shadecheck.validation.comparison.compare import compare

    return compare(test, reference, **options)


def write_exr(path: str | Path, image, metadata: dict | None = None) -> None:
    """Write ``image`` (a RenderImage: every layer, float32) to ``path`` atomically, ``metadata`` in its header."""
    from shadecheck.shading.image_io import write_exr as write

    write(path, image, metadata or {})


def comparison_record(label: str, result, *, engine: str | None, shading: str | None, test_image, reference_image,
                      references=(), description: str = ""):
    """One comparison as a row of a report or summary (a TaskResult), as ``validate`` makes them."""
    from shadecheck.validation.suite.runner import Task, TaskResult

    return TaskResult(Task(label, engine or "image", shading), "pass" if result.verdict_passed else "fail",
                      result.summary(), scene_name=label, description=description, comparison=result,
                      references=list(references), timings={"compare": result.seconds}, test_image=test_image,
                      reference_image=reference_image)


def write_report(folder: str | Path, records: list, *, title: str, notes: list[str] = ()) -> Path:
    """The HTML report of ``records`` (TaskResults) in ``folder``; returns its ``index.html``."""
    from shadecheck.validation.report.html import write_report as write

    return write(folder, records, title=title, notes=list(notes))


def write_failure_images(folder: str | Path, result, test_image, reference_image) -> Path:
    """``test.png``, ``reference.png``, ``diff.png`` (heat map), ``flip.png`` and ``test.exr`` of a comparison."""
    from shadecheck.shading.folders import make_folders
    from shadecheck.shading.image_io import write_exr as write, write_png, write_png_rgb8
    from shadecheck.validation.report.html import FLIP_COLORMAP, HEAT_COLORMAP, colorize, heat_scale_max

    folder = Path(folder)
    make_folders(folder)
    write_png(folder / "test.png", test_image.beauty)
    write_png(folder / "reference.png", reference_image.beauty)
    write(folder / "test.exr", test_image, {"comparison": result.to_dict()})
    if result.error_map is not None:
        vmax = heat_scale_max(result.error_map, result.tolerances.fail)
        write_png_rgb8(folder / "diff.png", colorize(result.error_map, vmax, HEAT_COLORMAP))
    if result.flip_map is not None:
        write_png_rgb8(folder / "flip.png", colorize(result.flip_map, 1.0, FLIP_COLORMAP))
    return folder
