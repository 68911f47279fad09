"""The names every layer shares, as data: shading modes, area estimators, pipeline conventions, profiles.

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

# The shading modes a rasterizer is judged in (the lecture's three), and the default one.
SHADING_MODES = ("flat", "gouraud", "phong")
DEFAULT_SHADING = "phong"
# The area-light estimators of ``[render] area_estimator``.
AREA_ESTIMATORS = ("sampled", "analytic")
# The highlight models a material can name (its ``specular_model``).
SPECULAR_MODELS = ("phong", "blinn-phong")


@dataclass(frozen=True)
class Convention:
    """One pipeline rule: the ``[raster]`` key ``name``, its allowed ``choices`` and ``default``.

    ``help`` is one line for ``--help`` and ``shadecheck profiles``; the command-line option is
    :attr:`option` (``area_sampling`` → ``--area-sampling``). ``stage`` says which typed form of
    :mod:`scenes.forms` decodes it: ``equation`` (what is computed at a shaded point; the truth of a
    profile follows it), ``evaluation`` (where and how a rasterizer evaluates it) or ``grid`` (the
    GPU's sub-pixel grid, no profile's business). ``kind = "integer"``: the value is
    an optional integer in [``minimum``, ``maximum``] (``choices`` empty, ``default`` None = not
    set); :meth:`parse` is the one place such a value is checked.
    """

    name: str
    choices: tuple[str, ...]
    default: str | None
    help: str
    kind: str = "choice"
    minimum: int | None = None
    maximum: int | None = None
    typical: tuple[int, ...] = ()  # an integer's values that real pipelines use (identification tries them)
    stage: str = "evaluation"

    @property
    def values(self) -> tuple:
        """The values worth trying: every choice, or for an integer unset (None) and its typical ones."""
        return self.choices if self.kind == "choice" else (None,) + self.typical

    @property
    def option(self) -> str:
        return "--" + self.name.replace("_", "-")

    @property
    def expected(self) -> str:
        """What a valid value is, in words (for the one-line error)."""
        if self.kind == "integer":
            return f"an integer from {self.minimum} to {self.maximum}"
        return "one of " + ", ".join(repr(c) for c in self.choices)

    def parse_text(self, text: str):
        """Command-line text as this convention's value (:meth:`parse`); ValueError if invalid."""
        if self.kind == "integer":
            try:
                return self.parse(int(text.strip()))
            except ValueError:
                raise ValueError(f"expected {self.expected}, got {text!r}") from None
        return self.parse(text)

    def parse(self, value):
        """A scene's ``value`` checked as this convention's value (integers range-checked); ValueError if invalid."""
        if self.kind == "integer":
            if isinstance(value, bool) or not isinstance(value, int) or not self.minimum <= value <= self.maximum:
                raise ValueError(f"expected {self.expected}, got {value!r}")
            return value
        if value not in self.choices:
            raise ValueError(f"expected {self.expected}, got {value!r}")
        return value


CONVENTIONS: dict[str, Convention] = {c.name: c for c in (
    Convention("interpolation", ("perspective", "screen"), "perspective",
               "perspective-correct (GPUs) or screen (linear in the image plane, scanline)"),
    Convention("clamp", ("none", "vertex", "fragment"), "none",
               "vertex: colours clamped to [0, 1] before interpolation (modes with vertex or triangle colours); "
               "fragment: at every pixel, after interpolation (Babylon.js's finalDiffuse)"),
    Convention("clamp_terms", ("sum", "separate-specular", "ambient-diffuse"), "sum",
               "what clamp clamps: the sum, or ambient + diffuse (+ the depth cue's term) and the highlight apart "
               "(separate-specular: GL_SEPARATE_SPECULAR_COLOR), or ambient + diffuse only, the highlight added "
               "unclamped (ambient-diffuse: Babylon.js)"),
    Convention("viewer", ("local", "infinite"), "local",
               "local (V toward the eye) or infinite (V = -forward)"),
    Convention("flat", ("centroid", "provoking", "fragment"), "centroid",
               "flat shading lit once at the centroid, once at the provoking (last) vertex, or per pixel "
               "with the face normal (fragment)"),
    Convention("area_sampling", ("stratified", "fixed"), "stratified",
               "area lights: stratified per shaded point, or fixed (the same lattice points everywhere)"),
    Convention("highlight", ("scene",) + SPECULAR_MODELS, "scene",
               "the highlight the pipeline computes: the scene's per material, or one for all", stage="equation"),
    Convention("specular", ("computed", "none"), "computed",
               "none: the mode computes no highlight at all (three.js's MeshGouraudMaterial, MeshLambertMaterial)", stage="equation"),
    Convention("specular_cosine", ("none", "n-dot-l"), "none",
               "n-dot-l: the highlight is also multiplied by max(0, N·L), as physically based pipelines light a BRDF", stage="equation"),
    Convention("specular_normalization", ("none", "normalized"), "none",
               "normalized: the lobe times (n + 2)/(8π), the energy normalization of normalized Blinn-Phong", stage="equation"),
    Convention("fresnel", ("none", "schlick", "schlick-sg"), "none",
               "the highlight's ks replaced by Schlick's F(V·H) with F0 = ks, F90 = 1: schlick (1 − v)^5, "
               "schlick-sg three.js's exp2((−5.55473·v − 6.98316)·v)", stage="equation"),
    Convention("specular_gate", ("n-dot-l", "none"), "n-dot-l",
               "the highlight only where N·L > 0 (n-dot-l), or wherever its lobe is positive (none: Babylon.js's "
               "computeLighting, not gated by N·L)", stage="equation"),
    Convention("exponent_floor", ("none", "1"), "none",
               "the highlight's exponent n as the material gives it, or at least 1 (Babylon.js: pow(·, max(1, n)))",
               stage="equation"),
    Convention("exponent_cap", ("none", "128"), "none",
               "the highlight's exponent n as given, or at most 128 (OpenGL's GL_SHININESS range [0, 128])",
               stage="equation"),
    Convention("diffuse", ("kd", "kd-over-pi"), "kd",
               "the diffuse reflection: kd·cos θ·I, or kd/π·cos θ·I (a Lambert BRDF lit by the irradiance)", stage="equation"),
    Convention("ambient", ("ka", "kd-over-pi"), "ka",
               "the ambient term: Ia·ka, or Ia·kd/π (three.js's AmbientLight)", stage="equation"),
    Convention("falloff", ("polynomial", "inverse-power", "linear-range"), "polynomial",
               "distance falloff: 1/(c0 + c1·d + c2·d²), or three.js's floored inverse power "
               "1/(c_k·max(d^k, 0.01)) of a one-term attenuation c_k·d^k, or Babylon.js's linear "
               "max(0, 1 − d/range) of a point light's range (1 without one; no other attenuation)",
               stage="equation"),
    Convention("depth_cue_curve", ("scene", "smoothstep"), "scene",
               "a linear depth cue as the scene's ramp, or three.js's Fog: 1 − smoothstep(near, far, d)", stage="equation"),
    Convention("depth_cue_distance", ("eye", "view-depth"), "eye",
               "depth cue by the distance to the eye, or by the view depth −z_view (three.js's fog depth)", stage="equation"),
    Convention("depth_cue_at", ("shading", "fragment"), "shading",
               "the depth cue where the mode shades (per vertex in gouraud, per triangle in flat), or per "
               "fragment on the interpolated colour (three.js's fog_fragment, even for MeshGouraudMaterial)"),
    Convention("facing", ("normal", "winding"), "normal",
               "the side a triangle is lit from: its face normal against the view ray (normal), or its winding in "
               "window coordinates, on the snapped grid where subpixel_bits is set (gl_FrontFacing); they differ "
               "only where snapping flips a sliver's winding"),
    Convention("lit_sides", ("both", "front"), "both",
               "both: a back face is lit with its normal turned toward the viewer (two-sided lighting); front: "
               "every face is lit with its normal as given, back faces too (one-sided: OpenGL 4.6 compatibility "
               "profile §12.2.1, GL_LIGHT_MODEL_TWO_SIDE = GL_FALSE; per-pixel shaders that never flip the "
               "normal, Babylon.js without TWOSIDEDLIGHTING)"),
    Convention("subpixel_bits", (), None,
               "projected vertices snapped to 1/2^N pixel as a GPU rasterizer does (GL_SUBPIXEL_BITS); "
               "unset: exact arithmetic", kind="integer", minimum=0, maximum=16, typical=(4, 8), stage="grid"),
    Convention("subpixel_weights", ("snapped", "exact"), "snapped",
               "with subpixel_bits: the perspective-correct weights from the snapped triangle (SwiftShader), or "
               "from the unsnapped one, only coverage snapped (llvmpipe)", stage="grid"),
)}


@dataclass(frozen=True)
class Profile:
    """A named bundle of conventions: what one real pipeline computes.

    ``conventions`` holds only the values that differ from each convention's default;
    ``sources`` says, per convention, where the pipeline's rule is written down; ``modes`` are the
    shading modes the pipeline has (three.js's MeshLambertMaterial has no Gouraud mode: that is
    MeshGouraudMaterial, another profile), the only ones identification tries it in.
    """

    name: str
    description: str
    conventions: Mapping[str, str] = field(default_factory=dict)
    sources: Mapping[str, str] = field(default_factory=dict)
    modes: tuple[str, ...] = SHADING_MODES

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
        modes=("flat", "gouraud"),  # GL_FLAT, GL_SMOOTH: no per-fragment lighting
    ),
    Profile(
        "threejs-phong",
        "three.js r171 MeshPhongMaterial (flatShading = true for flat mode), WebGL2",
        {"flat": "fragment", "highlight": "blinn-phong", "specular_cosine": "n-dot-l",
         "specular_normalization": "normalized", "fresnel": "schlick-sg", "diffuse": "kd-over-pi",
         "ambient": "kd-over-pi", "falloff": "inverse-power", "depth_cue_curve": "smoothstep",
         "depth_cue_distance": "view-depth", "facing": "winding"},
        {"flat": "ShaderChunk/normal_fragment_begin: flatShading takes the face normal from dFdx/dFdy of the view "
                 "position; L, V and the falloff stay per fragment",
         "highlight": "ShaderChunk/bsdfs BRDF_BlinnPhong: D = (N·H)^shininess",
         "specular_cosine": "ShaderChunk/lights_phong_pars_fragment RE_Direct_BlinnPhong: irradiance = (N·L)·color "
                            "multiplies the specular BRDF",
         "specular_normalization": "ShaderChunk/bsdfs D_BlinnPhong: 1/π·(0.5·shininess + 1), times G = 0.25",
         "fresnel": "ShaderChunk/bsdfs F_Schlick: spherical-Gaussian exp2((−5.55473·v − 6.98316)·v), "
                    "F0 = specular, F90 = 1, v = V·H",
         "diffuse": "ShaderChunk/bsdfs BRDF_Lambert: diffuseColor/π, lit by color·intensity (not π-scaled)",
         "ambient": "ShaderChunk/lights_fragment_begin getAmbientLightIrradiance: AmbientLight color × BRDF_Lambert",
         "falloff": "ShaderChunk/lights_pars_begin getDistanceAttenuation: 1/max(d^decay, 0.01), times "
                    "saturate(1 − (d/distance)^4)^2 when distance > 0",
         "depth_cue_curve": "ShaderChunk/fog_fragment: fogFactor = smoothstep(fogNear, fogFar, vFogDepth)",
         "depth_cue_distance": "ShaderChunk/fog_vertex: vFogDepth = −mvPosition.z",
         "facing": "ShaderChunk/normal_fragment_begin: faceDirection = gl_FrontFacing ? 1 : −1 turns vNormal; flatShading's cross(dFdx, dFdy) of the interpolated position turns with the window winding too"},
        modes=("flat", "phong"),  # flatShading or not; its Gouraud is MeshGouraudMaterial (threejs-gouraud)
    ),
    Profile(
        "threejs-lambert",
        "three.js r171 MeshLambertMaterial (per-fragment Lambert, flatShading = true for flat mode), WebGL2",
        {"flat": "fragment", "specular": "none", "diffuse": "kd-over-pi", "ambient": "kd-over-pi",
         "falloff": "inverse-power", "depth_cue_curve": "smoothstep", "depth_cue_distance": "view-depth",
         "facing": "winding"},
        {"flat": "ShaderChunk/normal_fragment_begin: the face normal from screen derivatives",
         "specular": "ShaderChunk/lights_lambert_pars_fragment: RE_Direct_Lambert has no specular term",
         "diffuse": "ShaderChunk/bsdfs BRDF_Lambert: diffuseColor/π",
         "ambient": "ShaderChunk/lights_fragment_begin getAmbientLightIrradiance × BRDF_Lambert",
         "falloff": "ShaderChunk/lights_pars_begin getDistanceAttenuation",
         "depth_cue_curve": "ShaderChunk/fog_fragment: smoothstep(fogNear, fogFar, vFogDepth)",
         "depth_cue_distance": "ShaderChunk/fog_vertex: vFogDepth = −mvPosition.z",
         "facing": "ShaderChunk/normal_fragment_begin: faceDirection = gl_FrontFacing ? 1 : −1 turns vNormal; flatShading's cross(dFdx, dFdy) of the interpolated position turns with the window winding too"},
        modes=("flat", "phong"),  # flatShading or not; its Gouraud is MeshGouraudMaterial (threejs-gouraud)
    ),
    Profile(
        "threejs-gouraud",
        "three.js r171 examples/jsm/materials/MeshGouraudMaterial (Lambert per vertex), WebGL2",
        {"specular": "none", "diffuse": "kd-over-pi", "ambient": "kd-over-pi", "falloff": "inverse-power",
         "depth_cue_curve": "smoothstep", "depth_cue_distance": "view-depth", "depth_cue_at": "fragment",
         "facing": "winding"},
        {"specular": "MeshGouraudMaterial.js: the vertex shader sums only Lambert irradiance (vLightFront)",
         "diffuse": "MeshGouraudMaterial.js: vLightFront × BRDF_Lambert(diffuseColor) in the fragment shader",
         "ambient": "MeshGouraudMaterial.js: vIndirectFront = ambientLightColor, × BRDF_Lambert",
         "falloff": "ShaderChunk/lights_pars_begin getDistanceAttenuation, per vertex",
         "depth_cue_curve": "ShaderChunk/fog_fragment: smoothstep(fogNear, fogFar, vFogDepth), per fragment",
         "depth_cue_distance": "ShaderChunk/fog_vertex: vFogDepth = −mvPosition.z",
         "depth_cue_at": "MeshGouraudMaterial.js: #include <fog_fragment> after the interpolated colour; "
                         "vFogDepth (linear in the position) is interpolated, smoothstep is per fragment",
         "facing": "MeshGouraudMaterial.js: gl_FrontFacing ? vLightFront : vLightBack (and vIndirectFront/Back)"},
        modes=("gouraud",),
    ),
    Profile(
        "vtk-opengl2",
        "VTK 9.7 vtkProperty Phong on the OpenGL2 backend (vtkOpenGLPolyDataMapper; SetInterpolationToPhong, "
        "SetInterpolationToFlat for flat mode; Gouraud is lit per fragment too, so it has no Gouraud mode)",
        {"flat": "fragment", "highlight": "phong", "facing": "winding"},
        {"flat": "Rendering/OpenGL2/vtkOpenGLPolyDataMapper.cxx ReplaceShaderNormal: under SetInterpolationToFlat the "
                 "point normals are not sent (BuildBufferObjects: n = nullptr for VTK_FLAT), so the fragment shader "
                 "takes normalize(cross(dFdx(vertexVC), dFdy(vertexVC))), turned toward the eye, and lights it per "
                 "fragment with L and V per fragment",
         "highlight": "vtkOpenGLPolyDataMapper.cxx ReplaceShaderLight (Directional, Positional): "
                      "sf = sign(df)·pow(max(1e-5, dot(reflect(−L, N), normalize(−vertexVC))), specularPower) for "
                      "every material: the reflected ray R·V, gated by N·L > 0 (the floor 1e-5 adds ≤ 1e-5^n)",
         "facing": "vtkOpenGLPolyDataMapper.cxx ReplaceShaderNormal: if (gl_FrontFacing == false) "
                   "normalVCVSOutput = −normalVCVSOutput: the side from the window winding"},
        modes=("flat", "phong"),  # its Gouraud is lit per fragment: no Gouraud mode
    ),
    Profile(
        "babylon-standard",
        "Babylon.js 9.35.0 StandardMaterial (per-fragment Blinn-Phong; flat mode as facet normals), WebGL2",
        {"flat": "fragment", "highlight": "blinn-phong", "specular_gate": "none", "exponent_floor": "1",
         "falloff": "linear-range", "facing": "winding", "clamp": "fragment", "clamp_terms": "ambient-diffuse"},
        {"flat": "default.fragment.fx: every light is computed per fragment (computeLighting); a flat mesh "
                 "(convertToFlatShadedMesh) carries the face normal to each fragment",
         "highlight": "lightsFragmentFunctions.fx computeLighting: angleW = normalize(viewDirectionW + "
                      "lightVectorW), specComp = max(0, dot(vNormal, angleW))",
         "specular_gate": "lightsFragmentFunctions.fx computeLighting: result.specular = specComp·specularColor·"
                          "attenuation, not multiplied by or gated on ndl",
         "exponent_floor": "lightsFragmentFunctions.fx computeLighting: specComp = pow(specComp, max(1., glossiness))",
         "falloff": "lightsFragmentFunctions.fx computeLighting: attenuation = max(0., 1.0 − length(direction)/range) "
                    "for point lights, no other falloff (range defaults to Number.MAX_VALUE: 1)",
         "facing": "default.fragment.fx: the rasterizer's winding decides front and back (gl_FrontFacing), "
                   "a triangle is drawn on its window winding's side",
         "clamp": "default.fragment.fx: finalDiffuse = clamp(diffuseBase·diffuseColor + vAmbientColor, 0.0, 1.0) "
                  "per fragment",
         "clamp_terms": "default.fragment.fx: color = finalDiffuse·baseAmbientColor + finalSpecular, the "
                        "highlight added after the clamp"},
        modes=("flat", "phong"),  # no per-vertex lighting in any built-in material
    ),
    Profile(
        "opengl-fixed-function-separate-specular",
        "OpenGL's fixed-function lighting with GL_LIGHT_MODEL_COLOR_CONTROL = GL_SEPARATE_SPECULAR_COLOR "
        "(OpenGL 1.2+), as the opengl engine draws it",
        {"clamp": "vertex", "clamp_terms": "separate-specular", "flat": "provoking", "highlight": "blinn-phong",
         "exponent_cap": "128"},
        {"clamp": "OpenGL 4.6 compatibility profile §12.2.1: the lit colours are clamped to [0, 1] per vertex",
         "clamp_terms": "OpenGL 4.6 compatibility profile §12.2.1 (GL_SEPARATE_SPECULAR_COLOR): the primary colour "
                        "(emission + ambient + diffuse) and the secondary colour (specular) are computed and "
                        "clamped apart, and summed per fragment (§14.9, colour sum)",
         "flat": "OpenGL 4.6 §13.6: flat shading takes the provoking (last) vertex's colour",
         "highlight": "OpenGL 4.6 compatibility profile §12.2.1.1: (N·H)^s with H = normalize(L + V)",
         "exponent_cap": "OpenGL 4.6 compatibility profile Table 12.8: GL_SHININESS (s_rm) in [0, 128]"},
        modes=("flat", "gouraud"),
    ),
)}

# The terms or effects an image can lack entirely where the scene has them — a set-up mistake (three.js's
# MeshGouraudMaterial starts with fog = false; an AmbientLight never added), not a convention: identification
# tries each as a candidate whose reference is the scene without it (:func:`scenes.effects.without`).
MISSING_EFFECTS: dict[str, str] = {
    "depth-cue": "the depth cue (fog) is not applied",
    "ambient": "no ambient light is applied",
}

# The profile a scene follows when it names none.
DEFAULT_PROFILE = "textbook"

# The conventions that are the illumination equation itself — what a pipeline computes at a shaded
# point — as opposed to where and how a rasterizer evaluates it (interpolation, vertex clamping, the
# flat rule, the infinite viewer, area-light sampling). The truth of a profile (per-pixel, with
# shadows) follows these; the others stay in the approximation line, the mode's cost.
EQUATION_CONVENTIONS = tuple(name for name, c in CONVENTIONS.items() if c.stage == "equation")

# The conventions of a rasterizer's sub-pixel grid: properties of the GPU that runs a pipeline, not of
# the pipeline (no profile sets them), so a profile tried in their place keeps the values stated.
GRID_CONVENTIONS = tuple(name for name, c in CONVENTIONS.items() if c.stage == "grid")


def unknown_profile(name: object) -> str:
    """The one-line message for a profile name that is not in :data:`PROFILES`."""
    return f"unknown profile {name!r} (expected one of: {', '.join(PROFILES)})"
