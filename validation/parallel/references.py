"""Filling the reference store in parallel: every missing (or, with ``update``, stale) reference.

One job per (scene, variant) on an executor, big references cut into tiles; each reference is
written to the store (atomically, by this process) the moment it is complete, so Ctrl-C or a
failing scene never costs the references that already finished. ``shadecheck references``
runs this, and ``validate`` runs it first so that its comparison tasks find every reference
already in the store instead of each worker rendering its own copy.
"""

from __future__ import annotations

from contextlib import closing
from dataclasses import asdict, dataclass

from shadecheck.scenes.model import Scene
from shadecheck.validation.parallel.render_jobs import RenderRequest, render_all
from shadecheck.validation.suite.store import MODEL_VARIANTS, VARIANTS, ReferenceStore


@dataclass
class ReferenceRow:
    """One reference in the store after this run.

    Attributes
    ----------
    scene : str, the scene argument (file path or built-in name)
    variant : str, ``shadows``, ``local`` or a model reference's mode (:data:`store.VARIANTS`)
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


def variants_for(scene: Scene, modes=MODEL_VARIANTS) -> list[str]:
    """The references ``validate`` can ask for: the model references of the shading ``modes``,
    ``local`` always and ``shadows`` when a light casts shadows."""
    return list(modes) + ["local"] + (["shadows"] if any(l.shadows for l in scene.lights) else [])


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
                local_only, shading = VARIANTS[variant]
                requests.append(RenderRequest(f"{len(requests)}:{arg}/{variant}", scene, shading=shading,
                                              local_only=local_only))
    labels = {r.key: r.key.split(":", 1)[1].rsplit("/", 1) for r in requests}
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
