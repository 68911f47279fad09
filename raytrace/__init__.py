"""The ray-traced reference: Embree primary rays, the shared Phong equation, shadow rays."""

from shadecheck.raytrace.renderer import render

__all__ = ["render"]
