"""``shadecheck bench``'s vtk row: VTK's time per render against the numpy rasterizer's.

Both render the bench scene in Phong mode at the same size, end to end as ``validate`` calls them (the
vtk engine's time includes its export, the worker's round trip through a pipe and the float texture's
download); the worker's start (VTK's import, ~3 s) is paid once per process and reported apart,
outside the ratio.
"""

from __future__ import annotations

import time

# Why ≤ 20 (measured 8.6× at 96 × 72 on 2 shared cores): VTK draws on llvmpipe (GL on the CPU) and builds a new render window, its shaders and a
# float framebuffer per render; each render also writes an export. Within 20× the numpy rasterizer,
# `validate --engines vtk` over the library stays a matter of seconds per scene.
TARGET = 20.0


def row_vtk(quick: bool):
    """Seconds per vtk render / seconds per numpy-rasterizer render (Phong, same scene and size)."""
    from shadecheck.validation.engines import EngineUnavailable, render_with
    from shadecheck.validation.performance.bench_row import Row, bench_scene, median_time

    width, height, subdiv = (96, 72, 3) if quick else (320, 240, 5)
    name = f"vtk engine / software rasterizer, {width}×{height} Phong"
    target = f"<= {TARGET:g}"
    scene = bench_scene(width, height, subdiv)
    try:
        t0 = time.perf_counter()
        render_with("vtk", scene, shading="phong")  # starts the worker: not in the ratio
        start = time.perf_counter() - t0
        seconds, result = median_time(lambda: render_with("vtk", scene, shading="phong"), warm=False)
        raster, _ = median_time(lambda: render_with("raster", scene, shading="phong"))
    except EngineUnavailable as exc:
        return Row(name, None, "x", target, None, f"unavailable: {exc}")
    except Exception as exc:  # a broken engine is a row that says so, not a crashed table
        return Row(name, None, "x", target, None, f"unavailable: vtk failed: {type(exc).__name__}: {exc}")
    ratio = seconds / raster
    s = result.stats["seconds"]
    detail = (f"{result.stats['triangles']} triangles on {result.stats['renderer']}: vtk {seconds:.3f} s per render "
              f"(export {s['export']:.3f} s, worker {s['worker']:.3f} s of which draw and read "
              f"{s['draw_and_read']:.3f} s), raster {raster:.3f} s; the first render, with the worker's start, "
              f"{start:.2f} s")
    return Row(name, ratio, "x", target, ratio <= TARGET, detail,
               {"vtk_s": seconds, "raster_s": raster, "first_render_s": start})
