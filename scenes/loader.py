"""The TOML scene loader: validates a scene file once and builds the frozen scene model.

Every problem becomes a :class:`scenes.errors.SceneError` naming the file and the field path
(``lights[1].intensity``) with what was expected, so the CLI can print one line and exit 2.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any

from shadecheck.scenes.conventions import (AREA_ESTIMATORS, CONVENTIONS, DEFAULT_PROFILE, PROFILES, SPECULAR_MODELS,
                                           unknown_profile)
from shadecheck.scenes.checks import MAX_SAMPLES, MAX_SUBDIVISIONS, _fmt, _Reader, check_resolution
from shadecheck.scenes.errors import SceneError
from shadecheck.scenes.model import (
    ATTENUATION_DISTANCES,
    DEPTH_CUE_MODES,
    AreaLight,
    Camera,
    DepthCue,
    DirectionalLight,
    Material,
    PointLight,
    RasterConventions,
    RenderSettings,
    Scene,
    SceneObject,
    falloff_problem,
)

LIBRARY = Path(__file__).parent / "library"

def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _norm(a) -> float:
    return math.hypot(*a)  # no underflow to 0 for tiny components such as 1e-300


def _camera(r: _Reader, doc: Any) -> Camera:
    t = r.table(doc, "camera", {"position", "look_at", "up", "fov", "width", "height"})
    for key in ("position", "look_at"):
        if key not in t:
            raise r.fail(f"camera.{key}", "missing (expected 3 numbers)")
    position = r.vector(t["position"], "camera.position", 3)
    look_at = r.vector(t["look_at"], "camera.look_at", 3)
    up = r.vector(t.get("up", [0.0, 1.0, 0.0]), "camera.up", 3, nonzero=True)
    forward = tuple(a - b for a, b in zip(look_at, position))
    if _norm(forward) == 0:
        raise r.fail("camera.look_at", "expected a point different from camera.position")
    if _norm(_cross(forward, up)) <= 1e-9 * _norm(forward) * _norm(up):
        raise r.fail("camera.up", f"expected a vector not parallel to the view direction, got {_fmt(list(up))}")
    fov = r.number(t.get("fov", 40.0), "camera.fov", positive=True, maximum=179.0)
    width = r.integer(t.get("width", 320), "camera.width", minimum=1)
    height = r.integer(t.get("height", 240), "camera.height", minimum=1)
    check_resolution(r.source, "camera", width, height)
    return Camera(position, look_at, up, fov, width, height)



def _materials(r: _Reader, doc: Any) -> dict[str, Material]:
    t = r.table(doc, "materials", set(doc) if isinstance(doc, dict) else set())
    out = {}
    for name, body in t.items():
        f = f"materials.{name}"
        m = r.table(body, f, {"ka", "kd", "ks", "n", "specular_model"})
        out[name] = Material(
            name=name,
            ka=r.vector(m.get("ka", 0.0), f"{f}.ka", 3, minimum=0.0, scalar_ok=True),
            kd=r.vector(m.get("kd", 0.0), f"{f}.kd", 3, minimum=0.0, scalar_ok=True),
            ks=r.vector(m.get("ks", 0.0), f"{f}.ks", 3, minimum=0.0, scalar_ok=True),
            n=r.number(m.get("n", 1.0), f"{f}.n", minimum=0.0),
            specular_model=r.choice(m.get("specular_model", "phong"), f"{f}.specular_model", SPECULAR_MODELS),
        )
    return out


_SHAPE_FIELDS = {
    "plane": {"size"},
    "box": {"extents"},
    "sphere": {"radius", "subdivisions"},
    "mesh": {"path"},
}
_COMMON_OBJECT_FIELDS = {"shape", "material", "normals", "scale", "rotate", "translate"}


def _object(r: _Reader, doc: Any, f: str, materials: dict, base: Path | None) -> SceneObject:
    if not isinstance(doc, dict):
        raise r.fail(f, f"expected a table, got {_fmt(doc)}")
    if "shape" not in doc:
        raise r.fail(f"{f}.shape", "missing (expected 'plane', 'box', 'sphere' or 'mesh')")
    shape = r.choice(doc["shape"], f"{f}.shape", tuple(_SHAPE_FIELDS))
    t = r.table(doc, f, _COMMON_OBJECT_FIELDS | _SHAPE_FIELDS[shape])
    if "material" not in t:
        raise r.fail(f"{f}.material", "missing (expected the name of a [materials] table)")
    material = r.string(t["material"], f"{f}.material")
    if material not in materials:
        known = ", ".join(sorted(materials)) or "none defined"
        raise r.fail(f"{f}.material", f"unknown material {material!r} (known: {known})")
    default_normals = "smooth" if shape in ("sphere", "mesh") else "flat"
    normals = r.choice(t.get("normals", default_normals), f"{f}.normals", ("smooth", "flat"))
    scale = r.vector(t.get("scale", 1.0), f"{f}.scale", 3, scalar_ok=True)
    if any(s == 0 for s in scale):
        raise r.fail(f"{f}.scale", f"expected non-zero scale factors, got {_fmt(t.get('scale'))}")
    kwargs: dict[str, Any] = dict(
        shape=shape, material=material, normals=normals, scale=scale,
        rotate=r.vector(t.get("rotate", [0.0, 0.0, 0.0]), f"{f}.rotate", 3),
        translate=r.vector(t.get("translate", [0.0, 0.0, 0.0]), f"{f}.translate", 3),
    )
    if shape == "plane":
        kwargs["size"] = r.vector(t.get("size", [1.0, 1.0]), f"{f}.size", 2, positive=True)
    elif shape == "box":
        kwargs["extents"] = r.vector(t.get("extents", [1.0, 1.0, 1.0]), f"{f}.extents", 3, positive=True)
    elif shape == "sphere":
        kwargs["radius"] = r.number(t.get("radius", 1.0), f"{f}.radius", positive=True)
        kwargs["subdivisions"] = r.integer(t.get("subdivisions", 3), f"{f}.subdivisions",
                                           minimum=0, maximum=MAX_SUBDIVISIONS)
    else:
        if "path" not in t:
            raise r.fail(f"{f}.path", "missing (expected a mesh file path relative to the scene file)")
        rel = r.string(t["path"], f"{f}.path")
        path = (base / rel) if base is not None else Path(rel)
        if not path.is_file():
            raise r.fail(f"{f}.path", f"mesh file not found: {path}")
        if not os.access(path, os.R_OK):
            raise r.fail(f"{f}.path", f"mesh file not readable: {path}")
        kwargs["path"] = path.resolve()
    return SceneObject(**kwargs)


def _light(r: _Reader, doc: Any, f: str):
    if not isinstance(doc, dict):
        raise r.fail(f, f"expected a table, got {_fmt(doc)}")
    if "type" not in doc:
        raise r.fail(f"{f}.type", "missing (expected 'point', 'directional' or 'area')")
    kind = r.choice(doc["type"], f"{f}.type", ("point", "directional", "area"))

    def need(t, key, what):
        if key not in t:
            raise r.fail(f"{f}.{key}", f"missing (expected {what})")
        return t[key]

    def distance(t) -> str:
        return r.choice(t.get("attenuation_distance", "light"), f"{f}.attenuation_distance", ATTENUATION_DISTANCES)

    if kind == "point":
        t = r.table(doc, f, {"type", "position", "intensity", "attenuation", "shadows", "attenuation_distance",
                             "range"})
        return PointLight(
            position=r.vector(need(t, "position", "3 numbers"), f"{f}.position", 3),
            intensity=r.vector(t.get("intensity", 1.0), f"{f}.intensity", 3, minimum=0.0, scalar_ok=True),
            attenuation=r.attenuation(t.get("attenuation", "none"), f"{f}.attenuation"),
            shadows=r.boolean(t.get("shadows", True), f"{f}.shadows"),
            attenuation_distance=distance(t),
            range=r.number(t["range"], f"{f}.range", positive=True) if "range" in t else None,
        )
    if kind == "directional":
        t = r.table(doc, f, {"type", "direction", "intensity", "shadows", "attenuation", "attenuation_distance"})
        d = r.vector(need(t, "direction", "3 numbers"), f"{f}.direction", 3, nonzero=True)
        n = _norm(d)
        att_distance = distance(t)
        attenuation = r.attenuation(t.get("attenuation", "none"), f"{f}.attenuation")
        if att_distance == "light" and attenuation != (1.0, 0.0, 0.0):
            # The light is infinitely far away: an attenuation of its distance would be 0 or 1/c0.
            raise r.fail(f"{f}.attenuation", "expected 'none' for a directional light (its distance is infinite) "
                                            "unless attenuation_distance = 'viewer', "
                                            f"got {_fmt(t.get('attenuation'))}")
        return DirectionalLight(
            direction=tuple(x / n for x in d),
            intensity=r.vector(t.get("intensity", 1.0), f"{f}.intensity", 3, minimum=0.0, scalar_ok=True),
            shadows=r.boolean(t.get("shadows", True), f"{f}.shadows"),
            attenuation=attenuation,
            attenuation_distance=att_distance,
        )
    t = r.table(doc, f, {"type", "corner", "edge1", "edge2", "radiance", "samples", "attenuation", "shadows",
                         "attenuation_distance"})
    e1 = r.vector(need(t, "edge1", "3 numbers"), f"{f}.edge1", 3, nonzero=True)
    e2 = r.vector(need(t, "edge2", "3 numbers"), f"{f}.edge2", 3, nonzero=True)
    if _norm(_cross(e1, e2)) <= 1e-12 * _norm(e1) * _norm(e2):
        raise r.fail(f"{f}.edge2", f"expected an edge not parallel to edge1, got {_fmt(list(e2))}")
    return AreaLight(
        corner=r.vector(need(t, "corner", "3 numbers"), f"{f}.corner", 3),
        edge1=e1,
        edge2=e2,
        radiance=r.vector(t.get("radiance", 1.0), f"{f}.radiance", 3, minimum=0.0, scalar_ok=True),
        samples=r.integer(t.get("samples", 16), f"{f}.samples", minimum=1, maximum=MAX_SAMPLES),
        attenuation=r.attenuation(t.get("attenuation", "quadratic"), f"{f}.attenuation"),
        shadows=r.boolean(t.get("shadows", True), f"{f}.shadows"),
        attenuation_distance=distance(t),
    )


_DEPTH_CUE_FIELDS = {"linear": {"near", "far"}, "exponential": {"density"}, "exponential2": {"density"}}


def _depth_cue(r: _Reader, doc: Any) -> DepthCue | None:
    if doc is None:
        return None
    t = r.table(doc, "depth_cue", {"mode", "color", "near", "far", "density"})
    mode = r.choice(t.get("mode", "linear"), "depth_cue.mode", DEPTH_CUE_MODES)
    for key in ("near", "far", "density"):
        if key in t and key not in _DEPTH_CUE_FIELDS[mode]:
            raise r.fail(f"depth_cue.{key}", f"not used by mode {mode!r} (expected "
                                             f"{' and '.join(sorted(_DEPTH_CUE_FIELDS[mode]))})")
    color = r.vector(t.get("color", 0.0), "depth_cue.color", 3, minimum=0.0, scalar_ok=True)
    if mode == "linear":
        for key in ("near", "far"):
            if key not in t:
                raise r.fail(f"depth_cue.{key}", "missing (expected a distance from the eye ≥ 0)")
        near = r.number(t["near"], "depth_cue.near", minimum=0.0)
        far = r.number(t["far"], "depth_cue.far", minimum=0.0)
        if far <= near:
            raise r.fail("depth_cue.far", f"expected a number > depth_cue.near ({near:g}), got {_fmt(t['far'])}")
        return DepthCue(mode, color, near=near, far=far)
    if "density" not in t:
        raise r.fail("depth_cue.density", "missing (expected a number ≥ 0, per unit of distance)")
    return DepthCue(mode, color, density=r.number(t["density"], "depth_cue.density", minimum=0.0))


def _raster(r: _Reader, doc: Any) -> RasterConventions:
    # ``profile`` first gives every value; each convention the table names overrides its profile's.
    t = r.table(doc, "raster", set(CONVENTIONS) | {"profile"})
    profile = t.get("profile", DEFAULT_PROFILE)
    if not isinstance(profile, str) or profile not in PROFILES:
        raise r.fail("raster.profile", unknown_profile(profile))
    return RasterConventions.from_profile(profile, {name: r.convention(t[name], f"raster.{name}", c)
                                                    for name, c in CONVENTIONS.items() if name in t})


def _render(r: _Reader, doc: Any) -> RenderSettings:
    t = r.table(doc, "render", {"spp", "seed", "area_estimator"})
    return RenderSettings(
        spp=r.integer(t.get("spp", 1), "render.spp", minimum=1, maximum=4096),
        seed=r.integer(t.get("seed", 0), "render.seed", minimum=0, maximum=2**32 - 1),
        area_estimator=r.choice(t.get("area_estimator", "sampled"), "render.area_estimator",
                                AREA_ESTIMATORS),
    )


def _list(r: _Reader, doc: Any, field: str) -> list:
    if not isinstance(doc, list):
        raise r.fail(field, f"expected an array of tables ([[{field}]]), got {_fmt(doc)}")
    return doc


def parse_scene(doc: dict, source: str, base: Path | None = None, name: str | None = None,
                source_hash: str = "") -> Scene:
    """Build a :class:`Scene` from an already parsed TOML document.

    Parameters
    ----------
    doc : dict
        The TOML document.
    source : str
        The file name used in error messages.
    base : Path, optional
        Directory that relative mesh paths are resolved against.
    name : str, optional
        Scene name used when the document has none (the file stem).
    """
    r = _Reader(source)
    top = r.table(doc, "", {"name", "description", "camera", "ambient", "materials", "objects",
                            "lights", "render", "depth_cue", "raster", "validation", "approximation_budget"})
    if "camera" not in top:
        raise r.fail("camera", "missing (expected a [camera] table)")
    camera = _camera(r, top["camera"])
    ambient_table = r.table(top.get("ambient", {}), "ambient", {"intensity"})
    ambient = r.vector(ambient_table.get("intensity", 0.0), "ambient.intensity", 3, minimum=0.0, scalar_ok=True)
    materials = _materials(r, top.get("materials", {}))
    objects = tuple(_object(r, o, f"objects[{i}]", materials, base)
                    for i, o in enumerate(_list(r, top.get("objects", []), "objects")))
    lights = tuple(_light(r, l, f"lights[{i}]") for i, l in enumerate(_list(r, top.get("lights", []), "lights")))
    validation = top.get("validation", {})
    if not isinstance(validation, dict):
        raise r.fail("validation", f"expected a table, got {_fmt(validation)}")
    budget = top.get("approximation_budget", {})
    if not isinstance(budget, dict):
        raise r.fail("approximation_budget", f"expected a table, got {_fmt(budget)}")
    scene_name = top.get("name", name or Path(source).stem)
    r.string(scene_name, "name")
    description = top.get("description", "")
    if not isinstance(description, str):
        raise r.fail("description", f"expected a string, got {_fmt(description)}")
    render, depth_cue = _render(r, top.get("render", {})), _depth_cue(r, top.get("depth_cue"))
    raster = _raster(r, top.get("raster", {}))
    problem = falloff_problem(lights, raster.falloff)
    if problem is not None:
        raise r.fail(*problem)
    return Scene(
        name=scene_name, camera=camera, ambient=ambient, materials=materials, objects=objects,
        lights=lights, render=render, depth_cue=depth_cue,
        raster=raster, validation=validation, approximation_budget=budget,
        path=None, source_hash=source_hash, description=description,
    )


def scene_hash(scene_bytes: bytes, objects: tuple[SceneObject, ...]) -> str:
    """SHA-256 over the scene file and every mesh file it uses, in object order."""
    h = hashlib.sha256(scene_bytes)
    for obj in objects:
        if obj.path is not None:
            h.update(obj.path.read_bytes())
    return h.hexdigest()


@contextlib.contextmanager
def nesting_bounded(source: str):
    """Turn a ``RecursionError`` while reading ``source`` into its one line: arrays or tables nested thousands
    deep exhaust the parsers' (and the checks') recursion, which is Python's stack, not this file's fault."""
    try:
        yield
    except RecursionError:
        raise SceneError(source, "", "nested too deeply (arrays or tables thousands of levels deep; a scene "
                                     "needs a few)") from None


def resolve_scene_path(arg: str | Path) -> Path:
    """A scene argument is a file path or the name of a built-in scene (``spheres``, ``hard/grazing``)."""
    p = Path(arg)
    if p.is_file():
        return p
    candidate = LIBRARY / f"{arg}.toml"
    if not p.suffix and candidate.is_file():
        return candidate
    known = ", ".join(builtin_names())
    raise SceneError(str(arg), "", f"no such scene file or built-in scene (built-in: {known})")


def load_scene(arg: str | Path) -> Scene:
    """Load a scene file (or built-in scene name, or an export folder or its ``scene.json``), raising
    :class:`SceneError` on bad input."""
    from shadecheck.scenes.export_scene import export_file

    if export_file(arg) is not None:
        return load_export(arg)
    path = resolve_scene_path(arg)
    source = str(arg) if not Path(arg).is_file() else str(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SceneError(source, "", f"cannot read file: {exc.strerror}") from None
    with nesting_bounded(source):
        try:
            doc = tomllib.loads(raw.decode("utf-8"))
        except UnicodeDecodeError:
            raise SceneError(source, "", "expected a UTF-8 TOML file") from None
        except tomllib.TOMLDecodeError as exc:
            raise SceneError(source, "", f"invalid TOML: {exc}") from None
        scene = parse_scene(doc, source, base=path.parent, name=path.stem)
    return replace(scene, path=path.resolve(), source_hash=scene_hash(raw, scene.objects))


def loads_scene(text: str, source: str = "<string>", base: Path | None = None) -> Scene:
    """Load a scene from TOML text (tests and generated scenes); mesh paths resolve against ``base``."""
    with nesting_bounded(source):
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SceneError(source, "", f"invalid TOML: {exc}") from None
        scene = parse_scene(doc, source, base=base, name=Path(source).stem)
    return replace(scene, source_hash=scene_hash(text.encode(), scene.objects))


def builtin_names(include_hard: bool = False) -> list[str]:
    """Names of the built-in scenes (``library/*.toml``; with ``include_hard`` also ``hard/*``)."""
    names = sorted(p.stem for p in LIBRARY.glob("*.toml"))
    if include_hard:
        names += sorted(f"hard/{p.stem}" for p in (LIBRARY / "hard").glob("*.toml"))
    return names


def load_export(arg: str | Path) -> Scene:
    """A folder written by ``shadecheck export`` (or its ``scene.json``) as a scene (:mod:`.export_scene`):
    its size, conventions and settings as exported, its meshes from the folder; bad input is one line
    naming ``scene.json`` and the field as that file spells it."""
    from shadecheck.scenes.export_scene import NAME_SUFFIX, json_field, read_export

    export = read_export(arg, _DEPTH_CUE_FIELDS)
    source = str(export.path)
    try:
        with nesting_bounded(source):
            scene = parse_scene(export.doc, source, base=export.base, name=export.path.parent.name)
    except SceneError as exc:
        raise SceneError(source, json_field(exc.field), exc.message) from None
    return replace(scene, name=scene.name + NAME_SUFFIX, path=export.path.resolve(),
                   source_hash=scene_hash(export.raw, scene.objects))
