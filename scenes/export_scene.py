"""An export folder (``shadecheck export``) read back as a scene: ``DIR``, or ``DIR/scene.json``.

``scene.json`` is complete: the camera, materials, lights, depth cue, pipeline conventions, render
settings and the ``[validation]`` / ``[approximation_budget]`` tables, with every object a mesh file of
the export (``meshes/*.ply``: world-space triangles after transforms and cleaning, with the vertex
normals the reference shades with). So the scene is rebuilt from the folder alone — a moved or copied
export still works, and the source scene file (recorded in ``source`` for information) is never read.

This module only turns ``scene.json`` into the document the TOML loader validates
(:func:`scenes.loader.parse_scene`): one checker for both, so a damaged value gets the loader's one line,
with the field named as ``scene.json`` spells it (:func:`json_field`). Its key in the reference store is
honest: the scene's hash is the SHA-256 of ``scene.json`` and its meshes, and its name is the exported
name with :data:`NAME_SUFFIX`, so its references never collide with the source scene's.
"""

from __future__ import annotations

import json
import re
import typing
from dataclasses import dataclass, fields
from pathlib import Path

from shadecheck.scenes.errors import SceneError
from shadecheck.scenes.model import Camera, DepthCue, Light, Material, RenderSettings

SCENE_FILE = "scene.json"
FORMAT = "shadecheck scene"
NAME_SUFFIX = ".export"  # the reference store keeps an export's references apart from its source scene's

# scene.json field → the loader's (for the document) and back (for error messages).
_CAMERA = {"fov_y": "fov"}
_TOP = {"ambient": "ambient.intensity"}


@dataclass(frozen=True)
class ExportDocument:
    """``scene.json`` as a loader document.

    Attributes
    ----------
    doc : dict, the document :func:`scenes.loader.parse_scene` validates
    raw : bytes, the file's content (hashed with the meshes)
    path : Path, the ``scene.json`` read
    base : Path, the export folder (mesh paths are relative to it)
    """

    doc: dict
    raw: bytes
    path: Path
    base: Path


def export_file(arg: str | Path) -> Path | None:
    """The ``scene.json`` that ``arg`` names (an export folder, or a ``.json`` file), else None."""
    p = Path(arg)
    if p.is_dir() and (p / SCENE_FILE).is_file():  # else a built-in name may still mean it
        return p / SCENE_FILE
    if p.suffix.lower() == ".json":
        return p
    return None


def _names(cls) -> set[str]:
    return {f.name for f in fields(cls)}


def _light_fields() -> dict[str, set[str]]:
    """Light type → the fields the scene model (and so the loader) has for it."""
    out = {}
    for cls in typing.get_args(Light):
        default = next(f.default for f in fields(cls) if f.name == "type")
        out[default] = _names(cls)
    return out


def _pick(table, keys: set[str]):
    """The entries of ``table`` that the model knows (the export's extra, informational ones left out; a
    JSON null is a value not set, as TOML spells it by leaving the key out); a value of the wrong type is
    passed on unchanged, for the loader to name."""
    return {k: v for k, v in table.items() if k in keys and v is not None} if isinstance(table, dict) else table


def _name(value):
    """``value`` if it is a string (a name to look up), else None: a list or a table in a name's place is passed
    on unchanged for the loader's choice check to name, and must not reach a lookup (unhashable)."""
    return value if isinstance(value, str) else None


def to_document(data, depth_cue_fields: dict[str, set[str]]) -> dict:
    """The loader document of a parsed ``scene.json``.

    Parameters
    ----------
    data : the parsed JSON
    depth_cue_fields : mode → the depth-cue fields it uses (the loader's table: the export writes them all)
    """
    if not isinstance(data, dict):
        raise SceneError(SCENE_FILE, "", f"expected a JSON object, got {type(data).__name__}")
    doc: dict = {}
    for key in ("name", "description", "validation", "approximation_budget"):
        if key in data:
            doc[key] = data[key]
    cam = data.get("camera")
    if isinstance(cam, dict):
        keys = _names(Camera)
        cam = {_CAMERA.get(k, k): v for k, v in cam.items() if _CAMERA.get(k, k) in keys}
    doc["camera"] = cam
    if "ambient" in data:
        doc["ambient"] = {"intensity": data["ambient"]}
    materials = data.get("materials", {})
    keys = _names(Material) - {"name"}
    doc["materials"] = ({n: _pick(m, keys) for n, m in materials.items()} if isinstance(materials, dict)
                        else materials)
    objects = data.get("objects", [])
    if isinstance(objects, list):
        objects = [{"shape": "mesh", "path": o.get("mesh"), "material": o.get("material"), "normals": o.get("normals")}
                   if isinstance(o, dict) else o for o in objects]
        objects = [{k: v for k, v in o.items() if v is not None} if isinstance(o, dict) else o for o in objects]
    doc["objects"] = objects
    lights = data.get("lights", [])
    if isinstance(lights, list):
        known = _light_fields()
        lights = [_pick(l, known[_name(l.get("type"))]) if isinstance(l, dict) and _name(l.get("type")) in known else l
                  for l in lights]
    doc["lights"] = lights
    cue = data.get("depth_cue")
    if isinstance(cue, dict):
        used = depth_cue_fields.get(_name(cue.get("mode")), set())
        cue = {k: v for k, v in cue.items() if k in _names(DepthCue) and (k in ("mode", "color") or k in used)}
    if cue is not None:
        doc["depth_cue"] = cue
    if "render" in data:
        doc["render"] = _pick(data["render"], _names(RenderSettings))
    if "raster" in data:
        doc["raster"] = data["raster"]
    return doc


def read_export(arg: str | Path, depth_cue_fields: dict[str, set[str]]) -> ExportDocument:
    """Read the export ``arg`` names (see :func:`export_file`); bad input is one :class:`SceneError` line."""
    path = export_file(arg)
    if path is None:
        raise SceneError(str(arg), "", f"expected an export folder (with {SCENE_FILE}) or a .json file")
    source = str(path)
    if not path.is_file():
        raise SceneError(source, "", "no such file (an export folder written by shadecheck export holds "
                                     "scene.json, meshes/ and scene.glb)")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SceneError(source, "", f"cannot read file: {exc.strerror}") from None
    try:
        data = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise SceneError(source, "", "expected a UTF-8 JSON file") from None
    except json.JSONDecodeError as exc:
        raise SceneError(source, "", f"invalid JSON: {exc}") from None
    except RecursionError:  # arrays or objects thousands deep: Python's stack, not a traceback of ours
        raise SceneError(source, "", "nested too deeply (arrays or objects thousands of levels deep; a scene "
                                     "needs a few)") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise SceneError(source, "format", f"expected {FORMAT!r} (a scene.json written by shadecheck export), "
                                           f"got {got!r}")
    try:
        doc = to_document(data, depth_cue_fields)
    except SceneError as exc:
        raise SceneError(source, exc.field, exc.message) from None
    return ExportDocument(doc, raw, path, path.parent)


def json_field(field: str) -> str:
    """A loader field path as ``scene.json`` spells it (``camera.fov`` → ``camera.fov_y``,
    ``objects[0].path`` → ``objects[0].mesh``, ``ambient.intensity`` → ``ambient``)."""
    for loader_name, json_name in ((v, k) for k, v in _CAMERA.items()):
        if field == f"camera.{loader_name}":
            return f"camera.{json_name}"
    for json_name, loader_name in _TOP.items():
        if field == loader_name:
            return json_name
    return re.sub(r"^(objects\[\d+\])\.path$", r"\1.mesh", field)
