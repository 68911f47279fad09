"""The render plan: which terms, lights, shadow rays and samples a scene actually calls for.

Renderers make the plan first and then do only that work, and the plan is reported with
the render stats, so a test can prove that nothing the scene does not ask for was simulated.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from shadecheck.scenes.geometry import TriangleGeometry
from shadecheck.scenes.model import AreaLight, Scene
from shadecheck.shading.samplers import analytic_sampler


@dataclass(frozen=True)
class LightPlan:
    """What is done for one scene light."""

    index: int
    type: str
    samples: int  # light samples per shaded point (1 for delta lights, 0 when skipped)
    shadow_rays: bool  # whether shadow rays are cast toward it
    contributes: bool  # False when its intensity is zero or no term can use it
    attenuation_distance: str = "light"  # the d of f_att(d): "light" or "viewer"


@dataclass(frozen=True)
class RenderPlan:
    """Everything a renderer will simulate for one scene and settings."""

    engine: str
    ambient: bool
    diffuse: bool
    specular: bool
    lights: tuple[LightPlan, ...]
    specular_models: tuple[str, ...]  # the highlight models of the materials in use ("phong", "blinn-phong")
    depth_cue: dict | None  # the [depth_cue] table (mode, color, near/far or density), None when off
    spp: int
    seed: int
    area_estimator: str
    width: int
    height: int

    def to_dict(self) -> dict:
        return asdict(self)


def make_plan(scene: Scene, geometry: TriangleGeometry, engine: str, *, shadows_supported: bool = True,
              area_estimator: str = "sampled", highlight: str | None = None,
              fixed_area_samples: bool = False) -> RenderPlan:
    """Decide which terms and lights matter, from the materials actually used by triangles.

    Parameters
    ----------
    shadows_supported : bool
        False for rasterizers, which simulate local illumination only.
    area_estimator : str
        The area-light estimator this engine uses ("sampled" | "analytic"). With "analytic",
        a light that Lambert's formula covers needs samples only for shadows or specular.
    highlight : str, optional
        The one highlight model an engine computes for every material (``"blinn-phong"``); None:
        the scene's conventions' (each material's ``specular_model`` unless ``[raster] highlight``
        names one, :attr:`scenes.forms.EquationForm.highlight_model`).
    fixed_area_samples : bool
        Area lights sampled on the fixed lattice (``[raster] area_sampling = "fixed"``), which
        the analytic estimator does not replace.

    The light samples decided here are the only count: the samplers are built to draw them
    (:func:`shading.samplers.light_samplers` ``samples``), nobody changes them afterwards.
    """
    equation = scene.raster.forms.equation
    used = np.unique(geometry.face_material)
    mats = geometry.materials
    any_ka = bool(used.size and mats.ka[used].max() > 0)
    any_kd = bool(used.size and mats.kd[used].max() > 0)
    any_ks = bool(used.size and mats.ks[used].max() > 0)
    lights = []
    for i, light in enumerate(scene.lights):
        emission = light.radiance if isinstance(light, AreaLight) else light.intensity
        contributes = max(emission) > 0 and (any_kd or any_ks)
        shadow_rays = contributes and light.shadows and shadows_supported
        samples = (light.samples if isinstance(light, AreaLight) else 1) if contributes else 0
        if (analytic_sampler(light, area_estimator, fixed_area_samples, equation.inverse_power) and not shadow_rays
                and not (any_ks and equation.specular)):
            samples = 0  # the diffuse term is Lambert's closed form: nothing to sample
        lights.append(LightPlan(i, light.type, samples, shadow_rays, contributes, light.attenuation_distance))
    any_light = any(l.contributes for l in lights)
    # specular = "none": the pipeline's mode computes no highlight, so none is scheduled.
    specular = any_ks and any_light and equation.specular
    # ambient = "kd-over-pi": Ia lights the diffuse colour (three.js's AmbientLight), not ka.
    ambient_coefficient = any_kd if equation.ambient_from_kd else any_ka
    shiny = used[mats.ks[used].max(axis=1) > 0] if specular else used[:0]
    if highlight is None:
        highlight = equation.highlight_model
    models = sorted({("blinn-phong" if mats.blinn[i] else "phong") if highlight is None else highlight
                     for i in shiny})
    cue = scene.depth_cue
    return RenderPlan(
        engine=engine,
        ambient=ambient_coefficient and max(scene.ambient) > 0,
        diffuse=any_kd and any_light,
        specular=specular,
        lights=tuple(lights),
        specular_models=tuple(models),
        depth_cue=None if cue is None else {"mode": cue.mode, "color": list(cue.color), **(
            {"near": cue.near, "far": cue.far} if cue.mode == "linear" else {"density": cue.density})},
        spp=scene.render.spp,
        seed=scene.render.seed,
        area_estimator=area_estimator,
        width=scene.camera.width,
        height=scene.camera.height,
    )
