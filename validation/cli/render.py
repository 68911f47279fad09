"""``shadecheck render``: render one scene with one engine to EXR (all layers) or PNG."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from shadecheck.scenes.conventions import SHADING_MODES
from shadecheck.validation.cli.commands import COMMANDS
from shadecheck.validation.cli.options import UsageError, add_scene_overrides, positive_int, scene_from_args


def register(sub) -> None:
    p = sub.add_parser("render", help=COMMANDS["render"],
                       description="Render SCENE (a .toml path, a built-in scene name or an export folder).")
    p.add_argument("scene", help="scene file, built-in scene name, or a folder written by shadecheck export")
    p.add_argument("-o", "--output", required=True, help="output path ending in .exr or .png")
    p.add_argument("--engine", default="raytrace", help="an engine of shadecheck doctor (default raytrace)")
    p.add_argument("--shading", choices=SHADING_MODES, help="rasterizer shading mode (default: the engine's)")
    p.add_argument("--threads", type=positive_int, help="worker threads (default: all cores)")
    add_scene_overrides(p)
    p.add_argument("--json", action="store_true", help="print one JSON object describing the render")
    p.set_defaults(func=run)


def run(args) -> int:
    import shadecheck
    from shadecheck.validation.engines import engine_names
    from shadecheck.validation.progress import progress_bar

    out = Path(args.output)
    if out.suffix.lower() not in (".exr", ".png"):
        raise UsageError(f"--output: expected a path ending in .exr or .png, got {args.output!r}")
    if args.engine not in engine_names():
        raise UsageError(f"--engine: expected one of {', '.join(engine_names())}, got {args.engine!r}")
    scene = scene_from_args(args)
    start = time.perf_counter()
    with progress_bar(scene.camera.width * scene.camera.height, f"render {scene.name}") as advance:
        result = shadecheck.render(scene, args.engine, shading=args.shading, threads=args.threads, progress=advance)
    saved = result.save(out)
    seconds = time.perf_counter() - start
    summary = {
        "output": saved["output"], "engine": result.engine, "scene": result.scene,
        "seconds": seconds, "plan": result.plan, "stats": result.stats, "settings": result.settings,
        "notes": result.notes,
    }
    if args.json:
        print(json.dumps(summary, indent=None, sort_keys=True))
    else:
        msg = (f"{result.engine}: {scene.name} → {saved['output']} in {seconds:.2f} s "
               f"({result.stats.get('primary_rays', 0)} primary rays, {result.stats.get('shadow_rays', 0)} shadow rays)")
        if "overflow_pixels" in saved:
            msg += f"; {saved['overflow_pixels']} pixels overflowed 1.0 and were clamped in the PNG"
        print(msg)
    # Notes say what was repaired or approximated (dropped triangles, fixed normals): warnings,
    # on stderr so that --json output stays one clean JSON object.
    for note in result.notes:
        print(f"shadecheck: warning: {note}", file=sys.stderr)
    return 0
