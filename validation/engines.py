"""The engine registry: every renderer is chosen by name, in one place.

An engine is a function ``(scene, *, shading, local_only, threads, progress) -> RenderResult``.
Optional engines (``gl``, ``mitsuba``) import their dependencies lazily and raise
:class:`EngineUnavailable` with the reason when this machine cannot run them.
"""

from __future__ import annotations

from typing import Callable

from scenes.model import Scene
from shading.result import RenderResult

SHADING_MODES = ("flat", "gouraud", "phong")


class EngineUnavailable(RuntimeError):
    """An engine that this machine cannot run (missing EGL, Mitsuba, ...); the message says why."""


def _raytrace(scene: Scene, *, shading=None, local_only=False, threads=None, progress=None) -> RenderResult:
    from raytrace import render

    return render(scene, threads=threads, local_only=local_only, progress=progress)


ENGINES: dict[str, Callable[..., RenderResult]] = {"raytrace": _raytrace}


def register(name: str, engine: Callable[..., RenderResult]) -> None:
    """Add an engine under ``name`` (used by the raster and Mitsuba modules)."""
    ENGINES[name] = engine


def _load_optional() -> None:
    # Each optional module registers itself on import; a missing one just isn't listed.
    for module in ("raster.engines", "validation.mitsuba_engine"):
        try:
            __import__(module)
        except ImportError:
            pass


def engine_names() -> list[str]:
    _load_optional()
    return list(ENGINES)


def render_with(engine: str, scene: Scene, *, shading: str | None = None, local_only: bool = False,
                threads: int | None = None, progress=None) -> RenderResult:
    """Render ``scene`` with the named engine.

    Raises
    ------
    KeyError
        Unknown engine name.
    EngineUnavailable
        The engine cannot run on this machine.
    """
    _load_optional()
    if engine not in ENGINES:
        raise KeyError(f"unknown engine {engine!r} (expected one of: {', '.join(ENGINES)})")
    return ENGINES[engine](scene, shading=shading, local_only=local_only, threads=threads, progress=progress)
