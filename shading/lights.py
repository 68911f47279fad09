"""Light sampling: every light answers "from these points, where are you and how bright?".

Each sampler turns a batch of M shading points into a :class:`LightSamples` of K samples
per point — directions, distances and incident intensity (attenuation included) — so the
shading code never asks which kind of light it is. Point lights and directional lights are
delta lights (one sample each, grouped so that 1,000 point lights are one batch); an area
light contributes ``samples`` stratified points with intensity L_e·A·cos θ_light / samples.

A light with ``attenuation_distance = "viewer"`` is attenuated by f_att of the distance from
the point to the viewer (``eye_distance``) instead of its own distance; samplers with such a
light have ``viewer_attenuated`` set, so the shader computes that distance only when needed.

The ``falloff`` convention picks f_att: 1/(c0 + c1·d + c2·d²) (``polynomial``) or three.js's
1/(c_k·max(d^k, 0.01)) (``inverse-power``); a point light's ``range`` windows either by the
light distance (:func:`shading.illumination.range_window`).
"""

from __future__ import annotations


import numpy as np

from shadecheck.scenes.model import AreaLight, DirectionalLight, PointLight

from shadecheck.shading.illumination import light_falloff, linear_range_factor, range_window
from shadecheck.shading.light_sampler import LightSamples, SamplerKind  # noqa: F401 - LightSamples re-exported
from shadecheck.shading.sampling import STREAM_AREA_LIGHT, lattice_2d, stratified_2d


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # |v| summed x² + y² + z² left to right, as np.linalg.norm does, without its slow length-3 reduction.
    d = np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1] + v[..., 2] * v[..., 2])
    safe = np.where(d > 0, d, 1.0)
    # A light exactly at the point has no direction: L = 0 gives N·L = 0, no contribution.
    return np.where((d > 0)[..., None], v / safe[..., None], 0.0), d


class PointLights:
    """All point lights of a scene as one batch of delta samples."""

    kind = SamplerKind.DELTA

    def __init__(self, lights: list[tuple[int, PointLight]], min_distance: float, inverse_power: bool = False,
                 linear_range: bool = False):
        self.index = np.array([i for i, _ in lights])
        self.inverse_power = inverse_power
        self.linear_range = linear_range  # falloff = "linear-range": max(0, 1 − d/range) instead of the window
        self.range = np.array([l.range or 0.0 for _, l in lights], np.float32)  # 0: no range
        self.windowed = bool((self.range > 0).any())
        self.position = np.array([l.position for _, l in lights], np.float64)  # (P, 3)
        self.intensity = np.array([l.intensity for _, l in lights], np.float32)
        self.coefficients = np.array([l.attenuation for _, l in lights], np.float32)
        self.shadows = np.array([l.shadows for _, l in lights], bool)
        self.viewer = np.array([l.attenuation_distance == "viewer" for _, l in lights], bool)
        self.viewer_attenuated = bool(self.viewer.any())
        self.min_distance = min_distance
        self.samples_per_point = len(lights)

    def sample(self, points: np.ndarray, ids: np.ndarray, eye_distance: np.ndarray | None = None) -> LightSamples:
        """K = P samples per point; ``eye_distance`` (M,) float32 is needed when ``viewer_attenuated``."""
        to_light, dist = _unit(self.position[None] - points.astype(np.float64)[:, None])
        dist = dist.astype(np.float32)
        att_distance = np.where(self.viewer[None], eye_distance[:, None], dist) if self.viewer_attenuated else dist
        att = light_falloff(att_distance, self.coefficients[None], self.min_distance, self.inverse_power)
        if self.windowed:
            window = linear_range_factor if self.linear_range else range_window
            att = att * window(dist, self.range[None])
        return LightSamples(to_light.astype(np.float32), dist, att[..., None] * self.intensity[None],
                            self.index, self.shadows)


class DirectionalLights:
    """All directional lights as one batch; L = −direction, no attenuation."""

    kind = SamplerKind.DELTA

    def __init__(self, lights: list[tuple[int, DirectionalLight]], min_distance: float = 0.0,
                 inverse_power: bool = False):
        self.index = np.array([i for i, _ in lights])
        self.inverse_power = inverse_power
        self.to_light = -np.array([l.direction for _, l in lights], np.float32)  # (D, 3)
        self.intensity = np.array([l.intensity for _, l in lights], np.float32)
        self.shadows = np.array([l.shadows for _, l in lights], bool)
        # Only viewer-distance attenuation applies to a light at infinity (the loader allows no other).
        self.coefficients = np.array([l.attenuation for _, l in lights], np.float32)
        self.viewer = np.array([l.attenuation_distance == "viewer" for _, l in lights], bool)
        self.viewer_attenuated = bool(self.viewer.any())
        self.min_distance = min_distance
        self.samples_per_point = len(lights)

    def sample(self, points: np.ndarray, ids: np.ndarray, eye_distance: np.ndarray | None = None) -> LightSamples:
        m, k = len(points), len(self.index)
        intensity = np.broadcast_to(self.intensity, (m, k, 3))
        if self.viewer_attenuated:
            att = light_falloff(eye_distance[:, None], self.coefficients[None], self.min_distance, self.inverse_power)
            intensity = np.where(self.viewer[None, :, None], att[..., None] * self.intensity[None],
                                 intensity).astype(np.float32)
        return LightSamples(
            np.broadcast_to(self.to_light, (m, k, 3)),
            np.full((m, k), np.inf, np.float32),
            intensity,
            self.index, self.shadows,
        )


def fixed_area_samples(light: AreaLight) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``area_sampling = "fixed"``: the light as its K lattice points, each a point light of intensity
    L_e·A/K emitting one-sidedly with the cosine law about the light's normal (what a fixed-function
    pipeline draws, and what :class:`AreaLightSampler` samples with ``fixed``).

    Returns
    -------
    positions : (K, 3) float64
    intensity : (3,) float64, the same for every point
    normal : (3,) float64, unit, the side the light emits to
    """
    corner, e1, e2 = (np.asarray(v, np.float64) for v in (light.corner, light.edge1, light.edge2))
    cross = np.cross(e1, e2)
    area = float(np.linalg.norm(cross))
    st = lattice_2d(light.samples)
    positions = corner + st[:, :1] * e1 + st[:, 1:] * e2
    return positions, np.asarray(light.radiance, np.float64) * area / light.samples, cross / area


class AreaLightSampler:
    """A one-sided parallelogram light sampled at ``samples`` stratified points per shaded point."""

    kind = SamplerKind.SAMPLED

    def __init__(self, index: int, light: AreaLight, seed: int, min_distance: float, fixed: bool = False,
                 inverse_power: bool = False):
        self.light = light
        self.inverse_power = inverse_power
        self.fixed = fixed  # the unshifted lattice for every point: the light as fixed point lights
        self.index = index
        self.corner = np.asarray(light.corner, np.float64)
        self.edge1 = np.asarray(light.edge1, np.float64)
        self.edge2 = np.asarray(light.edge2, np.float64)
        cross = np.cross(self.edge1, self.edge2)
        self.area = float(np.linalg.norm(cross))
        self.normal = cross / self.area
        self.radiance = np.asarray(light.radiance, np.float32)
        self.coefficients = np.asarray(light.attenuation, np.float32)
        self.viewer_attenuated = light.attenuation_distance == "viewer"
        self.seed = seed
        self.min_distance = min_distance
        self.samples_per_point = light.samples

    def sample_points(self, ids: np.ndarray) -> np.ndarray:
        """Stratified points on the light for each id (the same lattice for all when ``fixed``): (M, K, 3) float64."""
        if self.fixed:
            return np.broadcast_to(fixed_area_samples(self.light)[0], (len(ids), self.light.samples, 3))
        st = stratified_2d(self.light.samples, self.seed, STREAM_AREA_LIGHT + 2 * self.index, ids)
        return self.corner + st[..., :1] * self.edge1 + st[..., 1:] * self.edge2

    def sample(self, points: np.ndarray, ids: np.ndarray, eye_distance: np.ndarray | None = None) -> LightSamples:
        to_light, dist = _unit(self.sample_points(ids) - points.astype(np.float64)[:, None])
        # Lambertian emitter, one-sided: cos θ at the light, zero behind it.
        cos_light = np.maximum(0.0, -(to_light @ self.normal))
        weight = (self.area / self.light.samples) * cos_light  # (M, K)
        dist = dist.astype(np.float32)
        # Viewer distance: the same for every sample of a point (its (M, 1) column broadcasts).
        att = light_falloff(eye_distance[:, None] if self.viewer_attenuated else dist, self.coefficients,
                            self.min_distance, self.inverse_power)
        intensity = (weight * att)[..., None].astype(np.float32) * self.radiance
        k = self.light.samples
        return LightSamples(to_light.astype(np.float32), dist, intensity.astype(np.float32),
                            np.full(k, self.index), np.full(k, self.light.shadows))
