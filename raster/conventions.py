"""What the pipeline conventions (the ``[raster]`` table) mean for a rasterizer's notes."""

from __future__ import annotations

from shadecheck.scenes.model import Scene


def convention_notes(scene: Scene, shading: str) -> list[str]:
    """What the pipeline conventions mean for this mode (a rasterizer's notes)."""
    conv = scene.raster
    notes = []
    per_pixel = shading == "phong" or (shading == "flat" and conv.flat == "fragment")
    if conv.clamp == "vertex":
        notes.append("clamp = vertex: the beauty is interpolated from clamped vertex colours; the term layers are "
                     "not clamped" if not per_pixel else
                     f"clamp = vertex: {shading} shading lights every pixel, it has no vertex colours to clamp "
                     "(the convention does not apply)")
    if conv.flat == "fragment" and shading == "flat":
        notes.append("flat = fragment: the face normal at every pixel, with L, V, distances and depth cue per pixel")
    if conv.specular == "none":
        notes.append("specular = none: the mode computes no highlight (the plan schedules none)")
    if conv.depth_cue_at == "fragment" and scene.depth_cue is not None and not per_pixel:
        notes.append("depth_cue_at = fragment: the depth cue is applied per pixel to the interpolated colour")
    if conv.depth_cue_curve == "smoothstep" and scene.depth_cue is not None and scene.depth_cue.mode != "linear":
        notes.append(f"depth_cue_curve = smoothstep applies to a linear depth cue; the scene's "
                     f"{scene.depth_cue.mode} cue is computed as it is")
    if conv.subpixel_bits is not None:
        notes.append(f"subpixel_bits = {conv.subpixel_bits}: projected vertices snapped to 1/{2 ** conv.subpixel_bits} px"
                     + (" (coverage only; the weights from the unsnapped triangles)"
                        if conv.subpixel_weights == "exact" else ""))
    if conv.flat == "provoking" and shading == "flat":
        notes.append("flat = provoking: each triangle has the colour of its last vertex, with that vertex's normal")
    return notes
