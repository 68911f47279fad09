"""Shared helpers of the hard-case tests: loading, exact reference numbers, rescaling, rasterizers.

The expected numbers are computed here in float64 from the scene itself — the renderer's own
float32 primary rays intersected analytically with the case's planes — so a test states
what every pixel must hold, independently of the code under test.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from shadecheck.raytrace import render
from shadecheck.scenes.loader import load_scene
from shadecheck.scenes.model import AreaLight, DirectionalLight, PointLight, Scene
from shadecheck.shading.camera import PinholeCamera
from tests.conftest import skip_optional

# Rasterizer engines, the module that must exist for them, and the relative tolerance
# each must keep against the ray tracer with shadows off (spp = 1): the numpy rasterizer shares the
# equation and its float32 arithmetic, GL differs by float32 rounding in the driver.
RASTER_ENGINES = {"raster": ("shadecheck.raster.software", 1e-4), "gl": ("shadecheck.raster.gl", 2e-3)}
LAYERS = ("ambient", "diffuse", "specular", "beauty")


def hard(name: str, **overrides) -> Scene:
    """Load ``scenes/library/hard/NAME.toml`` with :meth:`Scene.with_overrides` applied."""
    scene = load_scene(f"hard/{name}")
    return scene.with_overrides(**overrides) if overrides else scene


def trace(scene: Scene, **kwargs):
    """The ray tracer's result (spp as in the scene)."""
    return render(scene, **kwargs)


def pixel_rays(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Camera position (3,) float64 and the renderer's float32 pixel-centre directions as (H, W, 3) float64."""
    cam = PinholeCamera.from_scene(scene.camera)
    w, h = scene.camera.width, scene.camera.height
    px, py = cam.sample_positions(0, w * h, 1, 0)
    d = cam.directions(px, py).astype(np.float64).reshape(h, w, 3)
    # The ray tracer casts from the float32 camera position: use the same origin.
    return cam.position.astype(np.float32).astype(np.float64), d


def plane_hits(scene: Scene, point, normal, half_size=None, axes=None):
    """Where each pixel-centre ray meets a plane: positions (H, W, 3), t (H, W), inside (H, W) bool.

    ``half_size`` and ``axes`` (two unit in-plane vectors) restrict ``inside`` to the
    rectangle ``point + a·axes[0] + b·axes[1]``, |a| ≤ half_size[0], |b| ≤ half_size[1].
    """
    origin, d = pixel_rays(scene)
    point, normal = np.asarray(point, np.float64), np.asarray(normal, np.float64)
    denom = d @ normal
    with np.errstate(divide="ignore", invalid="ignore"):  # rays parallel to the plane: t = ±inf
        t = ((point - origin) @ normal) / denom
        p = origin + t[..., None] * d
    inside = np.isfinite(t) & (t > 0)
    if half_size is not None:
        for axis, half in zip(axes, half_size):
            inside &= np.abs((p - point) @ np.asarray(axis, np.float64)) <= half
    return p, t, inside


def to_viewer(scene: Scene) -> np.ndarray:
    """Unit V at each pixel centre: (H, W, 3) float64."""
    return -pixel_rays(scene)[1]


def phong_direct(normal, view, to_light, incident, kd, ks, n, blinn=False):
    """Float64 Phong (or Blinn-Phong) diffuse and specular of one light: arrays broadcast over (..., 3)."""
    cos = np.sum(normal * to_light, axis=-1)
    diffuse = np.asarray(kd) * np.asarray(incident) * np.maximum(cos, 0)[..., None]
    if blinn:
        h = to_light + view
        rv = np.clip(np.sum(normal * h, axis=-1) / np.linalg.norm(h, axis=-1), 0, 1)
    else:
        r = 2 * cos[..., None] * normal - to_light
        rv = np.clip(np.sum(r * view, axis=-1), 0, 1)
    with np.errstate(divide="ignore"):
        lobe = np.power(rv, n)
    specular = np.where((cos > 0)[..., None], np.asarray(ks) * np.asarray(incident) * lobe[..., None], 0.0)
    return diffuse, specular


def rel_error(got, expected, floor=0.0):
    """|got − expected| / max(|expected|, floor), elementwise."""
    return np.abs(np.asarray(got, np.float64) - expected) / np.maximum(np.abs(expected), floor)


def rescale(scene: Scene, factor: float, shift=(0.0, 0.0, 0.0)) -> Scene:
    """The same scene with every coordinate mapped by x → factor·x + shift.

    Attenuation coefficients are adjusted so that every light delivers the same incident
    intensity at corresponding points (c1/f, c2/f² for point lights; c0·f², c1·f for area
    lights, whose area grows by f²), so the image must not change.
    """
    shift = np.asarray(shift, np.float64)

    def pt(p):
        return tuple(float(x) for x in np.asarray(p, np.float64) * factor + shift)

    def vec(v):
        return tuple(float(x) * factor for x in v)

    camera = replace(scene.camera, position=pt(scene.camera.position), look_at=pt(scene.camera.look_at))
    objects = tuple(replace(o, scale=vec(o.scale), translate=pt(o.translate)) for o in scene.objects)
    lights = []
    for light in scene.lights:
        if isinstance(light, PointLight):
            c0, c1, c2 = light.attenuation
            light = replace(light, position=pt(light.position), attenuation=(c0, c1 / factor, c2 / factor**2))
        elif isinstance(light, AreaLight):
            c0, c1, c2 = light.attenuation
            light = replace(light, corner=pt(light.corner), edge1=vec(light.edge1), edge2=vec(light.edge2),
                            attenuation=(c0 * factor**2, c1 * factor, c2))
        else:
            assert isinstance(light, DirectionalLight)
        lights.append(light)
    return replace(scene, camera=camera, objects=objects, lights=tuple(lights))


def raster_render(engine: str, scene: Scene):
    """Render with a rasterizer (Phong shading); skip when it has not landed or cannot run here."""
    from shadecheck.validation.engines import EngineUnavailable, render_with

    module, _ = RASTER_ENGINES[engine]
    pytest.importorskip(module, reason=f"{module} does not exist yet")
    try:
        return render_with(engine, scene, shading="phong")
    except EngineUnavailable as exc:
        skip_optional(f"{engine}: {exc}")


def compare_images(test, reference, floor_fraction=1e-3):
    """Worst relative error per layer at pixels both images cover fully, and the coverage mismatch.

    Errors are relative to each reference value, floored at ``floor_fraction`` of the
    layer's largest reference value (so a value of 1e-9 next to 1 is not judged relatively).

    Returns
    -------
    worst : dict layer → float
    mismatched : int, pixels covered by exactly one of the two
    both : (H, W) bool, the pixels compared
    """
    both = (test.alpha == 1) & (reference.alpha == 1)
    mismatched = int(((test.alpha > 0) != (reference.alpha > 0)).sum())
    worst = {}
    for layer in LAYERS:
        ref = reference.layer(layer)[both].astype(np.float64)
        got = test.layer(layer)[both]
        scale = np.abs(ref).max(initial=0.0)
        worst[layer] = float(rel_error(got, ref, max(scale * floor_fraction, 1e-30)).max(initial=0.0))
    return worst, mismatched, both


def finite_nonnegative(image) -> bool:
    """Every layer finite and ≥ 0."""
    return all(np.isfinite(image.layer(l)).all() and (image.layer(l) >= 0).all() for l in LAYERS)


def measured(case: str, what: str, value: float) -> None:
    """Print a measured worst error (``pytest -s`` shows them; the closing note lists them)."""
    print(f"[hard-case {case}] {what}: {value:.3g}", flush=True)


def sphere_mask(scene: Scene, centre, radius: float) -> np.ndarray:
    """Pixels whose centre ray passes within ``radius`` of ``centre`` in front of the camera: (H, W) bool."""
    origin, d = pixel_rays(scene)
    c = np.asarray(centre, np.float64) - origin
    along = d @ c
    return (np.linalg.norm(np.cross(d, c), axis=-1) < radius) & (along > 0)
