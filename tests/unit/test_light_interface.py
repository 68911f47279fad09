"""The light interface: every sampler declares its kind, and the shader asks the kind, not the class."""

from __future__ import annotations

import numpy as np
import pytest

from shadecheck.scenes.geometry import build_geometry
from shadecheck.shading.area_estimators import AnalyticAreaLight
from shadecheck.shading.illumination import MIN_DISTANCE_FRACTION
from shadecheck.shading.light_sampler import AnalyticLightSampler, LightSampler, SamplerKind
from shadecheck.shading.lights import AreaLightSampler, DirectionalLights, PointLights
from shadecheck.shading.plan import make_plan
from shadecheck.shading.samplers import light_samplers
from shadecheck.shading.shade import Shader, SurfacePoints

SCENE = """
[camera]
position = [0, 2, 3]
look_at = [0, 0, 0]
width = 16
height = 12
[materials.m]
kd = 0.5
[[objects]]
shape = "plane"
size = [4, 4]
material = "m"
[[lights]]
type = "point"
position = [1, 2, 1]
intensity = 1.0
[[lights]]
type = "directional"
direction = [0, -1, 0]
intensity = 0.5
[[lights]]
type = "area"
corner = [-0.5, 1.5, -0.5]
edge1 = [1, 0, 0]
edge2 = [0, 0, 1]
radiance = 2.0
samples = 9
shadows = false
[render]
area_estimator = "analytic"
"""


def test_every_sampler_class_declares_its_kind():
    assert PointLights.kind is DirectionalLights.kind is SamplerKind.DELTA
    assert AreaLightSampler.kind is SamplerKind.SAMPLED
    assert AnalyticAreaLight.kind is SamplerKind.ANALYTIC


def test_the_samplers_of_a_scene_satisfy_the_protocol(scene_from_toml):
    scene = scene_from_toml(SCENE)
    geometry = build_geometry(scene)
    samplers = light_samplers(scene.lights, 0, MIN_DISTANCE_FRACTION * geometry.extent, area_estimator="analytic")
    assert [s.kind for s in samplers] == [SamplerKind.DELTA, SamplerKind.DELTA, SamplerKind.ANALYTIC]
    assert all(isinstance(s, LightSampler) for s in samplers)
    assert isinstance(samplers[2], AnalyticLightSampler) and not isinstance(samplers[0], AnalyticLightSampler)


def floor_points(m: int = 64) -> SurfacePoints:
    rng = np.random.default_rng(3)
    position = np.column_stack([rng.uniform(-1.5, 1.5, m), np.zeros(m), rng.uniform(-1.5, 1.5, m)])
    up = np.broadcast_to(np.float32([0, 1, 0]), (m, 3)).copy()
    to_viewer = np.float32([0, 2, 3]) - position.astype(np.float32)
    to_viewer /= np.linalg.norm(to_viewer, axis=1, keepdims=True)
    return SurfacePoints(position, up, up.copy(), to_viewer.astype(np.float32), np.zeros(m, np.intp))


@pytest.mark.parametrize("kind", [SamplerKind.ANALYTIC, SamplerKind.SAMPLED])
def test_the_shader_takes_the_path_the_kind_names(scene_from_toml, kind):
    """The same analytic sampler object, told it is SAMPLED, is shaded from its samples: the
    shader branches on the declared kind, not on the class or an attribute's presence."""
    scene = scene_from_toml(SCENE.replace('type = "point"', 'type = "point"\nshadows = false'))
    geometry = build_geometry(scene)
    plan = make_plan(scene, geometry, "raster", shadows_supported=False)
    d_min = MIN_DISTANCE_FRACTION * geometry.extent
    analytic = light_samplers(scene.lights, 0, d_min, include={2}, area_estimator="analytic")[0]
    sampled = light_samplers(scene.lights, 0, d_min, include={2})[0]
    analytic.samples_per_point = sampled.samples_per_point  # both draw the same 9 samples per point
    analytic.kind = kind
    points, ids = floor_points(), np.arange(64, dtype=np.int64)
    got = Shader(scene, geometry, plan, [analytic], np.float64([0, 2, 3])).shade(points, ids).diffuse
    if kind is SamplerKind.SAMPLED:
        want = Shader(scene, geometry, plan, [sampled], np.float64([0, 2, 3])).shade(points, ids).diffuse
    else:
        want = np.float32(0.5) * analytic.irradiance(points.position, points.normal)
    np.testing.assert_array_equal(got, want)
    assert got.max() > 0


# ---- one decision: the plan's light samples are what the samplers draw --------------------------

PLAN_CASES = [(name, estimator, local, shading)
              for name in ("cornell", "disco", "spheres", "sun")
              for estimator in ("sampled", "analytic")
              for local, shading in ((False, None), (True, None), (True, "gouraud"))]


@pytest.mark.parametrize("name, estimator, local, shading", PLAN_CASES)
def test_the_plan_decides_the_samples_every_sampler_draws(name, estimator, local, shading):
    """Plan, samplers and stats agree for the physical, local and model references (the model
    reference of an analytic scene used to plan 16 samples while its sampler drew none)."""
    from shadecheck.raytrace import render
    from shadecheck.raytrace.renderer import prepare_frame
    from shadecheck.scenes.loader import load_scene

    scene = load_scene(name).with_overrides(width=8, height=6, area_estimator=estimator)
    frame = prepare_frame(scene, local, shading)
    planned = sum(lp.samples for lp in frame.plan.lights if lp.contributes)
    assert sum(s.samples_per_point for s in frame.tracer.samplers) == planned == frame.samples_per_ray
    for sampler in frame.tracer.samplers:
        if sampler.kind is not SamplerKind.DELTA:
            assert sampler.samples_per_point == frame.plan.lights[sampler.index].samples
    result = render(scene, local_only=local, shading=shading, threads=1)
    assert result.stats["light_samples_per_hit"] == (planned if frame.tracer.samplers else 0)


def test_an_analytic_light_draws_none_or_all_of_its_samples(scene_from_toml):
    light = scene_from_toml(SCENE).lights[2]
    assert AnalyticAreaLight(2, light, 0, 1e-6, 0).samples_per_point == 0
    assert AnalyticAreaLight(2, light, 0, 1e-6).samples_per_point == 9
    with pytest.raises(ValueError, match="0 or its 9 samples"):
        AnalyticAreaLight(2, light, 0, 1e-6, 4)


# ---- one set-up: the ray tracer's model reference and the rasterizer sample lights alike --------

@pytest.mark.parametrize("name", ["cornell", "disco", "spheres", "fog", "hard/many_lights"])
def test_model_reference_and_rasterizer_share_their_light_samplers(name):
    from shadecheck.raster.software import Frame
    from shadecheck.raytrace.renderer import prepare_frame
    from shadecheck.scenes.loader import load_scene

    scene = load_scene(name).with_overrides(width=8, height=6, spp=1)
    raster = Frame.build(scene)
    traced = prepare_frame(scene, True, "phong").tracer
    assert [(type(s), s.kind, s.samples_per_point) for s in raster.samplers] == \
        [(type(s), s.kind, s.samples_per_point) for s in traced.samplers]
    points = floor_points(16)
    ids = np.arange(16, dtype=np.int64)
    for a, b in zip(raster.samplers, traced.samplers):
        sa, sb = a.sample(points.position, ids, np.ones(16, np.float32)), b.sample(points.position, ids,
                                                                                   np.ones(16, np.float32))
        np.testing.assert_array_equal(sa.intensity, sb.intensity)
        np.testing.assert_array_equal(sa.to_light, sb.to_light)


def test_a_tiled_model_reference_is_the_whole_one(monkeypatch):
    """The model scene (spp 1) is made once, by prepare_frame: tiles, their key and the assembled
    result all start from the scene as given."""
    from shadecheck.raytrace import render, renderer
    from shadecheck.raytrace.renderer import prepare_frame
    from shadecheck.raytrace.tiles import render_tiled
    from shadecheck.scenes.loader import load_scene

    monkeypatch.setattr(renderer, "MIN_CHUNK_RAYS", 96)  # a grid of several chunks, so tiles differ
    monkeypatch.setattr(renderer, "MAX_CHUNK_RAYS", 96)
    scene = load_scene("cornell").with_overrides(width=24, height=18, spp=4, area_samples=4)
    assert prepare_frame(scene, True, "gouraud").scene.render.spp == 1
    assert prepare_frame(scene).scene is scene
    whole = render(scene, shading="gouraud", threads=1)
    tiled = render_tiled(scene, 3, shading="gouraud")
    for layer in ("beauty", "diffuse", "specular", "edge_distance"):
        np.testing.assert_array_equal(getattr(tiled.image, layer), getattr(whole.image, layer))
    assert tiled.stats["primary_rays"] == whole.stats["primary_rays"] == 24 * 18
    assert tiled.stats["chunks"] == whole.stats["chunks"] == 5
    assert tiled.settings == whole.settings and tiled.plan == whole.plan


# ---- the caster hook: a tool sees every ray without reaching into the tracer ---------------------

def test_the_caster_hook_sees_every_ray_of_the_render():
    from shadecheck.raytrace import render
    from shadecheck.raytrace.renderer import frame_result, prepare_frame, trace_pixels
    from shadecheck.scenes.loader import load_scene
    from shadecheck.validation.performance.bench import RecordingCaster, recorded_rays

    scene = load_scene("cornell").with_overrides(width=24, height=18, area_samples=4)
    wrapped = []
    frame = prepare_frame(scene, caster_hook=lambda c: wrapped.append(RecordingCaster(c)) or wrapped[-1])
    assert len(wrapped) == 1 and frame.tracer.caster is wrapped[0]
    block = trace_pixels(frame, 0, 24 * 18, 1)
    hooked = frame_result(scene, frame.summary(), block, threads=1, seconds=dict(geometry=0, bvh=0, trace=0), wall=0)
    plain = render(scene, threads=1)
    np.testing.assert_array_equal(hooked.image.beauty, plain.image.beauty)
    batches = wrapped[0].batches
    assert sum(len(b[1]) for b in batches if b[0] == "intersect") == plain.stats["primary_rays"]
    assert sum(len(b[1]) for b in batches if b[0] == "occluded") == plain.stats["shadow_rays"] > 0
    geometry, recorded, stats = recorded_rays(scene)
    assert len(recorded) == len(batches) and stats["shadow_rays"] == plain.stats["shadow_rays"]
    assert all(np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2]) for a, b in zip(recorded, batches))
