"""The equation at a batch of surface points: the one place that sums terms over light samples.

Every renderer hands the :class:`Shader` of its scene a :class:`SurfacePoints` batch — the
ray tracer its hits, the numpy rasterizer its pixels, vertices or centroids, the model-matched
references their vertices — and gets the ambient, diffuse, specular and depth-cue layers back.
Shadows are the only difference, and they come from outside: the ray tracer passes a
:class:`Visibility` that casts shadow rays, the rasterizers pass none (every sample visible).
``raster/shaders/phong_lighting.glsl``'s ``shade`` mirrors :meth:`Shader.shade` line for line.

The scene's pipeline conventions that change the equation
(:data:`shadecheck.scenes.conventions.EQUATION_CONVENTIONS`: the
highlight's form, kd/π diffuse and ambient, the falloff, the depth cue's curve and distance) are
read here once, so every renderer computes the same pipeline's terms; where a mode evaluates them
(flat = fragment, depth_cue_at) is the renderers' business.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from shadecheck.scenes.geometry import TriangleGeometry
from shadecheck.scenes.model import Scene
from shadecheck.shading.area_estimators import ratio_visibility, sample_weights
from shadecheck.shading.illumination import (
    Reflectance,
    ambient_reflectance,
    ambient_term,
    apply_depth_cue,
    bounded_exponent,
    depth_cue_factor,
    diffuse_reflectance,
    direct_terms,
    n_dot_l,
    smoothstep_depth_cue_factor,
    view_depth,
    viewer_distance,
)
from shadecheck.shading.light_sampler import AnalyticLightSampler, LightSampler, SamplerKind
from shadecheck.shading.plan import RenderPlan

@dataclass
class SurfacePoints:
    """Everything the shading needs at M points.

    Attributes
    ----------
    position : (M, 3) float64
    normal : (M, 3) float32, unit shading normal, facing the viewer
    geometric : (M, 3) float32, unit face normal, facing the viewer (shadow rays only)
    to_viewer : (M, 3) float32, unit V of the highlight
    material : (M,) intp, index into the geometry's material table
    offset : (M,) float32 or None, the ray tracer's shadow-ray offsets
    """

    position: np.ndarray
    normal: np.ndarray
    geometric: np.ndarray
    to_viewer: np.ndarray
    material: np.ndarray
    offset: np.ndarray | None = None


@dataclass
class ShadedTerms:
    """The layers of M shaded points, (M, 3) float32 each; ``depth_cue`` is None when not planned."""

    ambient: np.ndarray
    diffuse: np.ndarray
    specular: np.ndarray
    depth_cue: np.ndarray | None
    shadow_rays: np.ndarray  # (n_lights,) int64 cast toward each scene light
    shadow_seconds: float = 0.0


@dataclass(frozen=True)
class _Batch:
    """What every light of one :meth:`Shader.shade` call shares: the points and their reflectance, set up once."""

    points: SurfacePoints
    ids: np.ndarray  # (M,) int64 random streams
    eye_distance: np.ndarray | None  # (M,) float32, when a falloff or the depth cue needs it
    visibility: "Visibility | None"
    shadow_lights: set  # the scene light indices that cast shadow rays
    normal: np.ndarray  # (M, 1, 3) float32
    to_viewer: np.ndarray  # (M, 1, 3) float32
    surface: Reflectance  # kd (possibly /π), ks, n as (M, 1, ·)
    kd: np.ndarray  # (M, 3) float32, surface.kd without the sample axis (the analytic diffuse term)
    blinn: bool | np.ndarray
    counts: np.ndarray  # (n_lights,) int64 shadow rays, added to in place


class Visibility(Protocol):
    """Shadow rays, as the ray tracer casts them (:mod:`shadecheck.raytrace.renderer`)."""

    def occluded(self, points: SurfacePoints, point: np.ndarray, to_light: np.ndarray,
                 distance: np.ndarray) -> np.ndarray:
        """(N,) bool: whether the light sample at ``distance`` along unit ``to_light`` (N, 3)
        from point ``point`` (N,) of ``points`` is blocked."""

    def visible_fraction(self, sampler: AnalyticLightSampler, points: SurfacePoints,
                         ids: np.ndarray) -> tuple[np.ndarray, int]:
        """The ratio Σ w·V / Σ w of each point for an analytic area light, and the rays cast."""


class Shader:
    """What shading a batch of points of one scene needs, set up once per render.

    Parameters
    ----------
    scene, geometry, plan : the scene, its triangles (for the material table) and the render plan
    samplers : list of LightSampler, :func:`shading.samplers.light_samplers` of the planned lights
    eye : (3,) float64, the camera position (viewer-distance attenuation, depth cue)
    forward : (3,) float64, the camera's forward axis (the view depth of ``depth_cue_distance = "view-depth"``)
    """

    # The equation's terms, as an attribute so that a test can hand one renderer a broken copy
    # (a planted bug) while the reference keeps the real one.
    direct_terms = staticmethod(direct_terms)

    def __init__(self, scene: Scene, geometry: TriangleGeometry, plan: RenderPlan, samplers: list[LightSampler],
                 eye: np.ndarray, forward: np.ndarray | None = None):
        m = geometry.materials
        equation = scene.raster.forms.equation  # the pipeline's equation, decoded once (scenes.forms)
        self.plan = plan
        self.samplers = samplers
        self.eye = np.asarray(eye, np.float64)
        self.ambient = np.asarray(scene.ambient, np.float32)
        self.ka, self.kd, self.ks, self.n, self.blinn_table = m.ka, m.kd, m.ks, m.n, m.blinn
        # Only the highlight models of the shiny materials in use are computed.
        self.all_blinn = plan.specular_models == ("blinn-phong",)
        self.any_blinn = "blinn-phong" in plan.specular_models
        # The defaults are the textbook terms.
        self.form = equation.highlight
        self.exponent_bounds = ((equation.exponent_floor, equation.exponent_cap) if equation.bounds_exponent
                                else None)
        self.diffuse_over_pi = equation.diffuse_over_pi
        self.ambient_from_kd = equation.ambient_from_kd
        self.depth_cue = scene.depth_cue if plan.depth_cue else None
        self.cue_smoothstep = self.depth_cue is not None and equation.smoothstep_cue(self.depth_cue.mode)
        self.cue_view_depth = equation.depth_cue_view_depth
        if self.depth_cue is not None and self.cue_view_depth and forward is None:
            raise ValueError("depth_cue_distance = 'view-depth' needs the camera's forward axis")
        self.forward = None if forward is None else np.asarray(forward, np.float64)
        self.needs_eye_distance = ((self.depth_cue is not None and not self.cue_view_depth)
                                   or any(s.viewer_attenuated for s in samplers))
        self.n_lights = len(scene.lights)

    def _form_kwargs(self) -> dict:
        # Passed only when not the textbook term, so a planted direct_terms with the old signature still runs.
        return {} if self.form.is_plain else {"form": self.form}

    def depth_cue_weight(self, position: np.ndarray, eye_distance: np.ndarray | None = None) -> np.ndarray:
        """The depth-cue weight f (M,) float32 at (M, 3) float64 points, by the scene's cue and the conventions.

        ``eye_distance`` (M,) is reused when given (it is the cue's distance unless ``view-depth``).
        """
        c = self.depth_cue
        if self.cue_view_depth:
            d = view_depth(position, self.eye, self.forward)
        else:
            d = viewer_distance(position, self.eye) if eye_distance is None else eye_distance
        if self.cue_smoothstep:
            return smoothstep_depth_cue_factor(d, c.near, c.far)
        return depth_cue_factor(d, c.mode, c.near, c.far, c.density)

    def _blinn(self, material: np.ndarray):
        # Mixed models are looked up per material; one model (a pipeline's, or the only one in use) is a constant.
        if self.all_blinn or not self.any_blinn:
            return self.all_blinn
        return np.take(self.blinn_table, material)[:, None]

    def shade(self, points: SurfacePoints, ids: np.ndarray, visibility: Visibility | None = None,
              depth_cue: bool = True) -> ShadedTerms:
        """Ambient, diffuse, specular and depth cue at ``points``, with shadow rays from ``visibility``.

        Parameters
        ----------
        ids : (M,) int64
            The random streams of the area-light samples (ray, pixel, vertex or triangle index).
        visibility : Visibility, optional
            None: local illumination, every light sample visible, no shadow rays.
        depth_cue : bool
            False leaves the terms un-cued (``depth_cue`` zero): a mode that cues per fragment
            (``depth_cue_at = "fragment"``) applies :meth:`depth_cue_weight` after interpolating them.
        """
        m = len(ids)
        plan = self.plan
        mat = points.material
        if plan.ambient:
            ka = np.take(self.ka, mat, axis=0)
            if self.ambient_from_kd:
                ka = ambient_reflectance(ka, np.take(self.kd, mat, axis=0), True)
            ambient = ambient_term(self.ambient, ka)
        else:
            ambient = np.zeros((m, 3), np.float32)
        diffuse = np.zeros((m, 3), np.float32)
        specular = np.zeros((m, 3), np.float32)
        counts = np.zeros(self.n_lights, np.int64)
        shadow_seconds = 0.0
        eye_distance = viewer_distance(points.position, self.eye) if self.needs_eye_distance else None
        if self.samplers:
            kd = diffuse_reflectance(np.take(self.kd, mat, axis=0), self.diffuse_over_pi)
            shininess = np.take(self.n, mat)[:, None]
            if self.exponent_bounds is not None:
                shininess = bounded_exponent(shininess, *self.exponent_bounds)
            batch = _Batch(points, ids, eye_distance, visibility,
                           {lp.index for lp in plan.lights if lp.shadow_rays} if visibility is not None else set(),
                           points.normal[:, None, :], points.to_viewer[:, None, :],
                           Reflectance(kd[:, None, :], np.take(self.ks, mat, axis=0)[:, None, :],
                                       shininess),
                           kd, self._blinn(mat), counts)
            for sampler in self.samplers:
                d, s, seconds = self._light(sampler, batch)
                diffuse += d
                if s is not None:
                    specular += s
                shadow_seconds += seconds
        cue = None
        if self.depth_cue is not None and depth_cue:
            f = self.depth_cue_weight(points.position, eye_distance)
            ambient, diffuse, specular, cue = apply_depth_cue(ambient, diffuse, specular, f, self.depth_cue.color)
        elif self.depth_cue is not None:
            cue = np.zeros((m, 3), np.float32)
        return ShadedTerms(ambient, diffuse, specular, cue, counts, shadow_seconds)

    def _light(self, sampler: LightSampler, batch: "_Batch"):
        """One sampler's diffuse (M, 3) and specular (M, 3) or None, and the seconds spent on shadow rays."""
        plan = self.plan
        points, ids, visibility, shadow_lights = batch.points, batch.ids, batch.visibility, batch.shadow_lights
        normal, to_viewer, kd, blinn, counts = batch.normal, batch.to_viewer, batch.kd, batch.blinn, batch.counts
        seconds = 0.0
        analytic = sampler.kind is SamplerKind.ANALYTIC  # pbrt's IsDeltaLight(light.Type()): asked, not found
        irradiance = None
        if analytic:
            # Lambert's closed form for the unshadowed diffuse term (shading.area_estimators).
            irradiance = sampler.irradiance(points.position, points.normal) if plan.diffuse else None
            if sampler.samples_per_point == 0:  # no shadows, no specular: nothing to sample
                return (kd * irradiance if irradiance is not None else np.zeros_like(kd)), None, 0.0
            if (irradiance is not None and not plan.specular and visibility is not None
                    and sampler.index in shadow_lights):
                # Only the shadow ratio is needed: the lean visibility pass, no sampled intensities.
                t0 = time.perf_counter()
                ratio, rays = visibility.visible_fraction(sampler, points, ids)
                counts[sampler.index] += rays
                return kd * (irradiance * ratio[:, None]), None, time.perf_counter() - t0
        s = sampler.sample(points.position, ids, batch.eye_distance)
        incident = s.intensity
        visible = None
        casts = np.array([i in shadow_lights for i in s.light_index]) & s.shadows
        if visibility is not None and casts.any():
            t0 = time.perf_counter()
            # An ungated highlight (specular_gate = "none") is lit from below the shading normal too.
            lit_side = n_dot_l(normal, s.to_light) > 0 if self.form.gated else np.True_
            # Behind the geometric plane, the shaded side cannot see the light: dark, no ray needed.
            above = n_dot_l(points.geometric[:, None, :], s.to_light) > 0
            brightest = np.maximum(np.maximum(incident[..., 0], incident[..., 1]), incident[..., 2])
            want = lit_side & casts[None, :] & (brightest > 0)
            need_ray = want & above
            # Flat indices and np.take: the same rays as 2-D fancy indexing, gathered faster.
            flat = np.flatnonzero(need_ray)
            pi, ki = np.divmod(flat, need_ray.shape[1])
            blocked = visibility.occluded(points, pi, np.take(s.to_light.reshape(-1, 3), flat, axis=0),
                                          np.take(s.distance.reshape(-1), flat))
            visible = ~(want & ~above)
            visible.reshape(-1)[flat[blocked]] = False
            incident = np.where(visible[..., None], incident, np.float32(0))
            counts += np.bincount(s.light_index[ki], minlength=len(counts))
            seconds = time.perf_counter() - t0
        if analytic:
            diffuse = np.zeros_like(kd)
            if irradiance is not None:
                if visible is not None:  # the ratio estimator: E · Σ w·V / Σ w
                    weight = sample_weights(s.intensity, n_dot_l(normal, s.to_light))
                    irradiance = irradiance * ratio_visibility(weight, visible)[:, None]
                diffuse = kd * irradiance
            spec = None
            if plan.specular:  # no closed form for the highlight: it stays sampled
                _, sp = self.direct_terms(normal, to_viewer, s.to_light, incident, batch.surface,
                                          blinn=blinn, **self._form_kwargs())
                spec = sp.sum(axis=1, dtype=np.float32)
            return diffuse, spec, seconds
        d, sp = self.direct_terms(normal, to_viewer, s.to_light, incident, batch.surface,
                                  specular=plan.specular, blinn=blinn, **self._form_kwargs())
        # One sample per point (delta lights): its value is the sum, exactly; no reduction needed.
        diffuse = d[:, 0] if d.shape[1] == 1 else d.sum(axis=1, dtype=np.float32)
        spec = None if sp is None else (sp[:, 0] if sp.shape[1] == 1 else sp.sum(axis=1, dtype=np.float32))
        return diffuse, spec, seconds
