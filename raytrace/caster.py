"""Embree ray casting (embreex): closest hits and shadow-ray occlusion for float32 batches."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shadecheck.scenes.geometry import TriangleGeometry


@dataclass
class Hits:
    """Closest hits of N rays.

    Attributes
    ----------
    face : (N,) int32, hit triangle or −1 for a miss
    u, v : (N,) float32, barycentrics: hit = (1 − u − v)·v0 + u·v1 + v·v2
    t : (N,) float32, ray parameter of the hit
    """

    face: np.ndarray
    u: np.ndarray
    v: np.ndarray
    t: np.ndarray


class RayCaster:
    """One Embree scene over a :class:`TriangleGeometry`; thread-safe for concurrent queries."""

    def __init__(self, geometry: TriangleGeometry):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        self.empty = geometry.triangle_count == 0
        self._scene = rtcore_scene.EmbreeScene()
        if not self.empty:
            TriangleMesh(self._scene, np.ascontiguousarray(geometry.vertices, np.float32),
                         np.ascontiguousarray(geometry.faces, np.int32))

    def intersect(self, origins: np.ndarray, directions: np.ndarray) -> Hits:
        """Closest hits of rays (N, 3) float32 origins and directions."""
        n = len(origins)
        if self.empty or n == 0:
            z = np.zeros(n, np.float32)
            return Hits(np.full(n, -1, np.int32), z, z, np.full(n, np.inf, np.float32))
        r = self._scene.run(np.ascontiguousarray(origins, np.float32),
                            np.ascontiguousarray(directions, np.float32), output=1)
        return Hits(r["primID"], r["u"], r["v"], r["tfar"])

    def occluded(self, origins: np.ndarray, directions: np.ndarray, tfar: np.ndarray) -> np.ndarray:
        """Whether anything lies on each shadow ray between t = 0 and ``tfar``: (N,) bool."""
        n = len(origins)
        if self.empty or n == 0:
            return np.zeros(n, bool)
        geom = self._scene.run(np.ascontiguousarray(origins, np.float32),
                               np.ascontiguousarray(directions, np.float32),
                               dists=np.ascontiguousarray(tfar, np.float32), query="OCCLUDED")
        return np.asarray(geom) != -1
