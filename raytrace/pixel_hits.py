"""What each pixel centre sees: one Embree primary ray per pixel, the object it hits and how far.

The data of the comparison's edge mask (``validation.comparison.attribution.edge_mask`` takes it):
silhouettes are where neighbouring pixel centres see different objects or far-apart depths.
"""

from __future__ import annotations

import numpy as np


def pixel_center_hits(scene) -> tuple[np.ndarray, np.ndarray]:
    """The object and the hit distance seen through each pixel centre (one Embree ray per pixel).

    Returns
    -------
    object_ids : (H, W) int32, index into ``scene.objects``; −1 where the ray misses
    depth : (H, W) float32, hit distance; ``inf`` where it misses
    """
    from shadecheck.raytrace.caster import RayCaster
    from shadecheck.scenes.geometry import build_geometry
    from shadecheck.shading.camera import PinholeCamera

    geometry = build_geometry(scene)
    camera = PinholeCamera.from_scene(scene.camera)
    h, w = scene.camera.height, scene.camera.width
    if len(geometry.faces) == 0:  # a scene with no objects: every ray misses
        return np.full((h, w), -1, np.int32), np.full((h, w), np.inf, np.float32)
    i, j = np.divmod(np.arange(h * w, dtype=np.int64), w)
    dirs = camera.directions(j + 0.5, i + 0.5)
    origins = np.broadcast_to(camera.position.astype(np.float32), dirs.shape)
    hits = RayCaster(geometry).intersect(origins, dirs)
    hit = hits.face >= 0
    ids = np.where(hit, geometry.face_object[np.maximum(hits.face, 0)], -1).astype(np.int32)
    depth = np.where(hit, hits.t, np.inf).astype(np.float32)
    return ids.reshape(h, w), depth.reshape(h, w)
