"""A scene's pipeline conventions decoded once into typed forms: the one module that asks "which value is this?".

pbrt reads a parameter's name once, in a type's ``Create`` function; here :func:`decode` reads the
``[raster]`` values of :data:`scenes.conventions.CONVENTIONS` once and every renderer and reference
takes the forms it returns, by their stage (each :class:`scenes.conventions.Convention` states it):

* :class:`EquationForm`: what is computed at a shaded point — the numpy equation
  (:mod:`shading.illumination`) and the GLSL uniforms take its fields by name;
* :class:`EvaluationForm`: where and how a rasterizer evaluates it — :meth:`EvaluationForm.per_pixel`,
  the vertex clamp, the flat rule, the interpolation, the viewer, where the depth cue is applied;
* :class:`GridForm`: the GPU's sub-pixel grid — the snap, whose weights, which side is lit.

Nothing outside this module compares a convention's value with a string
(``tests/test_decode_once.py`` holds every module of the package to it).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Mapping

from shadecheck.scenes.conventions import CONVENTIONS


class Fresnel(Enum):
    """The highlight's Fresnel term (``fresnel``): none, Schlick's (1 − v)^5, or three.js's spherical Gaussian."""

    NONE = "none"
    SCHLICK = "schlick"
    SCHLICK_SG = "schlick-sg"


class ClampTerms(Enum):
    """What a clamp clamps (``clamp_terms``): the sum, or the highlight apart, or ambient + diffuse only."""

    SUM = "sum"
    SEPARATE_SPECULAR = "separate-specular"
    AMBIENT_DIFFUSE = "ambient-diffuse"


class FlatRule(Enum):
    """Where flat shading lights a triangle (``flat``): at its centroid, its provoking vertex, or per fragment."""

    CENTROID = "centroid"
    PROVOKING = "provoking"
    FRAGMENT = "fragment"


@dataclass(frozen=True)
class HighlightForm:
    """How the highlight is weighted beyond ks·lobe (``specular_cosine``, ``specular_normalization``, ``fresnel``).

    Attributes
    ----------
    cosine : bool
        × max(0, N·L): the BRDF lit by the irradiance (``specular_cosine = "n-dot-l"``).
    normalized : bool
        × (n + 2)/(8π), computed as three.js's G·D = 0.25 · (0.5·n + 1)/π.
    fresnel : Fresnel
        ks replaced by F(V·H) with F0 = ks, F90 = 1.
    gated : bool
        The highlight only where N·L > 0 (``specular_gate = "n-dot-l"``); False: wherever its lobe is positive.
    """

    cosine: bool = False
    normalized: bool = False
    fresnel: Fresnel = Fresnel.NONE
    gated: bool = True

    @property
    def is_plain(self) -> bool:
        """True for the textbook ks·lobe (nothing to do beyond it)."""
        return not (self.cosine or self.normalized) and self.fresnel is Fresnel.NONE and self.gated


@dataclass(frozen=True)
class EquationForm:
    """The illumination equation a pipeline computes at a shaded point (the ``equation`` stage).

    Attributes
    ----------
    highlight_model : str or None
        The one highlight model computed for every material (``"phong"`` / ``"blinn-phong"``, a
        material's ``specular_model`` spelling), or None: each material's own.
    specular : bool
        False: the pipeline computes no highlight at all (``specular = "none"``).
    highlight : HighlightForm
    diffuse_over_pi : bool
        The diffuse coefficient is kd/π (``diffuse = "kd-over-pi"``).
    ambient_from_kd : bool
        Ia multiplies kd/π instead of ka (``ambient = "kd-over-pi"``).
    inverse_power : bool
        three.js's floored inverse power instead of the polynomial falloff (``falloff = "inverse-power"``).
    depth_cue_smoothstep : bool
        A linear depth cue follows 1 − smoothstep(near, far, d) (``depth_cue_curve = "smoothstep"``).
    depth_cue_view_depth : bool
        The depth cue's d is the view depth −z_view, not the eye distance (``depth_cue_distance``).
    exponent_floor, exponent_cap : float
        The highlight's exponent is clamped to [floor, cap] (``exponent_floor``, ``exponent_cap``);
        0 leaves that side as the material gives it (no pipeline caps the exponent at 0).
    linear_range : bool
        A point light falls off as max(0, 1 − d/range), nothing else (``falloff = "linear-range"``).
    """

    highlight_model: str | None = None
    specular: bool = True
    highlight: HighlightForm = HighlightForm()
    diffuse_over_pi: bool = False
    ambient_from_kd: bool = False
    inverse_power: bool = False
    depth_cue_smoothstep: bool = False
    depth_cue_view_depth: bool = False
    exponent_floor: float = 0.0
    exponent_cap: float = 0.0
    linear_range: bool = False

    @property
    def bounds_exponent(self) -> bool:
        """Whether the exponent is clamped at all (the textbook leaves it untouched)."""
        return self.exponent_floor > 0 or self.exponent_cap > 0

    def smoothstep_cue(self, cue_mode: str | None) -> bool:
        """Whether a depth cue of ``cue_mode`` (a scene's ``depth_cue.mode``, None: none) follows the smoothstep."""
        return cue_mode == "linear" and self.depth_cue_smoothstep

    @property
    def is_textbook(self) -> bool:
        return self == EquationForm()


@dataclass(frozen=True)
class EvaluationForm:
    """Where and how a rasterizer evaluates the equation (the ``evaluation`` stage).

    Attributes
    ----------
    screen_interpolation : bool
        Weights linear in the image plane, not perspective-correct (``interpolation = "screen"``).
    clamp_vertex : bool
        Vertex (or flat triangle) colours clamped to [0, 1] before interpolation (``clamp = "vertex"``).
    clamp_fragment : bool
        The colour clamped at every pixel, after interpolation and the fragment's depth cue (``clamp = "fragment"``).
    clamp_terms : ClampTerms
        What either clamp clamps.
    infinite_viewer : bool
        V = −forward everywhere (``viewer = "infinite"``).
    flat : FlatRule
    fixed_area_samples : bool
        Area lights sampled on the same lattice at every point (``area_sampling = "fixed"``).
    depth_cue_at_fragment : bool
        The depth cue applied per fragment on the interpolated colour (``depth_cue_at = "fragment"``).
    facing_winding : bool
        A triangle is lit on the side of its window winding (``facing = "winding"``); see :attr:`GridForm.winding_sides`.
    front_only : bool
        One-sided lighting (``lit_sides = "front"``): the normal is used as given, never turned toward the
        viewer, so a back face is lit with the normal facing away (GL_LIGHT_MODEL_TWO_SIDE = GL_FALSE).
    """

    screen_interpolation: bool = False
    clamp_vertex: bool = False
    clamp_fragment: bool = False
    clamp_terms: ClampTerms = ClampTerms.SUM
    infinite_viewer: bool = False
    flat: FlatRule = FlatRule.CENTROID
    fixed_area_samples: bool = False
    depth_cue_at_fragment: bool = False
    facing_winding: bool = False
    front_only: bool = False

    def per_pixel(self, mode: str) -> bool:
        """Whether ``mode`` evaluates the equation at every pixel: phong, and flat under ``flat = "fragment"``."""
        return mode == "phong" or self.flat_per_fragment(mode)

    def flat_per_fragment(self, mode: str) -> bool:
        """Flat shading lit per pixel with the face normal (three.js's flatShading)."""
        return mode == "flat" and self.flat is FlatRule.FRAGMENT

    def flat_at_provoking(self, mode: str) -> bool:
        """Flat shading with the colour of each triangle's last vertex (OpenGL's provoking vertex)."""
        return mode == "flat" and self.flat is FlatRule.PROVOKING

    def flat_at_centroid(self, mode: str) -> bool:
        return mode == "flat" and self.flat is FlatRule.CENTROID

    def clamps(self, mode: str) -> bool:
        """Vertex (or flat triangle) colours clamped in ``mode``: a per-pixel mode has none to clamp."""
        return self.clamp_vertex and not self.per_pixel(mode)

    def fragment_cue(self, mode: str, has_cue: bool = True) -> bool:
        """The depth cue applied per pixel after interpolating un-cued terms (a mode with vertex or triangle colours)."""
        return self.depth_cue_at_fragment and not self.per_pixel(mode) and has_cue


@dataclass(frozen=True)
class GridForm:
    """The rasterizer's sub-pixel grid (the ``grid`` stage) and the side it lights on it.

    Attributes
    ----------
    subpixel_bits : int or None
        Projected vertices snapped to 1/2^N pixel; None: exact arithmetic.
    snapped_weights : bool
        With a grid, the interpolation weights from the snapped triangle (``subpixel_weights = "snapped"``);
        False: from the unsnapped one (only coverage snapped).
    winding_sides : bool
        On a grid, each triangle is lit on the side of its snapped window winding (``facing = "winding"``).
    """

    subpixel_bits: int | None = None
    snapped_weights: bool = True
    winding_sides: bool = False

    @property
    def snapped(self) -> bool:
        return self.subpixel_bits is not None

    @property
    def weights_snapped(self) -> bool:
        """Weights from the snapped triangle (a grid, and ``subpixel_weights = "snapped"``)."""
        return self.snapped and self.snapped_weights

    @property
    def weights_exact(self) -> bool:
        """Coverage snapped, weights from the unsnapped triangle (a grid, and ``subpixel_weights = "exact"``)."""
        return self.snapped and not self.snapped_weights


@dataclass(frozen=True)
class Forms:
    """The three forms of one set of conventions (:func:`decode`)."""

    equation: EquationForm
    evaluation: EvaluationForm
    grid: GridForm


def _is(values: Mapping, name: str, value: str) -> bool:
    # The registry's own spelling is checked here, so a renamed value fails at import, not silently.
    assert value in CONVENTIONS[name].choices, (name, value)
    return values[name] == value


def decode_equation(values: Mapping) -> EquationForm:
    """The :class:`EquationForm` of a mapping convention name → value (every ``equation`` convention)."""
    model = values["highlight"]
    return EquationForm(
        highlight_model=None if _is(values, "highlight", "scene") else model,
        specular=not _is(values, "specular", "none"),
        highlight=HighlightForm(cosine=_is(values, "specular_cosine", "n-dot-l"),
                                normalized=_is(values, "specular_normalization", "normalized"),
                                fresnel=Fresnel(values["fresnel"]),
                                gated=_is(values, "specular_gate", "n-dot-l")),
        diffuse_over_pi=_is(values, "diffuse", "kd-over-pi"),
        ambient_from_kd=_is(values, "ambient", "kd-over-pi"),
        inverse_power=_is(values, "falloff", "inverse-power"),
        depth_cue_smoothstep=_is(values, "depth_cue_curve", "smoothstep"),
        depth_cue_view_depth=_is(values, "depth_cue_distance", "view-depth"),
        exponent_floor=0.0 if _is(values, "exponent_floor", "none") else float(values["exponent_floor"]),
        exponent_cap=0.0 if _is(values, "exponent_cap", "none") else float(values["exponent_cap"]),
        linear_range=_is(values, "falloff", "linear-range"),
    )


def decode_evaluation(values: Mapping) -> EvaluationForm:
    """The :class:`EvaluationForm` of a mapping convention name → value."""
    return EvaluationForm(
        screen_interpolation=_is(values, "interpolation", "screen"),
        clamp_vertex=_is(values, "clamp", "vertex"),
        clamp_fragment=_is(values, "clamp", "fragment"),
        clamp_terms=ClampTerms(values["clamp_terms"]),
        infinite_viewer=_is(values, "viewer", "infinite"),
        flat=FlatRule(values["flat"]),
        fixed_area_samples=_is(values, "area_sampling", "fixed"),
        depth_cue_at_fragment=_is(values, "depth_cue_at", "fragment"),
        facing_winding=_is(values, "facing", "winding"),
        front_only=_is(values, "lit_sides", "front"),
    )


def decode_grid(values: Mapping) -> GridForm:
    """The :class:`GridForm` of a mapping convention name → value."""
    return GridForm(subpixel_bits=values["subpixel_bits"],
                    snapped_weights=_is(values, "subpixel_weights", "snapped"),
                    winding_sides=values["subpixel_bits"] is not None and _is(values, "facing", "winding"))


def decode(values: Mapping) -> Forms:
    """Every form of a mapping convention name → value (:meth:`RasterConventions.values`, the defaults filled in)."""
    full = {name: values.get(name, c.default) for name, c in CONVENTIONS.items()}
    return Forms(decode_equation(full), decode_evaluation(full), decode_grid(full))


def falloff_label(inverse_power: bool, linear_range: bool = False) -> str:
    """The ``falloff`` value an :attr:`EquationForm.inverse_power` / ``linear_range`` decodes (for messages)."""
    return "inverse-power" if inverse_power else ("linear-range" if linear_range else "polynomial")
