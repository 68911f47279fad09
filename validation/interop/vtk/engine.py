"""The ``vtk`` engine: the scene exported (``shadecheck export``) and rendered by VTK 9.7's own
``vtkProperty`` Phong on the OpenGL2 backend, offscreen on Mesa EGL (``vtkEGLRenderWindow``, no X).

Phong mode is ``SetInterpolationToPhong``, flat mode ``SetInterpolationToFlat``; Gouraud is
unavailable with the reason (VTK's OpenGL2 mapper lights it per fragment exactly as Phong, see
:data:`.mapping.GOURAUD_REASON`). VTK runs in a worker process (:mod:`.host`, :mod:`.worker`) that
reads only the export and sets the parameters of its ``pipelines.vtk`` section (:mod:`.mapping`), so
the engine exercises exactly what a user following that section does. The result states the
conventions VTK computes (``settings["raster"]``: the ``vtk-opengl2`` profile's, with ``profile``, the
GL context's ``subpixel_bits`` and the driver's ``subpixel_weights``), so it is judged against that
profile's model reference. Only the beauty exists (no term layers).

What VTK cannot express (area lights, light ranges, attenuation by the viewer distance or of a
directional light, depth cueing, exponents above 128) makes the engine unavailable for the scene,
with the reason. ``SHADECHECK_VTK_MISTAKE`` (or the ``mistake`` keyword) plants one set-up mistake —
``attenuation`` (the coefficients reversed), ``exponent`` (SpecularPower doubled), ``positional-off``
(SetPositional forgotten) — for the tests that prove they are caught.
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
from shadecheck.validation.interop.vtk import host
from shadecheck.validation.interop.vtk.mapping import PROFILE, modes, vtk_pipeline
from shadecheck.validation.interop.vtk.worker import MISTAKES

MISTAKE_VARIABLE = "SHADECHECK_VTK_MISTAKE"
TIMEOUT_VARIABLE = "SHADECHECK_VTK_TIMEOUT"


def stated_conventions(subpixel_bits: int | None, renderer: str) -> dict:
    """Every convention as VTK computes it, with the profile's name and the context's sub-pixel grid."""
    out = {**PROFILES[PROFILE].values(), "profile": PROFILE}
    if subpixel_bits is not None:
        out["subpixel_bits"] = int(subpixel_bits)
        out["subpixel_weights"] = subpixel_weights(renderer)  # llvmpipe: exact weights, as the gl engine's
    return out


def refusal(scene: Scene, shading: str) -> str | None:
    """Why VTK cannot render ``scene`` in ``shading`` (None: it can)."""
    entry = modes(scene).get(shading)
    if entry is None:
        return f"no {shading!r} shading mode (VTK has flat and phong)"
    if "unsupported" in entry:
        return entry["unsupported"]
    reasons = vtk_pipeline(scene, 0.1, 1.0)["unsupported"]
    return "; ".join(reasons) if reasons else None


def _mistake(value: str | None) -> str | None:
    value = value if value is not None else os.environ.get(MISTAKE_VARIABLE) or None
    if value is not None and value not in MISTAKES:
        raise ValueError(f"{MISTAKE_VARIABLE}: expected one of {', '.join(MISTAKES)}, got {value!r}")
    return value


def vtk(scene: Scene, *, shading=None, local_only=False, threads=None, progress=None,
        mistake: str | None = None, timeout: float | None = None) -> RenderResult:
    """Render ``scene`` with VTK (see the module docstring).

    Raises
    ------
    EngineUnavailable
        vtk is not installed here, or VTK cannot express the scene in ``shading``.
    RenderFailed
        The worker failed or passed its timeout (``timeout`` seconds, default ``SHADECHECK_VTK_TIMEOUT`` or 120).
    """
    from shadecheck.validation.interop.export import export

    mode = shading or "phong"
    t0 = time.perf_counter()
    reason = host.missing()
    if reason is not None:
        raise EngineUnavailable(f"the vtk engine needs VTK: {reason}")
    reason = refusal(scene, mode)
    if reason is not None:
        raise EngineUnavailable(f"the vtk engine cannot render {scene.name} in {mode}: {reason}")
    planted = _mistake(mistake)
    limit = float(timeout or os.environ.get(TIMEOUT_VARIABLE) or host.DEFAULT_TIMEOUT)
    geometry = build_geometry(scene)
    with tempfile.TemporaryDirectory(prefix="shadecheck-vtk-") as tmp:
        folder = Path(tmp) / "export"
        export(scene, folder)
        t_export = time.perf_counter()
        t_page = time.perf_counter()
        answer, pixels = host.render(folder, mode, mistake=planted, timeout=limit)
        t_render = time.perf_counter() - t_page
    t_end = time.perf_counter()
    width, height = scene.camera.width, scene.camera.height
    rgba = np.frombuffer(pixels, np.float32).reshape(height, width, 4)
    beauty = np.ascontiguousarray(rgba[..., :3])
    alpha = np.ascontiguousarray(rgba[..., 3])
    zero = np.zeros_like(beauty)
    image = RenderImage(beauty=beauty, ambient=zero, diffuse=zero.copy(), specular=zero.copy(), alpha=alpha)
    bits = answer.get("subpixel_bits")
    conventions = stated_conventions(bits, answer.get("renderer", ""))
    known = set(scene.raster.to_dict())
    plan = make_plan(scene.with_overrides(raster={k: v for k, v in conventions.items() if k in known}), geometry,
                     "vtk", shadows_supported=False)
    if progress is not None:
        progress(width * height)
    stats = {
        "triangles": geometry.triangle_count, "primary_rays": 0, "shadow_rays": 0,
        "interpolation": modes(scene)[mode]["interpolation"], "vtk": answer.get("vtk"),
        "renderer": answer.get("renderer"), "window": answer.get("window"), "subpixel_bits": bits,
        "edge_tolerance_px": max(1e-3, 2.0 ** -bits) if bits else None, "float_texture": answer.get("texture_type"),
        "covered_pixels": int(np.count_nonzero(alpha)), "shading": mode, "mistake": planted,
        "seconds": {"export": t_export - t0, **answer.get("seconds", {}), "worker": t_render, "total": t_end - t0},
    }
    if stats["edge_tolerance_px"] is None:
        del stats["edge_tolerance_px"]
    notes = list(geometry.notes) + [
        f"vtk: VTK {answer.get('vtk')} vtkProperty SetInterpolationTo{stats['interpolation']} on "
        f"{answer.get('renderer')}, judged by profile {PROFILE}", "vtk: only the beauty is rendered (no term layers)"]
    notes += [f"vtk: console: {line}" for line in answer.get("console", [])[:5]]
    if bits is None:
        notes.append(f"vtk: GL_SUBPIXEL_BITS unknown ({answer.get('subpixel_error')}): judged with exact coverage")
    if planted:
        notes.append(f"vtk: planted set-up mistake {planted!r} ({MISTAKE_VARIABLE})")
    settings = {**render_settings(scene, local_only=True), "shading": mode, "raster": conventions}
    return RenderResult(scene=scene.name, scene_hash=scene.source_hash, engine="vtk", image=image,
                        plan=plan.to_dict(), stats=stats, settings=settings, seconds=t_end - t0, notes=notes,
                        has_layers=False)


def probe() -> tuple[bool, str]:
    """For ``shadecheck doctor``: render a one-quad export and report the GL context."""
    reason = host.missing()
    if reason is not None:
        return False, reason
    from shadecheck.scenes.loader import loads_scene
    from shadecheck.validation.interop.threejs.engine import PROBE_SCENE

    scene = loads_scene(PROBE_SCENE, source="vtk-probe.toml")
    try:
        result = vtk(scene, shading="phong", timeout=60)
    except Exception as exc:  # a probe reports, it never crashes the doctor
        return False, f"{type(exc).__name__}: {exc}"
    s = result.stats
    return True, (f"VTK {s['vtk']} ({s['window']}, float colour texture): {s['renderer']}, "
                  f"{s['subpixel_bits']} sub-pixel bits")
