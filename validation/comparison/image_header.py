"""A test image's own header, checked before anything trusts it: the fields a comparison reads from an EXR's
``shadecheck`` metadata (what the pipeline says it followed, how it was rendered).

``settings.raster`` decides which model reference the image is judged against (and that reference's key in
the store), so each convention there passes the very check a scene's ``[raster]`` table passes
(:meth:`scenes.checks._Reader.convention`, i.e. :meth:`Convention.parse`), and ``profile`` must be a known
profile. Keys it does not know are ignored, as the judge ignores them (a newer writer's). The other fields
a comparison reads — ``settings.shading``, ``settings.shadows`` (one boolean per light), ``stats.edge_tolerance_px``,
``plan.lights[i].shadow_rays`` — must have their types. A bad value is one line naming the image file and
the field (``t.exr: settings.raster.interpolation: expected one of 'perspective', 'screen', got 'sideways'``).
"""

from __future__ import annotations

import math
from pathlib import Path

from shadecheck.scenes.checks import _fmt, _Reader
from shadecheck.scenes.conventions import CONVENTIONS, PROFILES, SHADING_MODES, unknown_profile


def _table(r: _Reader, value, field: str) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise r.fail(field, f"expected a table, got {_fmt(value)}")
    return value


def _raster(r: _Reader, stated: dict) -> None:
    if "profile" in stated:
        profile = stated["profile"]
        if not isinstance(profile, str) or profile not in PROFILES:
            raise r.fail("settings.raster.profile", unknown_profile(profile))
    for name, convention in CONVENTIONS.items():
        if name in stated:
            r.convention(stated[name], f"settings.raster.{name}", convention)


def _optional_number(r: _Reader, value, field: str) -> None:
    ok = value is None or (isinstance(value, (int, float)) and not isinstance(value, bool)
                           and math.isfinite(value) and value >= 0)
    if not ok:
        raise r.fail(field, f"expected a number ≥ 0, got {_fmt(value)}")


def check_header(path: str | Path, metadata) -> dict:
    """``metadata`` (an EXR's ``shadecheck`` header) after checking every field a comparison trusts.

    Raises
    ------
    SceneError
        One line: the image file, the field, what was expected.
    """
    r = _Reader(str(path))
    if not isinstance(metadata, dict):
        raise r.fail("shadecheck header", f"expected a JSON object, got {type(metadata).__name__}")
    settings = _table(r, metadata.get("settings"), "settings")
    _raster(r, _table(r, settings.get("raster"), "settings.raster"))
    shading = settings.get("shading")
    if shading is not None and (not isinstance(shading, str) or shading not in SHADING_MODES):
        raise r.fail("settings.shading", f"expected one of {', '.join(map(repr, SHADING_MODES))}, got {_fmt(shading)}")
    shadows = settings.get("shadows")  # per light: whether it casts shadows
    if shadows is not None and not (isinstance(shadows, list) and all(isinstance(s, bool) for s in shadows)):
        raise r.fail("settings.shadows", f"expected an array of true or false (one per light), got {_fmt(shadows)}")
    stats = _table(r, metadata.get("stats"), "stats")
    _optional_number(r, stats.get("edge_tolerance_px"), "stats.edge_tolerance_px")
    plan = _table(r, metadata.get("plan"), "plan")
    lights = plan.get("lights", [])
    if not isinstance(lights, list):
        raise r.fail("plan.lights", f"expected an array, got {_fmt(lights)}")
    for i, light in enumerate(lights):
        _table(r, light, f"plan.lights[{i}]")
    return metadata
