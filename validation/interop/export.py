"""``shadecheck export``: everything another renderer needs, exactly as the reference sees it.

``DIR/scene.json`` (camera with OpenGL view and projection matrices, materials, objects, lights,
the pipeline conventions and every other model option), ``DIR/meshes/*.ply`` (world-space
triangles after transforms, degenerate-triangle removal and normal repair, with the vertex normals
the reference shades with; flat objects as unshared corners carrying the face normal) and
``DIR/scene.glb`` (the same as glTF 2.0, camera included, point and directional lights as
``KHR_lights_punctual``, the Phong coefficients in ``extras``). Everything is written to a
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
from shadecheck.shading.illumination import MIN_DISTANCE_FRACTION
from shadecheck.shading.lights import fixed_area_samples
from shadecheck.shading.sampling import GOLDEN, STREAM_AREA_LIGHT
from shadecheck.validation.interop.clip_range import clip_range  # near/far from what the camera can see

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


def _light(index: int, light) -> dict:
    common = {"index": index, "shadows": light.shadows, "attenuation_distance": light.attenuation_distance}
    if isinstance(light, PointLight):
        return {"type": "point", "position": _vec(light.position), "intensity": _vec(light.intensity),
                "attenuation": _vec(light.attenuation), **common}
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
        "materials": {name: {"ka": _vec(m.ka), "kd": _vec(m.kd), "ks": _vec(m.ks), "n": m.n,
                             "specular_model": m.specular_model} for name, m in sorted(scene.materials.items())},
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
    }


def write_meshes(scene: Scene, geometry: TriangleGeometry, folder: Path) -> None:
    """One binary PLY per object (float32 exactly as rendered): its world-space triangles with the vertex
    normals the reference shades with."""
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    for i, name in enumerate(object_names(scene)):
        faces = geometry.faces[geometry.face_object == i]
        used, inverse = np.unique(faces, return_inverse=True)
        mesh = trimesh.Trimesh(geometry.vertices[used], inverse.reshape(-1, 3),
                               vertex_normals=geometry.vertex_normals[used], process=False)
        (folder / f"{name}.ply").write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary",
                                                                            vertex_normal=True))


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
        lights, nodes = [], []
        for light in description["lights"]:
            points = [light] if light["type"] != "area" else [
                {"type": "point", "position": p["position"], "intensity": p["intensity"], "attenuation": light["attenuation"],
                 "area_light": light["index"], "emitter_normal": p["emitter_normal"]} for p in light["sample_points"]]
            for p in points:
                rgb = np.asarray(p["intensity"], np.float64)
                peak = float(rgb.max()) or 1.0
                entry = {"type": p["type"], "color": _vec(rgb / peak), "intensity": peak,
                         "extras": {"attenuation": p["attenuation"], **{k: p[k] for k in ("area_light", "emitter_normal")
                                                                         if k in p}}}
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


def _rotation_from_minus_z(direction: np.ndarray) -> list[float]:
    """The unit quaternion (x, y, z, w) that turns −z onto ``direction``."""
    a, b = np.array([0.0, 0.0, -1.0]), direction / np.linalg.norm(direction)
    cross, dot = np.cross(a, b), float(a @ b)
    if dot < -1 + 1e-12:  # opposite: a half turn about x
        return [1.0, 0.0, 0.0, 0.0]
    q = np.array([*cross, 1.0 + dot])
    return _vec(q / np.linalg.norm(q))


def export(scene: Scene, out_dir: str | Path) -> Path:
    """Write ``scene.json``, ``meshes/`` and ``scene.glb`` into ``out_dir`` (replacing what is there).

    Returns
    -------
    Path of ``scene.json``
    """
    out = Path(out_dir)
    geometry = build_geometry(scene)
    description = scene_description(scene, geometry)
    description["notes"] = list(geometry.notes)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        write_meshes(scene, geometry, tmp / "meshes")
        write_glb(scene, geometry, description, tmp / "scene.glb")
        (tmp / "scene.json").write_text(json.dumps(description, indent=1, sort_keys=True), encoding="utf-8")
        if out.exists():
            old = out.with_name(f".{out.name}.old.{os.getpid()}")
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out / "scene.json"
