"""The numpy software rasterizer: a z-buffer with flat, Gouraud and Phong shading.

Triangles are projected with the ray tracer's own pinhole camera, clipped at a near plane
(:mod:`raster.clipping`), and their coverage is sampled exactly at pixel centres — the
points that the ray tracer's one-sample-per-pixel rays pass through — with a watertight
top-left rule (:mod:`raster.coverage`). The depth test keeps the nearest fragment per pixel
(:mod:`raster.zbuffer`). Shading is deferred: each covered pixel is shaded once, from its
winning triangle, with perspective-correct weights of the *original* triangle
(:mod:`raster.interpolation`: exact ray–plane weights, so clipping never distorts them).

The illumination equation is the shared one (:class:`shading.shade.Shader`, which sums
:mod:`shading.illumination`'s terms over the light samples), local illumination only: no
shadows. Shading modes:

* ``flat``: the face normal, evaluated once per triangle at its centroid (or, with
  ``flat = "provoking"``, the triangle's last vertex with its vertex normal);
* ``gouraud``: evaluated per vertex with the vertex normal, each term interpolated;
* ``phong``: the normal interpolated and renormalized per pixel, evaluated per pixel —
  the same computation as the ray tracer's ``local_only`` render at spp = 1.

The scene's pipeline conventions (``[raster]``) are honoured: ``interpolation = "screen"``
interpolates linearly in the image plane (weights a_k ∝ b_k·z_k from the perspective ones),
``clamp = "vertex"`` clamps each vertex's (or flat triangle's) beauty to [0, 1] before it is
interpolated, ``viewer = "infinite"`` takes V = −forward everywhere, ``flat = "fragment"`` lights
flat mode at every pixel with the face normal (:func:`shade_phong` with ``face_normal``), and
``depth_cue_at = "fragment"`` cues the interpolated gouraud (or flat) layers per pixel
(:func:`fragment_depth_cue`). The equation's own conventions (kd/π, Fresnel, falloff …) are the
shared :class:`shading.shade.Shader`'s.

Normals are two-sided like the ray tracer's: where the geometric normal faces away from
the viewer (seen from the pixel, vertex or centroid being shaded), both are flipped.
Area-light sample streams: phong uses the pixel index ``i·W + j`` (the ray tracer's id at
spp = 1), gouraud the global vertex index, flat the triangle index.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from shadecheck.scenes.conventions import SHADING_MODES
from shadecheck.scenes.forms import EvaluationForm
from shadecheck.scenes.geometry import TriangleGeometry
from shadecheck.scenes.model import Scene
from shadecheck.shading.camera import NEAR_FRACTION, PinholeCamera
from shadecheck.shading.illumination import apply_depth_cue, clamped_color
from shadecheck.shading.image_io import RenderImage
from shadecheck.shading.plan import RenderPlan
from shadecheck.shading.result import RenderResult
from shadecheck.shading.settings import rasterizer_settings
from shadecheck.shading.setup import render_setup
from shadecheck.shading.shade import Shader, SurfacePoints

from shadecheck.raster.clipping import clip_near
from shadecheck.raster.conventions import convention_notes
from shadecheck.raster.coverage import fragments, setup_triangles
from shadecheck.raster.snapping import snap_window, snapped_corners
from shadecheck.raster.interpolation import RaySetup, dot_ray, toward_viewer
from shadecheck.raster.zbuffer import DepthBuffer, depth_planes

# Light-sample elements (points × samples per point) per shading chunk, as in the ray tracer.
CHUNK_SAMPLE_ELEMENTS = 1 << 19
MIN_CHUNK_POINTS = 4096
MAX_CHUNK_POINTS = 1 << 16
TRIANGLE_CHUNK = 1 << 18  # triangles set up at once: bounds the per-triangle temporaries
NORMAL_EPSILON = 1e-6  # interpolated normals shorter than this fall back to the face normal
EDGE_TOLERANCE_PX = 1e-3  # pixel centres this close to an edge may show either triangle (exact ties)


@dataclass
class Frame:
    """What every stage of one render reads (read-only after setup).

    world : (V, 3) float64 vertices; corners : (3, F) int64 vertex index of each corner;
    cam : (3, 3, F) float64 camera-space vertices (component, corner, triangle).
    """

    scene: Scene
    geometry: TriangleGeometry
    plan: RenderPlan
    camera: PinholeCamera
    samplers: list
    shader: Shader
    layers: tuple[str, ...]  # the term layers: ambient, diffuse, specular (and depth_cue)
    world: np.ndarray
    corners: np.ndarray
    cam: np.ndarray
    weight_cam: np.ndarray | None = None  # subpixel_weights = "exact": the unsnapped corners the weights use
    side_normals: np.ndarray | None = None  # (F, 3): the normals whose side toward the eye is each triangle's

    @classmethod
    def build(cls, scene: Scene) -> "Frame":
        # Shader as this module names it: the mutation tests plant a broken equation here.
        setup = render_setup(scene, "raster", fixed_area_samples=scene.raster.forms.evaluation.fixed_area_samples,
                             shader=Shader)
        geometry, plan, camera = setup.geometry, setup.plan, setup.camera
        world = geometry.vertices.astype(np.float64)
        corners = np.ascontiguousarray(geometry.faces.T, dtype=np.int64)
        cam_vertices = np.ascontiguousarray(camera.to_camera_space(world).T)  # (3, V)
        layers = ("ambient", "diffuse", "specular") + (("depth_cue",) if plan.depth_cue else ())
        cam = np.take(cam_vertices, corners, axis=1)
        weight_cam = None
        grid = scene.raster.forms.grid
        if grid.snapped:  # coverage and depth of the snapped triangles
            if grid.weights_exact:
                weight_cam = cam  # … and the weights of the unsnapped ones
            unsnapped = cam
            cam = snapped_corners(cam, camera, grid.subpixel_bits, NEAR_FRACTION * geometry.extent)
        sides = geometry.face_normals
        if grid.winding_sides:
            sides = sides * winding_turned(unsnapped, cam)[:, None]  # gl_FrontFacing of the snapped triangle
        return cls(scene, geometry, plan, camera, setup.samplers, setup.shader, layers, world, corners, cam,
                   weight_cam, sides.astype(np.float32))

    @property
    def evaluation(self) -> EvaluationForm:
        """Where and how this scene's pipeline evaluates the equation (decoded once, :mod:`scenes.forms`)."""
        return self.scene.raster.forms.evaluation

    @property
    def both_sides(self) -> bool:
        """Two-sided lighting (``lit_sides = "both"``): a back face's normal is turned toward the viewer."""
        return not self.evaluation.front_only

    @property
    def samples_per_point(self) -> int:
        return sum(s.samples_per_point for s in self.samplers)

    def lobe_viewer(self, toward_eye: np.ndarray) -> np.ndarray:
        """The V of the highlight: ``toward_eye`` (M, 3), or −forward for an infinite viewer."""
        if self.evaluation.infinite_viewer:
            return np.broadcast_to(-self.camera.forward, toward_eye.shape).astype(np.float32)
        return toward_eye

    def clamps(self, shading: str) -> bool:
        """Whether vertex (or flat triangle) colours are clamped: ``clamp = "vertex"`` in a mode that has them."""
        return self.evaluation.clamps(shading)

    def clamped(self, terms: Terms, shading: str) -> Terms:
        """``terms`` plus, where :meth:`clamps`, their beauty clamped to [0, 1] (interpolated as a layer)."""
        if not self.clamps(shading):
            return terms
        return terms + (clamped_color(*terms[:3], terms[3] if len(terms) > 3 else None,
                                      self.evaluation.clamp_terms),)

    def per_pixel(self, shading: str) -> bool:
        """Whether the mode evaluates the equation at every pixel: phong, and flat under ``flat = "fragment"``."""
        return self.evaluation.per_pixel(shading)

    def fragment_cue(self, shading: str) -> bool:
        """``depth_cue_at = "fragment"`` in a mode with vertex or triangle colours: the cue is applied per pixel."""
        return self.evaluation.fragment_cue(shading, self.shader.depth_cue is not None)

    def chunk_points(self) -> int:
        """Points per shading chunk, so (points, samples, 3) arrays stay within the budget."""
        per = CHUNK_SAMPLE_ELEMENTS // max(1, self.samples_per_point)
        return int(min(MAX_CHUNK_POINTS, max(MIN_CHUNK_POINTS, per)))


Terms = tuple[np.ndarray, ...]  # one (M, 3) float32 array per layer of Frame.layers


def illuminate(frame: Frame, position: np.ndarray, normal: np.ndarray, to_viewer: np.ndarray,
               material: np.ndarray, ids: np.ndarray, *, depth_cue: bool = True) -> Terms:
    """The shared equation at M points, local illumination (every light sample visible).

    Parameters
    ----------
    position : (M, 3) float64
    normal, to_viewer : (M, 3) float32
        Unit shading normal facing the viewer and unit direction to the viewer.
    material : (M,) int
    ids : (M,) int64
        Random streams of the area-light samples.
    depth_cue : bool
        False: un-cued terms (the mode cues per fragment, :func:`fragment_depth_cue`).

    Returns
    -------
    One (M, 3) float32 array per layer of ``frame.layers``.
    """
    points = SurfacePoints(position, normal, normal, to_viewer, np.asarray(material, np.intp))
    shaded = frame.shader.shade(points, ids, depth_cue=depth_cue)
    return tuple(getattr(shaded, name) for name in frame.layers)


def illuminate_chunked(frame: Frame, position, normal, to_viewer, material, ids, *, depth_cue: bool = True) -> Terms:
    """:func:`illuminate` over bounded chunks of points."""
    out = [np.zeros((len(ids), 3), np.float32) for _ in frame.layers]
    step = frame.chunk_points()
    for a in range(0, len(ids), step):
        s = slice(a, a + step)
        for layer, term in zip(out, illuminate(frame, position[s], normal[s], to_viewer[s], material[s], ids[s],
                                               depth_cue=depth_cue)):
            layer[s] = term
    return tuple(out)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def winding_turned(unsnapped: np.ndarray, snapped: np.ndarray) -> np.ndarray:
    """``facing = "winding"``: −1 for the triangles whose snapped window winding is the other than their
    unsnapped one (snapping turned a sliver over), else +1: (F,) float64.

    Both from camera-space corners (3 components, 3 corners, F), the eye at the origin: a triangle's
    winding seen from the eye is the side of its plane the eye is on. Corners behind the near plane
    are not moved, so a clipped triangle keeps its side.
    """
    def eye_side(c):
        e1, e2 = c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]
        n = np.cross(e1.T, e2.T)  # (F, 3)
        return np.einsum("fc,fc->f", n, -c[:, 0].T)

    return np.where((eye_side(unsnapped) > 0) == (eye_side(snapped) > 0), 1.0, -1.0)


def two_sided(normal: np.ndarray, geometric: np.ndarray, to_viewer: np.ndarray, *, both: bool = True) -> np.ndarray:
    """Flip shading normals (M, 3) whose geometric normal faces away from the viewer, as the ray tracer does.

    ``both = False`` (``lit_sides = "front"``, one-sided lighting): the normals as given, back faces too.
    """
    if not both:
        return normal.astype(np.float32)
    facing = np.einsum("ij,ij->i", geometric, to_viewer) >= 0  # the ray tracer's own expression
    return np.where(facing[:, None], normal, -normal).astype(np.float32)


def pixel_centres(pixel: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Continuous coordinates (px, py) float64 of pixel indices ``i·W + j``."""
    i, j = np.divmod(pixel, width)
    return j + 0.5, i + 0.5


@dataclass
class VisibleTriangles:
    """The triangles that won at least one pixel, with their ray coefficients.

    tris : (Tv,) int64 triangle indices; row : (F,) int64 their row here (−1 for the rest);
    rays : RaySetup of those triangles; normal_map : (3, 3, Tv) interpolated normal × denominator.
    """

    tris: np.ndarray
    row: np.ndarray
    rays: RaySetup
    normal_map: np.ndarray | None

    @classmethod
    def from_owner(cls, frame: Frame, owner: np.ndarray, with_normals: bool) -> "VisibleTriangles":
        g = frame.geometry
        seen = np.zeros(len(g.faces), bool)
        seen[owner[owner >= 0]] = True
        tris = np.flatnonzero(seen)
        row = np.full(len(g.faces), -1, np.int64)
        row[tris] = np.arange(len(tris))
        rays = RaySetup.from_vertices(np.take(frame.cam if frame.weight_cam is None else frame.weight_cam, tris, axis=2))
        normal_map = None
        if with_normals:
            normals = np.ascontiguousarray(g.vertex_normals.T, dtype=np.float64)  # (3, V)
            normal_map = rays.linear_map(np.take(normals, frame.corners[:, tris], axis=1))
        return cls(tris, row, rays, normal_map)


def barycentrics(frame: Frame, vis: VisibleTriangles, tri: np.ndarray, px: np.ndarray,
                 py: np.ndarray) -> np.ndarray:
    """Perspective-correct barycentrics (3, M) float64 of the original triangles at pixel coordinates."""
    dx, dy = frame.camera.image_plane(px, py)
    return vis.rays.weights(vis.row[tri], dx, dy)[0]


def shade_phong(frame: Frame, vis: VisibleTriangles, pixel: np.ndarray, tri: np.ndarray,
                face_normal: bool = False) -> Terms:
    """Per-pixel Phong: reconstruct the surface point as the ray tracer does and shade it.

    The point is where the pixel's ray meets the triangle's plane; the normal is the
    interpolated vertex normal, renormalized (the face normal where it is flat or cancels), or
    with ``face_normal`` (``flat = "fragment"``, three.js's flatShading) the face normal.
    """
    g, cam = frame.geometry, frame.camera
    rows = vis.row[tri]
    dx, dy = cam.image_plane(*pixel_centres(pixel, cam.width))
    d = cam.ray_components(dx, dy)
    geometric = np.take(g.face_normals, tri, axis=0)
    side = np.take(frame.side_normals, tri, axis=0)  # whose side toward the eye is lit (facing)
    if frame.evaluation.screen_interpolation:
        return _shade_phong_screen(frame, vis, pixel, tri, dx=dx, dy=dy, d=d, geometric=geometric,
                                   face_normal=face_normal, side=side)
    denom = dot_ray(vis.rays.total, rows, dx, dy)
    z = vis.rays.depth(rows, denom)  # forward depth of the ray–plane hit
    position = np.stack([cam.position[c] + z * d[c] for c in range(3)], axis=1)
    if face_normal:
        to_viewer = toward_viewer(d)
        normal = two_sided(geometric, side, to_viewer, both=frame.both_sides)
        return illuminate(frame, position, normal, frame.lobe_viewer(to_viewer), g.face_material[tri], pixel)
    scaled = dot_ray(vis.normal_map, rows, dx, dy)  # (3, M): interpolated normal × denom
    scaled_len = np.sqrt(scaled[0] * scaled[0] + scaled[1] * scaled[1] + scaled[2] * scaled[2])
    usable = g.face_smooth[tri] & (scaled_len > NORMAL_EPSILON * np.abs(denom))
    inv = np.where(usable, np.sign(denom) / np.where(usable, scaled_len, 1.0), 0.0)
    normal = np.where(usable[:, None], (scaled * inv).T, geometric)
    to_viewer = toward_viewer(d)
    if frame.scene.raster.forms.grid.weights_snapped:
        # the snapped triangle's weights on the original corners
        position, to_viewer = snapped_surface(frame, vis, tri, dx, dy)
    normal = two_sided(normal, side, to_viewer, both=frame.both_sides)
    return illuminate(frame, position, normal, frame.lobe_viewer(to_viewer), g.face_material[tri], pixel)


def snapped_surface(frame: Frame, vis: VisibleTriangles, tri: np.ndarray, dx: np.ndarray,
                    dy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Under ``subpixel_bits``: the original corners interpolated with the snapped triangle's weights, as a
    vertex shader's position output is, and V toward that point: (M, 3) float64 and (M, 3) float32."""
    w = vis.rays.weights(vis.row[tri], dx, dy)[0]
    corners = frame.corners[:, tri]
    position = sum(w[k][:, None] * frame.world[corners[k]] for k in range(3))
    return position, _unit(frame.camera.position - position).astype(np.float32)


def _shade_phong_screen(frame: Frame, vis: VisibleTriangles, pixel, tri, *, dx, dy, d, geometric,
                        face_normal: bool = False, side: np.ndarray | None = None) -> Terms:
    """Phong with position and normal interpolated linearly in the image plane (the lecture's scanline)."""
    g = frame.geometry
    a = screen_weights(frame, tri, vis.rays.weights(vis.row[tri], dx, dy)[0])  # (3, M)
    corners = frame.corners[:, tri]  # (3, M) vertex indices
    position = sum(a[k][:, None] * frame.world[corners[k]] for k in range(3))
    if face_normal:
        normal = geometric
    else:
        interp = sum(a[k][:, None] * g.vertex_normals[corners[k]].astype(np.float64) for k in range(3))
        length = np.sqrt((interp * interp).sum(axis=1))
        usable = g.face_smooth[tri] & (length > NORMAL_EPSILON)
        normal = np.where(usable[:, None], interp / np.where(usable, length, 1.0)[:, None], geometric)
    normal = two_sided(normal, geometric if side is None else side, toward_viewer(d),  # the side: the pixel's ray
                       both=frame.both_sides)
    to_viewer = frame.lobe_viewer(_unit(frame.camera.position - position).astype(np.float32))
    return illuminate(frame, position, normal, to_viewer, g.face_material[tri], pixel)


@dataclass
class VertexTerms:
    """Per-vertex illumination of the visible triangles, for Gouraud interpolation.

    terms : (3·T, E) float32, the T layers (3 channels each) of E evaluations,
    one contiguous row per channel so that gathering and weighting run along E;
    corner_row : (Tv, 3) int64, the evaluation each corner of each visible triangle uses;
    evaluations : int, E.
    """

    terms: np.ndarray
    corner_row: np.ndarray
    evaluations: int


def vertex_terms(frame: Frame, vis: VisibleTriangles) -> VertexTerms:
    """Evaluate the equation at each vertex of the visible triangles, once per side it is seen from.

    A vertex is shared by triangles that may be seen from opposite sides (a silhouette of
    an open mesh), so it is evaluated with its normal flipped toward the viewer or not,
    as each triangle's geometric normal requires — at most twice, never once per corner.
    """
    g = frame.geometry
    tris = vis.tris
    corners = frame.corners[:, tris].T  # (Tv, 3)
    to_cam = frame.camera.position - frame.world[corners]  # (Tv, 3, 3)
    facing = np.einsum("tc,tkc->tk", frame.side_normals[tris].astype(np.float64), to_cam) >= 0
    facing |= not frame.both_sides  # lit_sides = "front": every corner lit with its normal as given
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
    to_viewer = frame.lobe_viewer(_unit(frame.camera.position - frame.world[vert]).astype(np.float32))
    terms = illuminate_chunked(frame, frame.world[vert], normal, to_viewer, material[vert], vert.astype(np.int64),
                               depth_cue=not frame.fragment_cue("gouraud"))
    corner_row = np.where(facing, row[0, corners], row[1, corners])
    return VertexTerms(_term_table(frame.clamped(terms, "gouraud")), corner_row, len(vert))


def _term_table(terms: Terms) -> np.ndarray:
    """T (E, 3) terms as one (3·T, E) table: row 3·t + c is channel c of term t."""
    return np.ascontiguousarray(np.concatenate([t.T for t in terms]))


def _table_terms(table: np.ndarray) -> Terms:
    """(3·T, M) table back to T (M, 3) float32 terms."""
    table = table.astype(np.float32, copy=False)
    return tuple(table[3 * t:3 * t + 3].T for t in range(len(table) // 3))


def screen_weights(frame: Frame, tri: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Screen-space (image-plane linear) weights (3, M) from perspective-correct ones: a_k ∝ b_k·z_k."""
    a = bary * np.take(frame.cam[2], tri, axis=1)  # camera depth of each corner
    return a / a.sum(axis=0)


def shade_gouraud(frame: Frame, vis: VisibleTriangles, vterms: VertexTerms, pixel: np.ndarray,
                  tri: np.ndarray) -> Terms:
    """Each term interpolated (in float64, perspective-correctly or in screen space) from the corners."""
    bary = barycentrics(frame, vis, tri, *pixel_centres(pixel, frame.camera.width))  # (3, M)
    if frame.evaluation.screen_interpolation:
        bary = screen_weights(frame, tri, bary)
    rows = vterms.corner_row[vis.row[tri]]  # (M, 3)
    return _table_terms(sum(np.take(vterms.terms, rows[:, k], axis=1) * bary[k] for k in range(3)))


def face_terms(frame: Frame, vis: VisibleTriangles) -> np.ndarray:
    """Flat shading: the equation once per visible triangle, at its centroid with its face normal
    (or at its provoking vertex).

    Returns
    -------
    (3·T, Tv) float32, the layers per row of ``vis`` (see :func:`_term_table`).
    """
    g = frame.geometry
    tris = vis.tris
    geometric = g.face_normals[tris]
    if frame.evaluation.flat_at_provoking("flat"):  # OpenGL: the last vertex's colour, its own normal
        vert = frame.corners[2, tris]
        point, normal, ids = frame.world[vert], g.vertex_normals[vert], vert.astype(np.int64)
    else:
        point, normal, ids = frame.world[frame.corners[:, tris].T].mean(axis=1), geometric, tris.astype(np.int64)
    toward_eye = _unit(frame.camera.position - point).astype(np.float32)
    # The side is the triangle's (its face normal against the eye); the highlight's V is the convention's.
    facing = np.einsum("ij,ij->i", frame.side_normals[tris], toward_eye) >= 0
    facing |= not frame.both_sides  # lit_sides = "front": the normal as given
    normal = np.where(facing[:, None], normal, -normal).astype(np.float32)
    terms = illuminate_chunked(frame, point, normal, frame.lobe_viewer(toward_eye), g.face_material[tris], ids,
                               depth_cue=not frame.fragment_cue("flat"))
    return _term_table(frame.clamped(terms, "flat"))


def pixel_positions(frame: Frame, vis: VisibleTriangles, pixel: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """The surface point (M, 3) float64 seen at each pixel centre, as the mode interpolates it: the ray–plane
    hit (perspective-correct) or the image-plane-linear blend of the corners (``interpolation = "screen"``)."""
    cam = frame.camera
    dx, dy = cam.image_plane(*pixel_centres(pixel, cam.width))
    rows = vis.row[tri]
    if frame.evaluation.screen_interpolation:
        a = screen_weights(frame, tri, vis.rays.weights(rows, dx, dy)[0])
        corners = frame.corners[:, tri]
        return sum(a[k][:, None] * frame.world[corners[k]] for k in range(3))
    d = cam.ray_components(dx, dy)
    z = vis.rays.depth(rows, dot_ray(vis.rays.total, rows, dx, dy))
    return np.stack([cam.position[c] + z * d[c] for c in range(3)], axis=1)


def fragment_depth_cue(frame: Frame, vis: VisibleTriangles, pixel: np.ndarray, tri: np.ndarray,
                       terms: Terms) -> Terms:
    """``depth_cue_at = "fragment"``: the depth cue at each pixel's point applied to its interpolated, un-cued
    layers (and to the interpolated clamped beauty), as three.js's fog_fragment does after the lighting."""
    f = frame.shader.depth_cue_weight(pixel_positions(frame, vis, pixel, tri))
    ambient, diffuse, specular, cue = apply_depth_cue(terms[0], terms[1], terms[2], f,
                                                      frame.shader.depth_cue.color)
    out = (ambient, diffuse, specular, cue)
    if len(terms) > 4:  # the clamped beauty
        out += (((terms[4] * f[:, None]) + cue).astype(np.float32),)
    return out


def rasterize(frame: Frame) -> tuple[np.ndarray, dict]:
    """Clip, project, cover and depth-test every triangle, a bounded chunk of triangles at a time.

    Returns
    -------
    owner : (H·W,) int64, the triangle seen at each pixel centre, −1 where none
    counts : dict of triangle and fragment counts and stage seconds
    """
    cam = frame.camera
    w, h = cam.width, cam.height
    n_faces = len(frame.geometry.faces)
    near = NEAR_FRACTION * frame.geometry.extent
    zbuffer = DepthBuffer(w * h, n_faces)
    drawn = np.zeros(n_faces, bool)
    n_fragments = n_tests = 0
    seconds = {"setup": 0.0, "coverage": 0.0}
    # The depth test is a commutative minimum, so chunking changes no pixel.
    for first in range(0, n_faces, TRIANGLE_CHUNK):
        t0 = time.perf_counter()
        part = frame.cam[:, :, first:first + TRIANGLE_CHUNK]
        clipped = clip_near(part, near)
        v = clipped.vertices
        px, py = cam.camera_to_pixels(v.reshape(3, -1).T)  # the camera's own projection, corner-major
        if frame.scene.raster.subpixel_bits is not None:  # the GPU's fixed-point window coordinates
            px, py = (snap_window(c, frame.scene.raster.subpixel_bits) for c in (px, py))
        n = v.shape[2]
        screen = setup_triangles(px.reshape(3, n), py.reshape(3, n), w, h)
        source = clipped.source[screen.index]  # triangle of each screen triangle, within the chunk
        planes = depth_planes(RaySetup.from_vertices(np.take(part, source, axis=2)), cam)
        source = source + first
        n_tests += int((screen.nx * screen.ny).sum())
        t1 = time.perf_counter()
        for frag in fragments(screen, w, h, planes, ids=source):
            zbuffer.add(frag.pixel, frag.value, frag.tri)
            drawn[frag.tri] = True
            n_fragments += len(frag.tri)
        seconds["setup"] += t1 - t0
        seconds["coverage"] += time.perf_counter() - t1
    in_front = (frame.cam[2] >= near).sum(axis=0)
    counts = {
        "triangles_clipped": int(((in_front > 0) & (in_front < 3)).sum()),
        "triangles_behind": int((in_front == 0).sum()),
        "triangles_drawn": int(drawn.sum()),
        "fragments": n_fragments,
        "coverage_tests": n_tests,
        "seconds": seconds,
    }
    return zbuffer.owner(), counts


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
    frame = Frame.build(scene)
    geometry, camera = frame.geometry, frame.camera
    t_geom = time.perf_counter()

    owner, counts = rasterize(frame)
    t_raster = time.perf_counter()

    w, h = camera.width, camera.height
    covered = np.flatnonzero(owner >= 0)
    vis = VisibleTriangles.from_owner(frame, owner, with_normals=shading == "phong")
    per_pixel = frame.per_pixel(shading)
    fragment_cue = frame.fragment_cue(shading)
    if per_pixel:
        evaluations = len(covered)
    elif shading == "gouraud":
        vterms = vertex_terms(frame, vis)
        evaluations = vterms.evaluations
    else:
        fterms = face_terms(frame, vis)
        evaluations = len(vis.tris)
    t_prepare = time.perf_counter()

    clamp_fragment = frame.evaluation.clamp_fragment
    columns = frame.layers + (("beauty",) if frame.clamps(shading) or clamp_fragment else ())
    layers = [np.zeros((w * h, 3), np.float32) for _ in columns]
    step = frame.chunk_points()
    done = 0
    for a in range(0, len(covered), step):
        pixel = covered[a:a + step]
        tri = owner[pixel]
        if shading == "phong":
            terms = shade_phong(frame, vis, pixel, tri)
        elif per_pixel:  # flat = "fragment"
            terms = shade_phong(frame, vis, pixel, tri, face_normal=True)
        elif shading == "gouraud":
            terms = shade_gouraud(frame, vis, vterms, pixel, tri)
        else:
            terms = _table_terms(np.take(fterms, vis.row[tri], axis=1))
        if fragment_cue:
            terms = fragment_depth_cue(frame, vis, pixel, tri, terms)
        if clamp_fragment:  # clamp = "fragment": the pixel's colour, after interpolation and its depth cue
            terms = terms + (clamped_color(*terms[:3], terms[3] if len(terms) > 3 else None,
                                           frame.evaluation.clamp_terms),)
        for layer, term in zip(layers, terms):
            layer[pixel] = term
        if progress is not None:
            end = int(pixel[-1]) + 1
            progress(end - done)
            done = end
    if progress is not None and done < w * h:
        progress(w * h - done)
    t_end = time.perf_counter()

    alpha = (owner >= 0).astype(np.float32).reshape(h, w)
    planes = {name: x.reshape(h, w, 3) for name, x in zip(columns, layers)}
    beauty = planes.pop("beauty", None)
    image = RenderImage.from_layers(planes, alpha)
    if beauty is not None:  # interpolated from clamped vertex colours: not the sum of the layers
        image.beauty = beauty
    stage = counts.pop("seconds")
    stats = {
        "triangles": geometry.triangle_count,
        **counts,
        "triangles_visible": int(len(vis.tris)),
        "covered_pixels": int(len(covered)),
        "shading": shading,
        "shading_evaluations": int(evaluations),
        "light_samples_per_evaluation": frame.samples_per_point,
        "primary_rays": 0,
        "shadow_rays": 0,
        # Coverage and weights are float64 at the exact pixel centres: only true ties are ambiguous.
        "edge_tolerance_px": EDGE_TOLERANCE_PX,
        "seconds": {
            "geometry": t_geom - t_start, **stage,
            "prepare": t_prepare - t_raster,  # visible set; gouraud: per vertex, flat: per triangle
            "pixel_shading": t_end - t_prepare,
        },
    }
    notes = list(geometry.notes) + convention_notes(scene, shading)
    if scene.render.spp > 1:
        notes.append(f"raster samples each pixel at its centre only; spp = {scene.render.spp} is not used")
    return RenderResult(
        scene=scene.name, scene_hash=scene.source_hash, engine="raster", image=image,
        plan=frame.plan.to_dict(), stats=stats,
        settings=rasterizer_settings(scene, shading),
        seconds=t_end - t_start, notes=notes,
    )
