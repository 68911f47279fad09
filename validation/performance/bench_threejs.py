"""``shadecheck bench``'s threejs row: three.js's time per render against the numpy rasterizer's.

Both render the bench scene in Phong mode at the same size, end to end as ``validate`` calls them
(the three.js engine's time includes its export and the page's round trip); the browser's start is
paid once per process and reported apart, outside the ratio.
"""

from __future__ import annotations

import time

# Why ≤ 20: on a machine without a GPU three.js runs on SwiftShader (WebGL on the CPU), and each
# render also writes an export and moves the float image through the page as base64. Within 20× the
# numpy rasterizer, `validate --engines threejs` over the library stays a matter of seconds per scene.
TARGET = 20.0


def row_threejs(quick: bool):
    """Seconds per threejs render / seconds per numpy-rasterizer render (Phong, same scene and size)."""
    from shadecheck.validation.engines import EngineUnavailable, render_with
    from shadecheck.validation.performance.bench_row import Row, bench_scene, median_time

    width, height, subdiv = (96, 72, 3) if quick else (320, 240, 5)
    name = f"threejs engine / software rasterizer, {width}×{height} Phong"
    target = f"<= {TARGET:g}"
    scene = bench_scene(width, height, subdiv)
    try:
        t0 = time.perf_counter()
        first = render_with("threejs", scene, shading="phong")  # starts the browser: not in the ratio
        start = time.perf_counter() - t0
        threejs, result = median_time(lambda: render_with("threejs", scene, shading="phong"), warm=False)
        raster, _ = median_time(lambda: render_with("raster", scene, shading="phong"))
    except EngineUnavailable as exc:
        return Row(name, None, "x", target, None, f"unavailable: {exc}")
    except Exception as exc:  # a broken engine is a row that says so, not a crashed table
        return Row(name, None, "x", target, None, f"unavailable: threejs failed: {type(exc).__name__}: {exc}")
    ratio = threejs / raster
    seconds = result.stats["seconds"]
    detail = (f"{result.stats['triangles']} triangles on {result.stats['renderer']}: threejs {threejs:.3f} s per render "
              f"(export {seconds['export']:.3f} s, page {seconds['page']:.3f} s), raster {raster:.3f} s; the first "
              f"render, with the browser's start, {start:.2f} s (page start {first.stats['seconds']['page_start']:.2f} s)")
    return Row(name, ratio, "x", target, ratio <= TARGET, detail,
               {"threejs_s": threejs, "raster_s": raster, "first_render_s": start})
