"""How an engine says it cannot run here (every layer's engines raise it).

An engine is a function ``(scene, *, shading, local_only, threads, progress) -> RenderResult``;
the registry that names them is :mod:`shadecheck.validation.engines`, the shading modes are
:data:`shadecheck.scenes.conventions.SHADING_MODES`.
"""

from __future__ import annotations


class EngineUnavailable(RuntimeError):
    """An engine that this machine cannot run (missing EGL, Mitsuba, ...); the message says why."""


class RenderFailed(RuntimeError):
    """An engine that runs here but whose render failed (a page error, a timeout, a broken install it
    found only while rendering): one line that says why, never a traceback."""
