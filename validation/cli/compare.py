"""``shadecheck compare``: judge an image rendered elsewhere against what its mode should compute.

The verdict, the approximation's cost beside it, the console line, the report and the JSON are
``validate``'s. Exit 0 pass, 1 fail, 2 bad input (an unreadable image, the wrong size, a bad scene).
"""

from __future__ import annotations

import json
import sys

from shadecheck.validation.cli.commands import COMMANDS
from shadecheck.validation.engines import DEFAULT_STORE


def register(sub) -> None:
    from shadecheck.scenes.conventions import SHADING_MODES
    from shadecheck.validation.cli.options import add_flip_option, add_identify_option, add_scene_overrides
    from shadecheck.validation.engines import DEFAULT_STORE

    p = sub.add_parser(
        "compare", help=COMMANDS["compare"],
        description="Judge IMAGE against what --shading MODE and the pipeline conventions should compute for "
                    "SCENE (the model-matched reference), and say how far it is from the truth. EXR is linear "
                    "(an A channel is coverage, this project's layers are judged per term); 8- and 16-bit PNG, "
                    "JPEG and TIFF are sRGB unless --encoding linear, and their quantization is allowed.")
    p.add_argument("image", nargs="+", metavar="IMAGE",
                   help="the image to judge; several images of one pipeline are identified together (a candidate "
                        "must explain every one of them)")
    p.add_argument("scene", help="scene file, built-in scene name, or a folder written by shadecheck export "
                                 "(or its scene.json)")
    p.add_argument("--shading", choices=SHADING_MODES,
                   help="the mode the image was rendered in (default: the image's own header, else phong)")
    p.add_argument("--encoding", choices=("srgb", "linear"), default="srgb",
                   help="how an 8- or 16-bit image's codes map to values (default srgb; EXR is always linear)")
    p.add_argument("--edge-tolerance", type=float, metavar="PX",
                   help="the renderer's sub-pixel precision: pixel centres this close to an edge are not judged "
                        "(default 1/256 pixel, or the image's own header)")
    p.add_argument("--store", default=DEFAULT_STORE, metavar="DIR", help=f"reference store (default ./{DEFAULT_STORE})")
    p.add_argument("--update", action="store_true", help="rewrite stale references in the store")
    p.add_argument("--report", metavar="DIR", help="also write an HTML report (index.html, summary.json)")
    p.add_argument("--save-profile", metavar="FILE.toml",
                   help="write the pipeline's fingerprint (what --identify finds to pass every image, or the stated "
                        "conventions when they pass) as a profile file, to judge with --profile FILE.toml")
    add_flip_option(p)
    add_identify_option(p)
    add_scene_overrides(p)
    p.add_argument("--json", action="store_true", help="print the summary (as validate's summary.json) on stdout")
    p.set_defaults(func=run)


def run(args) -> int:
    import shadecheck
    from shadecheck.validation.cli.lines import print_fingerprint, print_matches, result_line
    from shadecheck.validation.cli.options import scene_from_args

    scene = scene_from_args(args)
    images = args.image if len(args.image) > 1 else args.image[0]
    run = shadecheck.compare_image(images, scene, shading=args.shading, encoding=args.encoding,
                                   edge_tolerance_px=args.edge_tolerance, store=args.store, update=args.update,
                                   flip=args.flip, identify=args.identify, report=args.report,
                                   save_profile=args.save_profile)
    if args.json:  # whatever happened to the report
        print(json.dumps(run.summary, sort_keys=True, allow_nan=False), flush=True)
    else:
        for result in run.results:
            print(result_line(result), flush=True)
        shown = next((r for r in run.results if r.comparison.matches is not None), None)
        if shown is not None:  # one identification for all the images
            print_matches(shown.comparison)
            print_fingerprint(shown.comparison, args.image, args.scene, kept_options(args))
        if run.report:
            print(f"report: {run.report}", file=sys.stderr)
    saved = run.summary.get("saved_profile")
    if saved:
        print(f"shadecheck: saved the profile {saved} (judge with --profile {saved})", file=sys.stderr)
    for line in run.summary.get("save_profile_notes", ()):
        print(f"shadecheck: --save-profile: {line}", file=sys.stderr)
    if run.summary.get("save_profile_error"):
        print(f"shadecheck: --save-profile: {run.summary['save_profile_error']}", file=sys.stderr)
    if run.report_error:
        print(f"shadecheck: {run.report_error}", file=sys.stderr)
        return 2
    return run.exit_code


def kept_options(args) -> list[str]:
    """The options given that the fingerprint's command line keeps: the size and sampling overrides, the store and
    the encoding (the conventions and the profile are the fingerprint's)."""
    kept = []
    for name in ("width", "height", "spp", "seed", "area_samples", "area_estimator", "edge_tolerance"):
        value = getattr(args, name, None)
        if value is not None:
            kept += ["--" + name.replace("_", "-"), str(value)]
    if args.no_shadows:
        kept.append("--no-shadows")
    if args.store != DEFAULT_STORE:
        kept += ["--store", str(args.store)]
    if args.encoding != "srgb":
        kept += ["--encoding", args.encoding]
    return kept
