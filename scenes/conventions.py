"""The pipeline conventions and profiles, as data: what every key of a scene's ``[raster]`` table means.

Real rasterizers compute the illumination equation each by its own documented rules (OpenGL's
fixed function clamps vertex colours and uses Blinn-Phong; three.js divides diffuse by π …).
Each rule is one :class:`Convention` here — its ``[raster]`` key, its values, its default and
one line of help — and a :class:`Profile` is a named row of this table: the conventions one
real pipeline follows, each with the source it comes from. The loader, the command-line
options, the export, the engines and the identification of unknown images all read these
tables; nothing else spells a convention's values.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

# The highlight models a material can name (its ``specular_model``).
SPECULAR_MODELS = ("phong", "blinn-phong")


@dataclass(frozen=True)
class Convention:
    """One pipeline rule: the ``[raster]`` key ``name``, its allowed ``choices`` and ``default``.

    ``help`` is one line for ``--help`` and ``shadecheck profiles``; the command-line option is
    :attr:`option` (``area_sampling`` → ``--area-sampling``).
    """

    name: str
    choices: tuple[str, ...]
    default: str
    help: str

    @property
    def option(self) -> str:
        return "--" + self.name.replace("_", "-")


CONVENTIONS: dict[str, Convention] = {c.name: c for c in (
    Convention("interpolation", ("perspective", "screen"), "perspective",
               "perspective-correct (GPUs) or screen (linear in the image plane, scanline)"),
    Convention("clamp", ("none", "vertex"), "none",
               "vertex: colours clamped to [0, 1] before interpolation"),
    Convention("viewer", ("local", "infinite"), "local",
               "local (V toward the eye) or infinite (V = -forward)"),
    Convention("flat", ("centroid", "provoking"), "centroid",
               "flat shading at the centroid or the provoking (last) vertex"),
    Convention("area_sampling", ("stratified", "fixed"), "stratified",
               "area lights: stratified per shaded point, or fixed (the same lattice points everywhere)"),
    Convention("highlight", ("scene",) + SPECULAR_MODELS, "scene",
               "the highlight the pipeline computes: the scene's per material, or one for all"),
)}


@dataclass(frozen=True)
class Profile:
    """A named bundle of conventions: what one real pipeline computes.

    ``conventions`` holds only the values that differ from each convention's default;
    ``sources`` says, per convention, where the pipeline's rule is written down.
    """

    name: str
    description: str
    conventions: Mapping[str, str] = field(default_factory=dict)
    sources: Mapping[str, str] = field(default_factory=dict)

    def values(self) -> dict[str, str]:
        """Every convention's value under this profile (the defaults where it says nothing)."""
        return {name: self.conventions.get(name, c.default) for name, c in CONVENTIONS.items()}


PROFILES: dict[str, Profile] = {p.name: p for p in (
    Profile("textbook", "the lecture's Phong model, computed as written (the default)"),
    Profile(
        "opengl-fixed-function",
        "OpenGL's fixed-function lighting (glLight/glMaterial, GL_SMOOTH/GL_FLAT), as the opengl engine draws it",
        {"clamp": "vertex", "flat": "provoking", "highlight": "blinn-phong"},
        {"clamp": "OpenGL 4.6 compatibility profile §12.2.1: the lit colour is clamped to [0, 1] per vertex",
         "flat": "OpenGL 4.6 §13.6: flat shading takes the provoking (last) vertex's colour",
         "highlight": "OpenGL 4.6 compatibility profile §12.2.1.1: (N·H)^s with H = normalize(L + V)"},
    ),
)}
