"""The ray tracer as the engine registry calls it."""

from __future__ import annotations


def raytrace(scene, *, shading=None, local_only=False, threads=None, progress=None):
    """The ray-traced reference; with ``shading``, what a rasterizer in that mode should compute."""
    from shadecheck.raytrace.renderer import render

    return render(scene, threads=threads, local_only=local_only, progress=progress, shading=shading)
