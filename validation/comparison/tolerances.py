"""Two-stage tolerances (as OpenImageIO ``idiff`` and Blender's render tests use them).

A comparison passes when

- at most ``failpercent`` % of the pixels have a threshold error above ``fail``, and
- no pixel has a threshold error above ``hardfail``, and
- (if set) the mean FLIP error is at most ``flip``, and
- (``nonnegative``, on by default) no test value of any term is negative: every term of the
  Phong model is a sum of products of non-negative factors, so a negative value is a bug
  (a missing max(0, ·)) whatever the shading mode and however loose the other tolerances.

The threshold error is defined in :mod:`validation.comparison.metrics` (absolute in linear units,
relative above 1). Values come, later ones winning, from

1. the built-in defaults for the shading mode (:data:`DEFAULTS`),
2. the scene file's ``[validation]`` table (``fail = …`` applies to every mode),
3. its per-mode table (``[validation.gouraud] fail = …``),
4. explicit overrides (a pytest marker, keyword arguments).

Bad values raise :class:`scenes.errors.SceneError` naming the field, e.g.
``validation.gouraud.failpercent``.

The **approximation budget** (``[approximation_budget]``, per mode ``[approximation_budget.gouraud]``,
the same fields) is the opt-in gate on the other question — how far the mode is from the truth;
without it that distance is information, measured at :data:`INFORMATION`'s ``fail``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Mapping

from shadecheck.scenes.errors import SceneError

FIELDS = ("fail", "failpercent", "hardfail", "flip", "nonnegative")
from shadecheck.scenes.conventions import SHADING_MODES as MODES


@dataclass(frozen=True)
class Tolerances:
    """The thresholds one comparison is judged by.

    Attributes
    ----------
    fail : float, per-pixel threshold error above which a pixel counts as failing
    failpercent : float, share of pixels (0–100 %) allowed above ``fail``
    hardfail : float, no pixel may exceed it (``inf`` disables the check)
    flip : float or None, largest allowed mean FLIP error (None: not checked)
    nonnegative : bool, fail when a test value is negative
    origin : dict, for each field where its value came from (``default phong``, ``scene [validation.gouraud]``, …)
    """

    fail: float
    failpercent: float
    hardfail: float
    flip: float | None = None
    nonnegative: bool = True
    origin: Mapping[str, str] = field(default_factory=dict, compare=False)

    def to_dict(self) -> dict:
        return {
            "fail": self.fail, "failpercent": self.failpercent,
            "hardfail": None if math.isinf(self.hardfail) else self.hardfail,
            "flip": self.flip, "nonnegative": self.nonnegative, "origin": dict(self.origin),
        }

    def describe(self) -> str:
        """One line, e.g. ``fail 0.01, failpercent 0.2 %, hardfail 1``."""
        parts = [f"fail {self.fail:g}", f"failpercent {self.failpercent:g} %", f"hardfail {self.hardfail:g}"]
        if self.flip is not None:
            parts.append(f"flip {self.flip:g}")
        if not self.nonnegative:
            parts.append("negative values allowed")
        return ", ".join(parts)


# The documented default, one for every mode: a correct rasterizer samples the same pixel
# centres with the same equation as its model-matched reference, so only float rounding remains
# (measured on the built-in and hard-case library, numpy rasterizer ≤ 1e-5, GL ≤ 1e-3; exact edge
# ties are not judged at all). fail 0.005 keeps a fivefold margin for GL drivers; failpercent
# 0.2 % allows the odd tie the reference cannot see (a centre just outside a silhouette);
# hardfail 1: no pixel may be off by display white (100 % where the reference is HDR).
TIGHT = Tolerances(fail=0.005, failpercent=0.2, hardfail=1.0)
DEFAULTS: dict[str, Tolerances] = {mode: TIGHT for mode in MODES}
# How the approximation's distance from the truth is counted when no budget gates it, and what
# a budget that sets only some fields starts from.
INFORMATION = Tolerances(fail=0.01, failpercent=100.0, hardfail=math.inf, nonnegative=False)
BUDGET_DEFAULTS = Tolerances(fail=0.01, failpercent=1.0, hardfail=math.inf, nonnegative=False)


def defaults(shading: str | None) -> Tolerances:
    """The built-in tolerances of a shading mode (``None``, e.g. for the ray tracer: phong's)."""
    mode = shading if shading in DEFAULTS else "phong"
    base = DEFAULTS[mode]
    return replace(base, origin={k: f"default {mode}" for k in FIELDS})


def _number(value, source: str, where: str, *, low: float, high: float, allow_inf: bool = False) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and not math.isnan(value)
    if ok and math.isinf(value):
        ok = allow_inf and value > 0
    if ok:
        ok = low <= value <= high
    if not ok:
        bound = f"a number in [{low:g}, {high:g}]" + (" or inf" if allow_inf else "")
        raise SceneError(source, where, f"expected {bound}, got {value!r}")
    return float(value)


def parse_values(table: Mapping, source: str, prefix: str) -> dict[str, float]:
    """Validate one flat table of tolerance values (the keys of :data:`FIELDS`).

    Parameters
    ----------
    table : mapping
        Keys among :data:`FIELDS` (mode sub-tables must be removed first).
    source : str
        File name for error messages.
    prefix : str
        Field path of the table, e.g. ``validation.gouraud``.
    """
    out = {}
    for key, value in table.items():
        where = f"{prefix}.{key}" if prefix else key
        if key not in FIELDS:
            raise SceneError(source, where, f"unknown tolerance (expected one of: {', '.join(FIELDS)})")
        if key == "fail":
            out[key] = _number(value, source, where, low=0.0, high=1e6)
        elif key == "failpercent":
            out[key] = _number(value, source, where, low=0.0, high=100.0)
        elif key == "hardfail":
            out[key] = _number(value, source, where, low=0.0, high=1e6, allow_inf=True)
        elif key == "nonnegative":
            if not isinstance(value, bool):
                raise SceneError(source, where, f"expected true or false, got {value!r}")
            out[key] = value
        else:
            out[key] = _number(value, source, where, low=0.0, high=1.0)
    return out


def _scene_source(scene) -> str:
    return str(scene.path) if getattr(scene, "path", None) else getattr(scene, "name", "<scene>")


def scene_tables(scene) -> tuple[dict[str, float], dict[str, dict[str, float]]]:
    """The scene's validated ``[validation]`` values and its per-mode tables.

    Raises
    ------
    SceneError
        Unknown key, unknown mode, a value out of range, or ``hardfail`` below ``fail``.
    """
    source = _scene_source(scene)
    top, per_mode = _mode_tables(getattr(scene, "validation", {}), source, "validation")
    for mode in MODES:  # the merged values of every mode must be consistent
        mode_table = per_mode.get(mode, {})
        merged = {**_as_dict(defaults(mode)), **top, **mode_table}
        if merged["hardfail"] < merged["fail"]:
            # The defaults are consistent, so the scene set one of the two: name the most specific.
            for table, values in ((f"validation.{mode}", mode_table), ("validation", top)):
                key = next((k for k in ("hardfail", "fail") if k in values), None)
                if key:
                    break
            raise SceneError(source, f"{table}.{key}",
                             f"expected hardfail ≥ fail for {mode} shading, got fail {merged['fail']:g}, "
                             f"hardfail {merged['hardfail']:g}")
    return top, per_mode


def _mode_tables(raw, source: str, table: str) -> tuple[dict, dict[str, dict]]:
    """A ``[TABLE]`` with optional ``[TABLE.MODE]`` sub-tables, each checked: (top values, mode → values)."""
    per_mode: dict[str, dict] = {}
    flat: dict = {}
    for key, value in dict(raw or {}).items():
        if isinstance(value, dict):
            if key not in MODES:
                raise SceneError(source, f"{table}.{key}",
                                 f"unknown shading mode table (expected one of: {', '.join(MODES)})")
            per_mode[key] = parse_values(value, source, f"{table}.{key}")
        else:
            flat[key] = value
    return parse_values(flat, source, table), per_mode


def _as_dict(t: Tolerances) -> dict:
    return {"fail": t.fail, "failpercent": t.failpercent, "hardfail": t.hardfail, "flip": t.flip,
            "nonnegative": t.nonnegative}


def tolerances_for(scene=None, shading: str | None = None, overrides: Mapping | None = None,
                   override_origin: str = "argument") -> Tolerances:
    """The tolerances of one comparison: defaults ← scene ``[validation]`` ← ``[validation.MODE]`` ← overrides.

    Parameters
    ----------
    scene : Scene, optional
    shading : str, optional
        ``flat``, ``gouraud`` or ``phong``; None uses phong's defaults and no mode table.
    overrides : mapping, optional
        Explicit values (checked like the scene's), e.g. from a pytest marker.
    override_origin : str
        What ``origin`` says for the overridden fields.
    """
    base = defaults(shading)
    values = _as_dict(base)
    origin = dict(base.origin)
    if scene is not None:
        top, per_mode = scene_tables(scene)
        for k, v in top.items():
            values[k], origin[k] = v, "scene [validation]"
        for k, v in per_mode.get(shading, {}).items():
            values[k], origin[k] = v, f"scene [validation.{shading}]"
    if overrides:
        given = {k: v for k, v in overrides.items() if v is not None}
        for k, v in parse_values(given, override_origin, "").items():
            values[k], origin[k] = v, override_origin
    if values["hardfail"] < values["fail"]:
        raise SceneError(override_origin if overrides else _scene_source(scene), "hardfail",
                         f"expected hardfail ≥ fail, got fail {values['fail']:g}, hardfail {values['hardfail']:g}")
    return Tolerances(values["fail"], values["failpercent"], values["hardfail"], values["flip"],
                      values["nonnegative"], origin)


def budget_for(scene, shading: str | None) -> Tolerances | None:
    """The scene's approximation budget for ``shading``: ``[approximation_budget]`` ←
    ``[approximation_budget.MODE]`` over :data:`BUDGET_DEFAULTS`, or None when the scene sets none.

    Raises
    ------
    SceneError
        Unknown key or mode, a value out of range, or ``hardfail`` below ``fail``.
    """
    source = _scene_source(scene)
    top, per_mode = _mode_tables(getattr(scene, "approximation_budget", {}), source, "approximation_budget")
    mode_values = per_mode.get(shading, {})
    if not top and not mode_values:
        return None
    values = {**_as_dict(BUDGET_DEFAULTS), **top, **mode_values}
    origin = {k: (f"scene [approximation_budget.{shading}]" if k in mode_values else "scene [approximation_budget]")
              for k in FIELDS if k in top or k in mode_values}
    if values["hardfail"] < values["fail"]:
        raise SceneError(source, "approximation_budget.hardfail",
                         f"expected hardfail ≥ fail, got fail {values['fail']:g}, hardfail {values['hardfail']:g}")
    return Tolerances(values["fail"], values["failpercent"], values["hardfail"], values["flip"],
                      values["nonnegative"], origin)


def check_tables(scene) -> None:
    """Validate a scene's ``[validation]`` and ``[approximation_budget]`` tables up front (before any
    render): :class:`SceneError` naming the field, as :func:`scene_tables` and :func:`budget_for` give."""
    scene_tables(scene)
    for mode in MODES:
        budget_for(scene, mode)
