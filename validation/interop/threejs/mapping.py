"""How a scene's values map onto three.js's own parameters: the export's ``pipelines.threejs`` section.

One function, :func:`threejs_pipeline`, turns a scene (and the camera planes of its export) into
plain data — per mode the material class, per material, light, the ambient light, the fog, the
camera, the renderer (and its render target) and the meshes every three.js parameter that differs
from three.js's defaults, with one line of explanation each (colours say their colour space and how
to set them) — which ``shadecheck export`` writes into ``scene.json`` and the ``threejs`` engine's
page reads and sets, nothing more (tests/test_threejs_literal.py holds the page to it). The
mapping is the identity wherever three.js has the parameter (``color·intensity`` = I, ``shininess``
= n, ``specular`` = ks, ``color`` = kd, ``distance`` = range, Fog near/far/density); what three.js
then computes with them (kd/π diffuse, Ia·kd/π ambient, normalized Blinn-Phong with the
spherical-Gaussian Schlick Fresnel and N·L, the floored inverse-power falloff, smoothstep fog by the
view depth, the face normal per fragment for ``flatShading``) is what the ``threejs-*`` profiles of
:mod:`shadecheck.scenes.conventions` make the references compute, so nobody compensates anything by
hand. What three.js cannot express is listed under ``unsupported`` (the engine refuses with it).
"""

from __future__ import annotations

from shadecheck.scenes.conventions import PROFILES
from shadecheck.scenes.model import AreaLight, DirectionalLight, Scene

THREE_VERSION = "0.171.0"  # the release package.json pins; the profiles describe r171
# What three.js computes per mode with the standard materials, and under profile threejs-lambert.
PHONG_MODES = {
    "flat": {"material": "MeshPhongMaterial", "flatShading": True, "profile": "threejs-phong"},
    "gouraud": {"material": "MeshGouraudMaterial", "flatShading": False, "profile": "threejs-gouraud",
                "import": "three/addons/materials/MeshGouraudMaterial.js"},
    "phong": {"material": "MeshPhongMaterial", "flatShading": False, "profile": "threejs-phong"},
}
LAMBERT_MODES = {
    "flat": {"material": "MeshLambertMaterial", "flatShading": True, "profile": "threejs-lambert"},
    "gouraud": {"unsupported": "MeshLambertMaterial lights per fragment: three.js has no per-vertex Lambert "
                               "material but MeshGouraudMaterial (profile threejs-gouraud)"},
    "phong": {"material": "MeshLambertMaterial", "flatShading": False, "profile": "threejs-lambert"},
}
# The one-term attenuations three.js's decay can express: coefficient index → decay.
DECAYS = {0: 0, 1: 1, 2: 2}
# How every colour of the section is set: three.js's Color.set ignores a plain array (silently keeping its
# default), and a colour given without its space would be taken as sRGB and linearized.
LINEAR = ("linear sRGB: set it with .setRGB(r, g, b, THREE.LinearSRGBColorSpace) on the object's Color (a plain "
          "array given to a constructor or to Color.set is ignored, the default kept)")


def _vec(v) -> list[float]:
    return [float(x) for x in v]


def _color_intensity(rgb) -> tuple[list[float], float]:
    """``color`` in [0, 1] and ``intensity`` with color·intensity = rgb (three.js's idiom)."""
    peak = max(float(x) for x in rgb)
    return ([float(x) / peak for x in rgb], peak) if peak > 0 else ([0.0, 0.0, 0.0], 0.0)


def scene_profile(scene: Scene) -> str | None:
    """The scene's ``[raster] profile`` where the scene model has one (None: none named)."""
    return getattr(scene.raster, "profile", None)


MODE_EXPLAIN = {
    "material": "the three.js class to construct for every material of the scene in this mode (new THREE.<class>(), "
                "then set the material's parameters)",
    "flatShading": "material.flatShading = this value (true: the face normal from screen derivatives per fragment)",
    "import": "where the class is: it is not in three's core (import { MeshGouraudMaterial } from this module)",
    "profile": "the shadecheck profile whose model reference judges the image (compare --profile)",
    "unsupported": "why three.js has no material for this mode",
}


def modes(scene: Scene) -> dict:
    """Shading mode → the material three.js draws it with (or why it cannot), with a line per key."""
    table = LAMBERT_MODES if scene_profile(scene) == "threejs-lambert" else PHONG_MODES
    return {mode: {**entry, "explain": {k: MODE_EXPLAIN[k] for k in entry}} for mode, entry in table.items()}


def _one_term(attenuation) -> tuple[int, float] | None:
    """(k, c_k) of an attenuation 1/(c_k·d^k) with one non-zero coefficient, else None."""
    nonzero = [(k, float(c)) for k, c in enumerate(attenuation) if float(c) != 0.0]
    return nonzero[0] if len(nonzero) == 1 and nonzero[0][1] > 0 else None


def _sum_reason(attenuation) -> str:
    c = ", ".join(f"{float(x):g}" for x in attenuation)
    return (f"attenuation [{c}]: three.js's falloff 1/max(d^decay, 0.01) has one term (decay 0, 1 or 2), "
            "not a sum of them")


def light_entry(index: int, light) -> dict:
    """One scene light as a three.js light: its class, parameters and why each has its value."""
    if isinstance(light, AreaLight):
        return {"index": index, "class": None, "unsupported":
                "three.js has no one-sided Lambertian emitter for the standard materials (PointLight and SpotLight "
                "emit isotropically; RectAreaLight lights only MeshStandardMaterial/MeshPhysicalMaterial)"}
    if light.attenuation_distance != "light":
        reasons = ["attenuation by the distance to the viewer: three.js attenuates by the distance to the light only"]
        if not isinstance(light, DirectionalLight) and _one_term(light.attenuation) is None:
            reasons.append(_sum_reason(light.attenuation))
        return {"index": index, "class": None, "unsupported": "; ".join(reasons)}
    if isinstance(light, DirectionalLight):
        if tuple(float(c) for c in light.attenuation) != (1.0, 0.0, 0.0):
            return {"index": index, "class": None, "unsupported": "a directional light with attenuation"}
        color, intensity = _color_intensity(light.intensity)
        return {"index": index, "class": "DirectionalLight",
                "parameters": {"color": color, "intensity": intensity, "position": _vec(-x for x in light.direction),
                               "target": [0.0, 0.0, 0.0]},
                "explain": {
                    "color": "color·intensity = the light's intensity I; three.js lights with color·intensity as it "
                             "is, never π-scaled. " + LINEAR,
                    "intensity": "the largest component of I, so that color stays in [0, 1]",
                    "position": "−direction with the target at the origin: three.js's light travels from position "
                                "to target",
                    "target": "light.target.position = the origin (add light.target to the scene)"}}
    term = _one_term(light.attenuation)
    if term is None:
        return {"index": index, "class": None, "unsupported": _sum_reason(light.attenuation)}
    k, ck = term
    color, intensity = _color_intensity([float(x) / ck for x in light.intensity])
    distance = float(getattr(light, "range", None) or 0.0)
    return {"index": index, "class": "PointLight",
            "parameters": {"color": color, "intensity": intensity, "position": _vec(light.position),
                           "decay": DECAYS[k], "distance": distance},
            "explain": {
                "color": "color·intensity = I/c" + str(k) + (" (c0 = 1: = I)" if (k, ck) == (0, 1.0) else "")
                         + ": the attenuation's one coefficient folded into the intensity (three.js lights with "
                           "color·intensity, never π-scaled). " + LINEAR,
                "intensity": "the largest component of I/c" + str(k) + ", so that color stays in [0, 1]",
                "position": "the light's position (world space)",
                "decay": f"{DECAYS[k]}: the attenuation's power of d (three.js: 1/max(d^decay, 0.01))",
                "distance": "the light's range (0: none); three.js multiplies by saturate(1 − (d/distance)^4)^2"}}


def material_entry(material, fog: bool) -> dict:
    """One scene material as the parameters of every three.js material class (``fog``: the scene has fog)."""
    return {"parameters": {"color": _vec(material.kd), "specular": _vec(material.ks), "shininess": float(material.n),
                           "emissive": [0.0, 0.0, 0.0], "side": "DoubleSide", "fog": fog},
            "explain": {
                "color": "= kd; three.js's BRDF_Lambert divides it by π. " + LINEAR,
                "specular": "= ks, the Fresnel F0 of three.js's Schlick term (MeshPhongMaterial only; the other "
                            "classes have no specular). " + LINEAR,
                "shininess": "= n, the exponent of (N·H)^n (MeshPhongMaterial only; three.js floors it at 1e-4)",
                "emissive": "0: the model has no emission. " + LINEAR,
                "side": "THREE.DoubleSide: the model lights both sides (three.js flips the normal of faces whose "
                        "winding faces away; wind the meshes' faces as meshes.winding says)",
                "fog": ("true: the scene has fog" if fog else "false: the scene has no fog")
                       + " — set it on every material: MeshGouraudMaterial is constructed with fog = false, "
                         "MeshPhongMaterial and MeshLambertMaterial with fog = true",
                "ka": f"{_vec(material.ka)} is not used: three.js's AmbientLight contributes Ia·kd/π, never Ia·ka"}}


def fog_entry(scene: Scene) -> dict | None:
    cue = scene.depth_cue
    if cue is None:
        return None
    if cue.mode == "linear":
        return {"class": "Fog", "parameters": {"color": _vec(cue.color), "near": float(cue.near), "far": float(cue.far)},
                "explain": {"color": "the depth cue's colour: new THREE.Fog(color, near, far) with color a "
                                     "THREE.Color. " + LINEAR,
                            "near": "= near; three.js blends by smoothstep(near, far, −z_view), not linearly in the "
                                    "eye distance", "far": "= far"}}
    if cue.mode == "exponential2":
        return {"class": "FogExp2", "parameters": {"color": _vec(cue.color), "density": float(cue.density)},
                "explain": {"color": "the depth cue's colour: new THREE.FogExp2(color, density) with color a "
                                     "THREE.Color. " + LINEAR,
                            "density": "= density; three.js: 1 − exp(−(density·z)²) with z = −z_view, the view depth"}}
    return {"class": None, "unsupported": f"depth cue {cue.mode!r}: three.js's fog is linear-smoothstep (Fog) or "
                                          "exponential-squared (FogExp2), never e^(−density·d)"}


def renderer_entry(width: int, height: int) -> dict:
    """The WebGLRenderer and the render target it draws into: every setting that differs from three.js's defaults."""
    return {
        "parameters": {"constructor": {"antialias": False, "alpha": True}, "toneMapping": "NoToneMapping",
                       "outputColorSpace": "LinearSRGBColorSpace", "pixelRatio": 1, "size": [width, height],
                       "clearColor": [0.0, 0.0, 0.0], "clearAlpha": 0.0, "shadowMap": {"enabled": False},
                       "renderTarget": {"width": width, "height": height, "type": "FloatType", "format": "RGBAFormat",
                                        "colorSpace": "LinearSRGBColorSpace", "minFilter": "NearestFilter",
                                        "magFilter": "NearestFilter", "depthBuffer": True, "samples": 0,
                                        "depthTexture": {"type": "FloatType"}}},
        "explain": {"constructor": "new THREE.WebGLRenderer({antialias: false, alpha: true}): no multisampling (the "
                                   "model is judged at pixel centres); alpha so that the clear alpha below holds",
                    "toneMapping": "renderer.toneMapping = THREE.NoToneMapping: the images are linear radiometry",
                    "outputColorSpace": "renderer.outputColorSpace = THREE.LinearSRGBColorSpace; irrelevant for a "
                                        "render target (three.js converts only the canvas); for the canvas, "
                                        "SRGBColorSpace gives the sRGB image a PNG holds",
                    "pixelRatio": "renderer.setPixelRatio(1): one pixel per image pixel",
                    "size": "renderer.setSize(width, height, false): the camera's width and height",
                    "clearColor": "renderer.setClearColor(new THREE.Color(0, 0, 0), clearAlpha): black where no "
                                  "triangle is. " + LINEAR,
                    "clearAlpha": "0: alpha is the coverage (1 where a triangle is drawn)",
                    "shadowMap": "renderer.shadowMap.enabled = false: the model references a rasterizer is judged by "
                                 "have no shadows",
                    "renderTarget": "new THREE.WebGLRenderTarget(width, height, {type: THREE.FloatType, format: "
                                    "THREE.RGBAFormat, colorSpace: THREE.LinearSRGBColorSpace, minFilter and "
                                    "magFilter: THREE.NearestFilter, depthBuffer: true, samples: 0}) with "
                                    "target.depthTexture = new THREE.DepthTexture(width, height, THREE.FloatType) "
                                    "(32-bit depth): it keeps HDR values; renderer.setRenderTarget(target), render, "
                                    "read with readRenderTargetPixels into a Float32Array (rows bottom first: flip "
                                    "them for the reference's top-first rows)"}}


MESHES = {
    "parameters": {"loader": "PLYLoader", "winding": "counter-clockwise about the vertex normals"},
    "explain": {"loader": "each object of scene.json's objects: new THREE.Mesh(PLYLoader's geometry of its mesh file "
                          "(three/addons/loaders/PLYLoader.js), the material named by its material), added to the scene",
                "winding": "before drawing, swap two indices of every triangle (a, b, c) whose (b − a) × (c − a) "
                           "points against na + nb + nc: three.js takes a face's side from its winding "
                           "(gl_FrontFacing) and, with DoubleSide, flips the normal of back faces"}}


def threejs_pipeline(scene: Scene, near: float, far: float) -> dict:
    """The ``pipelines.threejs`` section of an export of ``scene`` (near and far: its clip planes)."""
    cam = scene.camera
    lights = [light_entry(i, l) for i, l in enumerate(scene.lights)]
    fog = fog_entry(scene)
    unsupported = [f"lights[{l['index']}]: {l['unsupported']}" for l in lights if "unsupported" in l]
    if fog is not None and "unsupported" in fog:
        unsupported.append(f"depth_cue: {fog['unsupported']}")
    color, intensity = _color_intensity(scene.ambient)
    fogged = fog is not None and fog.get("class") is not None
    return {
        "three": THREE_VERSION,
        "profiles": {name: p.description for name, p in PROFILES.items() if name.startswith("threejs-")},
        "modes": modes(scene),
        "renderer": renderer_entry(cam.width, cam.height),
        "camera": {
            "class": "PerspectiveCamera",
            "parameters": {"fov": float(cam.fov), "aspect": cam.width / cam.height, "near": float(near),
                           "far": float(far), "position": _vec(cam.position), "up": _vec(cam.up),
                           "lookAt": _vec(cam.look_at)},
            "explain": {"fov": "the vertical field of view in degrees, as the scene's (new THREE.PerspectiveCamera("
                               "fov, aspect, near, far); set afterwards, call camera.updateProjectionMatrix())",
                        "aspect": "width/height", "near": "the export's near plane", "far": "the export's far plane",
                        "position": "camera.position.set(x, y, z): the camera position",
                        "up": "camera.up.set(x, y, z), set before lookAt",
                        "lookAt": "camera.lookAt(x, y, z), after up"}},
        "ambient": {"class": "AmbientLight", "parameters": {"color": color, "intensity": intensity},
                    "explain": {"color": "color·intensity = Ia; three.js's ambient term is Ia·kd/π (BRDF_Lambert), "
                                         "the materials' ka is not used. " + LINEAR,
                                "intensity": "the largest component of Ia"}},
        "materials": {name: material_entry(m, fogged) for name, m in sorted(scene.materials.items())},
        "meshes": MESHES,
        "lights": lights,
        "fog": fog,
        "unsupported": unsupported,
    }
