"""Analytic ground-truth images of the diffuse term, at pixel centres, from closed-form irradiance.

For every pixel centre the primary hit (Embree, the ray tracer's own
:func:`raytrace.renderer.surface_points`, so the same positions, normals and kd) is shaded
with exact irradiance: ``kd · Σ E_light · V``. Point and directional lights use
:func:`shading.polygon_irradiance.point_irradiance` / ``directional_irradiance`` and, where
they cast shadows, the ray tracer's own shadow-ray visibility (one ray is exact for a delta
light). Area lights use Lambert's polygon formula and are **unshadowed only**: a scene whose
area light casts shadows raises :class:`AnalyticUnavailable` (render it with shadows off to
compare). Lambert's formula needs inverse-square attenuation 1/(c2·d²).

The ray tracer rendered with ``spp = 1`` shoots exactly these rays, so its diffuse layer
must equal this image for delta lights and converge to it as an area light's ``samples`` grows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shadecheck.raytrace.caster import RayCaster
from shadecheck.raytrace.offset import face_offsets, offset_origins, shadow_tfar
from shadecheck.raytrace.renderer import surface_points
from shadecheck.scenes.geometry import build_geometry
from shadecheck.scenes.model import AreaLight, DirectionalLight, PointLight, Scene
from shadecheck.shading.camera import PinholeCamera
from shadecheck.shading.polygon_irradiance import directional_irradiance, parallelogram, point_irradiance, polygon_irradiance


class AnalyticUnavailable(ValueError):
    """The scene's lighting has no closed form here (shadowed or non-inverse-square area light)."""


@dataclass
class AnalyticImage:
    """Exact diffuse term at pixel centres.

    Attributes
    ----------
    diffuse : (H, W, 3) float64
    alpha : (H, W) bool, whether the pixel centre's ray hits a surface
    notes : list of str
    """

    diffuse: np.ndarray
    alpha: np.ndarray
    notes: list[str] = field(default_factory=list)


def check_supported(scene: Scene) -> None:
    """Raise :class:`AnalyticUnavailable` unless every light has a closed form here."""
    for i, light in enumerate(scene.lights):
        if isinstance(light, AreaLight):
            c0, c1, c2 = light.attenuation
            if light.shadows:
                raise AnalyticUnavailable(f"lights[{i}]: the analytic area light is unshadowed only "
                                          "(render with shadows off to compare)")
            if not (c0 == 0 and c1 == 0 and c2 > 0):
                raise AnalyticUnavailable(f"lights[{i}]: Lambert's formula needs attenuation 1/(c2·d²), "
                                          f"got {list(light.attenuation)}")


def _visible(caster: RayCaster, pts, to_light: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """The ray tracer's visibility of one delta light from each point: (M,) bool.

    As in :func:`raytrace.renderer.shade_direct`: a light behind the geometric plane is not
    visible from the shaded side; otherwise an offset shadow ray decides.
    """
    above = np.einsum("ij,ij->i", pts.geometric, to_light) > 0
    origins = offset_origins(pts.position, pts.geometric, pts.offset)
    blocked = caster.occluded(origins, to_light.astype(np.float32), shadow_tfar(origins, distance))
    return above & ~blocked


def analytic_diffuse(scene: Scene) -> AnalyticImage:
    """The exact diffuse layer of ``scene`` at pixel centres (see the module docstring).

    Raises
    ------
    AnalyticUnavailable
        An area light casts shadows or is not inverse-square attenuated.
    """
    check_supported(scene)
    geometry = build_geometry(scene)
    cam = scene.camera
    camera = PinholeCamera.from_scene(cam)
    i, j = np.divmod(np.arange(cam.width * cam.height), cam.width)
    dirs = camera.directions(j + 0.5, i + 0.5)
    caster = RayCaster(geometry)
    hits = caster.intersect(np.broadcast_to(camera.position.astype(np.float32), dirs.shape), dirs)
    hit = np.nonzero(hits.face >= 0)[0]
    out = np.zeros((cam.width * cam.height, 3))
    notes = ["analytic: exact irradiance at pixel centres; area lights unshadowed"]
    if hit.size:
        pts = surface_points(geometry, face_offsets(geometry), hits.face[hit], hits.u[hit], hits.v[hit], dirs[hit])
        x = pts.position
        n = pts.normal.astype(np.float64)
        irradiance = np.zeros((len(hit), 3))
        for light in scene.lights:
            if isinstance(light, PointLight):
                e = point_irradiance(x, n, light.position, light.intensity, light.attenuation)
                if light.shadows:
                    v = np.asarray(light.position) - x
                    d = np.linalg.norm(v, axis=1)
                    e *= _visible(caster, pts, v / np.maximum(d, 1e-300)[:, None], d)[:, None]
            elif isinstance(light, DirectionalLight):
                e = directional_irradiance(n, light.direction, light.intensity)
                if light.shadows:
                    to_light = -np.broadcast_to(np.asarray(light.direction, np.float64), x.shape)
                    e *= _visible(caster, pts, to_light, np.full(len(x), np.inf))[:, None]
            else:
                poly = parallelogram(light.corner, light.edge1, light.edge2)
                e = polygon_irradiance(x, n, poly, light.radiance) / light.attenuation[2]
            irradiance += e
        out[hit] = np.take(geometry.materials.kd, pts.material, axis=0).astype(np.float64) * irradiance
    alpha = np.zeros(cam.width * cam.height, bool)
    alpha[hit] = True
    return AnalyticImage(out.reshape(cam.height, cam.width, 3), alpha.reshape(cam.height, cam.width), notes)


def relative_rms_error(estimate: np.ndarray, exact: AnalyticImage) -> float:
    """sqrt(mean((estimate − exact)²)) / mean(exact) over the pixels that hit a surface."""
    m = exact.alpha
    if not m.any():
        return 0.0
    mean = float(np.mean(exact.diffuse[m]))
    err = float(np.sqrt(np.mean((np.asarray(estimate, np.float64)[m] - exact.diffuse[m]) ** 2)))
    return err / mean if mean > 0 else err


def convergence(scene: Scene, samples: tuple[int, ...] = (4, 16, 64, 256)) -> dict:
    """The ray tracer's area-light error against Lambert's formula at several sample counts.

    Renders ``scene`` at ``spp = 1`` (pixel centres, the analytic image's rays) with each
    ``area_samples`` and fits the slope of log(error) against log(samples): −0.5 is plain
    Monte Carlo, stratification does better.

    Returns
    -------
    dict
        ``samples``, ``errors`` (relative RMS), ``slope``.
    """
    from shadecheck.raytrace import render

    exact = analytic_diffuse(scene)
    errors = [relative_rms_error(render(scene.with_overrides(spp=1, area_samples=s)).image.diffuse, exact)
              for s in samples]
    slope = float(np.polyfit(np.log(samples), np.log(np.maximum(errors, 1e-300)), 1)[0])
    return {"samples": list(samples), "errors": errors, "slope": slope}
