"""The render set-up every renderer shares: geometry, plan, camera, light samplers and shader, built once.

The ray tracer (:func:`raytrace.renderer.prepare_frame`), the numpy rasterizer
(:class:`raster.software.Frame`) and the GL engine (:func:`raster.gl.render`) all start from
:func:`render_setup`, so a scene's lights are sampled the same way in each — same samplers,
same counts, same minimum distance — and the samplers draw exactly the samples the plan
decided (:func:`shading.plan.make_plan`), which nobody changes afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass

from shadecheck.scenes.geometry import TriangleGeometry, build_geometry
from shadecheck.scenes.model import Scene
from shadecheck.shading.camera import PinholeCamera
from shadecheck.shading.illumination import MIN_DISTANCE_FRACTION
from shadecheck.shading.light_sampler import LightSampler
from shadecheck.shading.plan import RenderPlan, make_plan
from shadecheck.shading.samplers import light_samplers
from shadecheck.shading.shade import Shader


@dataclass(frozen=True)
class RenderSetup:
    """What one render of one scene reads, read-only once built.

    Attributes
    ----------
    scene : Scene
    geometry : TriangleGeometry
    plan : RenderPlan
    camera : PinholeCamera
    samplers : list of LightSampler, one per light kind and area light of the contributing lights
    shader : Shader, the equation over ``samplers`` for this plan
    min_distance : float, the d floor of the attenuation (a fraction of the scene's extent)
    """

    scene: Scene
    geometry: TriangleGeometry
    plan: RenderPlan
    camera: PinholeCamera
    samplers: list[LightSampler]
    shader: Shader
    min_distance: float

    @property
    def samples_per_point(self) -> int:
        """Light samples per shaded point, all samplers together (0: nothing is sampled)."""
        return sum(s.samples_per_point for s in self.samplers)


def render_setup(scene: Scene, engine: str, *, shadows_supported: bool = False, area_estimator: str = "sampled",
                 highlight: str | None = None, fixed_area_samples: bool = False,
                 shader: type[Shader] = Shader) -> RenderSetup:
    """Build the geometry, plan, camera, light samplers and shader of ``scene`` for ``engine``.

    Parameters
    ----------
    engine : str
        The plan's engine name ("raytrace", "raster", "gl").
    shadows_supported : bool
        Whether the plan may cast shadow rays (only the ray tracer's physical reference).
    area_estimator : str
        "sampled" | "analytic": the plan's and the area-light samplers' estimator (the same one).
    highlight : str, optional
        The one highlight model the engine computes for every material; None: the scene's conventions'.
    fixed_area_samples : bool
        Area lights sampled on the fixed lattice (``[raster] area_sampling = "fixed"``).
    shader : type
        The :class:`Shader` class; a renderer passes the one its module names, so that a test can
        plant a broken equation in that renderer alone (``monkeypatch.setattr(module, "Shader", …)``).
    """
    geometry = build_geometry(scene)
    plan = make_plan(scene, geometry, engine, shadows_supported=shadows_supported, area_estimator=area_estimator,
                     highlight=highlight, fixed_area_samples=fixed_area_samples)
    camera = PinholeCamera.from_scene(scene.camera)
    min_distance = MIN_DISTANCE_FRACTION * geometry.extent
    planned = {lp.index: lp.samples for lp in plan.lights if lp.contributes}
    samplers = light_samplers(scene.lights, scene.render.seed, min_distance, include=set(planned),
                              area_estimator=plan.area_estimator, fixed_area_samples=fixed_area_samples,
                              samples=planned, equation=scene.raster.forms.equation)
    shading = shader(scene, geometry, plan, samplers, camera.position, forward=camera.forward)
    return RenderSetup(scene, geometry, plan, camera, samplers, shading, min_distance)
