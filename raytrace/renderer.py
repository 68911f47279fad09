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
from dataclasses import dataclass, field, replace
from typing import Callable, Protocol

import numpy as np

from shadecheck.scenes.geometry import TriangleGeometry
from shadecheck.scenes.limits import MAX_PIXEL_SAMPLE_ELEMENTS
from shadecheck.scenes.conventions import CONVENTIONS
from shadecheck.scenes.model import RasterConventions, Scene
from shadecheck.shading.area_estimators import estimator_notes
from shadecheck.shading.camera import PinholeCamera
from shadecheck.shading.image_io import RenderImage
from shadecheck.shading.plan import RenderPlan
from shadecheck.shading.result import RenderResult
from shadecheck.shading.shade import SurfacePoints
from shadecheck.shading.settings import render_settings as base_settings
from shadecheck.shading.setup import RenderSetup, render_setup

from shadecheck.raytrace.caster import RayCaster
from shadecheck.raytrace.edge_ties import edge_distance_image, tie_candidates
from shadecheck.raytrace.snapping import exact_barycentrics, snapped_vertices, window_front
from shadecheck.raytrace.model_reference import ModelShading
from shadecheck.raytrace.offset import face_offsets, offset_origins, shadow_gap, shadow_tfar

# Light-sample elements (rays × samples per ray) per chunk: bounds the (M, K, 3) arrays.
CHUNK_SAMPLE_ELEMENTS = 1 << 19
MIN_CHUNK_RAYS = 4096
# Hard cap on rays × samples per chunk, whatever MIN_CHUNK_RAYS says; a scene whose one pixel exceeds it
# (spp × light samples) is refused when loaded (scenes.limits), so every chunk keeps within it.
MAX_CHUNK_SAMPLE_ELEMENTS = MAX_PIXEL_SAMPLE_ELEMENTS
MAX_CHUNK_RAYS = 1 << 15  # small enough that even a 320×240 image spreads over the threads


@dataclass
class ChunkOutput:
    """Per-pixel layers (name → (P, 3) float32, :func:`layer_names`) and counts of one chunk of pixels."""

    layers: dict
    alpha: np.ndarray
    hits: int
    shadow_rays: np.ndarray  # (n_lights,) int64
    seconds: dict = field(default_factory=dict)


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
        """Pack ``geometry``; ``offsets`` None computes :func:`face_offsets`."""
        f = geometry.faces
        rows = np.empty((len(f), 24), np.float32)
        for k in range(3):  # per corner: (F, 3) gathers written straight into their columns
            corner = f[:, k]
            rows[:, 3 * k:3 * k + 3] = np.take(geometry.vertices, corner, axis=0)
            rows[:, 9 + 3 * k:12 + 3 * k] = np.take(geometry.vertex_normals, corner, axis=0)
        rows[:, 18:21] = geometry.face_normals
        rows[:, 21] = offsets if offsets is not None else face_offsets(geometry)
        rows[:, 22] = geometry.face_material
        rows[:, 23] = geometry.face_smooth
        return cls(rows)

    @property
    def offsets(self) -> np.ndarray:
        """(F,) float32 shadow-ray offsets (a copy)."""
        return np.ascontiguousarray(self.rows[:, 21])


def surface_points(geometry: TriangleGeometry, offsets: np.ndarray, face: np.ndarray, u: np.ndarray,
                   v: np.ndarray, ray_dirs: np.ndarray, *, table: FaceTable | None = None,
                   weights: np.ndarray | None = None) -> SurfacePoints:
    """Reconstruct hit points from barycentrics and orient normals two-sided, toward the viewer.

    Smooth faces use the renormalized interpolated vertex normal; where that cancels to
    (nearly) zero length inside a triangle, the face normal is used instead. ``table``
    (built once per render) gives the same values as ``geometry`` and ``offsets``, faster.
    ``weights`` (3, M) float64 replaces the hit's barycentrics (1 − u − v, u, v) — the
    screen-space weights of a model reference; V is still −ray direction.
    """
    if table is None:
        table = FaceTable.build(geometry, offsets)
    # np.take of whole rows: the same values as fancy indexing of each array, far fewer cache misses.
    rows = np.take(table.rows, face, axis=0)  # (M, 24)
    if weights is None:
        wu = u.astype(np.float64)
        wv = v.astype(np.float64)
        w0 = 1 - wu - wv
    else:
        w0, wu, wv = weights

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
    return SurfacePoints(
        position=position,
        normal=(normal * sign).astype(np.float32),
        geometric=(geometric * sign).astype(np.float32),
        to_viewer=to_viewer.astype(np.float32),
        material=rows[:, 22].astype(np.intp),
        offset=np.ascontiguousarray(rows[:, 21]),
    )


class RayVisibility:
    """Shadow rays for :meth:`shading.shade.Shader.shade`: scale-free offsets, Embree occlusion."""

    def __init__(self, caster: RayCaster):
        self.caster = caster

    def occluded(self, points: SurfacePoints, point: np.ndarray, to_light: np.ndarray,
                 distance: np.ndarray) -> np.ndarray:
        origins = offset_origins(np.take(points.position, point, axis=0), np.take(points.geometric, point, axis=0),
                                 np.take(points.offset, point))
        return self.caster.occluded(origins, to_light, shadow_tfar(origins, distance))

    def visible_fraction(self, sampler, points: SurfacePoints, ids: np.ndarray) -> tuple[np.ndarray, int]:
        origins = offset_origins(points.position, points.geometric, points.offset)
        return sampler.visible_fraction(points.position, points.normal, points.geometric, origins, ids,
                                        occluded=self.caster.occluded, gap=shadow_gap)


class Caster(Protocol):
    """What the tracer casts rays with: :class:`raytrace.caster.RayCaster` or a hook's wrapper of it."""

    def intersect(self, origins: np.ndarray, directions: np.ndarray):
        """The closest hits of rays (N, 3) float32: ``face`` (N,) (−1: none), ``u``, ``v``."""

    def occluded(self, origins: np.ndarray, directions: np.ndarray, tfar: np.ndarray) -> np.ndarray:
        """(N,) bool: whether each ray is blocked before ``tfar``."""


# Given the render's caster (BVH built), the caster its rays go through instead: a tool that
# records or counts rays wraps it (validation.performance.bench.recorded_rays).
CasterHook = Callable[[RayCaster], Caster]


class _Tracer:
    """The state one render shares across chunks (read-only while chunks run).

    ``mode`` None traces the reference of the physical model (per-pixel Phong, shadows as
    planned); a shading mode traces what a rasterizer in that mode should compute
    (:mod:`raytrace.model_reference`) under the scene's pipeline conventions.
    """

    def __init__(self, setup: RenderSetup, mode: str | None = None, caster_hook: CasterHook | None = None):
        scene, geometry, plan = setup.scene, setup.geometry, setup.plan
        self.scene = scene
        self.geometry = geometry
        self.plan = plan
        self.camera = setup.camera
        # A model reference under subpixel_bits casts against the snapped triangles (raytrace.snapping)
        # and interpolates the original attributes (self.faces) with the hit's weights.
        grid = scene.raster.forms.grid
        self.bits = grid.subpixel_bits if mode is not None else None
        self.exact_weights = self.bits is not None and grid.weights_exact
        caster = RayCaster(geometry if self.bits is None else snapped_geometry(geometry, self.camera, self.bits))
        # Embree builds the BVH on the first query; do it here, once, so that the chunks'
        # threads never race to build it and the "bvh" stage time is the build's.
        caster.intersect(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32))
        # Every primary and shadow ray of the render goes through this one caster (the hook's, if given).
        self.caster = caster if caster_hook is None else caster_hook(caster)
        self.faces = FaceTable.build(geometry)
        self.offsets = self.faces.offsets  # = face_offsets(geometry)
        self.samplers = setup.samplers
        self.notes = estimator_notes(scene.lights, scene.render.area_estimator, scene.raster.forms.equation.inverse_power)
        self.shader = setup.shader
        self.layers = layer_names(plan)
        self.model = None
        if mode is not None:
            # facing = "winding" under a grid: each triangle's side is its snapped window winding's (a GPU's
            # gl_FrontFacing), which snapping can turn against its face normal on slivers.
            sides = (window_front(self.camera, geometry.vertices, geometry.faces, geometry.face_normals, self.bits,
                                  geometry.extent)
                     if self.bits is not None and grid.winding_sides else None)
            self.model = ModelShading(geometry, self.shader, self.camera, mode, scene.raster.forms.evaluation,
                                      self.layers,
                                      sides=sides)
            self.layers = self.model.columns + ("edge_distance",)
            self.edges = self._edge_distances()

    def _edge_distances(self) -> np.ndarray:
        """(H·W,) float32 :func:`raytrace.edge_ties.edge_distance_image` of the triangles that can show.

        One cast through every pixel centre finds them (the chunks then read their pixels' values).
        """
        cam = self.camera
        px, py = cam.sample_positions(0, cam.width * cam.height, 1, 0)
        dirs = cam.directions(px, py)
        hit = self.caster.intersect(np.broadcast_to(cam.position.astype(np.float32), dirs.shape), dirs).face
        g = self.geometry
        faces = g.faces[tie_candidates(cam, g.vertices, g.faces, hit, g.extent)]
        return edge_distance_image(cam, g.vertices, faces, self.bits, g.extent)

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
        layers = {name: np.zeros((rays, LAYER_CHANNELS.get(name, 3)), np.float32) for name in self.layers}
        counts = np.zeros(len(self.scene.lights), np.int64)
        shadow_s = 0.0
        if idx.size and self.model is not None:
            ids = first * spp + idx.astype(np.int64)

            def surface(face, u, v, d, weights):
                pts = surface_points(self.geometry, self.offsets, face, u, v, d, table=self.faces, weights=weights)
                if self.bits is not None and not self.exact_weights:  # off the snapped ray: V toward it, as a GPU's
                    pts.to_viewer = (self.camera.position - pts.position)
                    pts.to_viewer = (pts.to_viewer / np.linalg.norm(pts.to_viewer, axis=1, keepdims=True)
                                     ).astype(np.float32)
                return pts

            u, v = hits.u[idx], hits.v[idx]
            if self.exact_weights:  # coverage from the snapped triangle, weights from the original one
                u, v = exact_barycentrics(self.geometry.vertices, self.geometry.faces, hits.face[idx],
                                          self.camera.position, dirs[idx])
            values = self.model.shade(hits.face[idx], u, v, dirs[idx], ids, surface)
            for name, value in zip(self.model.columns, values):
                layers[name][idx] = value
        elif idx.size and self.model is None:
            pts = surface_points(self.geometry, self.offsets, hits.face[idx], hits.u[idx], hits.v[idx], dirs[idx],
                                 table=self.faces)
            ids = first * spp + idx.astype(np.int64)
            shaded = self.shader.shade(pts, ids, RayVisibility(self.caster))
            for name in self.layers:
                layers[name][idx] = getattr(shaded, name)
            counts, shadow_s = shaded.shadow_rays, shaded.shadow_seconds
        if self.model is not None:  # every pixel, hit or not: a tie has two sides
            layers["edge_distance"][:, 0] = self.edges[first:stop]
        t2 = time.perf_counter()

        def per_pixel(x):
            if spp == 1:  # the mean of one float32 sample is that sample, exactly
                return x.reshape(n_pix, -1)
            return x.reshape(n_pix, spp, -1).mean(axis=1, dtype=np.float64).astype(np.float32)

        return ChunkOutput(
            {name: per_pixel(x) for name, x in layers.items()},
            hit.reshape(n_pix, spp).mean(axis=1).astype(np.float32),
            int(idx.size), counts,
            {"intersect": t1 - t0, "shade": t2 - t1 - shadow_s, "shadow": shadow_s},
        )


def snapped_geometry(geometry: TriangleGeometry, camera: PinholeCamera, bits: int) -> TriangleGeometry:
    """``geometry`` with its vertices moved onto the 2^−bits px grid of ``camera`` (:mod:`raytrace.snapping`)."""
    moved = snapped_vertices(camera, geometry.vertices, bits, geometry.extent)
    return replace(geometry, vertices=moved.astype(np.float32))


LAYER_CHANNELS = {"edge_distance": 1}  # every other layer is RGB


def layer_names(plan: RenderPlan) -> tuple[str, ...]:
    """The term layers a render has: ambient, diffuse, specular, and depth_cue when the plan has fog."""
    return ("ambient", "diffuse", "specular") + (("depth_cue",) if plan.depth_cue else ())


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

    @property
    def scene(self) -> Scene:
        """The scene traced: the one given, or its :func:`model_scene` for a model reference."""
        return self.tracer.scene

    def summary(self) -> "FrameSummary":
        """What the result of a render of this frame reports about it, whoever traced its pixels."""
        return FrameSummary(self.plan.to_dict(), self.geometry.triangle_count, self.samples_per_ray,
                            list(self.geometry.notes) + list(self.tracer.notes))


@dataclass(frozen=True)
class FrameSummary:
    """The frame's part of a :class:`RenderResult` (plain data, so a tile can carry it between processes).

    plan : :meth:`shading.plan.RenderPlan.to_dict`; triangles; light_samples_per_hit (0: nothing
    sampled); notes : geometry notes, then the tracer's (estimators).
    """

    plan: dict
    triangles: int
    light_samples_per_hit: int
    notes: list[str]


@dataclass
class PixelBlock:
    """The traced layers of the pixels ``first … stop − 1`` (row-major) and their counts.

    layers: name → (P, 3) float32 (:func:`layer_names`), alpha (P,) float32 with
    P = stop − first; shadow_rays (n_lights,) int64; seconds sums the per-chunk stage times.
    """

    first: int
    stop: int
    layers: dict
    alpha: np.ndarray
    hits: int
    shadow_rays: np.ndarray
    chunks: int
    seconds: dict


def fixed_area_samples(scene: Scene, shading: str | None) -> bool:
    """Whether area lights are sampled on the fixed lattice: only in a model reference whose pipeline does."""
    return shading is not None and scene.raster.forms.evaluation.fixed_area_samples


def model_scene(scene: Scene, shading: str | None) -> Scene:
    """The scene a reference is traced for: a model reference (``shading`` set) samples pixel centres only."""
    return scene if shading is None or scene.render.spp == 1 else scene.with_overrides(spp=1)


def prepare_frame(scene: Scene, local_only: bool = False, shading: str | None = None, *,
                  caster_hook: CasterHook | None = None) -> Frame:
    """Build the geometry, plan, BVH and chunk grid of ``scene`` (nothing traced yet).

    ``shading`` set: the model reference of that rasterizer mode (local illumination, one ray
    per pixel centre): the frame traces :func:`model_scene` of ``scene`` (``Frame.scene``), made
    here and nowhere else. ``caster_hook`` wraps the caster every ray of the render goes
    through (called once, after the BVH is built; see :data:`CasterHook`).
    """
    scene = model_scene(scene, shading)
    t0 = time.perf_counter()
    # A model reference samples area lights as the rasterizer under test does (its convention).
    setup = render_setup(scene, "raytrace", shadows_supported=not local_only and shading is None,
                         area_estimator="sampled" if shading is not None else scene.render.area_estimator,
                         fixed_area_samples=fixed_area_samples(scene, shading))
    t1 = time.perf_counter()
    tracer = _Tracer(setup, shading, caster_hook)
    t2 = time.perf_counter()
    samples_per_ray = setup.samples_per_point  # 0: nothing sampled
    ranges = chunk_ranges(scene.camera.width * scene.camera.height, setup.plan.spp, samples_per_ray)
    return Frame(setup.geometry, setup.plan, tracer, samples_per_ray, ranges, {"geometry": t1 - t0, "bvh": t2 - t1})


def trace_pixels(frame: Frame, first: int, stop: int, threads: int, progress=None) -> PixelBlock:
    """Trace pixels ``first … stop − 1`` in the frame's chunks (clipped to the range) on ``threads`` threads."""
    ranges = [(max(a, first), min(b, stop)) for a, b in frame.ranges if a < stop and b > first]
    n_pix = stop - first
    layers = {name: np.zeros((n_pix, LAYER_CHANNELS.get(name, 3)), np.float32) for name in frame.tracer.layers}
    alpha = np.zeros(n_pix, np.float32)
    shadow_counts = np.zeros(len(frame.tracer.scene.lights), np.int64)
    stage = {"intersect": 0.0, "shade": 0.0, "shadow": 0.0}
    hits = 0
    with ThreadPoolExecutor(max_workers=threads) as pool:
        for (a, b), out in zip(ranges, pool.map(lambda r: frame.tracer.chunk(*r), ranges)):
            a, b = a - first, b - first
            for name, layer in layers.items():
                layer[a:b] = out.layers[name]
            alpha[a:b] = out.alpha
            shadow_counts += out.shadow_rays
            hits += out.hits
            for k in stage:
                stage[k] += out.seconds[k]
            if progress is not None:
                progress(b - a)
    return PixelBlock(first, stop, layers, alpha, hits, shadow_counts, len(ranges), stage)


def render(scene: Scene, *, threads: int | None = None, local_only: bool = False,
           progress=None, shading: str | None = None) -> RenderResult:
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
    shading : {"flat", "gouraud", "phong"}, optional
        Trace what a rasterizer in that mode should compute, under ``scene.raster``'s pipeline
        conventions (:mod:`raytrace.model_reference`): local illumination at the pixel
        centres (spp 1), the sampled area-light estimator. None: the physical reference.

    Returns
    -------
    RenderResult
        Engine ``raytrace``; stats count primary rays, hits and shadow rays per light.
    """
    t_start = time.perf_counter()
    local_only = local_only or shading is not None
    frame = prepare_frame(scene, local_only, shading)
    scene = frame.scene
    t_bvh = time.perf_counter()
    workers = threads or os.cpu_count() or 1
    block = trace_pixels(frame, 0, scene.camera.width * scene.camera.height, workers, progress)
    t_end = time.perf_counter()
    seconds = {"geometry": frame.seconds["geometry"], "bvh": frame.seconds["bvh"], "trace": t_end - t_bvh}
    return frame_result(scene, frame.summary(), block, threads=workers, seconds=seconds, wall=t_end - t_start,
                        local_only=local_only, shading=shading)


def frame_result(scene: Scene, summary: FrameSummary, block: PixelBlock, *, threads: int, seconds: dict,
                 wall: float, local_only: bool = False, shading: str | None = None) -> RenderResult:
    """The :class:`RenderResult` of a whole image traced as ``block`` (pixels 0 … W·H − 1).

    ``summary`` is the frame's (:meth:`Frame.summary`); ``seconds`` holds the wall-clock
    ``geometry``, ``bvh`` and ``trace`` stage times and ``wall`` the whole render's.
    """
    plan, notes = summary.plan, summary.notes
    w, h = scene.camera.width, scene.camera.height
    layers = {k: v.reshape(h, w, -1) for k, v in block.layers.items()}
    beauty = layers.pop("beauty", None)  # a model reference with vertex clamping: not the sum of the layers
    edges = layers.pop("edge_distance", None)
    image = RenderImage.from_layers(layers, block.alpha.reshape(h, w))
    if edges is not None:
        image.edge_distance = edges[..., 0]
    if beauty is not None:
        image.beauty = beauty
        notes = list(notes) + ["clamp = vertex: the beauty is interpolated from clamped vertex colours; "
                               "the term layers are not clamped"]
    shadow_counts, stage = block.shadow_rays, block.seconds
    stats = {
        "primary_rays": w * h * plan["spp"],
        "hits": block.hits,
        "shadow_rays": int(shadow_counts.sum()),
        "shadow_rays_per_light": [int(c) for c in shadow_counts],
        "light_samples_per_hit": summary.light_samples_per_hit,
        "triangles": summary.triangles,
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
        plan=plan, stats=stats, settings=render_settings(scene, local_only, shading),
        seconds=wall, notes=notes,
    )


# Bump whenever a change to the ray tracer changes its pixels: stored references made by an
# older version then read as stale ("settings changed: renderer_version 1 → 2") instead of
# being trusted.
RENDERER_VERSION = 2  # 2: edge_distance on both sides of every edge (raytrace.edge_ties)


def render_settings(scene: Scene, local_only: bool = False, shading: str | None = None) -> dict:
    """The ray tracer's settings: :func:`shading.settings.render_settings`, its version and, for a
    model reference, the mode and conventions (part of a reference's key).

    A Phong model reference under the default conventions computes exactly the local
    reference at spp 1, so it gets that key (and shares its stored file).
    """
    if shading is not None:
        scene = model_scene(scene, shading)
        local_only = True
    settings = {"renderer_version": RENDERER_VERSION, **base_settings(scene, local_only)}
    if shading is not None and not (shading == "phong" and scene.raster.values() == RasterConventions().values()):
        # Without a grid (subpixel_bits unset) the sub-pixel conventions do not apply: not part of the key.
        conv = scene.raster.values()
        if conv["subpixel_bits"] is None:
            conv.pop("subpixel_bits")
            conv.pop("subpixel_weights")
            conv.pop("facing")  # the window winding is the face normal's side where nothing is snapped
        settings["model"] = {"shading": shading, **conv}
    elif shading is None and not scene.raster.equation_is_textbook:
        # The truth computes the pipeline's own equation (a profile's): its conventions are in its key.
        settings["equation"] = {k: v for k, v in scene.raster.equation().items() if v != CONVENTIONS[k].default}
    return settings
