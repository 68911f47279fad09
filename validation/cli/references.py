"""``shadecheck references``: render every missing (with ``--update`` also every stale) reference into the store.

The work is spread over a local process pool (``--workers N``) or a Dask cluster
(``--scheduler ADDRESS``): one job per (scene, variant), big references cut into tiles. Each
reference is written to the store (atomically, by this process) the moment it is complete, so
Ctrl-C or a failing scene never costs the references that already finished.

The work itself is :func:`shadecheck.validation.parallel.references.fill_references`, which
``validate`` also runs first.
"""

from __future__ import annotations

import json
import sys
import time

from typing import TYPE_CHECKING

from shadecheck.scenes.conventions import SHADING_MODES
from shadecheck.validation.cli.commands import COMMANDS
from shadecheck.validation.engines import DEFAULT_STORE

if TYPE_CHECKING:
    from shadecheck.scenes.model import Scene
    from shadecheck.validation.parallel.references import ReferenceRow



def load_scenes(args) -> tuple[list[tuple[str, Scene]], list[ReferenceRow]]:
    """The scenes named on the command line (default: every built-in one) with the overrides applied.

    Bad input stops the command before anything renders: a scene that cannot be loaded, or whose
    meshes cannot be (a :class:`SceneError`, one line on stderr, exit 2).
    """
    from shadecheck.scenes.loader import builtin_names
    from shadecheck.validation.api import check_scene
    from shadecheck.validation.cli.options import load_overridden, scene_overrides

    scenes = []
    overrides = scene_overrides(args)
    for arg in args.scenes or builtin_names():
        scenes.append((arg, check_scene(load_overridden(arg, overrides))))
    return scenes, []


def _modes(text: str) -> list[str]:
    from shadecheck.validation.cli.options import UsageError
    from shadecheck.validation.suite.store import MODEL_VARIANTS

    if text.strip() == "none":
        return []
    modes = list(dict.fromkeys(m.strip() for m in text.split(",") if m.strip()))
    for m in modes:
        if m not in MODEL_VARIANTS:
            raise UsageError(f"--shading: unknown shading mode {m!r} (expected some of: "
                             f"{', '.join(MODEL_VARIANTS)}, or none)")
    return modes


def register(sub) -> None:
    from shadecheck.validation.cli.options import add_parallel_options, add_scene_overrides

    p = sub.add_parser(
        "references", help=COMMANDS["references"],
        description="Render the ray-traced references of SCENE ... (default: every built-in scene) that the "
                    "store lacks, on local worker processes or a Dask cluster. Finished references are "
                    "stored as they arrive, so an interrupted run loses none of them.")
    p.add_argument("scenes", nargs="*", metavar="SCENE", help="scene files or built-in scene names")
    p.add_argument("--store", default=DEFAULT_STORE, metavar="DIR",
                   help=f"reference store folder (default: ./{DEFAULT_STORE})")
    p.add_argument("--update", action="store_true", help="also re-render and rewrite stale references")
    p.add_argument("--shading", default=",".join(SHADING_MODES), metavar="MODES",
                   help="comma-separated shading modes whose model references to render (default: all three), "
                        "or 'none' for the truth references only")
    add_parallel_options(p)
    add_scene_overrides(p)
    p.add_argument("--json", action="store_true", help="print one JSON object with every row")
    p.set_defaults(func=run)


def run(args) -> int:
    from shadecheck.validation.cli.options import executor_from_args
    from shadecheck.validation.parallel.references import fill_references, variants_for
    from shadecheck.validation.progress import progress_bar
    from shadecheck.validation.suite.store import ReferenceStore

    start = time.perf_counter()
    modes = _modes(args.shading)
    store = ReferenceStore(args.store)
    scenes, rows = load_scenes(args)
    quiet = args.json

    def show(row):
        if not quiet:
            what = row.scene if row.variant == "-" else f"{row.scene}/{row.variant}"
            print(f"{row.state:>8}  {what}: {row.message}", flush=True)

    for row in rows:
        show(row)
    interrupted = False
    with executor_from_args(args) as executor:
        wanted = {arg: variants_for(s, modes) for arg, s in scenes}
        if modes:  # a profile's truth is measured against the textbook's: render that one too
            from shadecheck.validation.suite.judge import textbook_truths

            for label, textbook, variant in textbook_truths(scenes):
                scenes.append((label, textbook))
                wanted[label] = [variant]
        total = sum(s.camera.width * s.camera.height * len(wanted[arg]) for arg, s in scenes)
        try:
            with progress_bar(total, "references") as advance:
                rows += fill_references(scenes, store, executor, update=args.update, on_row=show,
                                        progress=advance, variants=wanted)
        except KeyboardInterrupt as exc:
            rows += getattr(exc, "rows", [])
            interrupted = True
        name = executor.name
    seconds = time.perf_counter() - start
    counts = {s: sum(r.state == s for r in rows) for s in ("rendered", "current", "stale", "error")}
    if interrupted:  # what was asked for and never came back
        counts["unfinished"] = sum(len(wanted[arg]) for arg, _ in scenes) - sum(r.variant != "-" for r in rows)
    summary = {"store": str(store.root), "executor": name, "seconds": seconds, "interrupted": interrupted,
               "counts": counts, "rows": [r.to_dict() for r in rows]}
    if args.json:
        print(json.dumps(summary, sort_keys=True))
    else:
        line = ", ".join(f"{n} {s}" for s, n in counts.items() if n) or "nothing to do"
        print(f"references: {line} in {seconds:.2f} s on {name}; store {store.root}")
    if interrupted:
        print(f"shadecheck: interrupted; the {counts['rendered']} references rendered so far are stored, "
              f"{counts['unfinished']} unfinished (run the same command again to finish them)", file=sys.stderr)
        return 130
    return 1 if counts["error"] else 0
