"""Which sampler each light of a scene gets: the one place that knows every kind of light.

:mod:`shading.lights` has the samplers of point, directional and (sampled) area lights,
:mod:`shading.area_estimators` the analytic area-light estimator built on them; the renderers
ask this module for a scene's samplers and never which kind a light is.
"""

from __future__ import annotations

from shadecheck.scenes.model import AreaLight, DirectionalLight, Light, PointLight
from shadecheck.shading.area_estimators import AnalyticAreaLight, analytic_supported
from shadecheck.shading.lights import AreaLightSampler, DirectionalLights, PointLights


def area_sampler(index: int, light: AreaLight, seed: int, min_distance: float, estimator: str = "sampled",
                 fixed: bool = False, falloff: str = "polynomial"):
    """The sampler of one area light for the ``[render] area_estimator`` ("sampled" | "analytic").

    "analytic" gives an :class:`shading.area_estimators.AnalyticAreaLight` where Lambert's
    formula applies (inverse-square attenuation), else the plain sampler; ``fixed`` samples the
    same unshifted lattice for every point (``[raster] area_sampling = "fixed"``).
    """
    if estimator == "analytic" and analytic_supported(light, falloff) and not fixed:
        return AnalyticAreaLight(index, light, seed, min_distance)
    return AreaLightSampler(index, light, seed, min_distance, fixed=fixed, inverse_power=falloff == "inverse-power")


def light_samplers(lights: tuple[Light, ...], seed: int, min_distance: float,
                   include: set[int] | None = None, area_estimator: str = "sampled",
                   fixed_area_samples: bool = False, falloff: str = "polynomial") -> list:
    """Samplers for the lights whose indices are in ``include`` (default: all that emit).

    Lights of zero intensity are always skipped; samplers keep the scene's light indices.
    ``area_estimator`` picks the area lights' samplers (see :func:`area_sampler`);
    ``fixed_area_samples`` gives every point the same area-light sample points; ``falloff`` is the
    ``[raster] falloff`` convention ("polynomial" | "inverse-power").
    """
    if falloff not in ("polynomial", "inverse-power"):
        raise ValueError(f"falloff: expected 'polynomial' or 'inverse-power', got {falloff!r}")
    inverse_power = falloff == "inverse-power"
    bright = [(i, l) for i, l in enumerate(lights)
              if (include is None or i in include)
              and max(l.radiance if isinstance(l, AreaLight) else l.intensity) > 0]
    samplers: list = []
    points = [(i, l) for i, l in bright if isinstance(l, PointLight)]
    if points:
        samplers.append(PointLights(points, min_distance, inverse_power))
    directional = [(i, l) for i, l in bright if isinstance(l, DirectionalLight)]
    if directional:
        samplers.append(DirectionalLights(directional, min_distance, inverse_power))
    samplers += [area_sampler(i, l, seed, min_distance, area_estimator, fixed_area_samples, falloff)
                 for i, l in bright if isinstance(l, AreaLight)]
    return samplers
