"""The rasterizer engines ``raster`` (numpy), ``gl`` (OpenGL shaders) and ``opengl`` (OpenGL's fixed
function) as the registry calls them.

:mod:`shadecheck.validation.engines` names these functions; this module imports nothing
heavy until an engine is used.
"""

from __future__ import annotations


def software(scene, *, shading=None, local_only=False, threads=None, progress=None):
    """The numpy z-buffer rasterizer (local illumination; ``threads`` is not used)."""
    from shadecheck.raster.software import render

    return render(scene, shading=shading or "phong", progress=progress)


def gl(scene, *, shading=None, local_only=False, threads=None, progress=None):
    """The OpenGL rasterizer running the GLSL shaders (local illumination)."""
    from shadecheck.raster.gl import render

    return render(scene, shading=shading or "phong", progress=progress)


def opengl(scene, *, shading=None, local_only=False, threads=None, progress=None):
    """OpenGL's fixed-function pipeline (Gouraud by default; it has no per-pixel mode)."""
    from shadecheck.raster.fixed_function import render

    return render(scene, shading=shading or "gouraud", progress=progress)
