"""What the pipeline conventions (the ``[raster]`` table) mean for a rasterizer's notes."""

from __future__ import annotations

from shadecheck.scenes.model import Scene


def convention_notes(scene: Scene, shading: str) -> list[str]:
    """What the pipeline conventions mean for this mode (a rasterizer's notes)."""
    conv = scene.raster
    forms = conv.forms
    evaluation, equation, grid = forms.evaluation, forms.equation, forms.grid
    notes = []
    per_pixel = evaluation.per_pixel(shading)
    if evaluation.clamp_vertex:
        notes.append("clamp = vertex: the beauty is interpolated from clamped vertex colours; the term layers are "
                     "not clamped" if not per_pixel else
                     f"clamp = vertex: {shading} shading lights every pixel, it has no vertex colours to clamp "
                     "(the convention does not apply)")
    if evaluation.flat_per_fragment(shading):
        notes.append("flat = fragment: the face normal at every pixel, with L, V, distances and depth cue per pixel")
    if not equation.specular:
        notes.append("specular = none: the mode computes no highlight (the plan schedules none)")
    if evaluation.fragment_cue(shading, scene.depth_cue is not None):
        notes.append("depth_cue_at = fragment: the depth cue is applied per pixel to the interpolated colour")
    if (equation.depth_cue_smoothstep and scene.depth_cue is not None
            and not equation.smoothstep_cue(scene.depth_cue.mode)):
        notes.append(f"depth_cue_curve = smoothstep applies to a linear depth cue; the scene's "
                     f"{scene.depth_cue.mode} cue is computed as it is")
    if grid.snapped:
        notes.append(f"subpixel_bits = {conv.subpixel_bits}: projected vertices snapped to 1/{2 ** conv.subpixel_bits} px"
                     + (" (coverage only; the weights from the unsnapped triangles)"
                        if grid.weights_exact else ""))
    if evaluation.flat_at_provoking(shading):
        notes.append("flat = provoking: each triangle has the colour of its last vertex, with that vertex's normal")
    return notes
