"""The light interface: what every light sampler answers, and the kind the shader asks it for.

As in pbrt-v4's ``Light`` (``SampleLi`` and ``Type()``, asked through ``IsDeltaLight``), one
interface covers every light: :meth:`LightSampler.sample` turns a batch of shading points into
:class:`LightSamples` (directions, distances, intensities). The only question
the shader asks is the sampler's :class:`SamplerKind` — never its class, never ``getattr``:

* ``DELTA``: point and directional lights, one sample per light and point (pdf = ∞);
* ``SAMPLED``: an area light estimated from ``samples_per_point`` stratified points;
* ``ANALYTIC``: an area light whose unshadowed diffuse term has a closed form
  (:meth:`AnalyticLightSampler.irradiance`); it samples only for shadows and the highlight,
  and ``samples_per_point`` is 0 when the render plan needs neither.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Callable, Protocol, runtime_checkable

import numpy as np


@dataclass
class LightSamples:
    """K light samples for each of M shading points.

    Attributes
    ----------
    to_light : (M, K, 3) float32, unit direction from the point toward the sample
    distance : (M, K) float32, distance to the sample (``inf`` for directional lights)
    intensity : (M, K, 3) float32, f_att(d)·I of the sample, before visibility
    light_index : (K,) int, the scene light each column belongs to
    shadows : (K,) bool, whether that light casts shadows
    """

    to_light: np.ndarray
    distance: np.ndarray
    intensity: np.ndarray
    light_index: np.ndarray
    shadows: np.ndarray


class SamplerKind(Enum):
    """How a sampler's light contributes: see the module docstring."""

    DELTA = "delta"
    SAMPLED = "sampled"
    ANALYTIC = "analytic"


@runtime_checkable
class LightSampler(Protocol):
    """One or more scene lights, sampled from batches of shading points.

    Attributes
    ----------
    kind : SamplerKind
    samples_per_point : int
        K, the columns of :meth:`sample`'s arrays (0: nothing is sampled).
    viewer_attenuated : bool
        Whether a light is attenuated by the point's distance to the viewer, so that
        :meth:`sample` needs ``eye_distance``.
    """

    kind: SamplerKind
    samples_per_point: int
    viewer_attenuated: bool

    def sample(self, points: np.ndarray, ids: np.ndarray, eye_distance: np.ndarray | None = None) -> LightSamples:
        """The :class:`LightSamples` of points (M, 3) float64, K per point.

        ``ids`` (M,) int64 are the random streams; ``eye_distance`` (M,) float32 is needed
        when ``viewer_attenuated``.
        """


@runtime_checkable
class AnalyticLightSampler(LightSampler, Protocol):
    """A ``SamplerKind.ANALYTIC`` sampler: one area light with a closed-form diffuse term.

    Attributes
    ----------
    index : int, the scene light it samples
    """

    index: int

    def irradiance(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Unshadowed irradiance E at points (M, 3) with unit normals (M, 3): (M, 3) float32."""

    def visible_fraction(self, points: np.ndarray, normals: np.ndarray, geometric: np.ndarray,
                         origins: np.ndarray, ids: np.ndarray, *,
                         occluded: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
                         gap: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, int]:
        """The ratio Σ w·V / Σ w (M,) float32 of every point from its own shadow rays, and the rays cast."""
