"""``shadecheck references``: render every missing (with ``--update`` also every stale) reference into the store.

The work is spread over a local process pool (``--workers N``) or a Dask cluster
(``--scheduler ADDRESS``): one job per (scene, variant), big references cut into tiles. Each
reference is written to the store (atomically, by this process) the moment it is complete, so
Ctrl-C or a failing scene never costs the references that already finished.

The work itself is :func:`shadecheck.references` (whose engine, ``fill_references``, ``validate``
also runs first).
"""

from __future__ import annotations

import json
import sys

from shadecheck.scenes.conventions import SHADING_MODES
from shadecheck.validation.cli.commands import COMMANDS
from shadecheck.validation.engines import DEFAULT_STORE


def _modes(text: str) -> list[str]:
    """``--shading``: comma-separated modes, or ``none`` (the API checks each name)."""
    if text.strip() == "none":
        return []
    return [m.strip() for m in text.split(",") if m.strip()]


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
    import shadecheck
    from shadecheck.validation.cli.options import scene_overrides

    quiet = args.json

    def show(row):
        if not quiet:
            what = row.scene if row.variant == "-" else f"{row.scene}/{row.variant}"
            print(f"{row.state:>8}  {what}: {row.message}", flush=True)

    run = shadecheck.references(args.scenes or None, store=args.store, update=args.update,
                                shadings=_modes(args.shading), workers=args.workers, scheduler=args.scheduler,
                                overrides=scene_overrides(args), on_row=show, show_progress=True)
    counts = run.counts
    if args.json:
        print(json.dumps(run.to_dict(), sort_keys=True))
    else:
        line = ", ".join(f"{n} {s}" for s, n in counts.items() if n) or "nothing to do"
        print(f"references: {line} in {run.seconds:.2f} s on {run.executor}; store {run.store}")
    if run.interrupted:
        print(f"shadecheck: interrupted; the {counts['rendered']} references rendered so far are stored, "
              f"{counts['unfinished']} unfinished (run the same command again to finish them)", file=sys.stderr)
    return run.exit_code
