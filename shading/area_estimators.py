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

import numpy as np

from scenes.model import AreaLight

from .lights import AreaLightSampler
from .polygon_irradiance import parallelogram, polygon_irradiance

ESTIMATORS = ("sampled", "analytic")


def analytic_supported(light: AreaLight) -> bool:
    """Whether Lambert's formula is exact for ``light``: attenuation 1/(c2·d²) with c2 > 0."""
    c0, c1, c2 = light.attenuation
    return c0 == 0 and c1 == 0 and c2 > 0


class AnalyticAreaLight(AreaLightSampler):
    """An area light whose diffuse term is Lambert's closed form (ratio-estimated shadows).

    It still samples like :class:`AreaLightSampler` — the same deterministic streams — for
    the shadow rays and the specular term, but only when those are needed.
    """

    analytic = True

    def __init__(self, index: int, light: AreaLight, seed: int, min_distance: float):
        super().__init__(index, light, seed, min_distance)
        self.polygon = parallelogram(light.corner, light.edge1, light.edge2)  # (4, 3) float64
        # f_att = 1/(c2·d²): the inverse-square part is in Lambert's formula, 1/c2 is a factor.
        self.scaled_radiance = np.asarray(light.radiance, np.float64) / light.attenuation[2]

    def samples_needed(self, shadows: bool, specular: bool) -> int:
        """Light samples per shaded point: none when neither shadows nor specular need them."""
        return self.light.samples if (shadows or specular) else 0

    def irradiance(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Unshadowed irradiance E at points (M, 3) with unit normals (M, 3): (M, 3) float32."""
        return polygon_irradiance(points, normals, self.polygon, self.scaled_radiance).astype(np.float32)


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


def estimator_notes(lights, estimator: str) -> list[str]:
    """Why an area light of ``lights`` (scene lights) cannot use the requested estimator."""
    if estimator != "analytic":
        return []
    return [f"light {i}: attenuation {tuple(light.attenuation)} is not 1/(c2·d²), so Lambert's formula "
            "does not apply; its diffuse term stays sampled"
            for i, light in enumerate(lights) if isinstance(light, AreaLight) and not analytic_supported(light)]
