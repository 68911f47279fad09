"""``shadecheck compare``: judge an image rendered elsewhere against what its mode should compute.

The verdict, the approximation's cost beside it, the console line, the report and the JSON are
``validate``'s. Exit 0 pass, 1 fail, 2 bad input (an unreadable image, the wrong size, a bad scene).
"""

from __future__ import annotations

import json
import sys

from shadecheck.validation.cli.commands import COMMANDS


def register(sub) -> None:
    from shadecheck.shading.engine import SHADING_MODES
    from shadecheck.validation.cli.options import add_flip_option, add_scene_overrides

    p = sub.add_parser(
        "compare", help=COMMANDS["compare"],
        description="Judge IMAGE against what --shading MODE and the pipeline conventions should compute for "
                    "SCENE (the model-matched reference), and say how far it is from the truth. EXR is linear "
                    "(an A channel is coverage, this project's layers are judged per term); 8- and 16-bit PNG, "
                    "JPEG and TIFF are sRGB unless --encoding linear, and their quantization is allowed.")
    p.add_argument("image", help="the image to judge")
    p.add_argument("scene", help="scene file or built-in scene name")
    p.add_argument("--shading", choices=SHADING_MODES,
                   help="the mode the image was rendered in (default: the image's own header, else phong)")
    p.add_argument("--encoding", choices=("srgb", "linear"), default="srgb",
                   help="how an 8- or 16-bit image's codes map to values (default srgb; EXR is always linear)")
    p.add_argument("--edge-tolerance", type=float, metavar="PX",
                   help="the renderer's sub-pixel precision: pixel centres this close to an edge are not judged "
                        "(default 1/256 pixel, or the image's own header)")
    p.add_argument("--store", default="references", metavar="DIR", help="reference store (default ./references)")
    p.add_argument("--update", action="store_true", help="rewrite stale references in the store")
    p.add_argument("--report", metavar="DIR", help="also write an HTML report (index.html, summary.json)")
    add_flip_option(p)
    add_scene_overrides(p)
    p.add_argument("--json", action="store_true", help="print the summary (as validate's summary.json) on stdout")
    p.set_defaults(func=run)


def run(args) -> int:
    from shadecheck.validation.cli.options import UsageError

    if args.edge_tolerance is not None and not args.edge_tolerance >= 0:
        raise UsageError(f"--edge-tolerance: expected a number of pixels ≥ 0, got {args.edge_tolerance}")
    from shadecheck.validation.suite.judge import FLIP_POLICIES

    if args.flip not in FLIP_POLICIES:
        raise UsageError(f"--flip: expected one of {', '.join(FLIP_POLICIES)}, got {args.flip!r}")

    staged = None
    if args.report:  # checked, and its temporary sibling made, before the comparison
        from shadecheck.validation.report.staging import ReportFolderError, StagedReport

        try:
            staged = StagedReport(args.report)
        except ReportFolderError as exc:
            raise UsageError(f"--report: {exc}") from None
    try:
        return _run(args, staged)
    finally:
        if staged is not None:
            staged.discard()  # nothing, once published


def _run(args, staged) -> int:
    from pathlib import Path

    from shadecheck.validation.api import compare_detailed
    from shadecheck.validation.cli.options import UsageError, scene_from_args
    from shadecheck.validation.cli.validate import _line
    from shadecheck.validation.comparison.compare import ComparisonError, as_inputs
    from shadecheck.validation.suite.runner import Task, TaskResult, exit_code, summary

    scene = scene_from_args(args)
    try:
        test = as_inputs(args.image, "test", args.encoding)
        judgement = compare_detailed(test, scene, shading=args.shading, store=args.store, update=args.update,
                                     encoding=args.encoding, edge_tolerance_px=args.edge_tolerance, flip=args.flip,
                                     labels={"scene": scene.name, "engine": "image", "image": str(args.image)})
    except ComparisonError as exc:
        text = str(exc).removeprefix("test: ")
        raise UsageError(text if str(args.image) in text else f"{args.image}: {text} "
                         f"(render it at the scene's size or give --width/--height)") from None
    c = judgement.comparison
    task = Task(str(args.scene), "image", c.labels.get("shading"))
    result = TaskResult(task, "pass" if c.verdict_passed else "fail", c.summary(), scene_name=scene.name,
                        description=f"{args.image} judged as {c.labels.get('shading')}", comparison=c,
                        references=judgement.records, test={"image": str(Path(args.image)), "encoding": args.encoding},
                        timings={"compare": c.seconds}, test_image=test.image, reference_image=judgement.reference,
                        truth_image=judgement.truth)
    data = summary([result], options={"image": str(args.image), "scene": str(args.scene)})
    data["tool"] = "shadecheck compare"
    report_error = None
    if staged is not None:
        from shadecheck.validation.report.html import write_report

        try:
            write_report(staged.folder, [result], data=data, title=f"shadecheck compare: {args.image}")
            data["report"] = str(staged.publish() / "index.html")
        except OSError as exc:
            report_error = data["report_error"] = (f"could not write the report: {args.report}: "
                                                   f"{exc.strerror or exc}")
    if args.json:  # whatever happened to the report
        print(json.dumps(data, sort_keys=True, allow_nan=False), flush=True)
    else:
        print(_line(result), flush=True)
        if data.get("report"):
            print(f"report: {data['report']}", file=sys.stderr)
    if report_error:
        print(f"shadecheck: {report_error}", file=sys.stderr)
        return 2
    return exit_code([result])
