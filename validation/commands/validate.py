"""``shadecheck validate``: judge the rasterizers against the ray-traced reference and write the report.

With no scene it runs the whole built-in library with the engines ``raster`` and ``gl`` in
every shading mode. Exit status: 0 when every comparison that could run passed, 1 when any
failed or crashed (or none could run at all), 2 on bad input (unknown engine or mode, a bad
scene file or ``[validation]`` value) — before anything is rendered.
"""

from __future__ import annotations

import json
import sys
import time

from validation.suite import DEFAULT_ENGINES, DEFAULT_SHADINGS

DEFAULT_REPORT = "report"
DEFAULT_STORE = "references"


def _names(text: str, option: str) -> list[str]:
    from validation.cli import UsageError

    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise UsageError(f"{option}: expected a comma-separated list, got {text!r}")
    return list(dict.fromkeys(names))  # keep order, drop repeats


def register(sub) -> None:
    from validation.executors import add_parallel_options

    from .render import add_scene_overrides, positive_int

    p = sub.add_parser(
        "validate", help="compare the rasterizers with the ray-traced reference; write an HTML report",
        description="Render SCENE ... (default: every built-in scene) with each engine and shading mode, "
                    "compare with the ray-traced reference rendered with the effects the engine simulates "
                    "(no shadow rays for a rasterizer) and write DIR/index.html and DIR/summary.json. "
                    "Exit 0 when every comparison passes, 1 when any fails, 2 on bad input.")
    p.add_argument("scenes", nargs="*", metavar="SCENE", help="scene files or built-in scene names")
    p.add_argument("--engines", default=",".join(DEFAULT_ENGINES),
                   help=f"comma-separated engines under test (default: {','.join(DEFAULT_ENGINES)})")
    p.add_argument("--shading", default=",".join(DEFAULT_SHADINGS),
                   help=f"comma-separated shading modes (default: {','.join(DEFAULT_SHADINGS)})")
    p.add_argument("--report", default=DEFAULT_REPORT, metavar="DIR",
                   help=f"report folder: index.html, summary.json, images/ (default: ./{DEFAULT_REPORT})")
    p.add_argument("--no-report", action="store_true", help="write no report folder")
    p.add_argument("--store", default=DEFAULT_STORE, metavar="DIR",
                   help=f"reference store folder (default: ./{DEFAULT_STORE})")
    p.add_argument("--update", action="store_true",
                   help="rewrite stale references in the store (missing ones are always stored)")
    p.add_argument("--hard", action="store_true", help="with no SCENE: include the hard-case library")
    p.add_argument("--crosscheck", action="store_true",
                   help="also cross-check each scene's diffuse term against Mitsuba (into the report)")
    p.add_argument("--crosscheck-spp", type=positive_int, metavar="N",
                   help="Mitsuba samples per pixel for --crosscheck (default: the cross-check's own)")
    p.add_argument("--cost", action="store_true",
                   help="also sweep each scene's accuracy-versus-time knobs (shadecheck cost) into the report")
    p.add_argument("--cost-quick", action="store_true", help="with --cost: the short sweep on a tiny image")
    p.add_argument("--threads", type=positive_int, help="render threads (default: all cores)")
    add_parallel_options(p)  # --workers N / --scheduler ADDRESS (validation.distributed)
    add_scene_overrides(p)
    p.add_argument("--json", action="store_true", help="print the summary (as in summary.json) on stdout")
    p.set_defaults(func=run)


def _check_inputs(args):
    """Everything that makes the run bad input, checked before anything renders."""
    from scenes.loader import builtin_names, check_resolution, load_scene
    from validation.cli import UsageError
    from validation.engines import SHADING_MODES, engine_names
    from validation.tolerances import scene_tables

    engines = _names(args.engines, "--engines")
    known = engine_names()
    for e in engines:
        if e not in known:
            raise UsageError(f"--engines: unknown engine {e!r} (expected one of: {', '.join(known)})")
    shadings = _names(args.shading, "--shading")
    for s in shadings:
        if s not in SHADING_MODES:
            raise UsageError(f"--shading: unknown shading mode {s!r} (expected one of: {', '.join(SHADING_MODES)})")
    scene_args = list(args.scenes) or builtin_names(include_hard=args.hard)
    overrides = {
        "width": args.width, "height": args.height, "spp": args.spp, "seed": args.seed,
        "area_samples": args.area_samples, "area_estimator": args.area_estimator,
        "shadows": False if args.no_shadows else None,
    }
    overrides = {k: v for k, v in overrides.items() if v is not None}
    for arg in scene_args:
        scene = load_scene(arg).with_overrides(**overrides)  # SceneError → exit 2
        scene_tables(scene)  # a bad [validation] value → exit 2, naming the field
        check_resolution("command line", "--width/--height", scene.camera.width, scene.camera.height)
    return scene_args, engines, shadings, overrides


def _line(r) -> str:
    t = r.task
    head = f"{r.status.upper():<11} {r.scene_name or t.scene:<10} {t.engine:<8} {t.shading or '-':<8}"
    return f"{head} {r.message}"


def run(args) -> int:
    from tqdm import tqdm

    from validation.distributed import run_tasks
    from validation.report import write_report
    from validation.suite import SuiteOptions, exit_code, make_tasks, run_crosscheck, summary

    start = time.perf_counter()
    scene_args, engines, shadings, overrides = _check_inputs(args)
    tasks = make_tasks(scene_args, engines, shadings, overrides)
    options = SuiteOptions(store=args.store, update=args.update, threads=args.threads)
    notes: list[str] = []

    def log(line: str) -> None:
        notes.append(line)
        tqdm.write(line, file=sys.stderr)  # above the progress bar, never on stdout

    def show(result) -> None:
        if not args.json:
            tqdm.write(_line(result), file=sys.stdout)

    results = run_tasks(tasks, options, args, log=log, on_result=show)  # pool, Dask or in-process
    crosschecks = []
    if args.crosscheck:
        for arg in scene_args:
            outcome = run_crosscheck(arg, spp=args.crosscheck_spp, overrides=overrides)
            crosschecks.append(outcome)
            if not args.json:
                print(f"{outcome.status.upper():<11} {outcome.scene:<10} crosscheck        {outcome.message}")
    costs = run_costs(scene_args, args, log) if args.cost else []
    seconds = time.perf_counter() - start
    given = {k: v for k, v in vars(args).items() if k not in ("func", "command") and v not in (None, False, [])}
    data = summary(results, crosschecks, seconds=seconds, store=args.store, options=given)
    data["costs"] = [c.to_dict() for c in costs]
    code = exit_code(results, crosschecks)
    index = None
    if not args.no_report:
        index = write_report(args.report, results, crosschecks, data=data, notes=notes, costs=costs)
    if args.json:
        print(json.dumps(data, sort_keys=True, allow_nan=False))
    else:
        c = data["counts"]
        tail = f"; report: {index}" if index else ""
        print(f"{len(results)} comparison{'' if len(results) == 1 else 's'}: {c['pass']} pass, {c['fail']} fail, {c['unavailable']} unavailable, "
              f"{c['error']} error in {seconds:.1f} s{tail}")
        if not c["pass"] and not c["fail"] and not c["error"]:
            print("no comparison could run (every engine is unavailable here): see `shadecheck doctor`")
    return code


def run_costs(scene_args: list[str], args, log) -> list:
    """``validate --cost``: one accuracy-versus-time sweep per scene, plots beside the report.

    A sweep that cannot run is a note, not a failed validation: cost is information.
    """
    import tempfile
    from pathlib import Path

    from scenes.loader import load_scene
    from validation.commands.cost import format_table
    from validation.cost import run_cost

    base = Path(tempfile.mkdtemp(prefix="shadecheck-cost-")) if args.no_report else Path(args.report)
    out = []
    for arg in scene_args:
        scene = load_scene(arg)
        folder = base / "cost" / scene.name.replace("/", "_")
        try:
            result = run_cost(scene, quick=args.cost_quick, out_dir=folder, threads=args.threads)
        except Exception as exc:  # a missing optional engine or a crash in one knob must not hide the rest
            log(f"cost {scene.name}: not measured ({type(exc).__name__}: {exc})")
            continue
        if not args.json:
            print(f"cost {scene.name}:\n{format_table(result)}")
        out.append(result)
    return out
