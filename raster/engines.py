"""Registers the rasterizer engines ``raster`` (numpy) and ``gl`` (OpenGL) with the registry."""

from __future__ import annotations

from validation.engines import register


def _software(scene, *, shading=None, local_only=False, threads=None, progress=None):
    from .software import render

    return render(scene, shading=shading or "phong", progress=progress)


def _gl(scene, *, shading=None, local_only=False, threads=None, progress=None):
    from .gl import render

    return render(scene, shading=shading or "phong", progress=progress)


register("raster", _software)
register("gl", _gl)
