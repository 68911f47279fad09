"""``shadecheck export``: everything another renderer needs, exactly as the reference sees it.

``DIR/scene.json`` (camera with OpenGL view and projection matrices, materials, objects, lights,
the pipeline conventions and every other model option), ``DIR/meshes/*.ply`` (world-space
triangles after transforms, degenerate-triangle removal and normal repair, with the vertex normals
the reference shades with; flat objects as unshared corners carrying the face normal) and
``DIR/scene.glb`` (the same as glTF 2.0, camera included, materials a glTF viewer renders as closely as
glTF allows — :func:`gltf_material` — and point and directional lights as ``KHR_lights_punctual`` with the
falloff glTF can express — :func:`gltf_light` —, the exact Phong coefficients in ``extras``). ``scene.json``
is complete enough to be read back as the scene (:mod:`scenes.export_scene`). Everything is written to a
temporary folder and renamed into place, so a failed export leaves no half-written one.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from shadecheck.scenes.geometry import TriangleGeometry, build_geometry
from shadecheck.scenes.model import AreaLight, DirectionalLight, PointLight, Scene
from shadecheck.shading.camera import PinholeCamera
from shadecheck.shading.folders import make_folders
from shadecheck.shading.illumination import MIN_DISTANCE_FRACTION
from shadecheck.shading.lights import fixed_area_samples
from shadecheck.shading.sampling import GOLDEN, STREAM_AREA_LIGHT
from shadecheck.validation.interop.clip_range import clip_range  # near/far from what the camera can see
from shadecheck.validation.interop.babylon.mapping import babylon_pipeline
from shadecheck.validation.interop.threejs.mapping import threejs_pipeline
from shadecheck.validation.interop.vtk.mapping import vtk_pipeline

FORMAT_VERSION = 1


def projection_matrix(camera: PinholeCamera, near: float, far: float) -> np.ndarray:
    """Eye → clip, OpenGL's perspective form (gluPerspective with the vertical fov and aspect W/H): 4×4."""
    f = 1.0 / camera.tan_half_fov
    m = np.zeros((4, 4))
    m[0, 0] = f / camera.aspect
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def _rows(m: np.ndarray) -> list[list[float]]:
    return [[float(x) for x in row] for row in m]


def _vec(v) -> list[float]:
    return [float(x) for x in v]


def object_names(scene: Scene) -> list[str]:
    """A file-safe, unique name per object: ``00_sphere``, ``01_plane``, …"""
    return [f"{i:02d}_{o.shape}" for i, o in enumerate(scene.objects)]


def area_sample_points(light: AreaLight) -> list[dict]:
    """The fixed sample points of an area light (``[raster] area_sampling = "fixed"``): each a point
    light of intensity L_e·A/K emitting one-sidedly with the cosine law about the light's normal."""
    positions, intensity, normal = fixed_area_samples(light)
    return [{"position": _vec(p), "intensity": _vec(intensity), "emitter_normal": _vec(normal)} for p in positions]


def _model_fields(obj, written: dict) -> dict:
    """``written`` plus every field of the model dataclass ``obj`` it lacks (a light's ``range`` …), so that
    the export stays a complete scene (:mod:`scenes.export_scene`) as the model grows."""
    import dataclasses

    extra = {}
    for f in dataclasses.fields(obj):
        if f.name not in written and f.name != "name":
            value = getattr(obj, f.name)
            extra[f.name] = _vec(value) if isinstance(value, tuple) else value
    return {**written, **extra}


def _light(index: int, light) -> dict:
    return _model_fields(light, _light_entry(index, light))


def _light_entry(index: int, light) -> dict:
    common = {"index": index, "shadows": light.shadows, "attenuation_distance": light.attenuation_distance}
    if isinstance(light, PointLight):
        return {"type": "point", "position": _vec(light.position), "intensity": _vec(light.intensity),
                "attenuation": _vec(light.attenuation), **common,
                "range": light.range}  # null: none; else f_att × saturate(1 − (d/range)⁴)² of the light distance
    if isinstance(light, DirectionalLight):
        return {"type": "directional", "direction": _vec(light.direction), "intensity": _vec(light.intensity),
                "attenuation": _vec(light.attenuation), **common}
    e1, e2 = np.asarray(light.edge1, np.float64), np.asarray(light.edge2, np.float64)
    cross = np.cross(e1, e2)
    return {"type": "area", "corner": _vec(light.corner), "edge1": _vec(e1), "edge2": _vec(e2),
            "normal": _vec(cross / np.linalg.norm(cross)), "area": float(np.linalg.norm(cross)),
            "radiance": _vec(light.radiance), "samples": light.samples, "attenuation": _vec(light.attenuation),
            "random_stream": STREAM_AREA_LIGHT + 2 * index, "sample_points": area_sample_points(light), **common}


def scene_description(scene: Scene, geometry: TriangleGeometry) -> dict:
    """What ``scene.json`` holds (see the README's "Validate your own rasterizer")."""
    camera = PinholeCamera.from_scene(scene.camera)
    near, far = clip_range(camera, geometry)
    cue = scene.depth_cue
    return {
        "format": "shadecheck scene", "format_version": FORMAT_VERSION, "name": scene.name,
        "scene_hash": scene.source_hash,
        "camera": {
            "width": scene.camera.width, "height": scene.camera.height,
            "position": _vec(scene.camera.position), "look_at": _vec(scene.camera.look_at), "up": _vec(scene.camera.up),
            "fov_y": scene.camera.fov, "near": near, "far": far,
            "view": _rows(camera.view_matrix()), "projection": _rows(projection_matrix(camera, near, far)),
            "convention": "row-major 4×4; a glViewport(0, 0, width, height) with these matrices samples at the "
                          "reference's pixel centres; row 0 of a reference image is the top row (GL's last)",
        },
        "ambient": _vec(scene.ambient),
        "materials": {name: _model_fields(m, {"ka": _vec(m.ka), "kd": _vec(m.kd), "ks": _vec(m.ks), "n": m.n,
                                              "specular_model": m.specular_model})
                      for name, m in sorted(scene.materials.items())},
        "objects": [{"name": name, "mesh": f"meshes/{name}.ply", "material": o.material, "normals": o.normals}
                    for name, o in zip(object_names(scene), scene.objects)],
        "lights": [_light(i, l) for i, l in enumerate(scene.lights)],
        "raster": scene.raster.to_dict(),
        "depth_cue": None if cue is None else {"mode": cue.mode, "color": _vec(cue.color), "near": cue.near,
                                               "far": cue.far, "density": cue.density},
        "render": {"spp": scene.render.spp, "seed": scene.render.seed, "area_estimator": scene.render.area_estimator},
        "model": {
            "equation": "I = Ia·ka + Σ f_att(d)·I_p·(kd·max(0, N·L) + ks·max(0, R·V)^n), blinn-phong: max(0, N·H)^n; "
                        "the highlight is 0 where N·L ≤ 0; f_att = 1/(c0 + c1·d + c2·d²)",
            "two_sided": "normals flipped toward the viewer where the face normal faces away",
            "min_distance": MIN_DISTANCE_FRACTION * geometry.extent,
            "area_light_streams": {"hash": "lowbias32", "lattice": "((k + 0.5)/K, frac(k·golden))", "golden": GOLDEN,
                                   "shift": "Cranley-Patterson, per shaded point, from (seed, stream, id)",
                                   "ids": "phong: pixel index i·W + j; gouraud: vertex index; flat: triangle index"},
        },
        # Enough to judge against the export alone (scenes.export_scene reads it back as a scene):
        "description": scene.description,
        "validation": _json_table(scene.validation),
        "approximation_budget": _json_table(scene.approximation_budget),
        "source": {"path": str(scene.path) if scene.path else None, "name": scene.name,
                   "scene_hash": scene.source_hash},
    }


def _json_table(table) -> dict:
    """A scene's raw TOML table, JSON-safe (TOML dates become their ISO text)."""
    return json.loads(json.dumps(dict(table), default=str))


def write_meshes(scene: Scene, geometry: TriangleGeometry, folder: Path) -> None:
    """One binary PLY per object (float32 exactly as rendered): its world-space triangles with the vertex
    normals the reference shades with."""
    import trimesh

    make_folders(folder)
    for i, name in enumerate(object_names(scene)):
        faces = geometry.faces[geometry.face_object == i]
        used, inverse = np.unique(faces, return_inverse=True)
        mesh = trimesh.Trimesh(geometry.vertices[used], inverse.reshape(-1, 3),
                               vertex_normals=geometry.vertex_normals[used], process=False)
        path = folder / f"{name}.ply"
        data = trimesh.exchange.ply.export_ply(mesh, encoding="binary", vertex_normal=True)
        try:
            path.write_bytes(data)
        except OSError as exc:  # a full disk names no file: this one
            raise OSError(exc.errno, exc.strerror or str(exc), exc.filename or str(path)) from None


def write_glb(scene: Scene, geometry: TriangleGeometry, description: dict, path: Path) -> None:
    """The scene as glTF 2.0: meshes with normals and their Phong coefficients in ``extras``, the camera,
    point and directional lights (``KHR_lights_punctual``; an area light as its fixed sample points)."""
    import trimesh

    camera = PinholeCamera.from_scene(scene.camera)
    gscene = trimesh.Scene()
    for i, (obj, info) in enumerate(zip(scene.objects, description["objects"])):
        faces = geometry.faces[geometry.face_object == i]
        used, inverse = np.unique(faces, return_inverse=True)
        mesh = trimesh.Trimesh(geometry.vertices[used], inverse.reshape(-1, 3),
                               vertex_normals=geometry.vertex_normals[used], process=False)
        mesh.metadata = {"shadecheck_material": obj.material, **description["materials"][obj.material],
                         "normals": obj.normals}
        gscene.add_geometry(mesh, geom_name=info["name"], node_name=info["name"])
    fov_y = scene.camera.fov
    fov_x = math.degrees(2 * math.atan(camera.tan_half_fov * camera.aspect))
    gscene.camera = trimesh.scene.Camera(resolution=(scene.camera.width, scene.camera.height), fov=(fov_x, fov_y),
                                         z_near=description["camera"]["near"], z_far=description["camera"]["far"])
    gscene.camera_transform = np.linalg.inv(camera.view_matrix())
    gscene.metadata = {"shadecheck": {k: description[k] for k in ("name", "ambient", "raster", "depth_cue", "render")}}

    def add_lights(tree: dict) -> None:
        # The camera exactly as the reference's (trimesh rounds the aspect through a pixel resolution).
        for cam in tree.get("cameras", []):
            cam["perspective"].update(aspectRatio=scene.camera.width / scene.camera.height,
                                      yfov=math.radians(scene.camera.fov), znear=description["camera"]["near"],
                                      zfar=description["camera"]["far"])
        add_materials(tree, scene, description)
        centre = _centre(geometry)
        lights, nodes = [], []
        for light in description["lights"]:
            points = [light] if light["type"] != "area" else [
                {"type": "point", "position": p["position"], "intensity": p["intensity"], "attenuation": light["attenuation"],
                 "attenuation_distance": light["attenuation_distance"], "area_light": light["index"],
                 "emitter_normal": p["emitter_normal"]} for p in light["sample_points"]]
            for p in points:
                entry = gltf_light(p, centre)
                node = {"name": f"light{len(lights)}", "extensions": {"KHR_lights_punctual": {"light": len(lights)}}}
                if p["type"] == "point":
                    node["translation"] = p["position"]
                else:  # a glTF directional light shines down its node's −z: rotate −z onto the direction
                    node["rotation"] = _rotation_from_minus_z(np.asarray(p["direction"], np.float64))
                lights.append(entry)
                nodes.append(node)
        if not lights:
            return
        first = len(tree.setdefault("nodes", []))
        tree["nodes"] += nodes
        tree["scenes"][0].setdefault("nodes", []).extend(range(first, first + len(nodes)))
        tree.setdefault("extensionsUsed", []).append("KHR_lights_punctual")
        tree.setdefault("extensions", {})["KHR_lights_punctual"] = {"lights": lights}

    data = trimesh.exchange.gltf.export_glb(gscene, include_normals=True, tree_postprocessor=add_lights)
    path.write_bytes(data)


# glTF's dielectric F0 with its default ior 1.5: ((1.5 − 1)/(1.5 + 1))² (KHR_materials_specular scales it).
GLTF_DIELECTRIC_F0 = 0.04


def gltf_roughness(n: float, specular_model: str) -> float:
    """glTF's perceptual roughness for a Phong exponent: Beckmann's α = √(2/(n' + 2)) (Walter et al. 2007)
    taken as GGX's α = roughness², with n' = n for Blinn-Phong's (N·H)^n and n' = 4n for Phong's (R·V)^n
    (the half vector turns half as far as the reflected one). An approximation: the lobes differ in shape."""
    exponent = 4.0 * n if specular_model == "phong" else n
    return float(min(1.0, max(0.0, (2.0 / (exponent + 2.0)) ** 0.25)))


def gltf_material(name: str, m: dict) -> dict:
    """A scene material as glTF: pbrMetallicRoughness (a dielectric: metallicFactor 0, baseColorFactor = kd,
    clamped to 1 as glTF requires; roughness from n, :func:`gltf_roughness`) and KHR_materials_specular
    (F0 = ks: specularColorFactor = ks/0.04 over glTF's dielectric 0.04; specularFactor 0 where ks = 0).
    The exact Phong coefficients stay in ``extras``."""
    kd, ks = np.asarray(m["kd"], np.float64), np.asarray(m["ks"], np.float64)
    specular = {"specularFactor": 1.0 if ks.any() else 0.0,
                "specularColorFactor": _vec(ks / GLTF_DIELECTRIC_F0)}
    return {"name": name,
            "pbrMetallicRoughness": {"baseColorFactor": _vec(np.clip(kd, 0, 1)) + [1.0], "metallicFactor": 0.0,
                                     "roughnessFactor": gltf_roughness(m["n"], m["specular_model"])},
            "doubleSided": True,
            "extensions": {"KHR_materials_specular": specular},
            "extras": {"shadecheck_material": name, **m,
                       "mapping": "baseColorFactor = kd (clamped to 1), metallic 0, roughness = (2/(n'+2))^(1/4) with "
                                  "n' = 4n for phong highlights, F0 = ks (KHR_materials_specular); glTF's BRDF is "
                                  "not Phong's: only these coefficients are exact"}}


def add_materials(tree: dict, scene: Scene, description: dict) -> None:
    """Give every mesh of the glTF tree its scene material (:func:`gltf_material`)."""
    names = sorted(description["materials"])
    by_object = {o["name"]: o["material"] for o in description["objects"]}
    tree["materials"] = [gltf_material(n, description["materials"][n]) for n in names]
    for mesh in tree.get("meshes", []):
        material = by_object.get(mesh.get("name"))
        if material is not None:
            for primitive in mesh.get("primitives", []):
                primitive["material"] = names.index(material)
    if any(m["extensions"] for m in tree["materials"]):
        tree.setdefault("extensionsUsed", []).append("KHR_materials_specular")


def _centre(geometry: TriangleGeometry) -> np.ndarray:
    if geometry.vertices.size == 0:
        return np.zeros(3)
    v = geometry.vertices.astype(np.float64)
    return (v.min(axis=0) + v.max(axis=0)) / 2


def gltf_light(p: dict, centre: np.ndarray) -> dict:
    """One KHR_lights_punctual light for a point or directional light of ``scene.json`` (an area light's sample
    point is a point light).

    glTF's Lambert BRDF is kd/π and its intensity is irradiance (directional, lux) or intensity (point,
    candela, falling off as 1/d², times the window clamp(1 − (d/range)⁴, 0, 1)² when ``range`` is set), so
    the intensity is π·I — the diffuse term is then the scene's kd·I·cos θ. A point light's falloff is exact for
    a quadratic attenuation c2·d² (intensity π·I/c2; three.js's floor of d² at 0.01 aside); any other
    attenuation is matched at the distance from the light to the scene's centre (``extras``). A light range
    (``range``) is glTF's ``range``, exact. Not expressible, and said in ``extras``: attenuation by the viewer
    distance, an area light's one-sided cosine emission, the ambient term (in the scene's extras).
    """
    rgb = np.asarray(p["intensity"], np.float64)
    peak = float(rgb.max()) or 1.0
    c0, c1, c2 = (float(c) for c in p.get("attenuation", (1.0, 0.0, 0.0)))
    extras = {"shadecheck_intensity": _vec(rgb), "attenuation": p.get("attenuation"),
              **{k: p[k] for k in ("area_light", "emitter_normal", "attenuation_distance") if k in p}}
    scale = math.pi
    exact = p.get("attenuation_distance", "light") == "light"
    if p["type"] == "point":
        if c0 == 0.0 and c1 == 0.0 and c2 > 0:
            scale /= c2
        else:
            d = float(np.linalg.norm(np.asarray(p["position"], np.float64) - centre)) or 1.0
            scale *= d * d / (c0 + c1 * d + c2 * d * d)
            extras["falloff_matched_at"] = d
            exact = False
        if p.get("range"):
            extras["range"] = p["range"]
    elif (c0, c1, c2) != (1.0, 0.0, 0.0):
        exact = False
    if "emitter_normal" in p:
        exact = False  # a glTF point light is isotropic; the sample emits with cos θ about the normal
    extras["falloff_exact"] = exact
    extras["intensity_scale"] = "π·I so that glTF's kd/π Lambert BRDF gives the scene's kd·I·cos θ"
    entry = {"type": p["type"], "color": _vec(rgb / peak), "intensity": peak * scale, "extras": extras}
    if p["type"] == "point" and p.get("range"):
        entry["range"] = float(p["range"])
    return entry


def _rotation_from_minus_z(direction: np.ndarray) -> list[float]:
    """The unit quaternion (x, y, z, w) that turns −z onto ``direction``."""
    a, b = np.array([0.0, 0.0, -1.0]), direction / np.linalg.norm(direction)
    cross, dot = np.cross(a, b), float(a @ b)
    if dot < -1 + 1e-12:  # opposite: a half turn about x
        return [1.0, 0.0, 0.0, 0.0]
    q = np.array([*cross, 1.0 + dot])
    return _vec(q / np.linalg.norm(q))


def pipeline_refusals(pipelines: dict) -> dict[str, str]:
    """Pipeline → why it cannot render the scene as exported (one line: every light, setting or mode it
    cannot express, with the reason), for each ``pipelines.*`` section that lists any; ``{}``: all can."""
    out = {}
    for name, section in sorted(pipelines.items()):
        reasons = list(section.get("unsupported", []))
        reasons += [f"no {mode} mode: {entry['unsupported']}" for mode, entry in section.get("modes", {}).items()
                    if "unsupported" in entry]
        if reasons:
            out[name] = "; ".join(reasons)
    return out


EXPORT_FILES = frozenset({"scene.json", "scene.glb", "meshes"})


class ExportFolderError(ValueError):
    """An output folder that export must not write (a file in the way, a folder holding someone's files):
    one line naming it."""


def check_output_folder(out_dir: str | Path) -> Path:
    """The absolute folder ``out_dir`` names, after checking that export may replace it: absent, empty,
    or a previous export (only ``scene.json``, ``scene.glb`` and ``meshes/``). A user's files are never
    deleted.

    Raises
    ------
    ExportFolderError
        A file in the way, or a non-empty folder that is not a previous export.
    """
    from shadecheck.shading.image_io import real_output_folder

    try:  # "." and "sub/.." have no name of their own to rename; a link is written through, never replaced
        out = real_output_folder(out_dir)
    except ValueError as exc:
        raise ExportFolderError(str(exc)) from None
    if out.parent == out:
        raise ExportFolderError(f"{out_dir}: cannot export into the root folder")
    if out.exists() and not out.is_dir():
        raise ExportFolderError(f"{out_dir}: exists and is not a folder")
    if out.is_dir():
        entries = {p.name for p in out.iterdir()}
        if entries and not (entries <= EXPORT_FILES and "scene.json" in entries):
            others = sorted(entries - EXPORT_FILES) or sorted(entries)
            raise ExportFolderError(f"{out_dir}: the folder is not empty and is not a previous export (it holds "
                                    f"{', '.join(others[:3])}{', …' if len(others) > 3 else ''}); give a new "
                                    "or empty folder")
    return out


def export(scene: Scene, out_dir: str | Path) -> Path:
    """Write ``scene.json``, ``meshes/`` and ``scene.glb`` into ``out_dir``: a new or empty folder, or a
    previous export, which is replaced (see :func:`check_output_folder`).

    Returns
    -------
    Path of ``scene.json``

    Raises
    ------
    ExportFolderError
        ``out_dir`` holds other files, or is a file.
    """
    from shadecheck.shading.image_io import as_if_created

    out = check_output_folder(out_dir)
    geometry = build_geometry(scene)
    description = scene_description(scene, geometry)
    description["notes"] = list(geometry.notes)
    near, far = description["camera"]["near"], description["camera"]["far"]
    description["pipelines"] = {"threejs": threejs_pipeline(scene, near, far), "vtk": vtk_pipeline(scene, near, far),
                                "babylon": babylon_pipeline(scene, near, far)}
    try:
        make_folders(out.parent)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    except OSError as exc:  # a read-only disk: the folder the user named, not our temporary one
        raise OSError(exc.errno, f"cannot export here: {exc.strerror or exc}", str(out_dir)) from None
    writing = out  # what is being written, for an error that names no file (a full disk)
    try:
        as_if_created(tmp, directory=True)  # mkdtemp's 0700 would stay with the renamed folder
        writing = out / "meshes"
        write_meshes(scene, geometry, tmp / "meshes")
        writing = out / "scene.glb"
        write_glb(scene, geometry, description, tmp / "scene.glb")
        writing = out / "scene.json"
        (tmp / "scene.json").write_text(json.dumps(description, indent=1, sort_keys=True), encoding="utf-8")
        writing = out
        if out.exists():
            check_output_folder(out)  # again: something may have arrived while we rendered
        if out.exists() and (Path.cwd() == out or out in Path.cwd().parents):
            _replace_in_place(tmp, out)  # renaming the working folder away would delete it under us
        elif out.exists():
            old = out.with_name(f".{out.name}.old.{os.getpid()}")
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise _as_output(exc, tmp, out, writing) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out / "scene.json"


def _as_output(exc: OSError, tmp: Path, out: Path, writing: Path) -> OSError:
    """``exc`` naming the file of the export as it would have been (``-o``'s path, not the temporary folder
    the export is written into), or ``writing`` when the system named none (a full disk at a write)."""
    name = Path(exc.filename) if exc.filename else None
    if name is not None and (name == tmp or tmp in name.parents):
        name = out / name.relative_to(tmp)
    return OSError(exc.errno, exc.strerror or str(exc), str(name or writing))


def _replace_in_place(tmp: Path, out: Path) -> None:
    """Move the export's entries from ``tmp`` into ``out`` one by one (each a rename), for a folder that
    cannot itself be swapped: the working folder (``export -o .``) or one above it."""
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
    try:
        for name in sorted(EXPORT_FILES):
            if (out / name).exists():
                os.replace(out / name, old / name)
            if (tmp / name).exists():
                os.replace(tmp / name, out / name)
    finally:
        shutil.rmtree(old, ignore_errors=True)
        shutil.rmtree(tmp, ignore_errors=True)
