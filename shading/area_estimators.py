"""Area-light diffuse estimators: Lambert's closed form, with a ratio estimator for shadows.

The diffuse term of a parallelogram light under the inverse-square law is
``kd · E(x)`` with ``E`` the unshadowed irradiance, which Lambert's polygon formula gives
exactly (:mod:`shading.polygon_irradiance`). Only visibility still needs samples. The ratio
estimator of Heitz, Hill and McGuire ("Combining Analytic Direct Illumination and
Stochastic Shadows", I3D 2018) combines the two:

    diffuse ≈ kd · E_analytic · Σ_k w_k·V_k / Σ_k w_k

with ``w_k`` the k-th sample's unshadowed contribution (its sampled intensity × max(0, N·L))
and ``V_k`` its shadow-ray visibility. Where every sample is visible the ratio is exactly
1 (the two sums add the same numbers in the same order), so fully lit points are exact;
noise remains only in penumbrae. Without shadows no sample is drawn for the diffuse term
at all. The specular term of an area light has no such closed form and stays sampled.

The closed form needs f_att = 1/(c2·d²); a light with any other attenuation keeps the
sampled estimator, and the renderer says so in its notes. The sampled estimator clamps d
at ``min_distance`` (1e-6 of the scene's extent); the closed form does not, which matters
only for points closer than that to the light.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from shadecheck.scenes.forms import falloff_label
from shadecheck.scenes.model import AreaLight

from shadecheck.shading.light_sampler import SamplerKind
from shadecheck.shading.lights import AreaLightSampler
from shadecheck.shading.polygon_irradiance import parallelogram, polygon_irradiance
from shadecheck.shading.sampling import STREAM_AREA_LIGHT, lattice_2d, uniform

# Light samples per batch of the visibility pass: its (points, samples) float32 arrays stay in cache.
VISIBILITY_BATCH = 1 << 15


def analytic_supported(light: AreaLight, inverse_power: bool = False) -> bool:
    """Whether Lambert's formula is exact for ``light``: attenuation 1/(c2·d²) of the light distance, c2 > 0
    (not under ``falloff = "inverse-power"``, ``inverse_power``, whose floor max(d², 0.01) has no closed form)."""
    c0, c1, c2 = light.attenuation
    return c0 == 0 and c1 == 0 and c2 > 0 and light.attenuation_distance == "light" and not inverse_power


class AnalyticAreaLight(AreaLightSampler):
    """An area light whose diffuse term is Lambert's closed form (ratio-estimated shadows).

    It still samples like :class:`AreaLightSampler` — the same deterministic streams — for
    the shadow rays and the specular term, but only when those are needed: ``samples`` is
    the render plan's count for the light (0 or ``light.samples``; None: ``light.samples``).
    """

    kind = SamplerKind.ANALYTIC

    def __init__(self, index: int, light: AreaLight, seed: int, min_distance: float, samples: int | None = None):
        super().__init__(index, light, seed, min_distance)
        # The render plan decides (shading.plan.make_plan): the light's samples where shadow rays
        # or the highlight need them, else 0 — Lambert's formula alone gives the diffuse term.
        if samples not in (None, 0, light.samples):
            raise ValueError(f"an analytic area light draws 0 or its {light.samples} samples per point, not {samples}")
        self.samples_per_point = light.samples if samples is None else samples
        self.polygon = parallelogram(light.corner, light.edge1, light.edge2)  # (4, 3) float64
        # f_att = 1/(c2·d²): the inverse-square part is in Lambert's formula, 1/c2 is a factor.
        self.scaled_radiance = np.asarray(light.radiance, np.float64) / light.attenuation[2]

    def irradiance(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Unshadowed irradiance E at points (M, 3) with unit normals (M, 3): (M, 3) float32."""
        return polygon_irradiance(points, normals, self.polygon, self.scaled_radiance).astype(np.float32)

    def visible_fraction(self, points: np.ndarray, normals: np.ndarray, geometric: np.ndarray,
                         origins: np.ndarray, ids: np.ndarray, *,
                         occluded: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
                         gap: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, int]:
        """The ratio Σ w·V / Σ w of every point, from its own shadow rays: no intensities, no colours.

        The diffuse term needs nothing else from the samples, so this computes only what
        the ratio needs, in float32, on the same stratified points as :meth:`sample` (same
        streams): per point, directions scaled by one point-wide factor (so the weights are
        scale-free), weights w ∝ cos θ_light · cos θ / d², and shadow rays where w > 0 and
        the sample is above the geometric plane (below it: not visible, no ray needed, as
        in the sampled estimator). The rays run from ``origins`` along the unnormalized
        direction, so the light sample is at t = scale; the ray stops short of it by the world
        distance ``gap`` gives (the ray tracer's :func:`raytrace.offset.shadow_gap`).

        Parameters
        ----------
        points : (M, 3) float64 positions
        normals, geometric : (M, 3) float32 unit shading and geometric normals (facing the viewer)
        origins : (M, 3) float32 shadow-ray origins (offset off the surface)
        ids : (M,) int64 random streams (primary-ray indices)
        occluded : callable (origins (N, 3), directions (N, 3), tfar (N,)) → (N,) bool
        gap : callable (reach (N,)) → (N,) world distance a shadow ray stops short of the light,
            where reach bounds the light sample's coordinates

        Returns
        -------
        ratio : (M,) float32, see :func:`ratio_visibility`
        rays : int, shadow rays cast
        """
        m, k = len(points), self.light.samples
        ratio = np.empty(m, np.float32)
        rays = 0
        step = max(1, VISIBILITY_BATCH // k)
        lattice = lattice_2d(k).astype(np.float32)
        stream = STREAM_AREA_LIGHT + 2 * self.index
        light_normal = self.normal.astype(np.float32)
        for a in range(0, m, step):  # batches of points; everything inside is vectorized
            b = min(a + step, m)
            rel = self.corner - np.asarray(points[a:b], np.float64)  # (B, 3) to the light's corner
            scale = np.linalg.norm(rel, axis=1) + np.linalg.norm(self.edge1) + np.linalg.norm(self.edge2)
            r, e1, e2 = ((x / scale[:, None]).astype(np.float32)
                         for x in (rel, np.broadcast_to(self.edge1, rel.shape), np.broadcast_to(self.edge2, rel.shape)))
            # Cranley–Patterson-shifted lattice, as shading.sampling.stratified_2d (in float32).
            su = uniform(self.seed, stream, ids[a:b]).astype(np.float32)[:, None]
            sv = uniform(self.seed, stream + 1, ids[a:b]).astype(np.float32)[:, None]
            u = lattice[None, :, 0] + su
            u -= u >= 1
            v = lattice[None, :, 1] + sv
            v -= v >= 1
            d = [r[:, c:c + 1] + u * e1[:, c:c + 1] + v * e2[:, c:c + 1] for c in range(3)]  # 3 × (B, K)
            n, g = normals[a:b], geometric[a:b]
            cos_light = -(d[0] * light_normal[0] + d[1] * light_normal[1] + d[2] * light_normal[2])
            cos_surface = d[0] * n[:, 0:1] + d[1] * n[:, 1:2] + d[2] * n[:, 2:3]
            length2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
            weight = np.maximum(cos_light, 0) * np.maximum(cos_surface, 0) / (length2 * length2)
            need = weight > 0
            if not np.array_equal(n, g):  # flat faces shade with the geometric normal: w > 0 is "above" then
                need &= d[0] * g[:, 0:1] + d[1] * g[:, 1:2] + d[2] * g[:, 2:3] > 0
            flat = np.flatnonzero(need)
            if flat.size:
                pi = a + flat // k
                dirs = np.stack([c.reshape(-1)[flat] for c in d], axis=1)
                # t runs in units of |dir|, so the world gap is gap/|dir| in t; per point, the
                # reach |origin|∞ + scale bounds every sample's coordinates (scale ≥ distance).
                point_gap = gap(np.abs(origins[a:b]).max(axis=1) + scale)
                length = np.sqrt(length2.reshape(-1)[flat])
                tfar = scale[pi - a] - point_gap[pi - a] / length
                blocked = occluded(origins[pi], dirs, tfar.astype(np.float32))
                need.reshape(-1)[flat[blocked]] = False
                rays += flat.size
            ratio[a:b] = ratio_visibility(weight, need)
        return ratio, rays


def ratio_visibility(weight: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """Σ w·V / Σ w per point: the unshadowed-contribution-weighted visible fraction.

    Parameters
    ----------
    weight : (M, K) float32
        Each sample's unshadowed contribution, ≥ 0.
    visible : (M, K) bool
        Shadow-ray visibility of each sample.

    Returns
    -------
    (M,) float32 in [0, 1]
        Exactly 1 where every sample of positive weight is visible. Where all weights are
        0 (every sample below the horizon or behind the light, while a sliver of the
        light may still be above it) the samples say nothing about shadows, so the point
        counts as unshadowed: 1, which keeps fully lit points exact.
    """
    total = weight.sum(axis=1, dtype=np.float32)
    lit = np.where(visible, weight, np.float32(0)).sum(axis=1, dtype=np.float32)
    has = total > 0
    return np.where(has, lit / np.where(has, total, np.float32(1)), np.float32(1)).astype(np.float32)


def sample_weights(intensity: np.ndarray, cos_theta: np.ndarray) -> np.ndarray:
    """Unshadowed contribution of each sample: Σ_rgb intensity × max(0, N·L): (M, K) float32.

    The radiance is the same all over the light, so summing the channels only scales every
    weight of a point by the same factor, which the ratio cancels.
    """
    return (intensity.sum(axis=-1, dtype=np.float32) * np.maximum(cos_theta, np.float32(0))).astype(np.float32)


def estimator_notes(lights, estimator: str, inverse_power: bool = False) -> list[str]:
    """Why an area light of ``lights`` (scene lights) cannot use the requested estimator."""
    if estimator != "analytic":
        return []
    def why(light) -> str:
        if light.attenuation_distance != "light":
            return "is attenuated by the viewer distance"
        if inverse_power:
            return f"falls off as [raster] falloff = {falloff_label(True)!r} (its floor has no closed form)"
        return f"has attenuation {tuple(light.attenuation)}, not 1/(c2·d²)"

    return [f"light {i}: {why(light)}, so Lambert's formula does not apply; its diffuse term stays sampled"
            for i, light in enumerate(lights) if isinstance(light, AreaLight) and not analytic_supported(light, inverse_power)]
