"""The ``babylon`` engine: the scene exported (``shadecheck export``) and rendered by Babylon.js 9.35.0's
StandardMaterial in headless Chromium (WebGL2; SwiftShader where there is no GPU).

Phong mode is StandardMaterial on the export's smooth normals, flat mode the same after
``mesh.convertToFlatShadedMesh()``; Gouraud is unavailable with the reason (Babylon lights per
fragment only). The page reads only the export and sets the parameters of its ``pipelines.babylon``
section (:mod:`.mapping`), so the engine exercises exactly what a user following that section does.
The result states the conventions Babylon computes (``settings["raster"]``: the ``babylon-standard``
profile's, with ``profile``, the WebGL context's ``subpixel_bits`` and the driver's
``subpixel_weights``), so it is judged against that profile's model reference. Only the beauty exists.

What Babylon cannot express (area lights, distance falloff other than its range, attenuation by the
viewer distance, depth cueing) makes the engine unavailable for the scene, with the reason.
``SHADECHECK_BABYLON_MISTAKE`` (or the ``mistake`` keyword) plants one of Babylon's defaults a
user forgets — ``left-handed`` (``useRightHandedSystem`` left false: the image is mirrored) and
``clockwise`` (``sideOrientation`` left clockwise: the front faces are lit from behind) — and
``one-sided`` (``twoSidedLighting`` left false: back faces lit with the normal facing away, what
``lit_sides = "front"`` describes) for the tests that prove they are caught.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from shadecheck.raster.gl_context import subpixel_weights
from shadecheck.scenes.conventions import PROFILES
from shadecheck.scenes.geometry import build_geometry
from shadecheck.scenes.model import Scene
from shadecheck.shading.engine import EngineUnavailable
from shadecheck.shading.image_io import RenderImage
from shadecheck.shading.plan import make_plan
from shadecheck.shading.result import RenderResult
from shadecheck.shading.settings import render_settings
from shadecheck.validation.interop.babylon import browser
from shadecheck.validation.interop.babylon.mapping import BABYLON_VERSION, PROFILE, babylon_pipeline, modes

MISTAKES = ("left-handed", "clockwise", "one-sided")
MISTAKE_VARIABLE = "SHADECHECK_BABYLON_MISTAKE"
TIMEOUT_VARIABLE = "SHADECHECK_BABYLON_TIMEOUT"
# StandardMaterial unrolls its light loop (#include<lightFragment>[0..maxSimultaneousLights]): one copy of
# the lighting code per light. Measured on SwiftShader (plain uniforms above 12 lights, see the mapping):
# 40 lights (disco) compile and draw in 3 s, 200 in 14 s; 1,000 exceed the uniform vectors a shader may have.
MAX_LIGHTS = 200


def stated_conventions(subpixel_bits: int | None, renderer: str) -> dict:
    """Every convention as Babylon computes it, with the profile's name and the context's sub-pixel grid."""
    out = {**PROFILES[PROFILE].values(), "profile": PROFILE}
    if subpixel_bits is not None:
        out["subpixel_bits"] = int(subpixel_bits)
        out["subpixel_weights"] = subpixel_weights(renderer)  # SwiftShader: snapped (as the threejs engine's)
    return out


def refusal(scene: Scene, shading: str) -> str | None:
    """Why Babylon cannot render ``scene`` in ``shading`` (None: it can)."""
    entry = modes(scene).get(shading)
    if entry is None:
        return f"no {shading!r} shading mode (Babylon.js has flat and phong)"
    if "unsupported" in entry:
        return entry["unsupported"]
    reasons = babylon_pipeline(scene, 0.1, 1.0)["unsupported"]
    if len(scene.lights) > MAX_LIGHTS:
        reasons.append(f"{len(scene.lights)} lights: StandardMaterial compiles one copy of its lighting code per "
                       f"light, and above {MAX_LIGHTS} its shaders take minutes to compile")
    return "; ".join(reasons) if reasons else None


def _mistake(value: str | None) -> str | None:
    value = value if value is not None else os.environ.get(MISTAKE_VARIABLE) or None
    if value is not None and value not in MISTAKES:
        raise ValueError(f"{MISTAKE_VARIABLE}: expected one of {', '.join(MISTAKES)}, got {value!r}")
    return value


def babylon(scene: Scene, *, shading=None, local_only=False, threads=None, progress=None,
            mistake: str | None = None, timeout: float | None = None) -> RenderResult:
    """Render ``scene`` with Babylon.js (see the module docstring).

    Raises
    ------
    EngineUnavailable
        Playwright, Chromium or the pinned Babylon.js is missing here, or Babylon cannot express the scene.
    RenderFailed
        The page failed or passed its timeout (``timeout`` seconds, default ``SHADECHECK_BABYLON_TIMEOUT``
        or 120).
    """
    from shadecheck.validation.interop.export import export

    mode = shading or "phong"
    t0 = time.perf_counter()
    reason = browser.missing()
    if reason is not None:
        raise EngineUnavailable(f"the babylon engine needs Playwright, Chromium and Babylon.js {BABYLON_VERSION}: "
                                f"{reason}")
    reason = refusal(scene, mode)
    if reason is not None:
        raise EngineUnavailable(f"the babylon engine cannot render {scene.name} in {mode}: {reason}")
    planted = _mistake(mistake)
    limit = float(timeout or os.environ.get(TIMEOUT_VARIABLE) or browser.DEFAULT_TIMEOUT)
    geometry = build_geometry(scene)
    with tempfile.TemporaryDirectory(prefix="shadecheck-babylon-") as tmp:
        folder = Path(tmp) / "export"
        export(scene, folder)
        t_export = time.perf_counter()
        try:
            answer = browser.render(folder, mode, mistake=planted, timeout=limit)
        except browser.BrowserUnavailable as exc:
            raise EngineUnavailable(f"the babylon engine cannot start Chromium: {exc}") from None
    t_end = time.perf_counter()
    width, height = scene.camera.width, scene.camera.height
    rgba = np.frombuffer(answer.pop("pixels"), np.float32).reshape(height, width, 4)
    beauty = np.ascontiguousarray(rgba[..., :3])
    alpha = np.ascontiguousarray(rgba[..., 3])
    zero = np.zeros_like(beauty)
    image = RenderImage(beauty=beauty, ambient=zero, diffuse=zero.copy(), specular=zero.copy(), alpha=alpha)
    bits = answer.get("subpixel_bits")
    conventions = stated_conventions(bits, answer.get("renderer", ""))
    known = set(scene.raster.to_dict())
    plan = make_plan(scene.with_overrides(raster={k: v for k, v in conventions.items() if k in known}), geometry,
                     "babylon", shadows_supported=False, highlight="blinn-phong")
    if progress is not None:
        progress(width * height)
    flat = modes(scene)[mode]["flatShaded"]
    stats = {
        "triangles": geometry.triangle_count, "primary_rays": 0, "shadow_rays": 0, "material": "StandardMaterial",
        "flat_shaded": flat, "babylon": answer.get("babylon"), "renderer": answer.get("renderer"),
        "webgl_version": answer.get("webgl_version"), "subpixel_bits": bits,
        "edge_tolerance_px": max(1e-3, 2.0 ** -bits) if bits else None, "float_target": answer.get("float_target"),
        "covered_pixels": int(np.count_nonzero(alpha)), "shading": mode, "mistake": planted,
        "seconds": {"export": t_export - t0, **answer.get("seconds", {}), "total": t_end - t0},
    }
    if stats["edge_tolerance_px"] is None:
        del stats["edge_tolerance_px"]
    notes = list(geometry.notes) + [
        f"babylon: Babylon.js {answer.get('babylon')} StandardMaterial" + (" after convertToFlatShadedMesh" if flat
                                                                           else "") + f", judged by profile {PROFILE}",
        "babylon: only the beauty is rendered (no term layers)"]
    notes += [f"babylon: console: {line}" for line in answer.get("console", [])[:5]]
    if planted:
        notes.append(f"babylon: planted set-up mistake {planted!r} ({MISTAKE_VARIABLE})")
    settings = {**render_settings(scene, local_only=True), "shading": mode, "raster": conventions}
    return RenderResult(scene=scene.name, scene_hash=scene.source_hash, engine="babylon", image=image,
                        plan=plan.to_dict(), stats=stats, settings=settings, seconds=t_end - t0, notes=notes,
                        has_layers=False)


def probe() -> tuple[bool, str]:
    """For ``shadecheck doctor``: render a one-quad export and report the WebGL context."""
    reason = browser.missing()
    if reason is not None:
        return False, reason
    from shadecheck.scenes.loader import loads_scene
    from shadecheck.validation.interop.threejs.engine import PROBE_SCENE

    scene = loads_scene(PROBE_SCENE, source="babylon-probe.toml")
    try:
        result = babylon(scene, shading="phong", timeout=60)
    except Exception as exc:  # a probe reports, it never crashes the doctor
        return False, f"{type(exc).__name__}: {exc}"
    s = result.stats
    return True, (f"Babylon.js {s['babylon']} in {browser.chromium.chromium_path()}: {s['renderer']}, "
                  f"{s['subpixel_bits']} sub-pixel bits")
