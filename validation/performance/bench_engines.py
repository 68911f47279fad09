"""``shadecheck bench``'s vtk and babylon rows: an engine's time per render against the numpy rasterizer's.

Both render the bench scene in Phong mode at the same size, end to end as ``validate`` calls them (the
engine's time includes its export and the round trip to its worker or page); the worker's or the
browser's start (VTK's import ~3 s; Chromium and babylon.js 4–10 s) is paid once per process and
reported apart, outside the ratio.
"""

from __future__ import annotations

import time

# Why ≤ 20 for vtk (measured 8.6× at 96 × 72 on 2 shared cores): VTK draws on llvmpipe (GL on the CPU)
# and builds a new render window, its shaders and a float framebuffer per render; each render also
# writes an export. Why ≤ 40 for babylon (measured 32× at 96 × 72): each render pays a fixed ~0.5 s on
# SwiftShader — a new Engine and WebGL context, StandardMaterial's shaders compiled afresh, the float image
# through the page as base64 — against a numpy rasterizer that takes 17 ms at that size. Within these, `validate
# --engines vtk,babylon` stays a matter of seconds per scene.
TARGETS = {"vtk": 20.0, "babylon": 40.0}
STARTS = {"vtk": "the worker's start (VTK's import)", "babylon": "the browser's start and babylon.js's load"}


def row_engine(engine: str, quick: bool):
    """Seconds per ``engine`` render / seconds per numpy-rasterizer render (Phong, same scene and size)."""
    from shadecheck.validation.engines import EngineUnavailable, render_with
    from shadecheck.validation.performance.bench_row import Row, bench_scene, median_time

    width, height, subdiv = (96, 72, 3) if quick else (320, 240, 5)
    name = f"{engine} engine / software rasterizer, {width}×{height} Phong"
    target = f"<= {TARGETS[engine]:g}"
    scene = bench_scene(width, height, subdiv)
    try:
        t0 = time.perf_counter()
        render_with(engine, scene, shading="phong")  # starts the worker or the browser: not in the ratio
        start = time.perf_counter() - t0
        seconds, result = median_time(lambda: render_with(engine, scene, shading="phong"), warm=False)
        raster, _ = median_time(lambda: render_with("raster", scene, shading="phong"))
    except EngineUnavailable as exc:
        return Row(name, None, "x", target, None, f"unavailable: {exc}")
    except Exception as exc:  # a broken engine is a row that says so, not a crashed table
        return Row(name, None, "x", target, None, f"unavailable: {engine} failed: {type(exc).__name__}: {exc}")
    ratio = seconds / raster
    s = result.stats["seconds"]
    detail = (f"{result.stats['triangles']} triangles on {result.stats['renderer']}: {engine} {seconds:.3f} s per "
              f"render (export {s['export']:.3f} s, draw and read {s['draw_and_read']:.3f} s), raster {raster:.3f} s; "
              f"the first render, with {STARTS[engine]}, {start:.2f} s")
    return Row(name, ratio, "x", target, ratio <= TARGETS[engine], detail,
               {f"{engine}_s": seconds, "raster_s": raster, "first_render_s": start})


def row_vtk(quick: bool):
    return row_engine("vtk", quick)


def row_babylon(quick: bool):
    return row_engine("babylon", quick)
