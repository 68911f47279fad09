"""The engine registry: every renderer is chosen by name, in one place.

An engine is a function ``(scene, *, shading, local_only, threads, progress) -> RenderResult``.
The built-in ones are named here as ``"module:function"`` strings and imported only when
first used, so listing engines costs no import and the registry depends on no engine. Other
packages add engines through the ``shadecheck.engines`` entry-point group
(``name = "package.module:function"``); an engine that cannot be imported, or that this
machine cannot run, raises :class:`EngineUnavailable` with the reason when it is used —
it never breaks the other engines.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Callable

from shadecheck.scenes.model import Scene
from shadecheck.shading.engine import SHADING_MODES, EngineUnavailable

if TYPE_CHECKING:  # listing engines must not import numpy: the CLI's start-up stays short
    from shadecheck.shading.result import RenderResult

__all__ = ["ENGINES", "SHADING_MODES", "EngineUnavailable", "register", "engine_names", "resolve", "render_with"]

ENTRY_POINT_GROUP = "shadecheck.engines"
# The engines under test when none are named (validate, the pytest plugin).
DEFAULT_ENGINES = ("raster", "gl")

# name → engine function, or its "module:function" import path (resolved on first use).
ENGINES: dict[str, Callable[..., RenderResult] | str] = {
    "raytrace": "shadecheck.raytrace.engine:raytrace",
    "raster": "shadecheck.raster.engines:software",
    "gl": "shadecheck.raster.engines:gl",
    "opengl": "shadecheck.raster.engines:opengl",
    "mitsuba": "shadecheck.validation.groundtruth.mitsuba_engine:mitsuba",
    "threejs": "shadecheck.validation.interop.threejs.engine:threejs",
}
# Where each engine came from ("built-in" or the distribution that provides the plugin).
ORIGINS: dict[str, str] = {name: "built-in" for name in ENGINES}
_plugins_loaded = False


def register(name: str, engine: Callable[..., RenderResult] | str, origin: str = "registered") -> None:
    """Add (or replace) the engine ``name``: a function or a ``"module:function"`` path."""
    ENGINES[name] = engine
    ORIGINS[name] = origin


def _load_plugins() -> None:
    """Add the engines of the ``shadecheck.engines`` entry points (once; built-in names win)."""
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in ENGINES:
            continue
        dist = getattr(ep, "dist", None)
        ENGINES[ep.name] = ep.value
        ORIGINS[ep.name] = f"plugin {dist.name}" if dist is not None else "plugin"


def engine_names() -> list[str]:
    """Every engine name: the built-in ones, then registered and plugin engines."""
    _load_plugins()
    return list(ENGINES)


def resolve(name: str) -> Callable[..., RenderResult]:
    """The engine function of ``name``, importing it if needed.

    Raises
    ------
    KeyError
        Unknown engine name.
    EngineUnavailable
        Its module cannot be imported here (the reason names the module and the error).
    """
    _load_plugins()
    if name not in ENGINES:
        raise KeyError(f"unknown engine {name!r} (expected one of: {', '.join(ENGINES)})")
    engine = ENGINES[name]
    if isinstance(engine, str):
        module, _, attr = engine.partition(":")
        try:
            engine = getattr(importlib.import_module(module), attr) if attr else importlib.import_module(module)
        except ModuleNotFoundError as exc:
            raise EngineUnavailable(f"module {exc.name} is not installed here ({ORIGINS.get(name, 'engine')} "
                                    f"{engine})") from None
        except Exception as exc:  # a plugin's own import error must not break the other engines
            raise EngineUnavailable(f"{ORIGINS.get(name, 'engine')} {engine} cannot be imported: "
                                    f"{type(exc).__name__}: {exc}") from None
        if not callable(engine):
            raise EngineUnavailable(f"{ORIGINS.get(name, 'engine')} {ENGINES[name]} is not a function")
    return engine


def render_with(engine: str, scene: Scene, *, shading: str | None = None, local_only: bool = False,
                threads: int | None = None, progress=None, **options) -> RenderResult:
    """Render ``scene`` with the named engine.

    ``options`` (pipeline conventions and the like) are passed on to engines that take them.

    Raises
    ------
    KeyError
        Unknown engine name.
    EngineUnavailable
        The engine cannot run on this machine.
    """
    fn = resolve(engine)
    return fn(scene, shading=shading, local_only=local_only, threads=threads, progress=progress, **options)
