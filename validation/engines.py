"""The engine registry: every renderer is one typed :class:`Engine` record, chosen by name, in one place.

An engine's render function is ``(scene, *, shading, local_only, threads, progress) -> RenderResult``.
The built-in ones are named here as ``"module:function"`` strings and imported only when first
used, so listing engines costs no import and the registry depends on no engine (the CLI starts
without numpy). Other packages add engines through the ``shadecheck.engines`` entry-point group
(``name = "package.module:function"``, or an object that is an :class:`Engine`); ``validate
--external`` programs register through the same record. An engine that cannot be imported, or
that this machine cannot run, raises :class:`EngineUnavailable` with the reason when it is used —
it never breaks the other engines.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Callable

from shadecheck.scenes.conventions import CONVENTIONS, DEFAULT_SHADING, SHADING_MODES
from shadecheck.scenes.model import Scene
from shadecheck.shading.engine import EngineUnavailable

if TYPE_CHECKING:  # listing engines must not import numpy: the CLI's start-up stays short
    from shadecheck.shading.result import RenderResult

__all__ = ["Engine", "Support", "unsupported", "ENGINES", "ComparisonError", "DEFAULT_ENGINES", "DEFAULT_STORE",
           "MAX_WORKERS", "FLIP_POLICIES", "IDENTIFY_POLICIES", "EngineUnavailable", "InvalidArgument", "check_flip",
           "check_identify", "check_count", "check_seconds", "register",
           "engine_names", "engine", "engine_modes", "resolve", "render_with", "optional_modules"]

ENTRY_POINT_GROUP = "shadecheck.engines"
# The reference store's folder when none is given (validate, compare, references, the API).
DEFAULT_STORE = "references"
# Local worker processes a run may start: each holds a renderer (~100 MB); a run also never starts
# more workers than it has tasks.
MAX_WORKERS = 64
# The cross-check's defaults (validation.groundtruth.crosscheck): Mitsuba samples per pixel per render,
# independent renders per engine (the dof of the standard-error estimate), the ray tracer's stratified
# rays per pixel per render, and the pixel count above which a scene is checked at a reduced size.
CROSSCHECK_SPP = 64
CROSSCHECK_SEEDS = 16
CROSSCHECK_RAYTRACE_SPP = 16
CROSSCHECK_MAX_PIXELS = 64 * 48
# The caps on the counts a run is given (checked once, by :func:`check_count`, in the public API): beyond
# them a run would go on for days or crash the engine underneath (drjit at a billion samples per pixel).
# Mitsuba's and the ray tracer's samples per pixel per cross-check render (the scene file's render.spp
# limit), the cross-check's independent renders per engine, turntable frames (one per degree), and the
# seconds one external program may run (a day).
MAX_SPP = 4096
CROSSCHECK_MAX_SPP = MAX_SPP
CROSSCHECK_MAX_SEEDS = 256
MAX_TURNTABLE_FRAMES = 360
MAX_EXTERNAL_TIMEOUT = 86400.0
# The knobs ``shadecheck cost`` sweeps (validation.performance.cost) and the rows of ``shadecheck bench``
# (validation.performance.bench), as their options name them.
COST_KNOBS = ("area-samples", "spp", "tessellation", "shading", "mitsuba-spp")
BENCH_ROWS = ("raytrace", "threads", "triangles", "resolution", "raster-gl", "memory", "mitsuba", "workers",
              "startup", "validate", "threejs", "vtk", "babylon", "identify")
# Which comparisons compute FLIP (validation.suite.judge.FLIP_SETTINGS says what each computes).
FLIP_POLICIES = ("auto", "all", "none")
# Which failing verdicts search the other model references an image matches (validation.suite.identify):
# failing ones, stopping at an exact match | failing ones, every candidate | none.
IDENTIFY_POLICIES = ("auto", "all", "none")

_ALL_CONVENTIONS = tuple(CONVENTIONS)


class InvalidArgument(ValueError):
    """An argument of a public function that is not what it expects: one line naming the argument.

    ``argument`` is the keyword's name (``"flip"``, ``"report"``); a front end may show its own
    spelling of it (the CLI's ``--flip``).
    """

    def __init__(self, argument: str, message: str):
        super().__init__(f"{argument}: {message}")
        self.argument, self.message = argument, message


class ComparisonError(ValueError):
    """The two images cannot be compared (different sizes, unreadable file, wrong shape); defined here,
    import-free, so that a front end can catch it without loading the comparison."""


@dataclass(frozen=True)
class Support:
    """A convention an engine computes only some values of: ``values``, and ``why`` not the others."""

    convention: str
    values: tuple
    why: str


# Modules whose absence means "this part is not installed here", for every engine.
_GL_MODULES = ("shadecheck.raster.gl_context", "moderngl", "glcontext")


@dataclass(frozen=True)
class Engine:
    """One renderer, as the suite, the CLI and ``shadecheck doctor`` see it.

    Attributes
    ----------
    name : str
    target : str or callable
        The render function, or its ``"module:function"`` import path (resolved on first use).
    modes : tuple of str
        Its shading modes; empty for a reference renderer, which has none (one task per scene).
    default_mode : str or None
        The mode it renders when none is asked for.
    shadows : bool
        Its images include cast shadows, so they are judged against the shadowed truth.
    reference : bool
        It renders ground truth (the ray tracer, Mitsuba), not a rasterizer under test.
    optional_modules : tuple of str
        Modules whose absence means "not installed here" (an unavailable row, not an error).
    conventions : tuple of str
        The ``[raster]`` conventions it follows as a scene asks; any other it fixes itself and
        states in its render's settings, which is what it is judged by.
    supports : tuple of Support
        The conventions it computes only some values of (the others make it unavailable for that scene,
        with the reason: :func:`unsupported`); a convention not named here it computes in every value.
    subpixel : str
        Its sub-pixel precision: ``"exact"`` (arithmetic in float; the ``subpixel_bits`` convention
        when set) or ``"context"`` (read from its GL context at render time and stated there).
    origin : str
        ``"built-in"``, ``"plugin DIST"``, ``"external program"`` or ``"registered"``.
    """

    name: str
    target: str | Callable[..., "RenderResult"]
    modes: tuple[str, ...] = SHADING_MODES
    default_mode: str | None = DEFAULT_SHADING
    shadows: bool = False
    reference: bool = False
    optional_modules: tuple[str, ...] = ()
    conventions: tuple[str, ...] = _ALL_CONVENTIONS
    supports: tuple[Support, ...] = ()
    subpixel: str = "exact"
    origin: str = "registered"

    @property
    def target_name(self) -> str:
        """Where its render function lives, for messages and ``doctor``."""
        t = self.target
        return t if isinstance(t, str) else f"{getattr(t, '__module__', '?')}.{getattr(t, '__qualname__', repr(t))}"


def _only_default(convention: str, why: str) -> Support:
    return Support(convention, (CONVENTIONS[convention].default,), why)


# What glLight/glMaterial compute (raster/fixed_function.py): only these conventions' defaults.
_FIXED_FUNCTION = (
    _only_default("interpolation", "the fixed-function pipeline interpolates perspective-correctly only "
                                   "(no screen-space interpolation)"),
    _only_default("specular", "glMaterial's GL_SPECULAR always adds the highlight where ks > 0"),
    _only_default("specular_cosine", "the fixed-function highlight is not multiplied by N·L "
                                     "(OpenGL 4.6 compatibility §12.2.1.1)"),
    _only_default("specular_normalization", "glMaterial's highlight is ks·(N·H)^s, never normalized"),
    _only_default("fresnel", "the fixed-function highlight has no Fresnel term"),
    _only_default("diffuse", "the fixed-function diffuse term is kd·cos θ·I (no 1/π)"),
    _only_default("ambient", "the fixed-function ambient term is Ia·ka (GL_AMBIENT of the material)"),
    _only_default("falloff", "glLight attenuates by 1/(c0 + c1·d + c2·d²) only (no floored inverse power, "
                             "no linear range)"),
    _only_default("specular_gate", "the fixed-function highlight is zero where N·L ≤ 0 (OpenGL 4.6 compatibility "
                                   "§12.2.1.1: f_i = 0 unless N·L > 0)"),
    _only_default("exponent_floor", "GL_SHININESS is used as given in [0, 128], never raised to 1"),
    Support("clamp_terms", ("sum", "separate-specular"), "GL_LIGHT_MODEL_COLOR_CONTROL clamps the sum "
                                                         "(GL_SINGLE_COLOR) or both colours (GL_SEPARATE_SPECULAR_COLOR)"),
)

_BUILT_IN = (
    Engine("raytrace", "shadecheck.raytrace.engine:raytrace", modes=(), default_mode=None, shadows=True,
           reference=True, origin="built-in"),
    Engine("raster", "shadecheck.raster.engines:software", optional_modules=("shadecheck.raster.software",),
           origin="built-in"),
    Engine("gl", "shadecheck.raster.engines:gl", optional_modules=("shadecheck.raster.gl",) + _GL_MODULES,
           subpixel="context", origin="built-in"),
    Engine("opengl", "shadecheck.raster.engines:opengl", modes=("flat", "gouraud"), default_mode="gouraud",
           optional_modules=("shadecheck.raster.fixed_function", "OpenGL") + _GL_MODULES,
           conventions=("viewer", "area_sampling", "clamp_terms", "exponent_cap", "lit_sides"),
           supports=_FIXED_FUNCTION, subpixel="context", origin="built-in"),
    Engine("mitsuba", "shadecheck.validation.groundtruth.mitsuba_engine:mitsuba", modes=(), default_mode=None,
           shadows=True, reference=True, conventions=(),
           optional_modules=("mitsuba", "drjit", "shadecheck.validation.groundtruth.mitsuba_engine",
                             "shadecheck.validation.groundtruth.crosscheck"), origin="built-in"),
    # three.js's own materials in headless Chromium: it states its profile and sub-pixel bits per render.
    Engine("threejs", "shadecheck.validation.interop.threejs.engine:threejs", conventions=(),
           optional_modules=("playwright", "shadecheck.validation.interop.threejs.engine"), subpixel="context",
           origin="built-in"),
    # Babylon.js's StandardMaterial in the same headless Chromium: it states its profile and sub-pixel bits.
    Engine("babylon", "shadecheck.validation.interop.babylon.engine:babylon", conventions=(),
           optional_modules=("playwright", "shadecheck.validation.interop.babylon.engine"), subpixel="context",
           origin="built-in"),
    # VTK's own vtkProperty Phong in a worker process on Mesa EGL; optional like Mitsuba (pip install vtk).
    Engine("vtk", "shadecheck.validation.interop.vtk.engine:vtk", conventions=(),
           optional_modules=("vtk", "shadecheck.validation.interop.vtk.engine"), subpixel="context",
           origin="built-in"),
)

# The engines under test when none are named (validate, the pytest plugin).
DEFAULT_ENGINES = ("raster", "gl")

# name → its record. A test may put a bare function or "module:function" here (monkeypatch):
# :func:`engine` then keeps the name's record and swaps its target.
ENGINES: dict[str, Engine | Callable | str] = {e.name: e for e in _BUILT_IN}
_plugins_loaded = False


def register(record: Engine | str, target: Callable | str | None = None, origin: str = "registered") -> Engine:
    """Add (or replace) an engine: an :class:`Engine`, or a name and its function / import path."""
    if not isinstance(record, Engine):
        record = Engine(record, target, origin=origin)
    ENGINES[record.name] = record
    return record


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
        ENGINES[ep.name] = Engine(ep.name, ep.value, origin=f"plugin {dist.name}" if dist is not None else "plugin")


def engine_names() -> list[str]:
    """Every engine name: the built-in ones, then registered and plugin engines."""
    _load_plugins()
    return list(ENGINES)


def engine(name: str) -> Engine:
    """The record of ``name``.

    Raises
    ------
    KeyError
        Unknown engine name (the message lists the known ones).
    """
    _load_plugins()
    if name not in ENGINES:
        raise KeyError(f"unknown engine {name!r} (expected one of: {', '.join(ENGINES)})")
    value = ENGINES[name]
    if isinstance(value, Engine):
        return value
    base = next((e for e in _BUILT_IN if e.name == name), None)
    return replace(base, target=value) if base is not None else Engine(name, value)


def engine_modes(name: str) -> tuple[str, ...]:
    """The shading modes of ``name``; empty for a reference renderer, or for an unknown name
    (which then fails, with the list of known engines, where it is rendered)."""
    try:
        return engine(name).modes
    except KeyError:
        return SHADING_MODES


def optional_modules() -> frozenset[str]:
    """Every module whose absence makes some engine unavailable rather than broken."""
    return frozenset(m for name in engine_names() for m in engine(name).optional_modules)


def resolve(name: str) -> Callable[..., RenderResult]:
    """The render function of ``name``, importing it if needed.

    Raises
    ------
    KeyError
        Unknown engine name.
    EngineUnavailable
        Its module cannot be imported here (the reason names the module and the error).
    """
    record = engine(name)
    target = record.target
    if isinstance(target, str):
        module, _, attr = target.partition(":")
        try:
            target = getattr(importlib.import_module(module), attr) if attr else importlib.import_module(module)
        except ModuleNotFoundError as exc:
            raise EngineUnavailable(f"module {exc.name} is not installed here ({record.origin} {record.target})") from None
        except Exception as exc:  # a plugin's own import error must not break the other engines
            raise EngineUnavailable(f"{record.origin} {record.target} cannot be imported: "
                                    f"{type(exc).__name__}: {exc}") from None
        if isinstance(target, Engine):  # a plugin may export a whole record
            register(replace(target, name=name, origin=record.origin))
            return resolve(name)
        if not callable(target):
            raise EngineUnavailable(f"{record.origin} {record.target} is not a function")
    return target


def check_flip(flip: str) -> str:
    """``flip`` if it names a FLIP policy; ValueError with the choices otherwise."""
    if flip not in FLIP_POLICIES:
        raise InvalidArgument("flip", f"unknown FLIP policy {flip!r} (expected one of: {', '.join(FLIP_POLICIES)})")
    return flip


def check_count(argument: str, value, minimum: int, maximum: int, unit: str = "") -> int:
    """``value`` as an int if it is an integer from ``minimum`` to ``maximum``; else :class:`InvalidArgument`
    naming ``argument`` and the range (``unit`` says what is counted, for the message)."""
    import numbers

    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool) and minimum <= value <= maximum
    if not ok:
        what = f" ({unit})" if unit else ""
        raise InvalidArgument(argument, f"expected an integer from {minimum} to {maximum}{what}, got {value!r}")
    return int(value)


def check_seconds(argument: str, value, maximum: float) -> float:
    """``value`` as a float if it is a finite number of seconds > 0 and ≤ ``maximum``; else
    :class:`InvalidArgument` (``inf`` would overflow the timers, ``nan`` compares false everywhere)."""
    import math
    import numbers

    ok = (isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
          and 0 < value <= maximum)
    if not ok:
        raise InvalidArgument(argument, f"expected seconds > 0 and ≤ {maximum:g}, got {value!r}")
    return float(value)


def check_identify(identify: str) -> str:
    """``identify`` if it names an identification policy; ValueError with the choices otherwise."""
    if identify not in IDENTIFY_POLICIES:
        raise InvalidArgument("identify", f"unknown identify policy {identify!r} "
                                          f"(expected one of: {', '.join(IDENTIFY_POLICIES)})")
    return identify


def unsupported(name: str, scene: Scene) -> str | None:
    """Why the named engine cannot compute ``scene``'s conventions (``"diffuse = kd-over-pi: …"``), or None.

    The one place an engine's limits on conventions are decided: its record's :attr:`Engine.supports`.
    """
    values = scene.raster.values()
    for s in engine(name).supports:
        if values[s.convention] not in s.values:
            return f"{s.convention} = {values[s.convention]}: {s.why}"
    return None


def render_with(name: str, scene: Scene, *, shading: str | None = None, local_only: bool = False,
                threads: int | None = None, progress=None) -> RenderResult:
    """Render ``scene`` with the named engine (its default mode when ``shading`` is None).

    Raises
    ------
    KeyError
        Unknown engine name.
    EngineUnavailable
        The engine cannot run on this machine.
    """
    fn = resolve(name)
    reason = unsupported(name, scene)
    if reason is not None:
        raise EngineUnavailable(f"the {name} engine cannot render {scene.name}: {reason}")
    return fn(scene, shading=shading, local_only=local_only, threads=threads, progress=progress)
