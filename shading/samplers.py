"""Which sampler each light of a scene gets: the one place that knows every kind of light.

:mod:`shading.lights` has the samplers of point, directional and (sampled) area lights,
:mod:`shading.area_estimators` the analytic area-light estimator built on them; the renderers
get a scene's samplers from this module (through :func:`shading.setup.render_setup`) and ask a
sampler only its kind (:mod:`shading.light_sampler`), never which kind of light it is.
"""

from __future__ import annotations

from typing import Mapping

from shadecheck.scenes.forms import EquationForm
from shadecheck.scenes.model import AreaLight, DirectionalLight, Light, PointLight
from shadecheck.shading.area_estimators import AnalyticAreaLight, analytic_supported
from shadecheck.shading.light_sampler import LightSampler
from shadecheck.shading.lights import AreaLightSampler, DirectionalLights, PointLights


def analytic_sampler(light: Light, estimator: str, fixed: bool = False, inverse_power: bool = False) -> bool:
    """Whether ``light`` gets the analytic estimator's sampler (``SamplerKind.ANALYTIC``).

    The one test of it: :func:`area_sampler` builds by it and :func:`shading.plan.make_plan`
    decides the light's samples by it. "analytic" applies where Lambert's formula does
    (inverse-square attenuation under the polynomial falloff, not ``inverse_power``), and not to ``fixed`` lattices,
    which a rasterizer samples.
    """
    return (isinstance(light, AreaLight) and estimator == "analytic" and analytic_supported(light, inverse_power)
            and not fixed)


def area_sampler(index: int, light: AreaLight, seed: int, min_distance: float, *, estimator: str = "sampled",
                 fixed: bool = False, samples: int | None = None, inverse_power: bool = False):
    """The sampler of one area light for the ``[render] area_estimator`` ("sampled" | "analytic").

    "analytic" gives an :class:`shading.area_estimators.AnalyticAreaLight` where Lambert's
    formula applies (inverse-square attenuation), else the plain sampler; ``fixed`` samples the
    same unshifted lattice for every point (``[raster] area_sampling = "fixed"``). ``samples``
    is what the render plan gives an analytic light (0 when it needs neither shadows nor the
    highlight; None: the light's ``samples``); ``inverse_power``: the ``[raster] falloff`` convention's
    floored inverse power (:attr:`scenes.forms.EquationForm.inverse_power`).
    """
    if analytic_sampler(light, estimator, fixed, inverse_power):
        return AnalyticAreaLight(index, light, seed, min_distance, samples)
    return AreaLightSampler(index, light, seed, min_distance, fixed=fixed, inverse_power=inverse_power)


def light_samplers(lights: tuple[Light, ...], seed: int, min_distance: float, *,
                   include: set[int] | None = None, area_estimator: str = "sampled",
                   fixed_area_samples: bool = False, samples: Mapping[int, int] | None = None,
                   equation: EquationForm = EquationForm()) -> list[LightSampler]:
    """Samplers for the lights whose indices are in ``include`` (default: all that emit).

    Lights of zero intensity are always skipped; samplers keep the scene's light indices.
    ``area_estimator`` picks the area lights' samplers (see :func:`area_sampler`);
    ``fixed_area_samples`` gives every point the same area-light sample points; ``samples``
    (scene light index → samples per point, :attr:`shading.plan.LightPlan.samples`) is what
    the render plan decided each light draws, which an analytic light follows; ``equation`` is the scene's
    decoded equation (:class:`scenes.forms.EquationForm`), whose falloff the samplers compute.
    """
    inverse_power, linear_range = equation.inverse_power, equation.linear_range
    bright = [(i, l) for i, l in enumerate(lights)
              if (include is None or i in include)
              and max(l.radiance if isinstance(l, AreaLight) else l.intensity) > 0]
    samplers: list[LightSampler] = []
    points = [(i, l) for i, l in bright if isinstance(l, PointLight)]
    if points:
        samplers.append(PointLights(points, min_distance, inverse_power, linear_range))
    directional = [(i, l) for i, l in bright if isinstance(l, DirectionalLight)]
    if directional:
        samplers.append(DirectionalLights(directional, min_distance, inverse_power))
    samplers += [area_sampler(i, l, seed, min_distance, estimator=area_estimator, fixed=fixed_area_samples,
                              samples=None if samples is None else samples[i], inverse_power=inverse_power)
                 for i, l in bright if isinstance(l, AreaLight)]
    return samplers
