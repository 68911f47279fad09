"""``shadecheck validate``: judge the rasterizers against the ray-traced reference and write the report.

With no scene it runs the whole built-in library with the engines ``raster`` and ``gl`` in
every shading mode. Exit status: 0 when every comparison that could run passed, 1 when any
failed or crashed (or none could run at all), 2 on bad input (unknown engine or mode, a bad
scene file or ``[validation]`` value) — before anything is rendered.
"""

from __future__ import annotations

import json
import sys

from shadecheck.scenes.conventions import SHADING_MODES as DEFAULT_SHADINGS
from shadecheck.validation.cli.commands import COMMANDS
from shadecheck.validation.engines import DEFAULT_ENGINES, DEFAULT_STORE

DEFAULT_REPORT = "report"


def _names(text: str, option: str) -> list[str]:
    from shadecheck.validation.cli.options import UsageError

    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise UsageError(f"{option}: expected a comma-separated list, got {text!r}")
    return list(dict.fromkeys(names))  # keep order, drop repeats


def register(sub) -> None:
    from shadecheck.validation.cli.options import (add_flip_option, add_identify_option, add_parallel_options,
                                                   add_scene_overrides, positive_int)

    p = sub.add_parser(
        "validate", help=COMMANDS["validate"],
        description="Render SCENE ... (default: every built-in scene) with each engine and shading mode, "
                    "compare with the ray-traced reference rendered with the effects the engine simulates "
                    "(no shadow rays for a rasterizer) and write DIR/index.html and DIR/summary.json. "
                    "Exit 0 when every comparison passes, 1 when any fails, 2 on bad input.")
    p.add_argument("scenes", nargs="*", metavar="SCENE",
                   help="scene files, built-in scene names or folders written by shadecheck export")
    p.add_argument("--engines", default=None,
                   help=f"comma-separated engines under test (default: {','.join(DEFAULT_ENGINES)}; with --external, "
                        "only the external programs)")
    p.add_argument("--external", action="append", default=[], metavar="NAME=COMMAND",
                   help="a program as an engine, repeatable: COMMAND renders {export} (a folder from shadecheck "
                        "export) in {shading} at {width}x{height} into {output} (EXR) or {output_png} (PNG)")
    p.add_argument("--external-timeout", type=float, default=None, metavar="S",
                   help="seconds each external run may take (default 300, at most a day: 86400)")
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
                   help="Mitsuba samples per pixel for --crosscheck (default: the cross-check's own; at most 4096)")
    p.add_argument("--cost", action="store_true",
                   help="also sweep each scene's accuracy-versus-time knobs (shadecheck cost) into the report")
    p.add_argument("--cost-quick", action="store_true", help="with --cost: the short sweep on a tiny image")
    p.add_argument("--turntable", type=positive_int, metavar="N",
                   help="also render N frames with every object turned by 360/N degrees more each time (camera "
                        "and lights fixed): implementation and approximation error per frame and their change; "
                        "2 to 360")
    p.add_argument("--threads", type=positive_int, help="render threads (default: all cores)")
    add_flip_option(p)
    add_identify_option(p)
    add_parallel_options(p)  # --workers N / --scheduler ADDRESS (validation.parallel.distributed)
    add_scene_overrides(p)
    p.add_argument("--json", action="store_true", help="print the summary (as in summary.json) on stdout")
    p.set_defaults(func=run)


def run(args) -> int:
    from tqdm import tqdm

    from shadecheck.validation.api import Execution, Extras, ValidateRequest, run_validation
    from shadecheck.validation.cli.cost import format_table
    from shadecheck.validation.cli.lines import result_line
    from shadecheck.validation.cli.options import scene_overrides

    externals = dict(_external(text) for text in args.external)

    def log(line: str) -> None:
        tqdm.write(line, file=sys.stderr)  # above the progress bar, never on stdout

    def show(result) -> None:
        if not args.json:
            tqdm.write(result_line(result), file=sys.stdout)

    def show_crosscheck(outcome) -> None:
        if not args.json:
            print(f"{outcome.status.upper():<11} {outcome.scene:<10} crosscheck        {outcome.message}")

    def show_cost(result) -> None:
        if not args.json:
            print(f"cost {result.scene}:\n{format_table(result)}")

    given = {k: v for k, v in vars(args).items() if k not in ("func", "command") and v not in (None, False, [])}
    request = ValidateRequest(
        scenes=tuple(args.scenes), hard=args.hard,
        engines=tuple(_names(args.engines, "--engines")) if args.engines is not None else None,
        shadings=tuple(_names(args.shading, "--shading")), overrides=scene_overrides(args), store=args.store,
        update=args.update, report=None if args.no_report else args.report, flip=args.flip,
        identify=args.identify, externals=externals, external_timeout=args.external_timeout,
        execution=Execution(workers=args.workers, scheduler=args.scheduler, threads=args.threads,
                            show_progress=True),
        extras=Extras(crosscheck=args.crosscheck, crosscheck_spp=args.crosscheck_spp, cost=args.cost,
                      cost_quick=args.cost_quick, turntable=args.turntable),
        options=given)
    run = run_validation(request, log=log, on_result=show, on_crosscheck=show_crosscheck, on_cost=show_cost)
    data = run.summary
    if args.json:  # whatever happened to the report: the results are never lost
        print(json.dumps(data, sort_keys=True, allow_nan=False), flush=True)
    else:
        c = data["counts"]
        n = len(run.results)
        tail = f"; report: {run.report}" if run.report else ""
        print(f"{n} comparison{'' if n == 1 else 's'}: {c['pass']} pass, {c['fail']} fail, {c['unavailable']} "
              f"unavailable, {c['error']} error in {data['seconds']:.1f} s{tail}")
        if not c["pass"] and not c["fail"] and not c["error"]:
            print("no comparison could run (every engine is unavailable here): see `shadecheck doctor`")
        for s in run.turntable:
            swim = f"{s.swimming:.3g}" if s.swimming is not None else "–"
            print(f"turntable {s.label}: {sum(x == 'pass' for x in s.status)}/{len(s.status)} frames pass, "
                  f"approximation RMSE {min(v for v in s.approximation if v is not None):.3g}…"
                  f"{max(v for v in s.approximation if v is not None):.3g}, swimming {swim}"
                  if any(v is not None for v in s.approximation) else
                  f"turntable {s.label}: {sum(x == 'pass' for x in s.status)}/{len(s.status)} frames pass")
        for f in run.frame_failures:
            print(f"FAIL turntable frame {f}")
    if run.report_error:  # the previous report (if any) is intact; the summary above has every result
        print(f"shadecheck: {run.report_error}", file=sys.stderr)
        return 2
    return run.exit_code


def _external(text: str) -> tuple[str, str]:
    """``NAME=COMMAND`` split at its first ``=`` (the API checks the name and the placeholders)."""
    from shadecheck.validation.cli.options import UsageError

    name, sep, command = text.partition("=")
    if not sep:
        raise UsageError(f"--external: expected NAME=COMMAND, got {text!r}")
    return name, command
