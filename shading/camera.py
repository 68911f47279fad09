"""The pinhole camera: primary rays for the ray tracer, projection for the rasterizers.

Conventions (both directions use the same numbers, so pixel centres line up exactly):
forward f = normalize(look_at − position), right r = normalize(f × up), true up u = r × f.
A point at continuous pixel coordinates (px, py) — px = j + 0.5 and py = i + 0.5 at the
centre of row i, column j, row 0 at the top — lies on the ray direction
``f + x·r + y·u`` with ``x = (2·px/W − 1)·tan(fov/2)·W/H`` and ``y = (1 − 2·py/H)·tan(fov/2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shadecheck.scenes.model import Camera

from shadecheck.shading.sampling import pixel_sample_offsets

# The rasterizers' near plane, as a fraction of the scene's size: far closer than any surface a
# pixel-centre ray could hit in a real scene, yet it keeps 1/depth finite (with reversed float
# depth the GL engines keep ~7 significant digits of depth at any distance, so it only decides
# how close to the eye geometry may be).
NEAR_FRACTION = 1e-6


@dataclass(frozen=True)
class PinholeCamera:
    """An orthonormal camera frame in float64 with the image size and field of view."""

    position: np.ndarray  # (3,) float64
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    tan_half_fov: float
    width: int
    height: int

    @classmethod
    def from_scene(cls, camera: Camera) -> "PinholeCamera":
        pos = np.asarray(camera.position, np.float64)
        f = np.asarray(camera.look_at, np.float64) - pos
        f /= np.linalg.norm(f)
        r = np.cross(f, np.asarray(camera.up, np.float64))
        r /= np.linalg.norm(r)
        u = np.cross(r, f)
        return cls(pos, f, r, u, math.tan(math.radians(camera.fov) / 2), camera.width, camera.height)

    @property
    def aspect(self) -> float:
        return self.width / self.height

    def view_matrix(self) -> np.ndarray:
        """World → eye in OpenGL's convention (the eye looks down −z): 4×4 float64, row-major."""
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3] = self.right, self.up, -self.forward
        m[:3, 3] = -m[:3, :3] @ self.position
        return m

    def image_plane(self, px: np.ndarray, py: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Continuous pixel coordinates (N,) to image-plane coordinates (x, y) (N,) float64 at depth 1.

        The one place where the pixel-centre convention lives: every renderer's rays go
        through ``f + x·r + y·u``.
        """
        x = (2.0 * px / self.width - 1.0) * self.tan_half_fov * self.aspect
        y = (1.0 - 2.0 * py / self.height) * self.tan_half_fov
        return x, y

    def ray_components(self, x: np.ndarray, y: np.ndarray) -> list[np.ndarray]:
        """Unnormalized world directions ``f + x·r + y·u`` as three (N,) float64 components.

        One component at a time: the same arithmetic as on (N, 3) arrays, without numpy's
        slow length-3 inner loops (this runs for every primary ray). A point at forward depth
        z on the ray is ``position + z·d``.
        """
        return [self.forward[c] + x * self.right[c] + y * self.up[c] for c in range(3)]

    def directions(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """Unit ray directions through continuous pixel coordinates.

        Parameters
        ----------
        px, py : (N,) float64
            Column and row coordinates; ``j + 0.5``, ``i + 0.5`` are pixel centres.

        Returns
        -------
        (N, 3) float32
        """
        d = self.ray_components(*self.image_plane(px, py))
        length = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        out = np.empty((len(length), 3), np.float32)
        for c in range(3):
            out[:, c] = d[c] / length
        return out

    def sample_positions(self, first_pixel: int, stop_pixel: int, spp: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """Continuous pixel coordinates of the primary rays of pixels ``first_pixel … stop_pixel − 1``.

        Pixels are numbered row-major (``i·W + j``) and rays are ordered pixel-major, samples
        inner. With ``spp = 1`` each ray goes exactly through its pixel centre, otherwise
        through stratified jittered points.

        Returns
        -------
        px, py : ((stop − first)·spp,) float64
        """
        pixel = np.arange(first_pixel, stop_pixel, dtype=np.int64)
        i, j = np.divmod(pixel, self.width)
        offsets = pixel_sample_offsets(pixel, spp, seed)  # (P, spp, 2) in [0, 1)
        px = j[:, None] + offsets[..., 0]
        py = i[:, None] + offsets[..., 1]
        return px.reshape(-1), py.reshape(-1)

    def to_camera_space(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) to camera coordinates (N, 3) float64: (right, up, forward)."""
        p = np.asarray(points, np.float64) - self.position
        return np.stack([p @ self.right, p @ self.up, p @ self.forward], axis=-1)

    def camera_to_pixels(self, cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Camera coordinates (N, 3) with forward depth > 0 to continuous pixel coordinates."""
        x = cam[:, 0] / cam[:, 2] / (self.tan_half_fov * self.aspect)
        y = cam[:, 1] / cam[:, 2] / self.tan_half_fov
        return (x + 1.0) * 0.5 * self.width, (1.0 - y) * 0.5 * self.height
