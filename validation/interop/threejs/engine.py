"""The ``threejs`` engine: the scene exported (``shadecheck export``) and rendered by three.js r171's own
materials in headless Chromium (WebGL2; SwiftShader where there is no GPU).

Phong mode is ``MeshPhongMaterial``, flat mode the same with ``flatShading = true``, Gouraud mode
``MeshGouraudMaterial`` (examples/jsm); under ``[raster] profile = "threejs-lambert"`` flat and
phong modes are ``MeshLambertMaterial`` (and there is no Gouraud mode). The page reads only the
export and sets the parameters of its ``pipelines.threejs`` section (:mod:`.mapping`), so the engine
exercises exactly what a user following that section does. The result states the conventions
three.js computes (``settings["raster"]``: the profile's, with ``profile`` and the WebGL context's
``subpixel_bits``) and the sub-pixel precision it measured (``stats["edge_tolerance_px"]``), so it
is judged against the model reference of that profile. Only the beauty exists (no term layers).

What three.js cannot express (area lights, attenuations of more than one term, attenuation by the
viewer distance, ``exponential`` depth cueing) makes the engine unavailable for the scene, with the
reason. ``SHADECHECK_THREEJS_MISTAKE`` (or the ``mistake`` keyword) plants one set-up mistake in the
page — ``intensity-pi``, ``decay``, ``flat-shading-off``, ``shininess`` — for the tests that prove
they are caught (and ``output-srgb``, the canvas's colour space, which must change nothing).
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from shadecheck.scenes.conventions import PROFILES
from shadecheck.scenes.geometry import build_geometry
from shadecheck.scenes.model import Scene
from shadecheck.shading.engine import EngineUnavailable
from shadecheck.shading.image_io import RenderImage
from shadecheck.shading.plan import make_plan
from shadecheck.shading.result import RenderResult
from shadecheck.shading.settings import render_settings
from shadecheck.validation.engines import InvalidArgument
from shadecheck.validation.interop.threejs import browser
from shadecheck.validation.interop.threejs.mapping import THREE_VERSION, modes, threejs_pipeline

MISTAKES = ("intensity-pi", "decay", "flat-shading-off", "shininess",
            "output-srgb")  # the last changes nothing: outputColorSpace applies to the canvas only
MISTAKE_VARIABLE = "SHADECHECK_THREEJS_MISTAKE"
TIMEOUT_VARIABLE = "SHADECHECK_THREEJS_TIMEOUT"
MAX_TIMEOUT = 3600.0  # seconds one three.js render may take (SwiftShader renders the library in seconds)
# three.js unrolls its light loops (#pragma unroll_loop_start): one copy of the lighting code per light.
# Measured on SwiftShader: 64 lights compile and draw in 2.4 s, 256 in 15 s, 1,000 not within 120 s.
MAX_LIGHTS = 256


def stated_conventions(profile: str, subpixel_bits: int | None) -> dict:
    """Every convention as three.js computes it under ``profile``, with the profile's name and the
    context's sub-pixel bits (keys the scene model does not know yet are ignored by the judge)."""
    out = {**PROFILES[profile].values(), "profile": profile}
    if subpixel_bits is not None:
        out["subpixel_bits"] = int(subpixel_bits)
        # SwiftShader interpolates with the snapped triangle's weights (measured at 320 × 240 on spheres,
        # torus and lowpoly: the interior error against the snapped-weights reference is 40–2,000× smaller
        # than against the exact-weights one, e.g. lowpoly gouraud 2.6e-7 against 5.8e-4), as GPUs do.
        out["subpixel_weights"] = "snapped"
    return out


def refusal(scene: Scene, shading: str) -> str | None:
    """Why three.js cannot render ``scene`` in ``shading`` (None: it can)."""
    entry = modes(scene).get(shading)
    if entry is None:
        return f"no {shading!r} shading mode (three.js has flat, gouraud, phong)"
    if "unsupported" in entry:
        return entry["unsupported"]
    # The lights, depth cue … (camera planes do not matter for what three.js can express).
    reasons = threejs_pipeline(scene, 0.1, 1.0)["unsupported"]
    if len(scene.lights) > MAX_LIGHTS:
        reasons.append(f"{len(scene.lights)} lights: three.js compiles one copy of its lighting code per light, and "
                       f"above {MAX_LIGHTS} its shaders take minutes to compile (SwiftShader: 256 lights 15 s)")
    return "; ".join(reasons) if reasons else None


def _mistake(value: str | None) -> str | None:
    given = value is not None
    value = value if given else os.environ.get(MISTAKE_VARIABLE) or None
    if value is not None and value not in MISTAKES:
        raise InvalidArgument("mistake" if given else MISTAKE_VARIABLE,
                              f"expected one of {', '.join(MISTAKES)}, got {value!r}")
    return value


def timeout_setting(timeout: float | None = None) -> float:
    """Seconds a render may take: ``timeout``, else ``SHADECHECK_THREEJS_TIMEOUT``, else the default (120).

    Raises
    ------
    InvalidArgument
        Not a finite number of seconds > 0 and ≤ :data:`MAX_TIMEOUT` (``0`` would switch Playwright's page-start
        timeout off, ``inf`` and ``nan`` overflow or never compare), naming the argument or the variable.
    """
    from shadecheck.validation.engines import check_seconds

    if timeout is not None:
        return check_seconds("timeout", timeout, MAX_TIMEOUT)
    text = os.environ.get(TIMEOUT_VARIABLE)
    if text is None or not text.strip():
        return browser.DEFAULT_TIMEOUT
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not math.isfinite(value) or not 0 < value <= MAX_TIMEOUT:
        raise InvalidArgument(TIMEOUT_VARIABLE, f"expected seconds > 0 and ≤ {MAX_TIMEOUT:g}, got {text!r}")
    return value


def threejs(scene: Scene, *, shading=None, local_only=False, threads=None, progress=None,
            mistake: str | None = None, timeout: float | None = None) -> RenderResult:
    """Render ``scene`` with three.js (see the module docstring).

    Raises
    ------
    EngineUnavailable
        Playwright, Chromium or the pinned three.js is missing here, or three.js cannot express the scene.
    RenderFailed
        The page failed or passed its timeout (``timeout`` seconds, default ``SHADECHECK_THREEJS_TIMEOUT``
        or 120).
    """
    from shadecheck.validation.interop.export import export

    mode = shading or "phong"
    t0 = time.perf_counter()
    planted = _mistake(mistake)  # the settings first: a bad one is refused on any machine
    limit = timeout_setting(timeout)
    reason = browser.missing()
    if reason is not None:
        raise EngineUnavailable(f"the threejs engine needs Playwright, Chromium and three.js {THREE_VERSION}: {reason}")
    reason = refusal(scene, mode)
    if reason is not None:
        raise EngineUnavailable(f"the threejs engine cannot render {scene.name} in {mode}: {reason}")
    profile = modes(scene)[mode]["profile"]
    geometry = build_geometry(scene)
    with tempfile.TemporaryDirectory(prefix="shadecheck-threejs-") as tmp:
        folder = Path(tmp) / "export"
        export(scene, folder)
        t_export = time.perf_counter()
        try:
            answer = browser.render(folder, mode, mistake=planted, timeout=limit)
        except browser.BrowserUnavailable as exc:
            raise EngineUnavailable(f"the threejs engine cannot start Chromium: {exc}") from None
    t_end = time.perf_counter()
    width, height = scene.camera.width, scene.camera.height
    rgba = np.frombuffer(answer.pop("pixels"), np.float32).reshape(height, width, 4)
    beauty = np.ascontiguousarray(rgba[..., :3])
    alpha = np.ascontiguousarray(rgba[..., 3])
    zero = np.zeros_like(beauty)
    image = RenderImage(beauty=beauty, ambient=zero, diffuse=zero.copy(), specular=zero.copy(), alpha=alpha)
    bits = answer.get("subpixel_bits")
    conventions = stated_conventions(profile, bits)
    known = set(scene.raster.to_dict())
    plan = make_plan(scene.with_overrides(raster={k: v for k, v in conventions.items() if k in known}), geometry,
                     "threejs", shadows_supported=False, highlight="blinn-phong")
    if progress is not None:
        progress(width * height)
    entry = modes(scene)[mode]
    stats = {
        "triangles": geometry.triangle_count, "primary_rays": 0, "shadow_rays": 0,
        "material": entry["material"], "flat_shading": entry["flatShading"], "three": answer.get("three"),
        "renderer": answer.get("renderer"), "webgl_version": answer.get("version"), "subpixel_bits": bits,
        "edge_tolerance_px": max(1e-3, 2.0 ** -bits) if bits else None, "float_color": answer.get("float_color"),
        "reverse_depth": answer.get("reverse_depth"), "covered_pixels": int(np.count_nonzero(alpha)),
        "shading": mode, "mistake": planted,
        "seconds": {"export": t_export - t0, **answer.get("seconds", {}), "total": t_end - t0},
    }
    if stats["edge_tolerance_px"] is None:
        del stats["edge_tolerance_px"]
    notes = list(geometry.notes) + [
        f"threejs: three.js r{answer.get('three')} {entry['material']}"
        + (" with flatShading" if entry["flatShading"] else "") + f", judged by profile {profile}",
        "threejs: only the beauty is rendered (no term layers)"]
    notes += [f"threejs: console: {line}" for line in answer.get("console", [])[:5]]
    if planted:
        notes.append(f"threejs: planted set-up mistake {planted!r} ({MISTAKE_VARIABLE})")
    settings = {**render_settings(scene, local_only=True), "shading": mode, "raster": conventions}
    return RenderResult(scene=scene.name, scene_hash=scene.source_hash, engine="threejs", image=image,
                        plan=plan.to_dict(), stats=stats, settings=settings, seconds=t_end - t0, notes=notes,
                        has_layers=False)


def probe() -> tuple[bool, str]:
    """For ``shadecheck doctor``: render a one-triangle export and report the WebGL context."""
    reason = browser.missing()
    node = browser.node_version()
    if reason is not None:
        return False, reason
    from shadecheck.scenes.loader import loads_scene

    scene = loads_scene(PROBE_SCENE, source="threejs-probe.toml")
    try:
        result = threejs(scene, shading="phong", timeout=60)
    except Exception as exc:  # a probe reports, it never crashes the doctor
        return False, f"{type(exc).__name__}: {exc}"
    s = result.stats
    return True, (f"three.js r{s['three']} in {browser.chromium_path()}: {s['renderer']}, {s['subpixel_bits']} "
                  f"sub-pixel bits; node {node or 'not installed (needed only by npm ci)'}")


PROBE_SCENE = """
[camera]
position = [0, 0, 3]
look_at = [0, 0, 0]
fov = 40
width = 8
height = 6
[materials.m]
kd = 0.5
[[objects]]
shape = "plane"
size = [1, 1]
rotate = [90, 0, 0]
material = "m"
[[lights]]
type = "directional"
direction = [0, 0, -1]
intensity = 1
"""
