"""What every engine shares: its shading modes and how it says it cannot run here.

An engine is a function ``(scene, *, shading, local_only, threads, progress) -> RenderResult``;
the registry that names them is :mod:`shadecheck.validation.engines`.
"""

from __future__ import annotations

SHADING_MODES = ("flat", "gouraud", "phong")


class EngineUnavailable(RuntimeError):
    """An engine that this machine cannot run (missing EGL, Mitsuba, ...); the message says why."""
