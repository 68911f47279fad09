"""What accuracy costs in time: sweep one knob at a time, time each setting, measure its error.

Every setting is rendered at least three times and its median wall-clock time kept; its
error is the relative RMSE, ``sqrt(mean((x − ref)²)) / mean(ref)`` over the compared
pixels and channels, against a converged reference: the exact analytic image where the
scene allows it (Lambert's formula for unshadowed area lights: the analytic estimator),
else a run at a much higher setting, which the result names. All figures come from one
run on one machine, so they compare with each other even on a noisy, shared machine.

Knobs (``KNOBS``):

- ``area-samples``: samples per area light, 1 … 1024, for both area estimators
  ("sampled" and "analytic"), diffuse layer, spp 1.
- ``spp``: primary rays per pixel, 1 … 64, with 1 area sample per ray (pixel and light
  sampled together, as Mitsuba does), beauty layer.
- ``tessellation``: sphere subdivisions, for the ray tracer and the rasterizers (Phong).
- ``shading``: flat, Gouraud and Phong shading of the rasterizers (``raster``, ``gl``)
  against the ray tracer's local illumination of the same triangles.
- ``mitsuba-spp``: Mitsuba's samples per pixel for the diffuse term, against Mitsuba at a
  much higher spp (pixels that see the light's rectangle are left out).
"""

from __future__ import annotations

import json
import math
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Callable

import numpy as np

from shadecheck.scenes.conventions import AREA_ESTIMATORS
from shadecheck.scenes.model import AreaLight, Scene
from shadecheck.shading.folders import make_folders
from shadecheck.shading.image_io import atomic_write
from shadecheck.validation.engines import COST_KNOBS, DEFAULT_ENGINES

from shadecheck.validation.performance.cost_plot import plot_cost
from shadecheck.validation.performance.cost_result import MIN_REPEATS, CostResult, Measurement

KNOBS = COST_KNOBS
FULL_PIXELS = 128 * 128  # the sweeps' image size: big enough to be typical, small enough for 1024 samples
QUICK_PIXELS = 40 * 40

# Settings per knob: (full sweep, quick sweep, reference setting full, reference setting quick).
SWEEPS = {
    "area-samples": ([1, 4, 16, 64, 256, 1024], [1, 4, 16], 4096, 256),
    "spp": ([1, 2, 4, 8, 16, 32, 64], [1, 4, 16], 256, 64),
    "tessellation": ([0, 1, 2, 3, 4, 5], [0, 1, 2], 7, 4),
    "mitsuba-spp": ([4, 16, 64, 256, 1024], [4, 16], 4096, 256),
}
SHADING_ENGINES = DEFAULT_ENGINES  # the rasterizers under test: their modes against the truth


def cost_resolution(scene: Scene, quick: bool) -> tuple[int, int]:
    """The sweep's image size: the scene's aspect ratio at about FULL_PIXELS (QUICK_PIXELS) pixels."""
    w, h = scene.camera.width, scene.camera.height
    scale = math.sqrt((QUICK_PIXELS if quick else FULL_PIXELS) / (w * h))
    return max(8, round(w * scale)), max(8, round(h * scale))


def relative_rmse(image: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None) -> float:
    """sqrt(mean((x − ref)²)) / mean(ref) over the pixels in ``mask`` (H, W) bool; all when None."""
    if mask is not None:
        image, reference = image[mask], reference[mask]
    mean = float(np.mean(reference, dtype=np.float64))
    if mean <= 0:
        return 0.0 if np.array_equal(image, reference) else math.inf
    return float(np.sqrt(np.mean((image.astype(np.float64) - reference) ** 2)) / mean)


def with_subdivisions(scene: Scene, subdivisions: int) -> Scene:
    """A copy with every sphere tessellated at ``subdivisions``."""
    objects = tuple(replace(o, subdivisions=subdivisions) if o.shape == "sphere" else o for o in scene.objects)
    return replace(scene, objects=objects)


def applicable_knobs(scene: Scene) -> list[str]:
    """The knobs that mean something for ``scene`` (the default of ``shadecheck cost``)."""
    from shadecheck.validation.engines import engine_names

    has_area = any(isinstance(l, AreaLight) for l in scene.lights)
    knobs = ["area-samples"] if has_area else []
    knobs.append("spp")
    if any(o.shape == "sphere" for o in scene.objects):
        knobs.append("tessellation")
    names = engine_names()
    if any(e in names for e in SHADING_ENGINES):
        knobs.append("shading")
    if has_area and "mitsuba" in names:
        knobs.append("mitsuba-spp")
    return knobs


class _Sweep:
    """Runs renders, times them and keeps the result; one per :func:`run_cost` call."""

    def __init__(self, result: CostResult, repeats: int, threads: int | None, advance: Callable[[int], None]):
        self.result = result
        self.repeats = max(MIN_REPEATS, repeats)
        self.threads = threads
        self.advance = advance
        self.warm: set[str] = set()

    def timed(self, key: str, fn: Callable[[], object]):
        """Median wall-clock of ``repeats`` calls (after one untimed warm-up per ``key``) and the last result."""
        if key not in self.warm:  # imports, JIT-compiled kernels, caches: not what a setting costs
            fn()
            self.warm.add(key)
        runs, out = [], None
        for _ in range(self.repeats):
            t0 = time.perf_counter()
            out = fn()
            runs.append(time.perf_counter() - t0)
        self.advance(1)
        return statistics.median(runs), runs, out

    def reference(self, name: str, description: str, fn: Callable[[], np.ndarray]) -> np.ndarray:
        t0 = time.perf_counter()
        image = fn()
        self.result.references[name] = {"description": description, "seconds": time.perf_counter() - t0}
        self.advance(1)
        return image

    def add(self, measurement: Measurement) -> None:
        self.result.measurements.append(measurement)


def _raytrace(scene: Scene, threads, local_only=False):
    from shadecheck.raytrace import render

    return render(scene, threads=threads, local_only=local_only)


def _area_samples(sw: _Sweep, scene: Scene, quick: bool) -> None:
    settings, quick_settings, ref_full, ref_quick = SWEEPS["area-samples"]
    settings = quick_settings if quick else settings
    base = scene.with_overrides(spp=1)
    shadowed = any(isinstance(l, AreaLight) and l.shadows for l in scene.lights)
    if shadowed:
        n_ref = ref_quick if quick else ref_full
        name = f"raytrace analytic, {n_ref} area samples"
        ref = sw.reference(name, "analytic estimator at a much higher sample count (shadows are sampled)",
                           lambda: _raytrace(base.with_overrides(area_estimator="analytic", area_samples=n_ref),
                                             sw.threads).image.diffuse)
    else:
        name = "Lambert (exact)"
        ref = sw.reference(name, "Lambert's polygon formula: the analytic estimator is exact without shadows",
                           lambda: _raytrace(base.with_overrides(area_estimator="analytic"), sw.threads).image.diffuse)
    for estimator in AREA_ESTIMATORS:
        method = f"raytrace {estimator}"
        for n in settings:
            s = base.with_overrides(area_estimator=estimator, area_samples=n)
            sec, runs, res = sw.timed(method, lambda: _raytrace(s, sw.threads))
            sw.add(Measurement("area-samples", method, n, n, sec, runs, relative_rmse(res.image.diffuse, ref), name,
                               "diffuse"))


def _spp(sw: _Sweep, scene: Scene, quick: bool) -> None:
    settings, quick_settings, ref_full, ref_quick = SWEEPS["spp"]
    settings = quick_settings if quick else settings
    n_ref = ref_quick if quick else ref_full
    base = scene.with_overrides(area_samples=1)
    name = f"raytrace, {n_ref} spp"
    ref = sw.reference(name, "the ray tracer at a much higher spp (1 area sample per ray)",
                       lambda: _raytrace(base.with_overrides(spp=n_ref), sw.threads).image.beauty)
    method = f"raytrace spp ({scene.render.area_estimator})"
    for n in settings:
        s = base.with_overrides(spp=n)
        sec, runs, res = sw.timed(method, lambda: _raytrace(s, sw.threads))
        sw.add(Measurement("spp", method, n, n, sec, runs, relative_rmse(res.image.beauty, ref), name, "beauty"))


def _available_rasterizers(sw: _Sweep, scene: Scene) -> list[str]:
    from shadecheck.validation.engines import EngineUnavailable, engine_names, render_with

    out = []
    for engine in SHADING_ENGINES:
        if engine not in engine_names():
            sw.result.notes.append(f"{engine}: unavailable: engine not installed")
            continue
        try:
            tiny = scene.with_overrides(width=8, height=8)
            render_with(engine, tiny, shading="phong")
        except EngineUnavailable as exc:
            sw.result.notes.append(f"{engine}: unavailable: {exc}")
            continue
        except Exception as exc:  # a broken engine is reported, it does not stop the others' sweep
            sw.result.notes.append(f"{engine}: unavailable: it failed on a tiny render: {type(exc).__name__}: {exc}")
            continue
        out.append(engine)
    return out


def _tessellation(sw: _Sweep, scene: Scene, quick: bool, rasterizers: list[str]) -> None:
    from shadecheck.validation.engines import render_with

    if not any(o.shape == "sphere" for o in scene.objects):
        sw.result.notes.append("tessellation: the scene has no spheres; skipped")
        return
    settings, quick_settings, ref_full, ref_quick = SWEEPS["tessellation"]
    settings = quick_settings if quick else settings
    n_ref = ref_quick if quick else ref_full
    fine = with_subdivisions(scene, n_ref)
    full_name, local_name = f"raytrace, subdivisions {n_ref}", f"raytrace local-only, subdivisions {n_ref}"
    ref = sw.reference(full_name, "the ray tracer with much finer spheres",
                       lambda: _raytrace(fine, sw.threads).image.beauty)
    local = None
    if rasterizers:
        local = sw.reference(local_name, "local illumination (no shadow rays) with much finer spheres",
                             lambda: _raytrace(fine.with_overrides(area_estimator="analytic"), sw.threads,
                                               local_only=True).image.beauty)
    for n in settings:
        s = with_subdivisions(scene, n)
        sec, runs, res = sw.timed("raytrace tessellation", lambda: _raytrace(s, sw.threads))
        sw.add(Measurement("tessellation", "raytrace tessellation", n, None, sec, runs,
                           relative_rmse(res.image.beauty, ref), full_name, "beauty"))
        for engine in rasterizers:
            method = f"{engine} phong tessellation"
            sec, runs, res = sw.timed(method, lambda: render_with(engine, s, shading="phong"))
            sw.add(Measurement("tessellation", method, n, None, sec, runs, relative_rmse(res.image.beauty, local),
                               local_name, "beauty"))


def _shading(sw: _Sweep, scene: Scene, rasterizers: list[str]) -> None:
    from shadecheck.scenes.conventions import SHADING_MODES
    from shadecheck.validation.engines import render_with

    if not rasterizers:
        return
    name = "raytrace local-only"
    # The analytic estimator makes the unshadowed area-light diffuse term exact (Lambert).
    ref = sw.reference(name, "the ray tracer's local illumination (per-pixel Phong of the same triangles; "
                             "area-light diffuse exact by Lambert's formula)",
                       lambda: _raytrace(scene.with_overrides(area_estimator="analytic"), sw.threads,
                                         local_only=True).image.beauty)
    for engine in rasterizers:
        for mode in SHADING_MODES:
            sec, runs, res = sw.timed(f"{engine} shading", lambda: render_with(engine, scene, shading=mode))
            sw.add(Measurement("shading", f"{engine} shading", mode, None, sec, runs,
                               relative_rmse(res.image.beauty, ref), name, "beauty"))


def _mitsuba_spp(sw: _Sweep, scene: Scene, quick: bool) -> None:
    from shadecheck.validation.engines import EngineUnavailable, engine_names

    if "mitsuba" not in engine_names():
        sw.result.notes.append("mitsuba-spp: unavailable: the mitsuba engine is not installed")
        return
    from shadecheck.validation.groundtruth import mitsuba_engine as me

    settings, quick_settings, ref_full, ref_quick = SWEEPS["mitsuba-spp"]
    settings = quick_settings if quick else settings
    n_ref = ref_quick if quick else ref_full
    try:
        loaded = me.load(scene, n_ref)
    except EngineUnavailable as exc:
        sw.result.notes.append(f"mitsuba-spp: unavailable: {exc}")
        return
    mask = ~me.emitter_pixels(scene)
    name = f"mitsuba {loaded.variant}, {n_ref} spp"
    ref = sw.reference(name, "Mitsuba (direct, multijitter) at a much higher spp; pixels seeing the light left out",
                       lambda: me.render_diffuse(loaded, 7919)[0])
    method = f"mitsuba {loaded.variant} multijitter"
    for n in settings:
        def run(n=n):  # the whole engine: scene load and render, as for the ray tracer
            return me.render_diffuse(me.load(scene, n), scene.render.seed)[0]

        sec, runs, image = sw.timed(method, run)
        sw.add(Measurement("mitsuba-spp", method, n, n, sec, runs, relative_rmse(image, ref, mask), name,
                           "diffuse"))
    sw.result.notes += [f"mitsuba: {n}" for n in loaded.notes]


def run_cost(scene: Scene, knobs: list[str] | None = None, quick: bool = False, *, out_dir=None,
             repeats: int = MIN_REPEATS, threads: int | None = None, progress: bool = True) -> CostResult:
    """Sweep ``knobs`` on ``scene`` and measure time and error of every setting.

    Parameters
    ----------
    scene : Scene
    knobs : list of str, optional
        Names from ``KNOBS``; default :func:`applicable_knobs`.
    quick : bool
        A short sweep on a tiny image (what the tests run).
    out_dir : path, optional
        Where to write ``cost.json`` and the plot ``cost.png`` (sets ``plot_path``/``json_path``).
    repeats : int
        Renders per setting (at least ``MIN_REPEATS``); the median time is kept.
    threads : int, optional
        Ray-tracer threads (default: all cores).
    progress : bool
        Show a progress bar on stderr (when it is a terminal).

    Raises
    ------
    ValueError
        An unknown knob name.
    """
    knobs = list(knobs) if knobs else applicable_knobs(scene)
    unknown = [k for k in knobs if k not in KNOBS]
    if unknown:
        raise ValueError(f"unknown knob {unknown[0]!r} (expected one of: {', '.join(KNOBS)})")
    w, h = cost_resolution(scene, quick)
    scene = scene.with_overrides(width=w, height=h)
    result = CostResult(scene.name, w, h, quick, knobs)
    from tqdm import tqdm

    total = sum(_count(k, scene, quick) for k in knobs)
    with tqdm(total=total, desc=f"cost {scene.name}", unit="setting", leave=False, file=sys.stderr,
              disable=not progress or not sys.stderr.isatty()) as bar:
        sw = _Sweep(result, repeats, threads, bar.update)
        rasterizers = _available_rasterizers(sw, scene) if {"shading", "tessellation"} & set(knobs) else []
        for knob in knobs:
            if knob == "area-samples":
                if any(isinstance(l, AreaLight) for l in scene.lights):
                    _area_samples(sw, scene, quick)
                else:
                    result.notes.append("area-samples: the scene has no area light; skipped")
            elif knob == "spp":
                _spp(sw, scene, quick)
            elif knob == "tessellation":
                _tessellation(sw, scene, quick, rasterizers)
            elif knob == "shading":
                if not rasterizers:
                    result.notes.append("shading: no rasterizer engine is available; skipped")
                _shading(sw, scene, rasterizers)
            else:
                _mitsuba_spp(sw, scene, quick)
    if out_dir is not None:
        write(result, out_dir)
    return result


def _count(knob: str, scene: Scene, quick: bool) -> int:
    """Progress-bar steps of a knob (settings plus references), roughly."""
    if knob == "shading":
        return 1 + 3 * len(SHADING_ENGINES)
    settings = SWEEPS[knob][1 if quick else 0]
    return 1 + len(settings) * (2 if knob == "area-samples" else 1 + (len(SHADING_ENGINES) if knob == "tessellation" else 0))


def write(result: CostResult, out_dir) -> tuple[Path, Path]:
    """Write ``cost.json`` and ``cost.png`` into ``out_dir`` (created); returns both paths."""
    out = Path(out_dir)
    make_folders(out)
    png = out / "cost.png"
    plot_cost(result, png)
    result.plot_path = str(png)
    path = out / "cost.json"
    text = json.dumps(result.to_dict(), indent=2, sort_keys=True)
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))
    result.json_path = str(path)
    return path, png
