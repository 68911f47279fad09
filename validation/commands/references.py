"""``shadecheck references``: render every missing (with ``--update`` also every stale) reference into the store.

The work is spread over a local process pool (``--workers N``) or a Dask cluster
(``--scheduler ADDRESS``): one job per (scene, variant), big references cut into tiles. Each
reference is written to the store (atomically, by this process) the moment it is complete, so
Ctrl-C or a failing scene never costs the references that already finished.

:func:`fill_references` is also what ``validate`` runs first, so its comparison tasks find every
reference already in the store instead of each worker rendering its own copy.
"""

from __future__ import annotations

import json
import sys
import time
from contextlib import closing
from dataclasses import asdict, dataclass

from scenes.model import Scene
from validation.store import VARIANTS, ReferenceStore

DEFAULT_STORE = "references"


@dataclass
class ReferenceRow:
    """One reference in the store after this run.

    Attributes
    ----------
    scene : str, the scene argument (file path or built-in name)
    variant : str, ``local`` or ``shadows``
    state : str, ``rendered`` (and stored), ``current`` (already there), ``stale`` (left alone
        without ``--update``), ``error`` (could not be rendered or stored)
    path : str, its place in the store
    message : str, one line for the user
    seconds : float, render time on the workers (summed over tiles)
    tiles : int, tiles it was rendered as (0 when not rendered)
    attempts : int, submissions it took
    """

    scene: str
    variant: str
    state: str
    path: str = ""
    message: str = ""
    seconds: float = 0.0
    tiles: int = 0
    attempts: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


def variants_for(scene: Scene) -> list[str]:
    """The references ``validate`` can ask for: ``local`` always, ``shadows`` when a light casts shadows."""
    return ["local"] + (["shadows"] if any(l.shadows for l in scene.lights) else [])


def fill_references(scenes: list[tuple[str, Scene]], store: ReferenceStore, executor, *, update: bool = False,
                    variants: dict[str, list[str]] | None = None, on_row=None,
                    progress=None) -> list[ReferenceRow]:
    """Render what the store lacks for ``scenes`` on ``executor`` and store each result as it arrives.

    Parameters
    ----------
    scenes : list of (argument, Scene)
        Scenes with their overrides applied; the argument labels the rows.
    update : bool
        Also re-render and rewrite stale references.
    variants : dict, optional
        Argument → the variants it needs (default :func:`variants_for`).
    on_row : callable, optional
        Called with each :class:`ReferenceRow` as soon as it is known.
    progress : callable, optional
        ``progress(pixels)`` as each rendered reference completes.

    Returns
    -------
    list of ReferenceRow, in completion order. On Ctrl-C the rows so far are attached to the
    ``KeyboardInterrupt`` as ``.rows`` and every reference already stored stays.
    """
    from validation.distributed import RenderRequest, render_all

    rows: list[ReferenceRow] = []

    def emit(row):
        rows.append(row)
        if on_row is not None:
            on_row(row)

    requests, seen = [], set()
    for arg, scene in scenes:
        for variant in (variants or {}).get(arg) or variants_for(scene):
            status = store.status(scene, variant)
            if status.path in seen:  # the same scene twice on the command line
                continue
            seen.add(status.path)
            if status.state == "current":
                emit(ReferenceRow(arg, variant, "current", str(status.path), f"{status.path} is current"))
            elif status.state == "stale" and not update:
                emit(ReferenceRow(arg, variant, "stale", str(status.path),
                                  f"STALE ({status.reason}); left alone, run with --update to rewrite it"))
            else:
                requests.append(RenderRequest(f"{arg}/{variant}", scene, local_only=VARIANTS[variant]))
    labels = {r.key: r.key.rsplit("/", 1) for r in requests}
    try:
        # closing(): an exception here (Ctrl-C while storing) stops the executor's workers at once.
        with closing(render_all(requests, executor)) as finished:
            for request, outcome in finished:
                arg, variant = labels[request.key]
                pixels = request.scene.camera.width * request.scene.camera.height
                if not outcome.ok:
                    emit(ReferenceRow(arg, variant, "error", str(store.path_for(request.scene, variant)),
                                      f"{outcome.error} (after {outcome.attempts} attempt"
                                      f"{'s' if outcome.attempts > 1 else ''})", attempts=outcome.attempts))
                else:
                    emit(_store_result(store, arg, variant, request.scene, outcome, update))
                if progress is not None:
                    progress(pixels)
    except KeyboardInterrupt as exc:
        exc.rows = rows
        raise
    return rows


def _store_result(store, arg, variant, scene, outcome, update) -> ReferenceRow:
    """Write one finished render through the store's own policy (atomic, header key checked)."""
    result = outcome.value
    tiles = result.stats.get("tiles", 1)
    try:
        _, record = store.get(scene, variant, update=update, render=lambda *a, **k: result)
    except OSError as exc:
        return ReferenceRow(arg, variant, "error", str(store.path_for(scene, variant)),
                            f"could not store it: {exc}", outcome.seconds, tiles, outcome.attempts)
    if not record.stored:  # another process stored it meanwhile, or the store refused it
        state = "current" if record.state == "current" else "error"
        return ReferenceRow(arg, variant, state, record.path, record.message, outcome.seconds, tiles,
                            outcome.attempts)
    how = f"{tiles} tiles" if tiles > 1 else "whole"
    return ReferenceRow(arg, variant, "rendered", record.path,
                        f"rendered ({outcome.seconds:.2f} s of worker time, {how}) → {record.path}", outcome.seconds, tiles,
                        outcome.attempts)


def load_scenes(args) -> tuple[list[tuple[str, Scene]], list[ReferenceRow]]:
    """The scenes named on the command line (default: every built-in one) with the overrides applied.

    A scene that cannot be loaded becomes an error row instead of stopping the others.
    """
    from scenes.errors import SceneError
    from scenes.loader import builtin_names, check_resolution, load_scene

    scenes, errors = [], []
    for arg in args.scenes or builtin_names():
        try:
            scene = load_scene(arg).with_overrides(
                width=args.width, height=args.height, spp=args.spp, seed=args.seed,
                area_samples=args.area_samples, area_estimator=args.area_estimator,
                shadows=False if args.no_shadows else None)
            check_resolution("command line", "--width/--height", scene.camera.width, scene.camera.height)
        except SceneError as exc:
            errors.append(ReferenceRow(arg, "-", "error", message=str(exc)))
            continue
        scenes.append((arg, scene))
    return scenes, errors


def register(sub) -> None:
    from validation.executors import add_parallel_options

    from .render import add_scene_overrides

    p = sub.add_parser(
        "references", help="render every missing (or, with --update, stale) reference into the store",
        description="Render the ray-traced references of SCENE ... (default: every built-in scene) that the "
                    "store lacks, on local worker processes or a Dask cluster. Finished references are "
                    "stored as they arrive, so an interrupted run loses none of them.")
    p.add_argument("scenes", nargs="*", metavar="SCENE", help="scene files or built-in scene names")
    p.add_argument("--store", default=DEFAULT_STORE, metavar="DIR",
                   help=f"reference store folder (default: ./{DEFAULT_STORE})")
    p.add_argument("--update", action="store_true", help="also re-render and rewrite stale references")
    add_parallel_options(p)
    add_scene_overrides(p)
    p.add_argument("--json", action="store_true", help="print one JSON object with every row")
    p.set_defaults(func=run)


def run(args) -> int:
    from validation.executors import executor_from_args

    from ..progress import progress_bar

    start = time.perf_counter()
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
        total = sum(s.camera.width * s.camera.height * len(variants_for(s)) for _, s in scenes)
        try:
            with progress_bar(total, "references") as advance:
                rows += fill_references(scenes, store, executor, update=args.update, on_row=show,
                                        progress=advance)
        except KeyboardInterrupt as exc:
            rows += getattr(exc, "rows", [])
            interrupted = True
        name = executor.name
    seconds = time.perf_counter() - start
    counts = {s: sum(r.state == s for r in rows) for s in ("rendered", "current", "stale", "error")}
    if interrupted:  # what was asked for and never came back
        counts["unfinished"] = sum(len(variants_for(s)) for _, s in scenes) - sum(r.variant != "-" for r in rows)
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
