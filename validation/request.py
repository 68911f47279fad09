"""What a run is asked to do, as frozen data checked once: a whole validation (:class:`ValidateRequest`) and
one judgement of a test image (:class:`JudgeRequest`).

The CLI, the pytest plugin and the public API's keyword functions all build these (the front ends through
:mod:`validation.api`, which re-exports them), so every argument is checked here, in one place, before
anything renders: a bad one is an :class:`InvalidArgument` naming it. Importing this module costs no numpy.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping

from shadecheck.scenes.conventions import SHADING_MODES
from shadecheck.validation.engines import (
    CROSSCHECK_MAX_SPP,
    DEFAULT_STORE,
    MAX_EXTERNAL_TIMEOUT,
    MAX_TURNTABLE_FRAMES,
    ComparisonError,
    InvalidArgument,
    check_count,
    check_flip,
    check_identify,
    check_seconds,
    engine_names,
)

def check_store(store: str | Path) -> str:
    """``store`` as a string, if the system can name the folders and files in it (a path thousands of folders
    deep cannot be); else :class:`InvalidArgument` naming ``store``, before anything renders."""
    from shadecheck.shading.folders import check_path_length

    try:  # a stored reference is STORE/SCENE/VARIANT-HASH.exr: leave room for that below it
        check_path_length(Path(store) / ("x" * 64) / ("x" * 64))
    except OSError as exc:
        raise InvalidArgument("store", f"{store if len(str(store)) <= 120 else exc.filename}: {exc.strerror} "
                                       "(give a shorter path)") from None
    return str(store)


# The words an external program's command may hold ({export}, {output}, …), filled in per render.
PLACEHOLDERS = ("export", "output", "output_png", "shading", "width", "height", "scene")


def parse_external(text: str) -> tuple[str, str]:
    """``NAME=COMMAND`` → (name, command); ValueError with the reason for anything else."""
    name, sep, command = text.partition("=")
    name = name.strip()
    if not sep or not name or not command.strip():
        raise ValueError(f"expected NAME=COMMAND, got {text!r}")
    if not name.replace("-", "").replace("_", "").isalnum():
        raise ValueError(f"the engine name {name!r} must be letters, digits, '-' or '_'")
    try:
        command.format(**{k: "" for k in PLACEHOLDERS})
    except (KeyError, IndexError, ValueError) as exc:
        raise ValueError(f"{name}: unknown placeholder in the command ({exc}); the placeholders are "
                         + ", ".join("{" + k + "}" for k in PLACEHOLDERS)) from None
    try:
        words = shlex.split(command)
    except ValueError as exc:  # an unclosed quote
        raise ValueError(f"{name}: cannot split the command into words ({exc})") from None
    if not words:
        raise ValueError(f"{name}: the command is empty")
    return name, command.strip()


def _check_shading(shading: str | None, error=ComparisonError) -> None:
    """A misspelt mode, in the user's words."""
    if shading is not None and shading not in SHADING_MODES:
        raise error(f"shading: unknown shading mode {shading!r} (expected one of: {', '.join(SHADING_MODES)})")


@dataclass(frozen=True)
class JudgeRequest:
    """How one test image is judged: against a scene's references (from ``store``) or against an image.

    Attributes
    ----------
    shading : str, optional, the test's mode (default: read from the test, else phong)
    scene : Scene, optional, when the reference is an image: its ``[validation]`` tolerances and edge attribution
    tolerances : Tolerances or dict, optional, over the scene's and the defaults
    store : str, the reference store; ``update`` rewrites a stale reference
    labels : dict, optional, context copied into the result
    flip : {"auto", "all", "none"}, which comparisons compute FLIP (:mod:`validation.suite.judge`)
    encoding : {"srgb", "linear"}, how an 8- or 16-bit image file's codes map to values
    edge_tolerance_px : float, optional, the test pipeline's sub-pixel precision (ties around edges)
    profile : str, optional, judge under this pipeline profile (the reference must then be a scene)
    identify : {"auto", "all", "none"}, whether a failing verdict searches the model references the test matches

    Raises
    ------
    InvalidArgument
        An unknown FLIP or identify policy, a negative edge tolerance.
    ComparisonError
        An unknown shading mode.
    """

    shading: str | None = None
    scene: object = None
    tolerances: object = None
    store: str = DEFAULT_STORE
    update: bool = False
    labels: Mapping | None = None
    flip: str = "auto"
    encoding: str = "srgb"
    edge_tolerance_px: float | None = None
    profile: str | None = None
    identify: str = "auto"

    def __post_init__(self):
        check_flip(self.flip)
        check_identify(self.identify)
        _check_shading(self.shading)
        if self.edge_tolerance_px is not None and not self.edge_tolerance_px >= 0:
            raise InvalidArgument("edge_tolerance_px",
                                  f"expected a number of pixels ≥ 0, got {self.edge_tolerance_px}")
        object.__setattr__(self, "store", check_store(self.store))


@dataclass(frozen=True)
class Execution:
    """Where and how a run's tasks execute; none of it changes a pixel.

    Attributes
    ----------
    workers : int or None, local worker processes (1: this process)
    scheduler : str or None, a Dask scheduler address instead
    threads : int or None, render threads per task (default: every core)
    show_progress : bool, a progress bar on stderr
    """

    workers: int | None = 1
    scheduler: str | None = None
    threads: int | None = None
    show_progress: bool = False


@dataclass(frozen=True)
class Extras:
    """What a run measures besides the verdicts.

    Attributes
    ----------
    crosscheck : bool, each scene's diffuse term against Mitsuba; ``crosscheck_spp`` its samples per pixel
    cost : bool, each scene's accuracy-versus-time sweep (``cost_quick``: the short one on a tiny image)
    turntable : int or None, N ≥ 2 frames with every object turned by 360°/N more each time
    """

    crosscheck: bool = False
    crosscheck_spp: int | None = None
    cost: bool = False
    cost_quick: bool = False
    turntable: int | None = None


@dataclass(frozen=True)
class ValidateRequest:
    """One validation run: scenes, engines × modes, conventions, store, policies, execution.

    Attributes
    ----------
    scenes : tuple of str, scene paths or built-in names (empty: the built-in library; ``hard`` adds the hard cases)
    engines : tuple of str or None, the engines under test (None: the defaults, or only the external programs when
        there are some)
    shadings : tuple of str, their modes
    overrides : dict, keyword arguments of :meth:`Scene.with_overrides` for every scene (None values dropped)
    profile : str, optional, a pipeline profile replacing every scene's ``[raster]`` conventions
    store : str, the reference store; ``update`` rewrites stale references
    report : str or None, the report folder
    flip, identify : the FLIP and identification policies (see :class:`JudgeRequest`)
    externals : tuple of (name, command), programs run as engines; ``external_timeout`` each run's limit (s)
    execution : Execution
    extras : Extras
    options : dict, recorded in the summary as the options the run was given

    Raises
    ------
    InvalidArgument
        An unknown engine, mode or policy, a bad external program or timeout, fewer than 2 turntable
        frames (scenes, the report folder and the scheduler are checked where they are opened, before anything
        renders).
    """

    scenes: tuple = ()
    hard: bool = False
    engines: tuple | None = None
    shadings: tuple = SHADING_MODES
    overrides: Mapping = field(default_factory=dict)
    profile: str | None = None
    store: str = DEFAULT_STORE
    update: bool = False
    report: str | None = None
    flip: str = "auto"
    identify: str = "auto"
    externals: tuple = ()
    external_timeout: float | None = None
    execution: Execution = Execution()
    extras: Extras = Extras()
    options: Mapping | None = None

    def __post_init__(self):
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731 - normalizing a frozen one
        put("scenes", tuple(str(s) for s in self.scenes or ()))
        put("shadings", tuple(dict.fromkeys(self.shadings)))
        put("store", check_store(self.store))
        put("report", None if self.report is None else str(self.report))
        put("overrides", {k: v for k, v in (self.overrides or {}).items() if v is not None})
        if isinstance(self.externals, Mapping):
            put("externals", tuple(self.externals.items()))
        if self.engines is not None:
            put("engines", tuple(dict.fromkeys(self.engines)))
        self._check()

    def _check(self) -> None:
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731 - normalizing a frozen one
        if self.external_timeout is not None:
            put("external_timeout", check_seconds("external_timeout", self.external_timeout, MAX_EXTERNAL_TIMEOUT))
        extras = self.extras
        if extras.crosscheck_spp is not None:
            extras = replace(extras, crosscheck_spp=check_count("crosscheck_spp", extras.crosscheck_spp, 1,
                                                                 CROSSCHECK_MAX_SPP, "samples per pixel"))
        if extras.turntable is not None:
            extras = replace(extras, turntable=check_count("turntable", extras.turntable, 2, MAX_TURNTABLE_FRAMES,
                                                           "frames"))
        put("extras", extras)
        parsed = []
        for n, c in self.externals:
            try:
                parsed.append(parse_external(f"{n}={c}"))
            except ValueError as exc:
                raise InvalidArgument("external", str(exc)) from None
        object.__setattr__(self, "externals", tuple(parsed))
        known = list(engine_names()) + [n for n, _ in parsed if n not in engine_names()]
        for e in self.engines or ():
            if e not in known:
                raise InvalidArgument("engines", f"unknown engine {e!r} (expected one of: {', '.join(known)})")
        check_flip(self.flip)
        check_identify(self.identify)
        for s in self.shadings:
            _check_shading(s, lambda message: InvalidArgument("shadings", message.removeprefix("shading: ")))

    @property
    def report_path(self) -> Path | None:
        return None if self.report is None else Path(self.report)
