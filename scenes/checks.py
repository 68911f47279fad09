"""The checks every scene value passes, from a scene file or a command-line override: one validation path.

:class:`_Reader` reads typed values out of a TOML table and raises :class:`SceneError` naming the file,
the field and what was expected; :func:`check_overrides` holds an override to the limits of the
scene-file field it replaces, and :func:`check_resolution` keeps an image within memory. The loader
(:mod:`scenes.loader`) and :meth:`scenes.model.Scene.with_overrides` both call them; this module
imports neither, so neither depends on the other through it.
"""

from __future__ import annotations

import math
import numbers
import os
from typing import Any

from shadecheck.scenes.conventions import AREA_ESTIMATORS
from shadecheck.scenes.errors import SceneError

# Bytes the renderers keep per pixel (13 float32 channels, coverage, hit records and the
# per-chunk ray buffers amortised): the basis of the "would exceed memory" check.
BYTES_PER_PIXEL = 256
MAX_SUBDIVISIONS = 8
MAX_SAMPLES = 1 << 16
FLOAT32_MAX = 3.4028234663852886e38  # numpy.finfo(numpy.float32).max


def _fmt(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


class _Reader:
    """Reads typed values out of a TOML table, raising SceneError with the field path."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, field: str, message: str) -> SceneError:
        return SceneError(self.source, field, message)

    def table(self, value: Any, field: str, allowed: set[str]) -> dict:
        if not isinstance(value, dict):
            raise self.fail(field, f"expected a table, got {_fmt(value)}")
        for key in value:
            if key not in allowed:
                where = f"{field}.{key}" if field else key
                raise self.fail(where, f"unknown field (expected one of: {', '.join(sorted(allowed))})")
        return value

    @staticmethod
    def _is_number(value: Any) -> bool:
        # Finite in float32 too: every renderer computes in float32, where 1e39 is already inf.
        return (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
                and abs(value) <= FLOAT32_MAX)

    @staticmethod
    def _out_of_range(value: Any) -> str:
        """A note for values that are finite numbers but too large for float32 ('' otherwise)."""
        values = value if isinstance(value, list) else [value]
        if any(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and abs(v) > FLOAT32_MAX
               for v in values):
            return f" (within ±{FLOAT32_MAX:.3g}, the float32 range)"
        return ""

    def number(self, value: Any, field: str, *, minimum: float | None = None,
               positive: bool = False, maximum: float | None = None) -> float:
        ok = self._is_number(value)
        if ok and minimum is not None and value < minimum:
            ok = False
        if ok and positive and value <= 0:
            ok = False
        if ok and maximum is not None and value > maximum:
            ok = False
        if not ok:
            note = self._out_of_range(value) if maximum is None else ""
            raise self.fail(field, f"expected {self._describe(1, minimum, positive, maximum)}{note}, got {_fmt(value)}")
        return float(value)

    @staticmethod
    def _describe(count: int, minimum, positive, maximum) -> str:
        # TOML allows nan and inf; the message shows them in the "got" part.
        noun = "a number" if count == 1 else f"{count} numbers"
        if positive:
            noun += " > 0"
        elif minimum is not None:
            noun += f" ≥ {minimum:g}"
        if maximum is not None:
            noun += f" ≤ {maximum:g}"
        return noun

    def vector(self, value: Any, field: str, count: int, *, minimum: float | None = None,
               positive: bool = False, scalar_ok: bool = False, nonzero: bool = False) -> tuple[float, ...]:
        if scalar_ok and self._is_number(value):
            value = [value] * count
        ok = isinstance(value, list) and len(value) == count and all(self._is_number(v) for v in value)
        if ok and minimum is not None:
            ok = all(v >= minimum for v in value)
        if ok and positive:
            ok = all(v > 0 for v in value)
        if not ok:
            what = self._describe(count, minimum, positive, None) + self._out_of_range(value)
            raise self.fail(field, f"expected {what}, got {_fmt(value)}")
        if nonzero and all(v == 0 for v in value):
            raise self.fail(field, f"expected a non-zero vector, got {_fmt(value)}")
        return tuple(float(v) for v in value)

    def integer(self, value: Any, field: str, *, minimum: int, maximum: int | None = None) -> int:
        ok = isinstance(value, int) and not isinstance(value, bool) and value >= minimum
        if ok and maximum is not None:
            ok = value <= maximum
        if not ok:
            bound = f" ≤ {maximum}" if maximum is not None else ""
            raise self.fail(field, f"expected an integer ≥ {minimum}{bound}, got {_fmt(value)}")
        return value

    def boolean(self, value: Any, field: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(field, f"expected true or false, got {_fmt(value)}")
        return value

    def choice(self, value: Any, field: str, options: tuple[str, ...]) -> str:
        # The type first: a list or a table is never a name, and it must not reach a lookup (unhashable).
        if not isinstance(value, str) or value not in options:
            raise self.fail(field, f"expected one of {', '.join(repr(o) for o in options)}, got {_fmt(value)}")
        return value

    def convention(self, value: Any, field: str, convention) -> Any:
        """A ``[raster]`` value checked by its :class:`Convention` (an unset integer stays None)."""
        if convention.kind == "choice":
            return self.choice(value, field, convention.choices)
        if value is None:
            return None
        try:
            return convention.parse(value)
        except ValueError:
            raise self.fail(field, f"expected {convention.expected}, got {_fmt(value)}") from None

    def string(self, value: Any, field: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(field, f"expected a non-empty string, got {_fmt(value)}")
        return value

    def attenuation(self, value: Any, field: str) -> tuple[float, float, float]:
        named = {"none": (1.0, 0.0, 0.0), "linear": (0.0, 1.0, 0.0), "quadratic": (0.0, 0.0, 1.0)}
        if isinstance(value, str):
            if value not in named:
                raise self.fail(field, f"expected 'none', 'linear', 'quadratic' or [c0, c1, c2], got {_fmt(value)}")
            return named[value]
        coeffs = self.vector(value, field, 3, minimum=0.0)
        if all(c == 0 for c in coeffs):
            raise self.fail(field, "expected [c0, c1, c2] with at least one coefficient > 0, got [0, 0, 0]")
        return coeffs




def memory_bytes() -> int:
    """Physical memory of this machine in bytes."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return 16 << 30


def check_resolution(source: str, field: str, width: int, height: int, *, exact_field: bool = False) -> None:
    """Reject a resolution whose image buffers alone would not fit in this machine's memory (the error
    names ``FIELD.width``, or ``field`` itself with ``exact_field``)."""
    need = width * height * BYTES_PER_PIXEL
    have = memory_bytes()
    if need > have // 2:
        raise SceneError(
            source, field if exact_field else f"{field}.width",
            f"expected a resolution whose buffers fit in memory: {width}×{height} needs about "
            f"{need / 2**30:.1f} GiB, this machine has {have / 2**30:.1f} GiB",
        )


# The limits a scene file's values obey, which command-line overrides obey too (one validation path):
# override → (the scene-file field it replaces, minimum, maximum).
OVERRIDE_LIMITS = {
    "width": ("camera.width", 1, None),
    "height": ("camera.height", 1, None),
    "spp": ("render.spp", 1, 4096),
    "seed": ("render.seed", 0, 2**32 - 1),
    "area_samples": ("lights[].samples", 1, MAX_SAMPLES),
}


def check_overrides(source: str = "command line", **values) -> None:
    """Check override values against the limits of the scene-file fields they replace (``None``: not
    given); an override is named by its option (``--area-samples``).

    Raises
    ------
    SceneError
        ``command line: --spp: expected an integer ≥ 1 ≤ 4096, got 100000``.
    """
    r = _Reader(source)
    for name, (_, minimum, maximum) in OVERRIDE_LIMITS.items():
        value = values.get(name)
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):
            values[name] = int(value)  # numpy integers from callers of the API are integers too
        if values.get(name) is not None:
            r.integer(values[name], "--" + name.replace("_", "-"), minimum=minimum, maximum=maximum)
    if values.get("area_estimator") is not None:
        r.choice(values["area_estimator"], "--area-estimator", AREA_ESTIMATORS)
    if values.get("width") is not None or values.get("height") is not None:
        # only the result counts: the file's width with the given height
        width, height = values.get("_resolution", (values.get("width") or 1, values.get("height") or 1))
        check_resolution(source, "--width/--height", width, height, exact_field=True)

