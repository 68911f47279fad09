"""How a scene's values map onto VTK's own objects: the export's ``pipelines.vtk`` section.

One function, :func:`vtk_pipeline`, turns a scene (and the camera planes of its export) into plain
data — per mode the ``vtkProperty`` interpolation, per material the property's coefficients and
colours, per light a ``vtkLight``, the camera and the render window's settings, each parameter with
one line of explanation — which ``shadecheck export`` writes into ``scene.json`` and the ``vtk``
engine's worker reads and sets, nothing more. The mapping is the identity wherever VTK has the
parameter (``DiffuseColor`` = kd, ``SpecularColor`` = ks, ``SpecularPower`` = n, ``Color·Intensity``
= I, ``AttenuationValues`` = (c0, c1, c2)); the one product is the ambient colour, ka·Ia, because
VTK's OpenGL2 mapper has no scene ambient light (``ambientColor = ambientIntensity ·
ambientColorUniform``). What VTK then computes (the reflected-ray highlight for every material, the
face normal from screen derivatives in flat mode, the side from ``gl_FrontFacing``) is the
``vtk-opengl2`` profile of :mod:`shadecheck.scenes.conventions`. What VTK cannot express is listed
under ``unsupported`` (the engine refuses with it).
"""

from __future__ import annotations

from shadecheck.scenes.conventions import PROFILES
from shadecheck.scenes.model import AreaLight, DirectionalLight, Scene

VTK_SERIES = "9.7"  # the release series the profile describes (pyproject: vtk>=9.7,<9.8)
PROFILE = "vtk-opengl2"
# vtkProperty.h: vtkSetClampMacro(SpecularPower, double, 0.0, 128.0) — larger exponents are clamped.
MAX_SPECULAR_POWER = 128.0
SOURCE = "Rendering/OpenGL2/vtkOpenGLPolyDataMapper.cxx"
# ReplaceShaderLight writes one copy of the lighting code per light into the fragment shader. Measured on
# llvmpipe (2 shared cores): 40 lights (disco) compile and draw in seconds, 64 take 85 s, 128 over 300 s.
MAX_LIGHTS = 40
GOURAUD_REASON = (f"VTK's OpenGL2 backend has no per-vertex lighting: SetInterpolationToGouraud draws the same "
                  f"per-fragment shader as Phong ({SOURCE} ReplaceShaderLight lights normalVCVSOutput, the "
                  "interpolated normal, in the fragment shader for every interpolation but flat), so a Gouraud "
                  "row would judge a Phong image as Gouraud; judge it in phong mode")
MODES = {
    "flat": {"interpolation": "Flat", "profile": PROFILE},
    "gouraud": {"unsupported": GOURAUD_REASON},
    "phong": {"interpolation": "Phong", "profile": PROFILE},
}


def _vec(v) -> list[float]:
    return [float(x) for x in v]


def _color_intensity(rgb) -> tuple[list[float], float]:
    """``Color`` in [0, 1] and ``Intensity`` with Color·Intensity = rgb (VTK's lightColor uniform)."""
    peak = max(float(x) for x in rgb)
    return ([float(x) / peak for x in rgb], peak) if peak > 0 else ([0.0, 0.0, 0.0], 0.0)


def modes(scene: Scene | None = None) -> dict:
    """Shading mode → the interpolation VTK draws it with (or why it cannot)."""
    return {mode: dict(entry) for mode, entry in MODES.items()}


LIGHT_EXPLAIN = {
    "LightType": "SceneLight: positioned in world coordinates (not a headlight or camera light)",
    "Color": "Color·Intensity = I (VTK's lightColor uniform = DiffuseColor·Intensity, used by diffuse and "
             "specular alike)",
    "Intensity": "the largest component of I, so that Color stays in [0, 1]",
}


def light_entry(index: int, light) -> dict:
    """One scene light as a ``vtkLight``: its parameters and why each has its value."""
    if isinstance(light, AreaLight):
        return {"index": index, "class": None, "unsupported":
                "VTK's vtkLight is a point, spot or directional light: no one-sided Lambertian area emitter"}
    if light.attenuation_distance != "light":
        return {"index": index, "class": None, "unsupported":
                "attenuation by the distance to the viewer: VTK attenuates by the distance to the light only"}
    color, intensity = _color_intensity(light.intensity)
    if isinstance(light, DirectionalLight):
        if tuple(float(c) for c in light.attenuation) != (1.0, 0.0, 0.0):
            return {"index": index, "class": None, "unsupported":
                    "a directional light with attenuation (VTK attenuates positional lights only)"}
        return {"index": index, "class": "vtkLight",
                "parameters": {"LightType": "SceneLight", "Positional": False, "Position": _vec(-x for x in light.direction),
                               "FocalPoint": [0.0, 0.0, 0.0], "Color": color, "Intensity": intensity},
                "explain": {**LIGHT_EXPLAIN,
                            "Positional": "off: a directional light (lightPositional = 0)",
                            "Position": "−direction, with FocalPoint at the origin: VTK's light travels from "
                                        "Position to FocalPoint",
                            "FocalPoint": "the origin"}}
    if getattr(light, "range", None) is not None:
        return {"index": index, "class": None, "unsupported":
                f"a light range ({light.range:g}): vtkLight has no cut-off distance"}
    return {"index": index, "class": "vtkLight",
            "parameters": {"LightType": "SceneLight", "Positional": True, "Position": _vec(light.position),
                           "FocalPoint": [0.0, 0.0, 0.0], "ConeAngle": 180.0, "Color": color, "Intensity": intensity,
                           "AttenuationValues": _vec(light.attenuation)},
            "explain": {**LIGHT_EXPLAIN,
                        "Positional": "on: a point light at Position (lightPositional = 1)",
                        "Position": "the light's position (world space)",
                        "FocalPoint": "unused by a point light (only a spot light's axis)",
                        "ConeAngle": "180 (≥ 90): not a spot light — VTK's default is 30, a spot cone",
                        "AttenuationValues": "(c0, c1, c2) as the scene's: VTK divides by c0 + c1·d + c2·d² with d "
                                             "the distance to the light"}}


def material_entry(material, ambient) -> dict:
    """One scene material as a ``vtkProperty`` (the same for every actor drawn with it)."""
    return {"parameters": {"Ambient": 1.0, "AmbientColor": [float(a) * float(k) for a, k in zip(ambient, material.ka)],
                           "Diffuse": 1.0, "DiffuseColor": _vec(material.kd), "Specular": 1.0,
                           "SpecularColor": _vec(material.ks), "SpecularPower": float(material.n), "Opacity": 1.0,
                           "BackfaceCulling": False, "Lighting": True},
            "explain": {
                "Ambient": "1: the coefficient (vtkProperty clamps it to [0, 1]); the colour carries ka·Ia",
                "AmbientColor": "= ka·Ia per channel: VTK's OpenGL2 mapper has no scene ambient light, its ambient "
                                "term is Ambient·AmbientColor",
                "Diffuse": "1 (clamped to [0, 1] by vtkProperty); the colour carries kd",
                "DiffuseColor": "= kd (not clamped)",
                "Specular": "1 (clamped to [0, 1]); the colour carries ks",
                "SpecularColor": "= ks",
                "SpecularPower": "= n, the exponent of max(1e-5, R·V)^n (vtkProperty clamps it to [0, 128])",
                "Opacity": "1: opaque (no depth peeling, no blending)",
                "BackfaceCulling": "off: both sides are drawn (and lit: the shader turns the normal of back faces)",
                "Lighting": "on"}}


def _unsupported(scene: Scene, lights: list[dict]) -> list[str]:
    out = [f"lights[{l['index']}]: {l['unsupported']}" for l in lights if "unsupported" in l]
    if len(scene.lights) > MAX_LIGHTS:
        out.append(f"{len(scene.lights)} lights: VTK writes one copy of its lighting code per light into the "
                   f"fragment shader, and above {MAX_LIGHTS} Mesa takes minutes to compile it (64 lights: 85 s, 128: over 300 s)")
    if scene.depth_cue is not None:
        out.append(f"depth_cue: VTK's polygon mapper has no depth cueing (fog) to express {scene.depth_cue.mode!r}")
    for name, m in sorted(scene.materials.items()):
        if float(m.n) > MAX_SPECULAR_POWER:
            out.append(f"materials.{name}: exponent n = {float(m.n):g} above {MAX_SPECULAR_POWER:g} (vtkProperty "
                       "clamps SpecularPower to [0, 128])")
    return out


def vtk_pipeline(scene: Scene, near: float, far: float) -> dict:
    """The ``pipelines.vtk`` section of an export of ``scene`` (near and far: its clip planes)."""
    cam = scene.camera
    lights = [light_entry(i, l) for i, l in enumerate(scene.lights)]
    return {
        "vtk": VTK_SERIES,
        "profiles": {PROFILE: PROFILES[PROFILE].description},
        "modes": modes(scene),
        "renderer": {
            "parameters": {"AutomaticLightCreation": False, "LightFollowCamera": False, "TwoSidedLighting": True,
                           "UseShadows": False, "UseFXAA": False, "UseDepthPeeling": False, "Background": [0.0, 0.0, 0.0],
                           "BackgroundAlpha": 0.0, "MultiSamples": 0, "AlphaBitPlanes": True, "OffScreenRendering": True,
                           "pass": {"class": "vtkFramebufferPass", "ColorFormat": "Float32", "DepthFormat": "Float32",
                                    "DelegatePass": "vtkRenderStepsPass"},
                           "window": "vtkEGLRenderWindow (VTK_DEFAULT_OPENGL_WINDOW), no X server"},
            "explain": {
                "AutomaticLightCreation": "off: otherwise VTK adds a headlight when the scene has no lights",
                "LightFollowCamera": "off: the lights stay where the scene puts them in world space",
                "TwoSidedLighting": "on (VTK's default): back faces are lit with the normal turned toward the viewer",
                "UseShadows": "off: the model references a rasterizer is judged by have no shadows",
                "UseFXAA": "off: the model is judged at pixel centres", "UseDepthPeeling": "off: opaque surfaces",
                "Background": "black", "BackgroundAlpha": "0: alpha marks the covered pixels",
                "MultiSamples": "0 (VTK's default is 8): one sample at each pixel centre",
                "AlphaBitPlanes": "on: keep the alpha channel", "OffScreenRendering": "on",
                "pass": "the window's own framebuffer is 8-bit (clamped, quantized): render into a Float32 "
                        "colour texture and download it (vtkTextureObject.Download, rows bottom first)",
                "window": "set the environment variable before vtk is imported (the engine's worker process does)"}},
        "camera": {
            "class": "vtkCamera",
            "parameters": {"Position": _vec(cam.position), "FocalPoint": _vec(cam.look_at), "ViewUp": _vec(cam.up),
                           "ViewAngle": float(cam.fov), "ClippingRange": [float(near), float(far)],
                           "UseHorizontalViewAngle": False},
            "explain": {"Position": "the camera position", "FocalPoint": "the look-at point",
                        "ViewUp": "the up vector (VTK builds the view as gluLookAt does)",
                        "ViewAngle": "the vertical field of view in degrees, as the scene's",
                        "ClippingRange": "the export's near and far planes (set after the camera, so that "
                                         "ResetCameraClippingRange is never called)",
                        "UseHorizontalViewAngle": "off: ViewAngle is vertical"}},
        "materials": {name: material_entry(m, scene.ambient) for name, m in sorted(scene.materials.items())},
        "actors": "one vtkActor per object of the export: vtkPLYReader on meshes/NAME.ply (its normals become the "
                  "point normals), faces wound counter-clockwise about their vertex normals (VTK's front faces), "
                  "vtkPolyDataMapper with ScalarVisibility off",
        "lights": lights,
        "unsupported": _unsupported(scene, lights),
    }
