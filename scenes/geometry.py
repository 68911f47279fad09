"""Triangle geometry of a scene: one world-space triangle soup that every renderer shares.

Objects are tessellated (icosphere, plane, box) or loaded (trimesh), transformed to world
space, cleaned (degenerate triangles dropped, broken vertex normals repaired) and
concatenated. Flat-shaded objects get unshared vertices whose normals equal the face
normal, so Gouraud and Phong interpolation of them is exactly flat.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from shadecheck.scenes.errors import SceneError
from shadecheck.scenes.limits import ply_header
from shadecheck.scenes.model import Scene, SceneObject

if TYPE_CHECKING:  # trimesh takes 0.4 s to import: only scenes with meshes, spheres or boxes pay it
    import trimesh

FLOAT32_MAX = float(np.finfo(np.float32).max)


@dataclass(frozen=True)
class MaterialTable:
    """Phong coefficients of every material, indexed by ``TriangleGeometry.face_material``.

    Attributes
    ----------
    names : tuple of str
    ka, kd, ks : (Mt, 3) float32
    n : (Mt,) float32
    blinn : (Mt,) bool, True where the highlight is Blinn-Phong's (``specular_model``)
    """

    names: tuple[str, ...]
    ka: np.ndarray
    kd: np.ndarray
    ks: np.ndarray
    n: np.ndarray
    blinn: np.ndarray


@dataclass(frozen=True)
class TriangleGeometry:
    """The whole scene as triangles in world space.

    Attributes
    ----------
    vertices : (V, 3) float32
    faces : (F, 3) int32
    vertex_normals : (V, 3) float32, unit length
    face_normals : (F, 3) float32, unit length, agreeing in orientation with the vertex normals
    face_material : (F,) int32, index into ``materials``
    face_smooth : (F,) bool, False where the object has ``normals = "flat"``
    face_object : (F,) int32, index of the scene object each face came from
    materials : MaterialTable
    extent : float, the diagonal of the bounding box (1 for an empty scene)
    notes : tuple of str, repairs made while building (dropped triangles, fixed normals)
    """

    vertices: np.ndarray
    faces: np.ndarray
    vertex_normals: np.ndarray
    face_normals: np.ndarray
    face_material: np.ndarray
    face_smooth: np.ndarray
    face_object: np.ndarray
    materials: MaterialTable
    extent: float
    notes: tuple[str, ...] = ()

    @property
    def triangle_count(self) -> int:
        return int(self.faces.shape[0])


def object_transform(obj: SceneObject) -> np.ndarray:
    """The 4×4 float64 matrix ``T · Rz · Ry · Rx · S`` of an object."""
    ax, ay, az = (math.radians(a) for a in obj.rotate)
    cx, sx, cy, sy, cz, sz = math.cos(ax), math.sin(ax), math.cos(ay), math.sin(ay), math.cos(az), math.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = rz @ ry @ rx @ np.diag(obj.scale)
    m[:3, 3] = obj.translate
    return m


def _normalize(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = v / length
    return unit, length[..., 0]


@functools.lru_cache(maxsize=16)
def _unit_icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere vertices (V, 3) float64 — also its exact normals — and faces (F, 3).

    Cached read-only: tessellation is most of a scene's set-up time, and validate builds
    the same scene's geometry for every engine and reference.
    """
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    v = np.asarray(m.vertices, dtype=np.float64)
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    f = np.asarray(m.faces, dtype=np.int64)
    v.flags.writeable = False
    f.flags.writeable = False
    return v, f


def _load_mesh_file(path, **kwargs):
    """``trimesh.load`` of ``path``; a text OBJ that is not UTF-8 (one Latin-1 byte in a comment) is read
    as Latin-1 here, where trimesh would need the optional ``charset_normalizer`` to guess."""
    import io

    import trimesh

    if path.suffix.lower() == ".obj":
        data = path.read_bytes()
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:
            text = data.decode("latin-1").encode("utf-8")
            return trimesh.load(io.BytesIO(text), file_type="obj", process=False,
                                resolver=trimesh.resolvers.FilePathResolver(str(path)), **kwargs)
    return trimesh.load(path, process=False, **kwargs)


def _local_mesh(obj: SceneObject, field: str, source: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Vertices (V,3), faces (F,3) and optional vertex normals of an object in its own space."""
    if obj.shape == "sphere":
        unit, faces = _unit_icosphere(obj.subdivisions)
        return unit * obj.radius, faces, unit
    if obj.shape == "plane":
        w, d = obj.size[0] / 2, obj.size[1] / 2
        v = np.array([[-w, 0, -d], [-w, 0, d], [w, 0, d], [w, 0, -d]], dtype=np.float64)
        return v, np.array([[0, 1, 2], [0, 2, 3]]), np.tile([0.0, 1.0, 0.0], (4, 1))
    import trimesh

    if obj.shape == "box":
        m = trimesh.creation.box(extents=obj.extents)
        return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64), None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = _load_mesh_file(obj.path)
            if not isinstance(m, trimesh.Trimesh):  # a scene of several parts (OBJ groups, glTF): merge them
                # (only then: force="mesh" copies and re-hashes a plain mesh, 3× the cost of reading it)
                m = _load_mesh_file(obj.path, force="mesh")
    except OSError as exc:
        raise SceneError(source, f"{field}.path", f"cannot read mesh {obj.path}: {exc.strerror or exc}") from None
    except Exception as exc:  # trimesh raises many types for unreadable files, in its parsers' words
        kind = obj.path.suffix.lstrip(".").upper() or "mesh"
        detail = " ".join(f"{type(exc).__name__}: {exc}".split())
        raise SceneError(source, f"{field}.path", f"cannot load mesh {obj.path}: not a valid {kind} file, "
                                                  f"truncated or malformed ({detail})") from None
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise SceneError(source, f"{field}.path", f"expected a triangle mesh in {obj.path}, found no triangles")
    _check_ply_counts(obj.path, len(m.vertices), len(m.faces), f"{field}.path", source)
    v = np.asarray(m.vertices, dtype=np.float64)
    f = np.asarray(m.faces, dtype=np.int64)
    if not np.isfinite(v).all():
        bad = int((~np.isfinite(v).all(axis=1)).sum())
        raise SceneError(source, f"{field}.path", f"expected finite vertex positions, {bad} vertices are NaN or inf in {obj.path}")
    if f.min() < 0 or f.max() >= len(v):
        raise SceneError(source, f"{field}.path", f"face indices out of range in {obj.path}")
    normals = _file_vertex_normals(m)
    if normals is not None and normals.shape != v.shape:
        normals = None
    return v, f, normals


def _check_ply_counts(path, vertices: int, triangles: int, field: str, source: str) -> None:
    """A PLY must hold what its header declares: trimesh reads a truncated ASCII file (cut inside the face
    list, or a header declaring more faces than present) as the triangles it found, silently."""
    header = ply_header(path) if path.suffix.lower() == ".ply" else None
    if header is None:
        return
    want_v, want_f = header.get("vertex", 0), header.get("face", 0)
    if vertices != want_v or triangles < want_f:  # a polygon gives one triangle or more, never none
        raise SceneError(source, field, f"cannot load mesh {path}: truncated or malformed PLY (its header declares "
                                        f"{want_v} vertices and {want_f} faces, the file holds {vertices} vertices "
                                        f"and {triangles} triangles)")


def _file_vertex_normals(m: trimesh.Trimesh) -> np.ndarray | None:
    """Vertex normals the mesh file itself provided (None when trimesh would compute them)."""
    if "vertex_normals" in m._cache:
        return np.asarray(m._cache["vertex_normals"], dtype=np.float64)
    raw = (m.metadata or {}).get("_ply_raw", {}).get("vertex", {}).get("data")
    names = raw.dtype.names if hasattr(raw, "dtype") else (tuple(raw) if isinstance(raw, dict) else ())
    if raw is not None and all(k in (names or ()) for k in ("nx", "ny", "nz")):
        return np.stack([np.asarray(raw[k], dtype=np.float64).reshape(-1) for k in ("nx", "ny", "nz")], axis=-1)
    return None


def _row_length(e: np.ndarray) -> np.ndarray:
    """Euclidean length of each column of a (3, N) array, summed x² + y² + z² left to right as
    np.linalg.norm does over a row of three."""
    return np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])


def _area_weighted_normals(v: np.ndarray, f: np.ndarray, face_cross: np.ndarray) -> np.ndarray:
    acc = np.zeros_like(v)
    for corner in range(3):  # three scatter-adds, not a loop over triangles
        np.add.at(acc, f[:, corner], face_cross)
    return _normalize(acc)[0]


def _object_triangles(obj: SceneObject, index: int, source: str, notes: list[str]):
    field = f"objects[{index}]"
    v, f, normals = _local_mesh(obj, field, source)
    m = object_transform(obj)
    lin = m[:3, :3]
    v = v @ lin.T + m[:3, 3]
    largest = float(np.abs(v).max()) if v.size else 0.0
    if not largest <= FLOAT32_MAX:  # the renderers work in float32: inf there would poison everything
        raise SceneError(source, field, f"expected vertex coordinates within float32 range (±{FLOAT32_MAX:.3g}) "
                                        f"after the object's transform, got {largest:.3g}")
    if normals is not None:
        # NaN or inf normals from a file are expected here (repaired below): no warning for them.
        with np.errstate(invalid="ignore", over="ignore"):
            normals = normals @ np.linalg.inv(lin)  # inverse transpose, applied to row vectors
    if np.linalg.det(lin) < 0:  # a mirroring transform flips the winding; undo that
        f = f[:, ::-1]

    # Degenerate triangles (zero area, repeated or collinear vertices) have no normal: drop them.
    # Component-major (3, F) rows, so every step below runs over contiguous memory; the arithmetic
    # per element is np.cross's and np.linalg.norm's ((x² + y²) + z², left to right), bit for bit.
    rows = np.ascontiguousarray(v.astype(np.float32).astype(np.float64).T)  # (3, V)
    p0, p1, p2 = (np.take(rows, f[:, k], axis=1) for k in range(3))
    e01, e02, e12 = p1 - p0, p2 - p0, p2 - p1
    cross_rows = np.stack([e01[1] * e02[2] - e01[2] * e02[1],
                           e01[2] * e02[0] - e01[0] * e02[2],
                           e01[0] * e02[1] - e01[1] * e02[0]])
    area2 = _row_length(cross_rows)
    longest = np.maximum(np.maximum(_row_length(e02), _row_length(e01)), _row_length(e12))
    keep = area2 > 1e-10 * longest**2  # a triangle thinner than 1e-10 of its longest edge is a line
    if not keep.all():
        notes.append(f"{field}: dropped {int((~keep).sum())} degenerate triangles")
        f, cross_rows, area2 = f[keep], cross_rows[:, keep], area2[keep]
    if len(f) == 0:
        raise SceneError(source, field, "expected at least one triangle with non-zero area")
    cross = np.ascontiguousarray(cross_rows.T)  # (F, 3)
    face_rows = cross_rows / area2  # (3, F) unit face normals

    if obj.normals == "flat":
        face_n = np.ascontiguousarray(face_rows.T)
        v = v[f].reshape(-1, 3)
        vn = np.repeat(face_n, 3, axis=0)
        f = np.arange(len(v)).reshape(-1, 3)
        return v, f, vn, face_n

    if normals is None:
        vn = _area_weighted_normals(v, f, cross)
    else:
        vn, length = _normalize(normals)
        broken = ~np.isfinite(length) | (length < 1e-12)
        if broken.any():
            notes.append(f"{field}: repaired {int(broken.sum())} zero-length or NaN vertex normals from face normals")
            vn[broken] = _area_weighted_normals(v, f, cross)[broken]
    # Vertices no face uses may still have no normal; give them any unit vector.
    bad = ~np.isfinite(vn).all(axis=1)
    vn[bad] = (0.0, 0.0, 1.0)
    # Orient each face normal with its vertex normals, so that two-sided flipping keeps them together.
    normal_rows = np.ascontiguousarray(vn.T)  # (3, V)
    summed = sum(np.take(normal_rows, f[:, k], axis=1) for k in range(3))  # (3, F)
    agree = face_rows[0] * summed[0] + face_rows[1] * summed[1] + face_rows[2] * summed[2] >= 0
    face_n = np.ascontiguousarray(np.where(agree, face_rows, -face_rows).T)
    return v, f, vn, face_n


def axis_rotation(axis, degrees: float) -> np.ndarray:
    """The 3×3 float64 rotation by ``degrees`` about the unit vector along ``axis`` (Rodrigues)."""
    k = np.asarray(axis, np.float64)
    k = k / np.linalg.norm(k)
    a = math.radians(degrees)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(a) * cross + (1 - math.cos(a)) * (cross @ cross)


def _turned(part, degrees: float, up) -> tuple:
    """One object's triangles turned by ``degrees`` about the vertical through its bounding-box centre."""
    v, f, vn, fn = part
    rot = axis_rotation(up, degrees)
    centre = (v.min(axis=0) + v.max(axis=0)) / 2
    return (v - centre) @ rot.T + centre, f, vn @ rot.T, fn @ rot.T


def build_geometry(scene: Scene) -> TriangleGeometry:
    """Tessellate, transform and concatenate every object of ``scene``.

    With ``scene.turntable`` set, every object is then turned by that many degrees about the
    vertical (the camera's up) through its own centre: the frames of ``validate --turntable``.

    Raises
    ------
    SceneError
        For a mesh that cannot be loaded or has no usable triangles.
    """
    source = str(scene.path) if scene.path else scene.name
    names = tuple(sorted(scene.materials))
    mat_index = {name: i for i, name in enumerate(names)}
    notes: list[str] = []
    try:
        parts = [_object_triangles(obj, i, source, notes) for i, obj in enumerate(scene.objects)]
    except SceneError as exc:  # an export's mesh: the field as its scene.json spells it (objects[0].mesh)
        from shadecheck.scenes.export_scene import SCENE_FILE, json_field

        if scene.path is None or scene.path.name != SCENE_FILE:
            raise
        raise SceneError(exc.source, json_field(exc.field), exc.message) from None
    if scene.turntable:
        parts = [_turned(part, scene.turntable, scene.camera.up) for part in parts]
    verts, faces, vnorm, fnorm, fmat, fsmooth, fobj = [], [], [], [], [], [], []
    offset = 0
    for i, (obj, (v, f, vn, fn)) in enumerate(zip(scene.objects, parts)):
        verts.append(v)
        faces.append(f + offset)
        vnorm.append(vn)
        fnorm.append(fn)
        fmat.append(np.full(len(f), mat_index[obj.material], np.int32))
        fsmooth.append(np.full(len(f), obj.normals == "smooth"))
        fobj.append(np.full(len(f), i, np.int32))
        offset += len(v)
    if parts:
        vertices = np.concatenate(verts)
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        extent = float(np.linalg.norm(hi - lo)) or 1.0
    else:
        vertices = np.zeros((0, 3))
        extent = 1.0
    cat = (lambda xs, shape, dt: np.concatenate(xs).astype(dt) if xs else np.zeros(shape, dt))
    mats = [scene.materials[n] for n in names]
    table = MaterialTable(
        names=names,
        ka=np.array([m.ka for m in mats], np.float32).reshape(-1, 3),
        kd=np.array([m.kd for m in mats], np.float32).reshape(-1, 3),
        ks=np.array([m.ks for m in mats], np.float32).reshape(-1, 3),
        n=np.array([m.n for m in mats], np.float32).reshape(-1),
        blinn=np.array([m.specular_model == "blinn-phong" for m in mats], bool).reshape(-1),
    )
    return TriangleGeometry(
        vertices=vertices.astype(np.float32),
        faces=cat(faces, (0, 3), np.int32),
        vertex_normals=cat(vnorm, (0, 3), np.float32),
        face_normals=cat(fnorm, (0, 3), np.float32),
        face_material=cat(fmat, (0,), np.int32),
        face_smooth=cat(fsmooth, (0,), bool),
        face_object=cat(fobj, (0,), np.int32),
        materials=table,
        extent=extent,
        notes=tuple(notes),
    )
