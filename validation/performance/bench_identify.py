"""The ``identify`` row of ``shadecheck bench``: what identifying a pipeline costs, in reference renders.

An image of the numpy rasterizer under three conventions that differ from the stated ones (Blinn-Phong,
per-fragment flat, kd/π diffuse: no single convention explains it) is judged and identified twice into one
fresh store (spheres at 160×120; lowpoly at 48×36 when quick) — the first run renders the candidates' references, the second finds them stored. The baseline,
measured in the same run: one model reference render of the same scene and mode (the median of
:data:`REPEATS`). The ratio is the first identification's seconds over that render's: a search that costs
about one render per candidate it renders, and far less once they are stored.
"""

from __future__ import annotations

import tempfile
import time

from shadecheck.validation.performance.bench_row import REPEATS, Row, median_time

CONVENTIONS = {"highlight": "blinn-phong", "flat": "fragment", "diffuse": "kd-over-pi"}
MODE = "flat"


def row_identify(quick: bool) -> Row:
    """Identification's first and stored runs against one reference render (see the module docstring)."""
    from shadecheck.scenes.loader import load_scene
    from shadecheck.validation.engines import render_with
    from shadecheck.validation.suite.identify import MAX_CANDIDATES, MAX_SECONDS, MAX_STEPS
    from shadecheck.validation.request import JudgeRequest
    from shadecheck.validation.suite.runner import SuiteOptions, compare_with_scene

    width, height = (48, 36) if quick else (160, 120)
    scene = load_scene("lowpoly" if quick else "spheres").with_overrides(width=width, height=height)
    image = render_with("raster", scene.with_overrides(raster=CONVENTIONS), shading=MODE).image
    one, _ = median_time(lambda: render_with("raytrace", scene, shading=MODE, local_only=True), REPEATS)
    runs = {}
    with tempfile.TemporaryDirectory(prefix="shadecheck-bench-identify-") as store:
        for run in ("first run", "stored"):
            t0 = time.perf_counter()
            c = compare_with_scene(image, scene, JudgeRequest(shading=MODE, store=store),
                                   SuiteOptions(store=store)).comparison
            seconds = time.perf_counter() - t0
            stats = c.identification or {}
            best = next((m for m in c.matches or () if m["passed"]), None)
            runs[run] = {"seconds": seconds, "identify_s": stats.get("seconds", 0.0),
                         "candidates": stats.get("judged", 0), "identical": stats.get("identical_references", 0),
                         "rendered": stats.get("references_rendered", 0), "reused": stats.get("references_reused", 0),
                         "greedy_steps": stats.get("greedy_steps", 0), "found": best["conventions"] if best else None}
    first, stored = runs["first run"], runs["stored"]
    ratio = first["identify_s"] / one
    detail = (f"{width}×{height} {scene.name}, flat, 3 conventions off ({', '.join(f'{k} = {v}' for k, v in CONVENTIONS.items())}"
              f"): found {first['found']}; first run {first['identify_s']:.2f} s, {first['candidates']} candidates "
              f"judged ({first['identical']} identical, {first['rendered']} references rendered, "
              f"{first['greedy_steps']} greedy steps); stored {stored['identify_s']:.2f} s "
              f"({stored['identify_s'] / one:.1f} reference renders, {stored['rendered']} rendered); one reference "
              f"render {one:.3f} s (median of {REPEATS}); bounds {MAX_CANDIDATES} candidates, {MAX_STEPS} steps, "
              f"{MAX_SECONDS:g} s")
    target = first["rendered"] + first["candidates"] // 2  # about one render per rendered reference, little else
    return Row("identify: a 3-convention fingerprint / one reference render", ratio, "x", f"<= {target}",
               ratio <= target, detail, {"reference_s": one, **{k.replace(" ", "_"): v for k, v in runs.items()}})
