"""The render settings: everything besides the scene file that determines an image's pixels."""

from __future__ import annotations

from shadecheck.scenes.model import Scene


def render_settings(scene: Scene, local_only: bool = False) -> dict:
    """The settings part of an image's key (stored in its EXR header; a reference's key).

    Parameters
    ----------
    local_only : bool
        The image has no shadow rays (``shadows`` is then false for every light).
    """
    return {
        "width": scene.camera.width, "height": scene.camera.height,
        "spp": scene.render.spp, "seed": scene.render.seed,
        "area_estimator": scene.render.area_estimator,
        "area_samples": [getattr(l, "samples", None) for l in scene.lights],
        "shadows": [l.shadows and not local_only for l in scene.lights],
        "turntable": scene.turntable,
    }


def rasterizer_settings(scene: Scene, shading: str | None, raster: dict | None = None) -> dict:
    """A rasterizer's settings: local illumination, its shading mode and the conventions it followed.

    ``raster`` is what the engine states when its pipeline fixes some conventions itself (the
    fixed-function pipeline's clamp, a browser engine's profile); by default the scene's.
    """
    return {**render_settings(scene, local_only=True), "shading": shading,
            "raster": scene.raster.to_dict() if raster is None else raster}
