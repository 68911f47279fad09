"""What the pipeline conventions (the ``[raster]`` table) mean for a rasterizer's notes."""

from __future__ import annotations

from shadecheck.scenes.model import Scene


def convention_notes(scene: Scene, shading: str) -> list[str]:
    """What the pipeline conventions mean for this mode (a rasterizer's notes)."""
    conv = scene.raster
    notes = []
    if conv.clamp == "vertex":
        notes.append("clamp = vertex: the beauty is interpolated from clamped vertex colours; the term layers are "
                     "not clamped" if shading != "phong" else
                     "clamp = vertex: phong shading has no vertex colours to clamp (the convention does not apply)")
    if conv.subpixel_bits is not None:
        notes.append(f"subpixel_bits = {conv.subpixel_bits}: projected vertices snapped to 1/{2 ** conv.subpixel_bits} px"
                     + (" (coverage only; the weights from the unsnapped triangles)"
                        if conv.subpixel_weights == "exact" else ""))
    if conv.flat == "provoking" and shading == "flat":
        notes.append("flat = provoking: each triangle has the colour of its last vertex, with that vertex's normal")
    return notes
