"""The ray-traced reference: Embree primary rays, the shared Phong equation, shadow rays."""

from .renderer import render

__all__ = ["render"]
