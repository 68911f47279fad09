"""What a rasterizer in a given shading mode and pipeline convention should compute, by ray tracing.

The reference a rasterizer is judged by: at every pixel centre, the triangle Embree finds and
the equation evaluated where the mode says (the shared :class:`shading.shade.Shader`, local
illumination, with the rasterizers' light-sample streams), combined as the conventions say:

* ``phong``: per pixel, the interpolated normal renormalized (as the ray tracer always does);
* ``gouraud``: at the hit triangle's three vertices (vertex normal, flipped toward the viewer
  with the triangle as every hit is, V from the vertex, streams = vertex index), each term
  interpolated with the hit's barycentrics;
* ``flat``: once per triangle — at its centroid with its face normal (streams = triangle
  index), or (``flat = "provoking"``) at its last vertex with that vertex's normal (streams =
  vertex index), as OpenGL's provoking vertex; or (``flat = "fragment"``, three.js's
  flatShading) per pixel at the hit with the hit triangle's face normal facing the viewer.

``facing = "winding"`` (with ``subpixel_bits``): each hit is lit on the side of its triangle's snapped
window winding (``sides``, a GPU's gl_FrontFacing) rather than the side its face normal shows the ray.
``lit_sides = "front"``: every hit is lit with its normals as given, back faces too (one-sided lighting).

``depth_cue_at = "fragment"`` (gouraud and per-triangle flat): the terms are interpolated
un-cued and the depth cue is applied at each pixel's hit (three.js's fog_fragment).

Conventions (:class:`scenes.model.RasterConventions`): Embree's u, v are the perspective-correct
weights; ``screen`` weights are a_k ∝ b_k·z_k (z_k the vertex's camera depth) — the lecture's
interpolation in the image plane. ``infinite`` viewer: V = −forward. ``vertex`` clamp: the
beauty of each vertex (or flat triangle) is clamped to [0, 1] before interpolation; the term
layers are not. Nothing here is shared with :mod:`shadecheck.raster` — coverage, weights and
per-vertex code are this module's own — so a rasterizer's bug cannot hide in its reference.
"""

from __future__ import annotations

import numpy as np

from shadecheck.scenes.conventions import SHADING_MODES as MODES
from shadecheck.scenes.geometry import TriangleGeometry
from shadecheck.scenes.forms import EvaluationForm
from shadecheck.shading.camera import PinholeCamera
from shadecheck.shading.illumination import apply_depth_cue, clamped_color
from shadecheck.shading.shade import Shader, SurfacePoints



def _unit_rows(v: np.ndarray) -> np.ndarray:
    length = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2])
    return v / np.where(length > 0, length, 1.0)[:, None]


class ModelShading:
    """The model-matched shading of hits, for one scene, mode and set of conventions.

    Parameters
    ----------
    geometry : TriangleGeometry
    shader : Shader, of the local plan (no shadows)
    camera : PinholeCamera
    mode : {"flat", "gouraud", "phong"}
    evaluation : EvaluationForm, where and how the pipeline evaluates the equation (``scene.raster.forms``)
    layers : tuple of str, the term layers the render has (``depth_cue`` with fog)
    sides : (T,) bool, optional, whether each triangle is front-facing (``facing = "winding"``: its snapped
        window winding, :func:`raytrace.snapping.window_front`); None: the face normal against the view ray
    """

    def __init__(self, geometry: TriangleGeometry, shader: Shader, camera: PinholeCamera, mode: str,
                 evaluation: EvaluationForm, layers: tuple[str, ...], *, sides: np.ndarray | None = None):
        if mode not in MODES:
            raise ValueError(f"shading: expected one of {', '.join(MODES)}, got {mode!r}")
        self.g, self.shader, self.camera, self.mode, self.evaluation, self.layers = (
            geometry, shader, camera, mode, evaluation, layers)
        self.sides = sides
        self.vertices = geometry.vertices.astype(np.float64)
        # Camera depth of every vertex: the screen-space weights need it.
        self.depth = (self.vertices - camera.position) @ camera.forward
        self.per_pixel = evaluation.per_pixel(mode)
        self.clamped = evaluation.clamps(mode)  # no vertex colours per pixel
        # The depth cue per fragment on the interpolated (or flat) colour, not at the shaded points.
        self.fragment_cue = evaluation.fragment_cue(mode, shader.depth_cue is not None)

    def _to_viewer(self, position: np.ndarray) -> np.ndarray:
        if self.evaluation.infinite_viewer:
            return np.broadcast_to(-self.camera.forward, position.shape).astype(np.float32)
        return _unit_rows(self.camera.position - position).astype(np.float32)

    def _evaluate(self, position, normal, material, ids) -> np.ndarray:
        """The layers (and, clamped, the beauty) at points: (L, N, 3) float32 stacked per :attr:`columns`."""
        pts = SurfacePoints(position, normal.astype(np.float32), normal.astype(np.float32),
                            self._to_viewer(position), material)
        shaded = self.shader.shade(pts, ids, depth_cue=not self.fragment_cue)
        out = [getattr(shaded, name) for name in self.layers]
        if self.clamped:
            out.append(clamped_color(out[0], out[1], out[2], out[3] if len(out) > 3 else None,
                                     self.evaluation.clamp_terms))
        return np.stack(out)

    @property
    def columns(self) -> tuple[str, ...]:
        """The layers :meth:`shade` returns, in order: the term layers, then ``beauty`` when clamped."""
        return self.layers + (("beauty",) if self.clamped or self.evaluation.clamp_fragment else ())

    def weights(self, face: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Interpolation weights (M, 3) float64 of the hits: Embree's (1 − u − v, u, v), or screen-space ones."""
        b = np.stack([1.0 - u.astype(np.float64) - v, u.astype(np.float64), v.astype(np.float64)], axis=1)
        if not self.evaluation.screen_interpolation:
            return b
        a = b * np.take(self.depth, self.g.faces[face])  # a_k ∝ b_k·z_k
        return a / a.sum(axis=1, keepdims=True)

    def shade(self, face: np.ndarray, u: np.ndarray, v: np.ndarray, dirs: np.ndarray, ids: np.ndarray,
              surface) -> np.ndarray:
        """The model's layers at M hits: (L, M, 3) float32 in the order of :attr:`columns`.

        Parameters
        ----------
        face, u, v : (M,) the hit triangles and Embree barycentrics
        dirs : (M, 3) float32 unit ray directions
        ids : (M,) int64 the rays' random streams (the pixel index at one sample per pixel)
        surface : callable (face, u, v, dirs, weights) → SurfacePoints, the ray tracer's hit reconstruction
        """
        g = self.g
        geometric = np.take(g.face_normals, face, axis=0)
        # The two-sided rule of every hit, per triangle: the face normal against the view ray.
        front = np.einsum("ij,ij->i", geometric, -dirs) >= 0
        turned = None
        if self.evaluation.front_only:  # lit_sides = "front": every hit lit with the normals as given
            turned, front = ~front, np.ones_like(front)
        elif self.sides is not None:  # facing = "winding": the side of the (snapped) window winding
            side = self.sides[face]
            turned, front = side != front, side
        if self.per_pixel:
            pts = surface(face, u, v, dirs, None if not self.evaluation.screen_interpolation
                          else self.weights(face, u, v).T)
            if turned is not None and turned.any():  # the hit reconstruction took the face normal's side: undo it
                flip = np.where(turned, -1.0, 1.0).astype(np.float32)[:, None]
                pts.normal, pts.geometric = pts.normal * flip, pts.geometric * flip
            pts.to_viewer = self._to_viewer(pts.position) if (self.evaluation.infinite_viewer
                                                               or self.evaluation.screen_interpolation) else pts.to_viewer
            if self.mode == "flat":  # flat = "fragment": the face normal, facing the viewer, at every pixel
                pts.normal = pts.geometric.copy()
            shaded = self.shader.shade(pts, ids)
            return self._fragment_clamped(np.stack([getattr(shaded, name) for name in self.layers]))
        return self._fragment_clamped(self._cued(self._interpolated(face, u, v, front), face, u, v))

    def _fragment_clamped(self, values: np.ndarray) -> np.ndarray:
        """``clamp = "fragment"``: the layers (L, M, 3) and the colour clamped at each hit, the last row."""
        if not self.evaluation.clamp_fragment:
            return values
        beauty = clamped_color(values[0], values[1], values[2], values[3] if len(values) > 3 else None,
                               self.evaluation.clamp_terms)
        return np.concatenate([values, beauty[None]])

    def _cued(self, values: np.ndarray, face: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``depth_cue_at = "fragment"``: the depth cue of each hit applied to its interpolated layers (L, M, 3)."""
        if not self.fragment_cue:
            return values
        w = self.weights(face, u, v)  # the hit, as the rasterizer interpolates its position
        corners = self.vertices[self.g.faces[face]]  # (M, 3 corners, 3)
        position = sum(corners[:, k] * w[:, k, None] for k in range(3))
        f = self.shader.depth_cue_weight(position)
        color = self.shader.depth_cue.color
        ambient, diffuse, specular, cue = apply_depth_cue(values[0], values[1], values[2], f, color)
        out = [ambient, diffuse, specular, cue]
        if self.clamped:  # the clamped colour, fogged after interpolation
            out.append(((values[4] * f[:, None]) + cue).astype(np.float32))
        return np.stack(out)

    def _interpolated(self, face: np.ndarray, u: np.ndarray, v: np.ndarray, front: np.ndarray) -> np.ndarray:
        """Flat (centroid, provoking) and gouraud: the layers evaluated where the mode says, spread over the hits."""
        g = self.g
        if self.evaluation.flat_at_centroid(self.mode):
            key = face * 2 + (~front)  # (triangle, side)
            uniq, inverse = np.unique(key, return_inverse=True)
            tri, back = np.divmod(uniq, 2)
            s = np.where(back == 1, -1.0, 1.0)[:, None]
            centroid = self.vertices[g.faces[tri]].mean(axis=1)
            values = self._evaluate(centroid, g.face_normals[tri] * s, g.face_material[tri].astype(np.intp),
                                    tri.astype(np.int64))
            return values[:, inverse]
        corners = g.faces[face]  # (M, 3)
        if self.mode == "flat":  # provoking: the last vertex's colour over the whole triangle
            corners = corners[:, 2:3]
        key = corners * 2 + (~front)[:, None]  # (vertex, side): a vertex's two sides differ
        uniq, inverse = np.unique(key, return_inverse=True)
        vert, back = np.divmod(uniq, 2)
        s = np.where(back == 1, -1.0, 1.0)[:, None]
        material = np.zeros(len(g.vertices), np.intp)
        material[g.faces] = g.face_material[:, None]  # vertices are never shared between objects
        values = self._evaluate(self.vertices[vert], g.vertex_normals[vert] * s, material[vert],
                                vert.astype(np.int64))  # (L, U, 3)
        inverse = inverse.reshape(corners.shape)
        if self.mode == "flat":
            return values[:, inverse[:, 0]]
        w = self.weights(face, u, v)
        blended = sum(values[:, inverse[:, k]].astype(np.float64) * w[None, :, k, None] for k in range(3))
        return blended.astype(np.float32)
