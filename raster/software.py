"""The numpy software rasterizer: a z-buffer with flat, Gouraud and Phong shading.

Triangles are projected with the ray tracer's own pinhole camera, clipped at a near plane
(:mod:`raster.clipping`), and their coverage is sampled exactly at pixel centres — the
points that the ray tracer's one-sample-per-pixel rays pass through — with a watertight
top-left rule (:mod:`raster.coverage`). The depth test keeps the nearest fragment per pixel
(:mod:`raster.zbuffer`), then shading is deferred: each covered pixel is shaded once from
its winning triangle, with perspective-correct barycentrics of the *original* triangle
(exact ray–plane weights, so clipping never distorts interpolation).

The illumination equation is the shared one (``direct_terms`` and ``ambient_term`` from
:mod:`shading.illumination`, looked up in this module's namespace at call time), local
illumination only: no shadows. Shading modes:

* ``flat``: the face normal, evaluated once per triangle at its centroid;
* ``gouraud``: evaluated per vertex with the vertex normal, each term interpolated;
* ``phong``: the normal interpolated and renormalized per pixel, evaluated per pixel —
  the same computation as the ray tracer's ``local_only`` render at spp = 1.

Area-light sample streams: phong uses the pixel index ``i·W + j`` (the ray tracer's id at
spp = 1), gouraud the global vertex index, flat the triangle index.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from raytrace.renderer import render_settings
from scenes.geometry import TriangleGeometry, build_geometry
from scenes.model import Scene
from shading.camera import PinholeCamera
from shading.illumination import MIN_DISTANCE_FRACTION, ambient_term, direct_terms
from shading.image_io import RenderImage
from shading.lights import light_samplers
from shading.plan import RenderPlan, make_plan
from shading.result import RenderResult

from .clipping import clip_near
from .coverage import fragments, setup_triangles
from .zbuffer import DepthBuffer, depth_planes

SHADING_MODES = ("flat", "gouraud", "phong")
# The near plane, as a fraction of the scene's extent: far closer than any pixel of a
# pinhole camera can see a surface the ray tracer would miss, yet keeps 1/depth finite.
NEAR_FRACTION = 1e-6
# Light-sample elements (points × samples per point) per shading chunk, as in the ray tracer.
CHUNK_SAMPLE_ELEMENTS = 1 << 19
MIN_CHUNK_POINTS = 4096
MAX_CHUNK_POINTS = 1 << 16
NORMAL_EPSILON = 1e-6  # interpolated normals shorter than this fall back to the face normal


@dataclass
class Frame:
    """What every shading stage of one render reads (read-only after setup).

    cam_tris (F, 3, 3) float64 camera-space vertices of every triangle; world (V, 3) float64.
    """

    scene: Scene
    geometry: TriangleGeometry
    plan: RenderPlan
    camera: PinholeCamera
    samplers: list
    ambient: np.ndarray
    world: np.ndarray
    cam_tris: np.ndarray

    @property
    def samples_per_point(self) -> int:
        return sum(s.samples_per_point for s in self.samplers)

    def chunk_points(self) -> int:
        """Points per shading chunk, so (points, samples, 3) arrays stay within the budget."""
        per = CHUNK_SAMPLE_ELEMENTS // max(1, self.samples_per_point)
        return int(min(MAX_CHUNK_POINTS, max(MIN_CHUNK_POINTS, per)))


def illuminate(frame: Frame, position: np.ndarray, normal: np.ndarray, to_viewer: np.ndarray,
               material: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The shared Phong equation at M points, local illumination (every light sample visible).

    Parameters
    ----------
    position : (M, 3) float64
    normal, to_viewer : (M, 3) float32
        Unit shading normal facing the viewer and unit direction to the viewer.
    material : (M,) int
    ids : (M,) int64
        Random streams of the area-light samples.

    Returns
    -------
    ambient, diffuse, specular : (M, 3) float32
    """
    m = len(ids)
    mats = frame.geometry.materials
    plan = frame.plan
    ambient = (ambient_term(frame.ambient, mats.ka[material]) if plan.ambient
               else np.zeros((m, 3), np.float32))
    diffuse = np.zeros((m, 3), np.float32)
    specular = np.zeros((m, 3), np.float32)
    kd, ks = mats.kd[material][:, None, :], mats.ks[material][:, None, :]
    shininess = mats.n[material][:, None]
    n, v = normal[:, None, :], to_viewer[:, None, :]
    for sampler in frame.samplers:  # a handful of light batches, not a loop over points
        s = sampler.sample(position, ids)
        d, sp = direct_terms(n, v, s.to_light, s.intensity, kd, ks, shininess, specular=plan.specular)
        diffuse += d.sum(axis=1, dtype=np.float32)
        if sp is not None:
            specular += sp.sum(axis=1, dtype=np.float32)
    return ambient, diffuse, specular


def illuminate_chunked(frame: Frame, position, normal, to_viewer, material, ids):
    """:func:`illuminate` over bounded chunks of points: (M, 3, 3) float32 (term, point, rgb)."""
    out = np.zeros((3, len(ids), 3), np.float32)
    step = frame.chunk_points()
    for a in range(0, len(ids), step):
        s = slice(a, a + step)
        out[:, s] = illuminate(frame, position[s], normal[s], to_viewer[s], material[s], ids[s])
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def two_sided(normal: np.ndarray, geometric: np.ndarray, to_viewer: np.ndarray) -> np.ndarray:
    """Flip shading normals (M, 3) whose geometric normal faces away from the viewer, as the ray tracer does."""
    facing = np.einsum("ij,ij->i", geometric, to_viewer) >= 0
    return np.where(facing[:, None], normal, -normal).astype(np.float32)


def pixel_centres(pixel: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Continuous coordinates (px, py) float64 of pixel indices ``i·W + j``."""
    i, j = np.divmod(pixel, width)
    return j + 0.5, i + 0.5


def barycentrics(frame: Frame, tri: np.ndarray, px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """Perspective-correct barycentrics of the original triangles at pixel centres: (M, 3) float64.

    The ray through the pixel hits the triangle at weights proportional to the volumes
    ``D·(P_{k+1} × P_{k+2})`` (camera space, D the unnormalized ray direction): exact
    ray–plane weights, identical to interpolating with 1/depth in screen space.
    """
    cam = frame.camera
    p = frame.cam_tris[tri]  # (M, 3, 3)
    d = np.stack([(2.0 * px / cam.width - 1.0) * cam.tan_half_fov * cam.aspect,
                  (1.0 - 2.0 * py / cam.height) * cam.tan_half_fov, np.ones_like(px)], axis=-1)
    w = np.stack([np.einsum("mi,mi->m", d, np.cross(p[:, (k + 1) % 3], p[:, (k + 2) % 3])) for k in range(3)],
                 axis=-1)
    return w / w.sum(axis=1, keepdims=True)


def shade_phong(frame: Frame, pixel: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Per-pixel Phong: reconstruct the surface point as the ray tracer does and shade it.

    Returns
    -------
    (3, M, 3) float32, the ambient, diffuse and specular terms.
    """
    g = frame.geometry
    px, py = pixel_centres(pixel, frame.camera.width)
    w = barycentrics(frame, tri, px, py)
    corners = g.faces[tri]
    position = np.einsum("mk,mkc->mc", w, frame.world[corners])
    interp = np.einsum("mk,mkc->mc", w, g.vertex_normals[corners].astype(np.float64))
    length = np.linalg.norm(interp, axis=1)
    geometric = g.face_normals[tri]
    usable = g.face_smooth[tri] & (length > NORMAL_EPSILON)
    normal = np.where(usable[:, None], interp / np.where(usable, length, 1.0)[:, None], geometric)
    to_viewer = -frame.camera.directions(px, py)
    normal = two_sided(normal, geometric, to_viewer)
    return np.stack(illuminate(frame, position, normal, to_viewer, g.face_material[tri], pixel))


@dataclass
class VertexTerms:
    """Per-vertex illumination of the visible triangles, for Gouraud interpolation.

    terms : (3, E, 3) float32, ambient/diffuse/specular of E evaluations;
    corner_row : (F, 3) int64, the evaluation each visible triangle's corner uses (−1 elsewhere);
    evaluations : int, E.
    """

    terms: np.ndarray
    corner_row: np.ndarray
    evaluations: int


def vertex_terms(frame: Frame, visible: np.ndarray) -> VertexTerms:
    """Evaluate the equation at each vertex of the visible triangles, once per side it is seen from.

    A vertex is shared by triangles that may be seen from opposite sides (a silhouette of
    an open mesh), so it is evaluated with its normal flipped toward the viewer or not,
    as each triangle's geometric normal requires — at most twice, never once per corner.
    """
    g = frame.geometry
    tris = np.flatnonzero(visible)
    corners = g.faces[tris].astype(np.int64)  # (Tv, 3)
    to_cam = frame.camera.position - frame.world[corners]  # (Tv, 3, 3)
    facing = np.einsum("tc,tkc->tk", g.face_normals[tris].astype(np.float64), to_cam) >= 0
    n_vert = len(g.vertices)
    used = np.zeros((2, n_vert), bool)  # [front-facing use, back-facing use]
    used[0, corners[facing]] = True
    used[1, corners[~facing]] = True
    side, vert = np.nonzero(used)
    row = np.full((2, n_vert), -1, np.int64)
    row[side, vert] = np.arange(len(vert))
    # Materials are per object and vertices are never shared between objects, so a vertex's
    # material is that of any face using it.
    material = np.zeros(n_vert, np.int64)
    material[corners] = g.face_material[tris][:, None]
    sign = np.where(side == 0, 1.0, -1.0)[:, None]
    normal = (g.vertex_normals[vert] * sign).astype(np.float32)
    to_viewer = _unit(frame.camera.position - frame.world[vert]).astype(np.float32)
    terms = illuminate_chunked(frame, frame.world[vert], normal, to_viewer, material[vert], vert.astype(np.int64))
    corner_row = np.full((len(g.faces), 3), -1, np.int64)
    corner_row[tris] = np.where(facing, row[0, corners], row[1, corners])
    return VertexTerms(terms, corner_row, len(vert))


def face_terms(frame: Frame, visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat shading: the equation once per visible triangle, at its centroid, with its face normal.

    Returns
    -------
    terms : (3, F, 3) float32 (zero for invisible triangles)
    evaluations : int
    """
    g = frame.geometry
    tris = np.flatnonzero(visible)
    centroid = frame.world[g.faces[tris]].mean(axis=1)
    to_viewer = _unit(frame.camera.position - centroid).astype(np.float32)
    geometric = g.face_normals[tris]
    normal = two_sided(geometric, geometric, to_viewer)
    terms = np.zeros((3, len(g.faces), 3), np.float32)
    terms[:, tris] = illuminate_chunked(frame, centroid, normal, to_viewer, g.face_material[tris],
                                        tris.astype(np.int64))
    return terms, len(tris)


def rasterize(frame: Frame) -> tuple[np.ndarray, dict]:
    """Project, clip, cover and depth-test every triangle.

    Returns
    -------
    owner : (H·W,) int64, the triangle seen at each pixel centre, −1 where none
    counts : dict of triangle and fragment counts and stage seconds
    """
    cam = frame.camera
    w, h = cam.width, cam.height
    t0 = time.perf_counter()
    near = NEAR_FRACTION * frame.geometry.extent
    clipped = clip_near(frame.cam_tris, near)
    px, py = cam.camera_to_pixels(clipped.vertices.reshape(-1, 3))
    screen = setup_triangles(px.reshape(-1, 3), py.reshape(-1, 3), w, h)
    source = clipped.source[screen.index]  # original triangle of each screen triangle
    planes = depth_planes(frame.cam_tris, cam)[source]
    t1 = time.perf_counter()
    n_faces = len(frame.geometry.faces)
    zbuffer = DepthBuffer(w * h, n_faces)
    drawn = np.zeros(n_faces, bool)
    n_fragments = 0
    for frag in fragments(screen, w, h, planes):
        ids = source[frag.tri]
        zbuffer.add(frag.pixel, frag.value, ids)
        drawn[ids] = True
        n_fragments += len(ids)
    owner = zbuffer.owner()
    t2 = time.perf_counter()
    in_front = (frame.cam_tris[:, :, 2] >= near)
    counts = {
        "triangles_clipped": int((in_front.any(axis=1) & ~in_front.all(axis=1)).sum()),
        "triangles_behind": int((~in_front.any(axis=1)).sum()),
        "triangles_drawn": int(drawn.sum()),
        "fragments": n_fragments,
        "coverage_tests": int((screen.nx * screen.ny).sum()),
        "seconds": {"setup": t1 - t0, "coverage": t2 - t1},
    }
    return owner, counts


def render(scene: Scene, shading: str = "phong", progress=None) -> RenderResult:
    """Rasterize ``scene`` with local illumination.

    Parameters
    ----------
    scene : Scene
        With any overrides applied. Coverage is sampled at pixel centres only (spp is not used).
    shading : {"flat", "gouraud", "phong"}
    progress : callable, optional
        Called with the number of pixels finished after each shading chunk (H·W in total).

    Returns
    -------
    RenderResult
        Engine ``raster``; alpha is the coverage (1 where a triangle won the pixel, else 0).
    """
    if shading not in SHADING_MODES:
        raise ValueError(f"shading: expected one of {', '.join(SHADING_MODES)}, got {shading!r}")
    t_start = time.perf_counter()
    geometry = build_geometry(scene)
    plan = make_plan(scene, geometry, "raster", shadows_supported=False)
    planned = {lp.index for lp in plan.lights if lp.contributes}
    samplers = light_samplers(scene.lights, scene.render.seed, MIN_DISTANCE_FRACTION * geometry.extent,
                              include=planned)
    camera = PinholeCamera.from_scene(scene.camera)
    world = geometry.vertices.astype(np.float64)
    cam_tris = camera.to_camera_space(world)[geometry.faces] if len(geometry.faces) else np.zeros((0, 3, 3))
    frame = Frame(scene, geometry, plan, camera, samplers, np.asarray(scene.ambient, np.float32), world, cam_tris)
    t_geom = time.perf_counter()

    owner, counts = rasterize(frame)
    t_raster = time.perf_counter()

    w, h = camera.width, camera.height
    covered = np.flatnonzero(owner >= 0)
    visible = np.zeros(len(geometry.faces), bool)
    visible[owner[covered]] = True
    if shading == "gouraud":
        vterms = vertex_terms(frame, visible)
        evaluations = vterms.evaluations
    elif shading == "flat":
        fterms, evaluations = face_terms(frame, visible)
    else:
        evaluations = len(covered)
    t_vertex = time.perf_counter()

    layers = np.zeros((3, w * h, 3), np.float32)  # ambient, diffuse, specular
    step = frame.chunk_points()
    done = 0
    for a in range(0, len(covered), step):
        pixel = covered[a:a + step]
        tri = owner[pixel]
        if shading == "phong":
            layers[:, pixel] = shade_phong(frame, pixel, tri)
        elif shading == "gouraud":
            bary = barycentrics(frame, tri, *pixel_centres(pixel, w))
            rows = vterms.corner_row[tri]  # (M, 3)
            layers[:, pixel] = np.einsum("mk,tmkc->tmc", bary, vterms.terms[:, rows]).astype(np.float32)
        else:
            layers[:, pixel] = fterms[:, tri]
        if progress is not None:
            end = int(pixel[-1]) + 1
            progress(end - done)
            done = end
    if progress is not None and done < w * h:
        progress(w * h - done)
    t_end = time.perf_counter()

    ambient, diffuse, specular = (x.reshape(h, w, 3) for x in layers)
    alpha = (owner >= 0).astype(np.float32).reshape(h, w)
    image = RenderImage(beauty=ambient + diffuse + specular, ambient=ambient, diffuse=diffuse,
                        specular=specular, alpha=alpha)
    stage = counts.pop("seconds")
    stats = {
        "triangles": geometry.triangle_count,
        **counts,
        "triangles_visible": int(visible.sum()),
        "covered_pixels": int(len(covered)),
        "shading": shading,
        "shading_evaluations": int(evaluations),
        "light_samples_per_evaluation": frame.samples_per_point,
        "primary_rays": 0,
        "shadow_rays": 0,
        "seconds": {
            "geometry": t_geom - t_start, **stage,
            "vertex_or_face_shading": t_vertex - t_raster,  # gouraud: per vertex, flat: per triangle
            "pixel_shading": t_end - t_vertex,
        },
    }
    notes = list(geometry.notes)
    if scene.render.spp > 1:
        notes.append(f"raster samples each pixel at its centre only; spp = {scene.render.spp} is not used")
    return RenderResult(
        scene=scene.name, scene_hash=scene.source_hash, engine="raster", image=image,
        plan=plan.to_dict(), stats=stats, settings={**render_settings(scene, local_only=True), "shading": shading},
        seconds=t_end - t_start, notes=notes,
    )
