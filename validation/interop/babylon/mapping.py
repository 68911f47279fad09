"""How a scene's values map onto Babylon.js's own objects: the export's ``pipelines.babylon`` section.

One function, :func:`babylon_pipeline`, turns a scene (and the camera planes of its export) into plain
data — per mode whether the mesh is flat-shaded, per material a ``StandardMaterial``, per light a
``PointLight`` or ``DirectionalLight``, the scene, camera and render target, each parameter with one line
of explanation — which ``shadecheck export`` writes into ``scene.json`` and the ``babylon`` engine's
page reads and sets, nothing more. The mapping is the identity wherever Babylon has the parameter
(``diffuseColor`` = kd, ``specularColor`` = ks, ``specularPower`` = n, ``ambientColor`` = ka,
``scene.ambientColor`` = Ia, the light's ``diffuse`` = ``specular`` = I, ``range`` = range). What
Babylon then computes with them (lightsFragmentFunctions ``computeLighting``: Blinn-Phong with the
exponent floored at 1 and not gated by N·L, the falloff ``max(0, 1 − d/range)`` only; default.fragment:
``clamp(diffuse + ambient, 0, 1)`` before the highlight is added) is the ``babylon-standard`` profile of
:mod:`shadecheck.scenes.conventions`. What Babylon cannot express is listed under ``unsupported``.
"""

from __future__ import annotations

from shadecheck.scenes.conventions import PROFILES
from shadecheck.scenes.model import AreaLight, DirectionalLight, Scene

BABYLON_VERSION = "9.35.0"  # the release package.json pins; the profile describes it
PROFILE = "babylon-standard"
GOURAUD_REASON = ("Babylon.js has no per-vertex lighting: StandardMaterial (and every other built-in material) "
                  "lights per fragment (default.fragment.fx, lightFragment), so it has no Gouraud mode")
# Lights that fit in uniform blocks (measured on SwiftShader: 12 compile, 13 fail with "VERTEX shader uniform
# block count exceeds GL_MAX_VERTEX_UNIFORM_BUFFERS (14)").
UBO_LIGHTS = 12
MODES = {
    "flat": {"flatShaded": True, "profile": PROFILE},
    "gouraud": {"unsupported": GOURAUD_REASON},
    "phong": {"flatShaded": False, "profile": PROFILE},
}


def _vec(v) -> list[float]:
    return [float(x) for x in v]


def modes(scene: Scene | None = None) -> dict:
    """Shading mode → how Babylon draws it (or why it cannot)."""
    return {mode: dict(entry) for mode, entry in MODES.items()}


def _constant(attenuation) -> float | None:
    """c0 of an attenuation with c1 = c2 = 0 (the only one StandardMaterial can express), else None."""
    c = [float(x) for x in attenuation]
    return c[0] if c[0] > 0 and c[1] == 0.0 and c[2] == 0.0 else None


COLOR_EXPLAIN = {
    "diffuse": "= I/c0 (Color3, may exceed 1): computeLighting's diffuseColor is the light's diffuse × intensity",
    "specular": "= I/c0: the highlight's light colour (specular × intensity)",
    "intensity": "1: the colours carry I",
}


def light_entry(index: int, light) -> dict:
    """One scene light as a Babylon light: its class, parameters and why each has its value."""
    if isinstance(light, AreaLight):
        return {"index": index, "class": None, "unsupported":
                "StandardMaterial has no one-sided Lambertian area emitter (RectAreaLight is an LTC approximation)"}
    if light.attenuation_distance != "light":
        return {"index": index, "class": None, "unsupported":
                "attenuation by the distance to the viewer: Babylon attenuates by the distance to the light only"}
    c0 = _constant(light.attenuation)
    if c0 is None:
        c = ", ".join(f"{float(x):g}" for x in light.attenuation)
        return {"index": index, "class": None, "unsupported":
                f"attenuation [{c}]: StandardMaterial's only distance falloff is its range, max(0, 1 − d/range) "
                "(lightsFragmentFunctions computeLighting), never 1/(c0 + c1·d + c2·d²)"}
    color = [float(x) / c0 for x in light.intensity]
    if isinstance(light, DirectionalLight):
        return {"index": index, "class": "DirectionalLight",
                "parameters": {"direction": _vec(light.direction), "diffuse": color, "specular": color,
                               "intensity": 1.0},
                "explain": {**COLOR_EXPLAIN, "direction": "the direction the light travels, as the scene's "
                                                          "(computeLighting: L = normalize(−direction))"}}
    entry = {"index": index, "class": "PointLight",
             "parameters": {"position": _vec(light.position), "diffuse": color, "specular": color, "intensity": 1.0},
             "explain": {**COLOR_EXPLAIN, "position": "the light's position (world space)"}}
    if getattr(light, "range", None) is not None:
        entry["parameters"]["range"] = float(light.range)
        entry["explain"]["range"] = ("= the light's range: StandardMaterial multiplies by max(0, 1 − d/range), "
                                     "linear, not the model's windowed saturate(1 − (d/range)^4)^2")
    else:
        entry["explain"]["range"] = "left at Number.MAX_VALUE (Babylon's default): 1 − d/range = 1, no falloff"
    return entry


def material_entry(material, lights: int) -> dict:
    return {"class": "StandardMaterial",
            "parameters": {"diffuseColor": _vec(material.kd), "specularColor": _vec(material.ks),
                           "specularPower": float(material.n), "ambientColor": _vec(material.ka),
                           "emissiveColor": [0.0, 0.0, 0.0], "backFaceCulling": False, "twoSidedLighting": True,
                           "maxSimultaneousLights": max(4, lights), "sideOrientation": None},
            "explain": {
                "diffuseColor": "= kd", "specularColor": "= ks",
                "specularPower": "= n; computeLighting raises N·H to max(1, specularPower)",
                "ambientColor": "= ka: the ambient term is scene.ambientColor × ambientColor (vAmbientColor)",
                "emissiveColor": "0: the model has no emission",
                "backFaceCulling": "off: both sides are drawn",
                "twoSidedLighting": "on (with backFaceCulling off: TWOSIDEDLIGHTING): back faces are lit with the "
                                    "normal turned (gl_FrontFacing ? normalW : −normalW)",
                "maxSimultaneousLights": "at least the scene's light count (Babylon's default 4 drops the others)",
                "sideOrientation": "null: the mesh's sideOrientation decides the front faces"}}


def babylon_pipeline(scene: Scene, near: float, far: float) -> dict:
    """The ``pipelines.babylon`` section of an export of ``scene`` (near and far: its clip planes)."""
    cam = scene.camera
    lights = [light_entry(i, l) for i, l in enumerate(scene.lights)]
    unsupported = [f"lights[{l['index']}]: {l['unsupported']}" for l in lights if "unsupported" in l]
    if scene.depth_cue is not None:
        unsupported.append(f"depth_cue {scene.depth_cue.mode!r}: Babylon's fog blends by the view depth, not the "
                           "model's eye-distance ramp")
    return {
        "babylon": BABYLON_VERSION,
        "profiles": {PROFILE: PROFILES[PROFILE].description},
        "modes": modes(scene),
        "engine": {"parameters": {"antialias": False, "preserveDrawingBuffer": True, "hardwareScalingLevel": 1,
                                  "disableUniformBuffers": len(scene.lights) > UBO_LIGHTS},
                   "explain": {"antialias": "off: the model is judged at pixel centres",
                               "disableUniformBuffers": f"on only above {UBO_LIGHTS} lights: StandardMaterial gives "
                                                        "each light a uniform block, and SwiftShader's "
                                                        "GL_MAX_VERTEX_UNIFORM_BUFFERS (14) leaves room for 12; "
                                                        "plain uniforms compute the same",
                               "preserveDrawingBuffer": "on: nothing is cleared behind the readback",
                               "hardwareScalingLevel": "1: the canvas is width × height pixels"}},
        "scene": {"parameters": {"useRightHandedSystem": True, "ambientColor": _vec(scene.ambient),
                                 "imageProcessingConfiguration.isEnabled": False, "fogMode": "FOGMODE_NONE",
                                 "shadowsEnabled": False, "clearColor": [0.0, 0.0, 0.0, 0.0]},
                  "explain": {"useRightHandedSystem": "on: the export's frame is right-handed (Babylon's default "
                                                      "is left-handed, which mirrors the image)",
                              "ambientColor": "= Ia (times each material's ambientColor = ka)",
                              "imageProcessingConfiguration.isEnabled": "off: no tone mapping, no exposure, no "
                                                                        "gamma: linear values",
                              "fogMode": "none", "shadowsEnabled": "off: the model references a rasterizer is "
                                                                   "judged by have no shadows",
                              "clearColor": "transparent black: alpha marks the covered pixels"}},
        "meshes": {"parameters": {"sideOrientation": "Material.CounterClockWiseSideOrientation"},
                   "explain": {"sideOrientation": "counter-clockwise front faces (Babylon's default is clockwise): "
                                                  "the page winds each triangle counter-clockwise about its vertex "
                                                  "normals, as the export's meshes are lit",
                               "flatShaded": "flat mode: mesh.convertToFlatShadedMesh() (one normal per face, lit "
                                             "per fragment)"}},
        "renderTarget": {"class": "RenderTargetTexture",
                         "parameters": {"type": "TEXTURETYPE_FLOAT", "generateMipMaps": False,
                                        "samplingMode": "TEXTURE_NEAREST_SAMPLINGMODE"},
                         "explain": {"type": "32-bit float colour: HDR values, no 8-bit quantization; read with "
                                             "readPixels() → Float32Array (rows bottom first)",
                                     "generateMipMaps": "off", "samplingMode": "nearest"}},
        "camera": {"class": "TargetCamera",
                   "parameters": {"position": _vec(cam.position), "target": _vec(cam.look_at),
                                  "upVector": _vec(cam.up), "fov": float(cam.fov) * 3.141592653589793 / 180.0,
                                  "fovMode": "FOVMODE_VERTICAL_FIXED", "minZ": float(near), "maxZ": float(far)},
                   "explain": {"position": "the camera position", "target": "camera.setTarget(look_at)",
                               "upVector": "the up vector, set before setTarget",
                               "fov": "the vertical field of view in radians", "fovMode": "vertical",
                               "minZ": "the export's near plane", "maxZ": "the export's far plane"}},
        "materials": {name: material_entry(m, len(scene.lights)) for name, m in sorted(scene.materials.items())},
        "lights": lights,
        "unsupported": unsupported,
    }
