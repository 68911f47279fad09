"""``shadecheck bench``: is the project fast where it matters? Each row against a baseline of the same run.

Machines are shared and noisy, so no row reports an absolute time alone: every figure is
a ratio of two timings measured here, one after the other, each the median of at least
three runs. Each row states its target and whether it is met. ``quick=True`` shrinks every
size so the whole table takes seconds (the test runs it); its numbers show that the
machinery works, not whether the targets are met at full size.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict
from typing import Callable

import numpy as np

from shadecheck.scenes.conventions import SHADING_MODES
from shadecheck.validation.engines import BENCH_ROWS
from shadecheck.scenes.loader import load_scene
from shadecheck.scenes.model import Scene

from shadecheck.validation.performance.bench_row import REPEATS, Row, bench_scene, median_time
from shadecheck.validation.performance.bench_identify import row_identify
from shadecheck.validation.performance.bench_threejs import row_threejs
from shadecheck.validation.performance.bench_engines import row_babylon, row_vtk
from shadecheck.validation.performance.bench_usage import row_startup, row_validate_compare

GIB = 1 << 30


def interleaved_times(fns: list[Callable[[], object]], repeats: int = 5) -> list[float]:
    """Median seconds of each function, timed in turns (A B A B …) after one warm-up each.

    Taking turns spreads the machine's background load over all of them alike, which
    matters more than the number of runs on a shared machine.
    """
    for fn in fns:
        fn()
    runs: list[list[float]] = [[] for _ in fns]
    for _ in range(max(REPEATS, repeats)):
        for fn, out in zip(fns, runs):
            t0 = time.perf_counter()
            fn()
            out.append(time.perf_counter() - t0)
    return [statistics.median(r) for r in runs]


class RecordingCaster:
    """Wraps a :class:`raytrace.caster.RayCaster` and keeps every batch of rays it casts, in order."""

    def __init__(self, caster):
        self.caster = caster
        self.batches: list = []  # ("intersect", origins, dirs) | ("occluded", origins, dirs, tfar)

    def intersect(self, origins, directions):
        self.batches.append(("intersect", np.array(origins), np.array(directions)))
        return self.caster.intersect(origins, directions)

    def occluded(self, origins, directions, tfar):
        self.batches.append(("occluded", np.array(origins), np.array(directions), np.array(tfar)))
        return self.caster.occluded(origins, directions, tfar)


def recorded_rays(scene: Scene) -> tuple[object, list, dict]:
    """Render ``scene`` once on one thread while recording the exact rays it casts.

    Returns the geometry, the ray batches in casting order and the render's stats.
    """
    from shadecheck.raytrace.renderer import frame_result, prepare_frame, trace_pixels

    recorders: list[RecordingCaster] = []

    def record(caster):  # the renderer's caster hook: every ray of the render goes through it
        recorders.append(RecordingCaster(caster))
        return recorders[-1]

    frame = prepare_frame(scene, caster_hook=record)
    block = trace_pixels(frame, 0, scene.camera.width * scene.camera.height, 1)  # 1 thread: one ordered list
    result = frame_result(scene, frame.summary(), block, threads=1, seconds={"geometry": 0, "bvh": 0, "trace": 0},
                          wall=0.0)
    return frame.geometry, recorders[0].batches, result.stats


def cast_batches(geometry, batches: list, threads: int, build: bool = True, caster=None) -> float:
    """Seconds Embree alone needs for these batches on ``threads`` threads (BVH build included if ``build``)."""
    from shadecheck.raytrace.caster import RayCaster

    t0 = time.perf_counter()
    caster = RayCaster(geometry) if build or caster is None else caster

    def run(b):
        if b[0] == "intersect":
            caster.intersect(b[1], b[2])
        else:
            caster.occluded(b[1], b[2], b[3])

    if threads == 1:
        for b in batches:
            run(b)
    else:
        with ThreadPoolExecutor(max_workers=threads) as pool:
            list(pool.map(run, batches))
    return time.perf_counter() - t0


def ray_count(batches: list) -> int:
    return sum(len(b[1]) for b in batches)


# A torus mesh file on a floor under one point light with shadows: what "end to end" means for a
# user's scene (the file read and parsed, the BVH built, primary and shadow rays cast and shaded).
MESH_SCENE = """
name = "bench-mesh"
[camera]
position = [0.0, 2.2, 3.0]
look_at = [0.0, 0.0, 0.0]
fov = 45.0
width = {size}
height = {size}
[ambient]
intensity = 0.05
[materials.m]
ka = 0.2
kd = [0.6, 0.5, 0.4]
ks = 0.4
n = 30.0
[[objects]]
shape = "mesh"
path = "torus.ply"
material = "m"
[[objects]]
shape = "plane"
size = [8.0, 8.0]
material = "m"
translate = [0.0, -0.6, 0.0]
[[lights]]
type = "point"
position = [2.0, 3.0, 2.0]
intensity = 1.0
shadows = true
"""
FLOOR = np.array([[-4.0, -0.6, -4.0], [-4.0, -0.6, 4.0], [4.0, -0.6, 4.0], [4.0, -0.6, -4.0]], np.float32)


def write_torus(path, around: int, across: int, radius: float = 1.0, tube: float = 0.35) -> int:
    """A smooth torus of ``2 · around · across`` triangles, tilted 20°, with exact vertex normals, as binary PLY."""
    import trimesh

    u, v = np.meshgrid(np.arange(around) * 2 * np.pi / around, np.arange(across) * 2 * np.pi / across,
                       indexing="ij")
    ring = radius + tube * np.cos(v)
    points = np.stack([ring * np.cos(u), tube * np.sin(v), ring * np.sin(u)], -1).reshape(-1, 3)
    normals = np.stack([np.cos(v) * np.cos(u), np.sin(v), np.cos(v) * np.sin(u)], -1).reshape(-1, 3)
    c, s = math.cos(math.radians(20)), math.sin(math.radians(20))
    tilt = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    i, j = np.meshgrid(np.arange(around), np.arange(across), indexing="ij")
    a, b = i * across + j, (i + 1) % around * across + j
    c2, d = (i + 1) % around * across + (j + 1) % across, i * across + (j + 1) % across
    faces = np.concatenate([np.stack([a, d, b], -1).reshape(-1, 3), np.stack([b, d, c2], -1).reshape(-1, 3)])
    mesh = trimesh.Trimesh(points @ tilt.T, faces, vertex_normals=normals @ tilt.T, process=False)
    mesh.export(path)
    return len(faces)


def raw_embree(ply, batches: list, threads: int) -> None:
    """embreex alone doing the render's ray work: read the mesh file, build the BVH over it and the
    floor, cast the same primary and shadow rays on ``threads`` threads."""
    import trimesh
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    mesh = trimesh.load(ply, process=False)
    n = len(mesh.vertices)
    vertices = np.concatenate([np.asarray(mesh.vertices, np.float32), FLOOR])
    faces = np.concatenate([np.asarray(mesh.faces, np.int32), np.array([[n, n + 1, n + 2], [n, n + 2, n + 3]],
                                                                        np.int32)])
    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene, vertices, faces)

    def run(b):
        if b[0] == "intersect":
            scene.run(b[1], b[2], output=1)
        else:
            scene.run(b[1], b[2], dists=b[3], query="OCCLUDED")

    with ThreadPoolExecutor(max_workers=threads) as pool:
        list(pool.map(run, batches))


def row_raytrace_vs_embree(quick: bool, threads: int) -> Row:
    import tempfile
    from pathlib import Path

    import trimesh

    from shadecheck.raytrace import render

    size, around, across = (128, 64, 32) if quick else (512, 320, 160)
    with tempfile.TemporaryDirectory(prefix="shadecheck-bench-") as folder:
        ply = Path(folder) / "torus.ply"
        write_torus(ply, around, across)
        path = Path(folder) / "bench-mesh.toml"
        path.write_text(MESH_SCENE.format(size=size))
        scene = load_scene(path)
        geometry, batches, stats = recorded_rays(scene)
        results = []
        end_to_end, raw, read = interleaved_times([
            lambda: results.append(render(load_scene(path), threads=threads)),
            lambda: raw_embree(ply, batches, threads),
            lambda: trimesh.load(ply, process=False)], repeats=7)
        caster = _prebuilt(geometry)
        cast_only = interleaved_times([lambda: cast_batches(geometry, batches, threads, build=False, caster=caster)])[0]
    result = results[-1]
    same = (result.stats["shadow_rays"] == stats["shadow_rays"]
            and ray_count(batches) == stats["primary_rays"] + stats["shadow_rays"])
    ratio = end_to_end / raw
    sec = result.stats["seconds"]
    staged = sec["geometry"] + sec["bvh"] + sec["trace"]
    detail = (f"{size}x{size}, a {geometry.triangle_count}-triangle PLY torus on a floor, {stats['primary_rays']} "
              f"primary + {stats['shadow_rays']} shadow rays, {threads} threads: scene file to image "
              f"{end_to_end:.3f} s; embreex {raw:.3f} s (read {read:.3f} s, BVH build ≈ {raw - read - cast_only:.3f} s, "
              f"casting {cast_only:.3f} s); render stages: geometry {sec['geometry']:.3f} s, BVH {sec['bvh']:.3f} s, "
              f"trace {sec['trace']:.3f} s, outside them {max(0.0, end_to_end - staged):.3f} s"
              + ("" if same else "; WARNING: ray counts differ"))
    return Row("ray tracer end-to-end / embreex reading, building and casting the same", ratio, "x", "<= 1.5",
               ratio <= 1.5 and same, detail,
               {"render_s": end_to_end, "embree_s": raw, "read_s": read, "embree_cast_only_s": cast_only,
                "ratio_vs_cast_only": end_to_end / cast_only, "triangles": geometry.triangle_count,
                "rays": ray_count(batches), "stages": sec})


_PREBUILT: dict[int, object] = {}


def _prebuilt(geometry):
    from shadecheck.raytrace.caster import RayCaster

    if id(geometry) not in _PREBUILT:
        _PREBUILT.clear()
        _PREBUILT[id(geometry)] = RayCaster(geometry)
    return _PREBUILT[id(geometry)]


def row_thread_scaling(quick: bool) -> Row:
    size, subdiv = (128, 4) if quick else (512, 6)
    geometry, batches, _ = recorded_rays(bench_scene(size, size, subdiv))
    caster = _prebuilt(geometry)
    one, two = interleaved_times([lambda: cast_batches(geometry, batches, 1, build=False, caster=caster),
                                  lambda: cast_batches(geometry, batches, 2, build=False, caster=caster)])
    speedup = one / two
    cores = os.cpu_count() or 1
    # How many cores the 2-thread run actually got: CPU seconds per wall second (2 = both).
    c0, w0 = time.process_time(), time.perf_counter()
    cast_batches(geometry, batches, 2, build=False, caster=caster)
    busy = (time.process_time() - c0) / (time.perf_counter() - w0)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    detail = (f"embreex casting {ray_count(batches)} rays: 1 thread {one:.3f} s, 2 threads {two:.3f} s; the "
              f"2-thread run got {busy:.2f} CPU-s per s; {cores} cores, load average {load:.1f} "
              "(other processes take cores from the second thread)")
    return Row("ray casting speed-up, 2 threads vs 1", speedup, "x", ">= 1.7", speedup >= 1.7, detail,
               {"one_s": one, "two_s": two, "cores": cores, "cpu_per_wall_2_threads": busy, "load_average": load})


def trace_seconds(scene: Scene, threads: int) -> tuple[float, float, dict]:
    """Median end-to-end seconds, median seconds of tracing alone (rays + shading: the frame's
    geometry and BVH built beforehand) and the render's stats."""
    from shadecheck.raytrace import render
    from shadecheck.raytrace.renderer import prepare_frame, trace_pixels

    frame = prepare_frame(scene)
    n = scene.camera.width * scene.camera.height
    results = []
    total, trace = interleaved_times([lambda: results.append(render(scene, threads=threads)),
                                      lambda: trace_pixels(frame, 0, n, threads)])
    return total, trace, results[-1].stats


def row_triangles(quick: bool, threads: int) -> Row:
    # One sphere of 20·4^s triangles (plus the floor): s = 3 → 1 282, s = 8 → 1 310 722.
    levels = (3, 5) if quick else (3, 5, 6, 7, 8)
    size = 128 if quick else 512
    per_ray, raw = {}, {}
    for s in levels:
        scene = bench_scene(size, size, s, spheres=1)
        _, trace, stats = trace_seconds(scene, threads)
        n = stats["triangles"]
        per_ray[n] = trace / (stats["primary_rays"] + stats["shadow_rays"])
        geometry, batches, _ = recorded_rays(scene)
        caster = _prebuilt(geometry)
        t, _ = median_time(lambda: cast_batches(geometry, batches, threads, build=False, caster=caster))
        raw[n] = t / ray_count(batches)
    counts = sorted(per_ray)
    growth = per_ray[counts[-1]] / per_ray[counts[0]]
    detail = ("trace stage (casting + shading) per ray: "
              + ", ".join(f"{n} tris {per_ray[n] * 1e9:.0f} ns" for n in counts)
              + f" ({size}², one sphere and the floor, geometry and BVH built beforehand); embreex alone: "
              + ", ".join(f"{raw[n] * 1e9:.0f} ns" for n in counts)
              + f" (growth {raw[counts[-1]] / raw[counts[0]]:.2f}x)")
    return Row(f"time per ray, {counts[0]} → {counts[-1]} triangles", growth, "x growth", "<= 2", growth <= 2,
               detail, {"ns_per_ray": {str(n): per_ray[n] * 1e9 for n in counts},
                        "embree_ns_per_ray": {str(n): raw[n] * 1e9 for n in counts}})


def row_resolution(quick: bool, threads: int) -> Row:
    sizes = (32, 64, 128) if quick else (128, 256, 512)
    subdiv = 4 if quick else 6
    per_ray, end_to_end = {}, {}
    for size in sizes:
        total, trace, stats = trace_seconds(bench_scene(size, size, subdiv), threads)
        per_ray[size] = trace / (stats["primary_rays"] + stats["shadow_rays"])
        end_to_end[size] = total / stats["primary_rays"]
    growth = per_ray[sizes[-1]] / per_ray[sizes[0]]
    detail = ("trace stage per ray: " + ", ".join(f"{s}² {per_ray[s] * 1e9:.0f} ns" for s in sizes)
              + "; end to end per primary ray (fixed geometry/BVH cost spread over fewer rays): "
              + ", ".join(f"{s}² {end_to_end[s] * 1e9:.0f} ns" for s in sizes))
    return Row(f"time per ray, {sizes[0]}² → {sizes[-1]}²", growth, "x growth",
               "<= 2 (the triangle row's bound: this row has no target of its own)", growth <= 2, detail,
               {"ns_per_ray": {str(s): per_ray[s] * 1e9 for s in sizes},
                "end_to_end_ns_per_primary_ray": {str(s): end_to_end[s] * 1e9 for s in sizes}})


def row_raster_vs_gl(quick: bool) -> Row:
    from shadecheck.validation.engines import EngineUnavailable, engine_names, render_with

    size, subdiv = (128, 4) if quick else (512, 6)
    scene = bench_scene(size, size, subdiv)
    name = f"software rasterizer / GL, {size}² Phong"
    missing = [e for e in (SOFTWARE, GL) if e not in engine_names()]
    if missing:
        return Row(name, None, "x", "<= 5", None, f"unavailable: engine {', '.join(missing)} not installed")
    times = {}
    for engine in (SOFTWARE, GL):
        try:
            times[engine], _ = median_time(lambda: render_with(engine, scene, shading="phong"))
        except EngineUnavailable as exc:
            return Row(name, None, "x", "<= 5", None, f"unavailable: {engine}: {exc}")
        except Exception as exc:  # a broken engine is a row that says so, not a crashed table
            return Row(name, None, "x", "<= 5", None, f"unavailable: {engine} failed: {type(exc).__name__}: {exc}")
    ratio = times["raster"] / times["gl"]
    tris = 2 + 2 * 20 * 4 ** subdiv
    detail = f"{tris} triangles, end to end: raster {times['raster']:.3f} s, gl {times['gl']:.3f} s"
    return Row(name, ratio, "x", "<= 5", ratio <= 5, detail, {"raster_s": times["raster"], "gl_s": times["gl"]})


MEMORY_SCRIPT = r"""
import json, resource, sys, time

def peaks():
    # VmHWM: the peak resident set of this process's own address space. ru_maxrss survives
    # execve on Linux, so in a child it can report the (larger) parent's resident set.
    hwm = None
    try:
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                hwm = int(line.split()[1])
    except OSError:
        pass
    return hwm, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss

from shadecheck.scenes.loader import load_scene
from shadecheck.raytrace import render
w, samples = int(sys.argv[1]), int(sys.argv[2])
scene = load_scene("cornell").with_overrides(width=w, height=w, area_samples=samples)
before = peaks()
t0 = time.perf_counter()
result = render(scene)
seconds = time.perf_counter() - t0
after = peaks()
print(json.dumps({"hwm_kib": after[0], "maxrss_kib": after[1], "imports_hwm_kib": before[0],
                  "seconds": seconds, "shadow_rays": result.stats["shadow_rays"]}))
"""


def row_peak_memory(quick: bool) -> Row:
    size, samples = (256, 16) if quick else (1024, 64)
    name = f"peak memory, {size}² render with {samples} area samples"
    proc = subprocess.run([sys.executable, "-c", MEMORY_SCRIPT, str(size), str(samples)],
                          capture_output=True, text=True, timeout=1800)
    if proc.returncode != 0:
        return Row(name, None, "GiB", "<= 2 GiB", None, f"unavailable: the subprocess failed: {proc.stderr[-300:]}")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    kib = out["hwm_kib"] if out["hwm_kib"] is not None else out["maxrss_kib"]
    peak = kib * 1024 / GIB
    imports = (out["imports_hwm_kib"] or 0) * 1024 / GIB
    detail = (f"cornell (sampled estimator), {out['shadow_rays']} shadow rays, {out['seconds']:.1f} s, in a "
              f"subprocess: peak resident set {peak:.3f} GiB (VmHWM; {imports:.2f} GiB after the imports; "
              f"getrusage ru_maxrss {out['maxrss_kib'] * 1024 / GIB:.3f} GiB, which on Linux can carry the "
              "parent's peak across exec)")
    return Row(name, peak, "GiB", "<= 2 GiB", peak <= 2, detail,
               {"peak_gib": peak, "imports_gib": imports, "maxrss_gib": out["maxrss_kib"] * 1024 / GIB,
                "seconds": out["seconds"]})


def time_at_error(points: list[tuple[float, float]], error: float) -> float | None:
    """Seconds a method needs for ``error``: log–log interpolation of its (seconds, error) points.

    Beyond the measured range the curve is extended along its last segment; None with < 2 points.
    """
    pts = sorted((e, t) for t, e in points if e > 0)
    if len(pts) < 2:
        return None
    le = np.log([p[0] for p in pts])
    lt = np.log([p[1] for p in pts])
    x = math.log(error)
    if x <= le[0]:
        i = 0
    elif x >= le[-1]:
        i = len(pts) - 2
    else:
        i = int(np.searchsorted(le, x)) - 1
    slope = (lt[i + 1] - lt[i]) / (le[i + 1] - le[i]) if le[i + 1] != le[i] else 0.0
    return float(math.exp(lt[i] + slope * (x - le[i])))


def row_mitsuba(quick: bool, threads: int) -> Row:
    from shadecheck.raytrace import render
    from shadecheck.validation.performance.cost import relative_rmse
    from shadecheck.validation.engines import EngineUnavailable, engine_names

    size = 48 if quick else 128
    name = f"project / Mitsuba at equal error, cornell {size}², diffuse with shadows"
    target = "<= 0.5"
    if "mitsuba" not in engine_names():
        return Row(name, None, "x", target, None, "unavailable: the mitsuba engine is not installed")
    from shadecheck.validation.groundtruth import mitsuba_engine as me

    scene = load_scene("cornell").with_overrides(width=size, height=size)
    project_samples = (4, 16, 64) if quick else (4, 16, 64, 256)
    mitsuba_spp = (16, 64) if quick else (16, 64, 256, 1024)
    level_spp = mitsuba_spp[-2]  # the equal-error level: what Mitsuba reaches at 256 spp (quick: 16)
    ref_n = 512 if quick else 4096
    try:
        loaded = me.load(scene, ref_n)
    except EngineUnavailable as exc:
        return Row(name, None, "x", target, None, f"unavailable: {exc}")
    mask = ~me.emitter_pixels(scene)
    mi_ref, _ = me.render_diffuse(loaded, 7919)
    ours_ref = render(scene.with_overrides(area_estimator="analytic", area_samples=ref_n), threads=threads).image.diffuse
    images: dict = {}
    fns = []
    for spp in mitsuba_spp:
        loaded_spp = me.load(scene, spp)
        fns.append(lambda spp=spp, l=loaded_spp: images.__setitem__(("mitsuba", spp), me.render_diffuse(l, 1)[0]))
        fns.append(lambda spp=spp: me.load(scene, spp))
    for n in project_samples:
        s = scene.with_overrides(area_estimator="analytic", area_samples=n)
        fns.append(lambda n=n, s=s: images.__setitem__(("project", n), render(s, threads=threads).image.diffuse))
    # All settings of both engines take turns, so background load hits them alike.
    times = interleaved_times(fns, repeats=REPEATS)
    mitsuba_pts, mitsuba_total = [], {}
    for i, spp in enumerate(mitsuba_spp):
        t, t_load = times[2 * i], times[2 * i + 1]
        mitsuba_pts.append((t, relative_rmse(images[("mitsuba", spp)], mi_ref, mask)))
        mitsuba_total[spp] = t + t_load
    project_pts = [(t, relative_rmse(images[("project", n)], ours_ref, mask))
                   for t, n in zip(times[2 * len(mitsuba_spp):], project_samples)]
    t_mi, level = mitsuba_pts[mitsuba_spp.index(level_spp)]
    t_ours = time_at_error(project_pts, level)
    ratio = t_ours / t_mi
    ratio_total = t_ours / mitsuba_total[level_spp]
    detail = (f"equal error = Mitsuba's {level:.2%} relative RMSE at {level_spp} spp: Mitsuba {loaded.variant} "
              f"multijitter renders it in {t_mi:.3f} s (scene load not counted; {mitsuba_total[level_spp]:.3f} s "
              f"with it: ratio {ratio_total:.2f}), the project's analytic estimator in {t_ours:.3f} s end to end "
              f"(interpolated); each against its own converged image ({ref_n} samples), pixels seeing the light "
              f"left out. project (s, error): "
              + ", ".join(f"{n}: ({t:.3f}, {e:.2%})" for n, (t, e) in zip(project_samples, project_pts))
              + "; mitsuba: " + ", ".join(f"{n}: ({t:.3f}, {e:.2%})" for n, (t, e) in zip(mitsuba_spp, mitsuba_pts)))
    return Row(name, ratio, "x", target, ratio <= 0.5, detail,
               {"error_level": level, "project_s": t_ours, "mitsuba_s": t_mi,
                "mitsuba_with_load_s": mitsuba_total[level_spp], "ratio_with_load": ratio_total,
                "project": project_pts, "mitsuba": mitsuba_pts,
                "agreement_of_converged_images": relative_rmse(ours_ref, mi_ref, mask)})


# The two rasterizers the raster-gl row sets against each other.
SOFTWARE = "raster"
GL = "gl"
ROWS = BENCH_ROWS


def row_workers(quick: bool) -> Row:
    """Validation-suite wall time on 1 vs 2 local worker processes (validation.parallel.distributed)."""

    return Row(**bench_workers(quick))


def run_bench(quick: bool = False, threads: int | None = None, rows=ROWS, progress: bool = True) -> list[Row]:
    """Measure every row (``rows`` names a subset); a row that cannot run says why instead of failing."""
    from tqdm import tqdm

    threads = threads or min(2, os.cpu_count() or 1)
    makers = {
        "raytrace": lambda: row_raytrace_vs_embree(quick, threads),
        "threads": lambda: row_thread_scaling(quick),
        "triangles": lambda: row_triangles(quick, threads),
        "resolution": lambda: row_resolution(quick, threads),
        "raster-gl": lambda: row_raster_vs_gl(quick),
        "memory": lambda: row_peak_memory(quick),
        "mitsuba": lambda: row_mitsuba(quick, threads),
        "workers": lambda: row_workers(quick),
        "startup": lambda: row_startup(quick),
        "validate": lambda: row_validate_compare(quick),
        "threejs": lambda: row_threejs(quick),
        "vtk": lambda: row_vtk(quick),
        "babylon": lambda: row_babylon(quick),
        "identify": lambda: row_identify(quick),
    }
    out = []
    for key in tqdm(rows, desc="bench", unit="row", leave=False, file=sys.stderr,
                    disable=not progress or not sys.stderr.isatty()):
        try:
            out.append(makers[key]())
        except Exception as exc:  # one broken row must not hide the others
            out.append(Row(key, None, "", "", None, f"unavailable: {type(exc).__name__}: {exc}"))
    return out


def format_table(rows: list[Row], quick: bool) -> str:
    lines = [("row", "measured", "target", "met")]
    for r in rows:
        value = "—" if r.value is None else f"{r.value:.3g} {r.unit}"
        met = "n/a" if r.met is None else ("yes" if r.met else "NO")
        lines.append((r.name, value, r.target, met))
    widths = [max(len(l[i]) for l in lines) for i in range(4)]
    text = ["shadecheck bench" + (" (quick: reduced sizes, targets apply to the full run)" if quick else "")]
    text += ["  ".join(c.ljust(w) for c, w in zip(l, widths)).rstrip() for l in lines]
    text += [f"- {r.name}: {r.detail}" for r in rows]
    return "\n".join(text)


def to_dict(rows: list[Row], quick: bool) -> dict:
    return {"quick": quick, "rows": [asdict(r) for r in rows]}


def bench_workers(quick: bool = False, *, scenes: list[str] | None = None,
                  engines: tuple[str, ...] = ("raster",), shadings: tuple[str, ...] = SHADING_MODES,
                  overrides: dict | None = None, workers: tuple[int, int] = (1, 2), repeats: int | None = None,
                  target: float = 1.7) -> dict:
    """The ``shadecheck bench`` row: validation-suite wall time on 1 vs 2 local worker processes.

    Each run starts from an empty temporary store (so the references are rendered too), starts
    its pool inside the timing and pins every job to one thread (renders and OpenMP), so the
    worker processes are the only parallelism measured. The forkserver that every pool forks
    from is started once beforehand, outside both timings. Runs alternate between the worker
    counts, and the two must agree task by task (status and message) or the row is not met.

    Parameters
    ----------
    quick : bool
        Two scenes at 64×48, one run each: shows the machinery works, says nothing about the target.
    scenes : list of str, default every built-in scene (quick: spheres, cornell)
    overrides : dict, default 160×120 pixels (a run is a few seconds per worker count here)
    repeats : int, default 3 (quick: 1); the median counts

    Returns
    -------
    dict
        The fields of :class:`validation.performance.bench.Row`: ``name``, ``value`` (speed-up t₁/t₂ of the
        medians), ``unit``, ``target``, ``met``, ``detail``, ``data`` (every run's seconds).
    """
    import statistics
    import tempfile
    from multiprocessing import forkserver

    from shadecheck.scenes.loader import builtin_names
    from shadecheck.validation.parallel.distributed import run_suite_on
    from shadecheck.validation.parallel.executors import LocalExecutor, _spawn_context
    from shadecheck.validation.suite.runner import SuiteOptions, make_tasks

    if quick:
        scenes, overrides, repeats = scenes or ["spheres", "cornell"], overrides or {"width": 64, "height": 48}, 1
    tasks = make_tasks(scenes or builtin_names(), engines, shadings,
                       {"width": 160, "height": 120} if overrides is None else overrides)
    repeats = repeats or 3
    _spawn_context()
    forkserver.ensure_running()  # once per process: outside the timings, so neither run pays it
    with tempfile.TemporaryDirectory(prefix="shadecheck-bench-") as store, LocalExecutor(1, threads=1) as warm:
        # Untimed: the first run would otherwise pay alone for cold caches (imports, page cache).
        run_suite_on(tasks[:1], SuiteOptions(store=store, threads=1), warm, show_progress=False)
    seconds: dict[int, list[float]] = {n: [] for n in workers}
    outcomes = {}
    for rep in range(repeats):
        for n in workers if rep % 2 == 0 else workers[::-1]:
            with tempfile.TemporaryDirectory(prefix="shadecheck-bench-") as store:
                t0 = time.perf_counter()
                with LocalExecutor(n, threads=1) as executor:
                    results = run_suite_on(tasks, SuiteOptions(store=store, threads=1), executor,
                                           show_progress=False)
                seconds[n].append(time.perf_counter() - t0)
            outcomes[n] = [(r.status, r.message) for r in results]
    one, two = workers
    same = outcomes[one] == outcomes[two]
    median = {n: statistics.median(s) for n, s in seconds.items()}
    value = median[one] / median[two]
    cores = os.cpu_count() or 1
    detail = (f"validate suite of {len(tasks)} comparisons ({', '.join(engines)}), empty store each run: "
              f"{one} worker {median[one]:.2f} s, {two} workers {median[two]:.2f} s (median of {repeats}); "
              f"results {'identical' if same else 'DIFFER'}; {cores} cores, shared with whatever else runs")
    return {
        "name": f"validate suite speed-up, {two} local workers vs {one}", "value": value, "unit": "x",
        "target": f">= {target}", "met": bool(same and value >= target), "detail": detail,
        "data": {"seconds": {str(n): s for n, s in seconds.items()}, "tasks": len(tasks), "cores": cores,
                 "same_results": same, "best_ratio": min(seconds[one]) / min(seconds[two])},
    }
