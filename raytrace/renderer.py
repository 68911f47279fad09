"""The ray-traced reference renderer.

Primary rays through the pixels (Embree), the shared Phong equation at every hit, shadow
rays toward every light sample that can contribute. The image is cut into chunks of whole
pixels with a fixed size, shaded on a thread pool (embreex and numpy release the GIL) and
assembled in order, so memory stays bounded and the output is bit-identical whatever the
thread count.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from shadecheck.scenes.geometry import TriangleGeometry, build_geometry
from shadecheck.scenes.model import Scene
from shadecheck.shading.area_estimators import estimator_notes, ratio_visibility, sample_weights
from shadecheck.shading.camera import PinholeCamera
from shadecheck.shading.illumination import MIN_DISTANCE_FRACTION, ambient_term, direct_terms, n_dot_l
from shadecheck.shading.image_io import RenderImage
from shadecheck.shading.samplers import light_samplers
from shadecheck.shading.plan import RenderPlan, make_plan
from shadecheck.shading.result import RenderResult
from shadecheck.shading.settings import render_settings as base_settings

from shadecheck.raytrace.caster import RayCaster
from shadecheck.raytrace.offset import offset_origins, offsets_from_corners, shadow_gap, shadow_tfar

# Light-sample elements (rays × samples per ray) per chunk: bounds the (M, K, 3) arrays.
CHUNK_SAMPLE_ELEMENTS = 1 << 19
MIN_CHUNK_RAYS = 4096
MAX_CHUNK_SAMPLE_ELEMENTS = 1 << 23  # hard cap on rays × samples per chunk, whatever MIN_CHUNK_RAYS says
MAX_CHUNK_RAYS = 1 << 15  # small enough that even a 320×240 image spreads over the threads


@dataclass
class ChunkOutput:
    """Per-pixel layers and counts of one chunk of pixels."""

    ambient: np.ndarray
    diffuse: np.ndarray
    specular: np.ndarray
    alpha: np.ndarray
    hits: int
    shadow_rays: np.ndarray  # (n_lights,) int64
    seconds: dict = field(default_factory=dict)


@dataclass
class SurfacePoints:
    """Everything the shading needs at M hit points (float32 unless noted).

    position (M, 3) float64, normal (M, 3) shading normal facing the viewer,
    geometric (M, 3) face normal facing the viewer, to_viewer (M, 3), ka/kd/ks (M, 3),
    shininess (M,), offset (M,) shadow-ray offset distance.
    """

    position: np.ndarray
    normal: np.ndarray
    geometric: np.ndarray
    to_viewer: np.ndarray
    ka: np.ndarray
    kd: np.ndarray
    ks: np.ndarray
    shininess: np.ndarray
    offset: np.ndarray


@dataclass(frozen=True)
class FaceTable:
    """Everything a hit needs from its triangle, one float32 row per face: (F, 24).

    Columns: the three vertices (0:9), their normals (9:18), the face normal (18:21), the
    shadow-ray offset (21), the material index (22, exact in float32 below 2^24) and
    smooth (23, 0 or 1). A hit then reads one contiguous row instead of ten scattered
    arrays, which is what time per ray grows with on large meshes (cache misses).
    """

    rows: np.ndarray

    @classmethod
    def build(cls, geometry: TriangleGeometry, offsets: np.ndarray | None = None) -> "FaceTable":
        """Pack ``geometry``; ``offsets`` None computes :func:`face_offsets` from the packed corners."""
        f = geometry.faces
        rows = np.empty((len(f), 24), np.float32)
        rows[:, 0:9] = np.take(geometry.vertices, f, axis=0).reshape(-1, 9)
        rows[:, 9:18] = np.take(geometry.vertex_normals, f, axis=0).reshape(-1, 9)
        rows[:, 18:21] = geometry.face_normals
        rows[:, 21] = offsets if offsets is not None else offsets_from_corners(rows[:, 0:9])
        rows[:, 22] = geometry.face_material
        rows[:, 23] = geometry.face_smooth
        return cls(rows)

    @property
    def offsets(self) -> np.ndarray:
        """(F,) float32 shadow-ray offsets (a copy)."""
        return np.ascontiguousarray(self.rows[:, 21])


def surface_points(geometry: TriangleGeometry, offsets: np.ndarray, face: np.ndarray, u: np.ndarray,
                   v: np.ndarray, ray_dirs: np.ndarray, table: FaceTable | None = None) -> SurfacePoints:
    """Reconstruct hit points from barycentrics and orient normals two-sided, toward the viewer.

    Smooth faces use the renormalized interpolated vertex normal; where that cancels to
    (nearly) zero length inside a triangle, the face normal is used instead. ``table``
    (built once per render) gives the same values as ``geometry`` and ``offsets``, faster.
    """
    if table is None:
        table = FaceTable.build(geometry, offsets)
    # np.take of whole rows: the same values as fancy indexing of each array, far fewer cache misses.
    rows = np.take(table.rows, face, axis=0)  # (M, 24)
    wu = u.astype(np.float64)
    wv = v.astype(np.float64)
    w0 = 1 - wu - wv

    def barycentric(first: int) -> list[np.ndarray]:
        # (1−u−v)·a + u·b + v·c per component, in float64, straight from the packed float32
        # columns: no (M, 3, 3) float64 copies, no einsum.
        return [w0 * rows[:, first + c] + wu * rows[:, first + 3 + c] + wv * rows[:, first + 6 + c]
                for c in range(3)]

    position = np.stack(barycentric(0), axis=1)
    geometric = np.ascontiguousarray(rows[:, 18:21])
    n = barycentric(9)
    interp = np.stack(n, axis=1)
    length = np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    usable = (rows[:, 23] > 0) & (length > 1e-6)
    normal = np.where(usable[:, None], interp / np.where(usable, length, 1.0)[:, None], geometric)
    to_viewer = -ray_dirs
    facing = np.einsum("ij,ij->i", geometric, to_viewer) >= 0
    sign = np.where(facing, 1.0, -1.0)[:, None]
    mat = rows[:, 22].astype(np.intp)
    m = geometry.materials
    return SurfacePoints(
        position=position,
        normal=(normal * sign).astype(np.float32),
        geometric=(geometric * sign).astype(np.float32),
        to_viewer=to_viewer.astype(np.float32),
        ka=np.take(m.ka, mat, axis=0), kd=np.take(m.kd, mat, axis=0), ks=np.take(m.ks, mat, axis=0),
        shininess=np.take(m.n, mat), offset=np.ascontiguousarray(rows[:, 21]),
    )


def shade_direct(points: SurfacePoints, samplers: list, ids: np.ndarray, plan: RenderPlan,
                 caster: RayCaster | None, n_lights: int):
    """Diffuse and specular sums over every light sample, with shadow rays where planned.

    Parameters
    ----------
    ids : (M,) int64
        Global primary-ray indices: the random streams of the light samples.
    caster : RayCaster or None
        None renders local illumination only (no shadow rays at all).

    Returns
    -------
    diffuse, specular : (M, 3) float32
    shadow_rays : (n_lights,) int64, shadow rays cast toward each scene light
    shadow_seconds : float
    """
    m = len(ids)
    diffuse = np.zeros((m, 3), np.float32)
    specular = np.zeros((m, 3), np.float32)
    counts = np.zeros(n_lights, np.int64)
    shadow_seconds = 0.0
    normal = points.normal[:, None, :]
    shadow_lights = {lp.index for lp in plan.lights if lp.shadow_rays}
    for sampler in samplers:
        analytic = getattr(sampler, "analytic", False)
        if analytic:
            # Lambert's closed form for the unshadowed diffuse term (shading.area_estimators).
            irradiance = sampler.irradiance(points.position, points.normal) if plan.diffuse else None
            if sampler.samples_per_point == 0:  # no shadows, no specular: nothing to sample
                if irradiance is not None:
                    diffuse += points.kd * irradiance
                continue
            if irradiance is not None and not plan.specular and caster is not None and sampler.index in shadow_lights:
                # Only the shadow ratio is needed: the lean visibility pass, no sampled intensities.
                t0 = time.perf_counter()
                origins = offset_origins(points.position, points.geometric, points.offset)
                ratio, rays = sampler.visible_fraction(points.position, points.normal, points.geometric, origins,
                                                       ids, caster.occluded, shadow_gap)
                diffuse += points.kd * (irradiance * ratio[:, None])
                counts[sampler.index] += rays
                shadow_seconds += time.perf_counter() - t0
                continue
        s = sampler.sample(points.position, ids)
        incident = s.intensity
        visible = None
        casts = np.array([i in shadow_lights for i in s.light_index]) & s.shadows
        if caster is not None and casts.any():
            t0 = time.perf_counter()
            lit_side = n_dot_l(normal, s.to_light) > 0
            # Behind the geometric plane, the shaded side cannot see the light: dark, no ray needed.
            above = n_dot_l(points.geometric[:, None, :], s.to_light) > 0
            brightest = np.maximum(np.maximum(incident[..., 0], incident[..., 1]), incident[..., 2])
            want = lit_side & casts[None, :] & (brightest > 0)
            need_ray = want & above
            # Flat indices and np.take: the same rays as 2-D fancy indexing, gathered faster.
            flat = np.flatnonzero(need_ray)
            pi, ki = np.divmod(flat, need_ray.shape[1])
            origins = offset_origins(np.take(points.position, pi, axis=0), np.take(points.geometric, pi, axis=0),
                                     np.take(points.offset, pi))
            dist = np.take(s.distance.reshape(-1), flat)
            blocked = caster.occluded(origins, np.take(s.to_light.reshape(-1, 3), flat, axis=0),
                                      shadow_tfar(origins, dist))
            visible = ~(want & ~above)
            visible.reshape(-1)[flat[blocked]] = False
            incident = np.where(visible[..., None], incident, np.float32(0))
            counts += np.bincount(s.light_index[ki], minlength=n_lights)
            shadow_seconds += time.perf_counter() - t0
        if analytic:
            if irradiance is not None:
                if visible is not None:  # the ratio estimator: E · Σ w·V / Σ w
                    weight = sample_weights(s.intensity, n_dot_l(normal, s.to_light))
                    irradiance = irradiance * ratio_visibility(weight, visible)[:, None]
                diffuse += points.kd * irradiance
            if plan.specular:  # no closed form for the Phong lobe: it stays sampled
                _, sp = direct_terms(normal, points.to_viewer[:, None, :], s.to_light, incident,
                                     points.kd[:, None, :], points.ks[:, None, :], points.shininess[:, None])
                specular += sp.sum(axis=1, dtype=np.float32)
            continue
        d, sp = direct_terms(normal, points.to_viewer[:, None, :], s.to_light, incident,
                             points.kd[:, None, :], points.ks[:, None, :], points.shininess[:, None],
                             specular=plan.specular)
        # One sample per point (delta lights): its value is the sum, exactly; no reduction needed.
        diffuse += d[:, 0] if d.shape[1] == 1 else d.sum(axis=1, dtype=np.float32)
        if sp is not None:
            specular += sp[:, 0] if sp.shape[1] == 1 else sp.sum(axis=1, dtype=np.float32)
    return diffuse, specular, counts, shadow_seconds


class _Tracer:
    """The state one render shares across chunks (read-only while chunks run)."""

    def __init__(self, scene: Scene, geometry: TriangleGeometry, plan: RenderPlan):
        self.scene = scene
        self.geometry = geometry
        self.plan = plan
        self.camera = PinholeCamera.from_scene(scene.camera)
        self.caster = RayCaster(geometry)
        # Embree builds the BVH on the first query; do it here, once, so that the chunks'
        # threads never race to build it and the "bvh" stage time is the build's.
        self.caster.intersect(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32))
        self.faces = FaceTable.build(geometry)
        self.offsets = self.faces.offsets  # = face_offsets(geometry), from the packed corners
        planned = {lp.index for lp in plan.lights if lp.contributes}
        self.samplers = light_samplers(scene.lights, scene.render.seed,
                                       MIN_DISTANCE_FRACTION * geometry.extent, include=planned,
                                       area_estimator=scene.render.area_estimator)
        shadowed = {lp.index for lp in plan.lights if lp.shadow_rays}
        for sampler in self.samplers:
            if getattr(sampler, "analytic", False):  # it samples only for shadows or highlights
                sampler.samples_per_point = sampler.samples_needed(sampler.index in shadowed, plan.specular)
        self.notes = estimator_notes(scene.lights, scene.render.area_estimator)
        self.ambient = np.asarray(scene.ambient, np.float32)

    def chunk(self, first: int, stop: int) -> ChunkOutput:
        spp = self.plan.spp
        n_pix = stop - first
        t0 = time.perf_counter()
        px, py = self.camera.sample_positions(first, stop, spp, self.plan.seed)
        dirs = self.camera.directions(px, py)
        origins = np.broadcast_to(self.camera.position.astype(np.float32), dirs.shape)
        hits = self.caster.intersect(origins, dirs)
        t1 = time.perf_counter()
        hit = hits.face >= 0
        idx = np.nonzero(hit)[0]
        rays = n_pix * spp
        amb = np.zeros((rays, 3), np.float32)
        dif = np.zeros((rays, 3), np.float32)
        spe = np.zeros((rays, 3), np.float32)
        counts = np.zeros(len(self.scene.lights), np.int64)
        shadow_s = 0.0
        if idx.size:
            pts = surface_points(self.geometry, self.offsets, hits.face[idx], hits.u[idx], hits.v[idx], dirs[idx],
                                 self.faces)
            if self.plan.ambient:
                amb[idx] = ambient_term(self.ambient, pts.ka)
            if self.samplers:
                ids = first * spp + idx.astype(np.int64)
                d, s, counts, shadow_s = shade_direct(pts, self.samplers, ids, self.plan, self.caster,
                                                      len(self.scene.lights))
                dif[idx], spe[idx] = d, s
        t2 = time.perf_counter()

        def per_pixel(x):
            if spp == 1:  # the mean of one float32 sample is that sample, exactly
                return x.reshape(n_pix, -1)
            return x.reshape(n_pix, spp, -1).mean(axis=1, dtype=np.float64).astype(np.float32)

        return ChunkOutput(
            per_pixel(amb), per_pixel(dif), per_pixel(spe),
            hit.reshape(n_pix, spp).mean(axis=1).astype(np.float32),
            int(idx.size), counts,
            {"intersect": t1 - t0, "shade": t2 - t1 - shadow_s, "shadow": shadow_s},
        )


def chunk_ranges(n_pixels: int, spp: int, samples_per_ray: int) -> list[tuple[int, int]]:
    """Fixed pixel ranges, sized so a chunk's light-sample arrays stay within the budget."""
    rays = min(MAX_CHUNK_RAYS, max(MIN_CHUNK_RAYS, CHUNK_SAMPLE_ELEMENTS // max(1, samples_per_ray)))
    # MIN_CHUNK_RAYS must not override memory: at 65,536 area samples per ray a 4,096-ray
    # chunk would hold (4096, 65536, 3) arrays of gigabytes each.
    rays = max(1, min(rays, MAX_CHUNK_SAMPLE_ELEMENTS // max(1, samples_per_ray)))
    pixels = max(1, rays // spp)
    return [(a, min(a + pixels, n_pixels)) for a in range(0, n_pixels, pixels)]


@dataclass
class Frame:
    """What one render shares between its pixel ranges: geometry, plan, tracer and chunk grid.

    ``ranges`` is the fixed chunk grid of the whole image; every pixel range is traced in
    exactly these chunks, which is what makes a tiled render bit-identical to a whole one.
    """

    geometry: TriangleGeometry
    plan: RenderPlan
    tracer: _Tracer
    samples_per_ray: int
    ranges: list[tuple[int, int]]
    seconds: dict  # {"geometry", "bvh"}


@dataclass
class PixelBlock:
    """The traced layers of the pixels ``first … stop − 1`` (row-major) and their counts.

    ambient, diffuse, specular (P, 3) float32, alpha (P,) float32 with P = stop − first;
    shadow_rays (n_lights,) int64; seconds sums the per-chunk stage times.
    """

    first: int
    stop: int
    ambient: np.ndarray
    diffuse: np.ndarray
    specular: np.ndarray
    alpha: np.ndarray
    hits: int
    shadow_rays: np.ndarray
    chunks: int
    seconds: dict


def prepare_frame(scene: Scene, local_only: bool = False) -> Frame:
    """Build the geometry, plan, BVH and chunk grid of ``scene`` (nothing traced yet)."""
    t0 = time.perf_counter()
    geometry = build_geometry(scene)
    plan = make_plan(scene, geometry, "raytrace", shadows_supported=not local_only,
                     area_estimator=scene.render.area_estimator)
    t1 = time.perf_counter()
    tracer = _Tracer(scene, geometry, plan)
    t2 = time.perf_counter()
    samples_per_ray = sum(s.samples_per_point for s in tracer.samplers)  # 0: nothing sampled
    ranges = chunk_ranges(scene.camera.width * scene.camera.height, plan.spp, samples_per_ray)
    return Frame(geometry, plan, tracer, samples_per_ray, ranges, {"geometry": t1 - t0, "bvh": t2 - t1})


def trace_pixels(frame: Frame, first: int, stop: int, threads: int, progress=None) -> PixelBlock:
    """Trace pixels ``first … stop − 1`` in the frame's chunks (clipped to the range) on ``threads`` threads."""
    ranges = [(max(a, first), min(b, stop)) for a, b in frame.ranges if a < stop and b > first]
    n_pix = stop - first
    layers = {name: np.zeros((n_pix, 3), np.float32) for name in ("ambient", "diffuse", "specular")}
    alpha = np.zeros(n_pix, np.float32)
    shadow_counts = np.zeros(len(frame.tracer.scene.lights), np.int64)
    stage = {"intersect": 0.0, "shade": 0.0, "shadow": 0.0}
    hits = 0
    with ThreadPoolExecutor(max_workers=threads) as pool:
        for (a, b), out in zip(ranges, pool.map(lambda r: frame.tracer.chunk(*r), ranges)):
            a, b = a - first, b - first
            layers["ambient"][a:b], layers["diffuse"][a:b], layers["specular"][a:b] = out.ambient, out.diffuse, out.specular
            alpha[a:b] = out.alpha
            shadow_counts += out.shadow_rays
            hits += out.hits
            for k in stage:
                stage[k] += out.seconds[k]
            if progress is not None:
                progress(b - a)
    return PixelBlock(first, stop, layers["ambient"], layers["diffuse"], layers["specular"], alpha,
                      hits, shadow_counts, len(ranges), stage)


def render(scene: Scene, *, threads: int | None = None, local_only: bool = False,
           progress=None) -> RenderResult:
    """Render the reference image of ``scene``.

    Parameters
    ----------
    scene : Scene
        With any command-line overrides already applied (:meth:`Scene.with_overrides`).
    threads : int, optional
        Worker threads (default: the number of cores). The output does not depend on it.
    local_only : bool
        Local illumination only, as a rasterizer sees it: the plan casts no shadow rays.
    progress : callable, optional
        Called with the number of pixels finished after each chunk.

    Returns
    -------
    RenderResult
        Engine ``raytrace``; stats count primary rays, hits and shadow rays per light.
    """
    t_start = time.perf_counter()
    frame = prepare_frame(scene, local_only)
    t_bvh = time.perf_counter()
    workers = threads or os.cpu_count() or 1
    block = trace_pixels(frame, 0, scene.camera.width * scene.camera.height, workers, progress)
    t_end = time.perf_counter()
    seconds = {"geometry": frame.seconds["geometry"], "bvh": frame.seconds["bvh"], "trace": t_end - t_bvh}
    return frame_result(scene, frame.plan.to_dict(), frame.geometry.triangle_count,
                        frame.samples_per_ray if frame.tracer.samplers else 0,
                        list(frame.geometry.notes) + frame.tracer.notes,
                        block, workers, seconds, t_end - t_start, local_only)


def frame_result(scene: Scene, plan: dict, triangles: int, light_samples_per_hit: int, notes: list[str],
                 block: PixelBlock, threads: int, seconds: dict, wall: float,
                 local_only: bool = False) -> RenderResult:
    """The :class:`RenderResult` of a whole image traced as ``block`` (pixels 0 … W·H − 1).

    ``seconds`` holds the wall-clock ``geometry``, ``bvh`` and ``trace`` stage times.
    """
    w, h = scene.camera.width, scene.camera.height
    layers = {"ambient": block.ambient, "diffuse": block.diffuse, "specular": block.specular}
    beauty = layers["ambient"] + layers["diffuse"] + layers["specular"]
    image = RenderImage(
        beauty=beauty.reshape(h, w, 3), ambient=layers["ambient"].reshape(h, w, 3),
        diffuse=layers["diffuse"].reshape(h, w, 3), specular=layers["specular"].reshape(h, w, 3),
        alpha=block.alpha.reshape(h, w),
    )
    shadow_counts, stage = block.shadow_rays, block.seconds
    stats = {
        "primary_rays": w * h * plan["spp"],
        "hits": block.hits,
        "shadow_rays": int(shadow_counts.sum()),
        "shadow_rays_per_light": [int(c) for c in shadow_counts],
        "light_samples_per_hit": light_samples_per_hit,
        "triangles": triangles,
        "threads": threads,
        "chunks": block.chunks,
        "seconds": {
            "geometry": seconds["geometry"], "bvh": seconds["bvh"], "trace": seconds["trace"],
            # summed over threads, so they can add up to more than the wall-clock trace time
            "intersect_thread": stage["intersect"], "shade_thread": stage["shade"],
            "shadow_thread": stage["shadow"],
        },
    }
    return RenderResult(
        scene=scene.name, scene_hash=scene.source_hash, engine="raytrace", image=image,
        plan=plan, stats=stats, settings=render_settings(scene, local_only),
        seconds=wall, notes=notes,
    )


# Bump whenever a change to the ray tracer changes its pixels: stored references made by an
# older version then read as stale ("settings changed: renderer_version 1 → 2") instead of
# being trusted.
RENDERER_VERSION = 1


def render_settings(scene: Scene, local_only: bool = False) -> dict:
    """The ray tracer's settings: :func:`shading.settings.render_settings` and its version
    (part of a reference's key)."""
    return {"renderer_version": RENDERER_VERSION, **base_settings(scene, local_only)}
