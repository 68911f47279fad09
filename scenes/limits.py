"""What a scene may cost, checked before the cost is paid: file sizes, triangles, samples per pixel.

Each check refuses up front with one :class:`SceneError` line that names the figure (the size, the
triangles and the memory they need, the product of the options) and the cap, as
:func:`scenes.checks.check_resolution` does for a resolution:

* a scene file (TOML or ``scene.json``) is read only up to :data:`MAX_SCENE_FILE_BYTES`
  (:func:`read_capped`);
* the triangles a scene will have are estimated from its description — spheres' subdivisions, boxes,
  planes, and each mesh's file (a PLY's header, else its size), once per use, so a mesh named 20,000 times
  counts 20,000 times — and refused where they would not fit in half this machine's memory
  (:func:`check_triangles`);
* a pixel's primary rays × light samples are traced in one chunk (the renderer's chunks hold whole
  pixels), so their product is capped at :data:`MAX_PIXEL_SAMPLE_ELEMENTS` — the renderer's chunk cap —
  which makes the chunking bound spp × samples × pixels for every accepted scene
  (:func:`check_samples_per_pixel`).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from shadecheck.scenes import checks
from shadecheck.scenes.errors import SceneError

MAX_SCENE_FILE_BYTES = 32 << 20  # a scene.json of 20,000 objects is 1.5 MB; a hand-written TOML far less
MAX_PLY_HEADER_BYTES = 1 << 16
# Peak bytes per triangle from loading to tracing (float64 build arrays, the float32 soup, the face table,
# Embree's BVH): 300 measured for smooth spheres at 1.6 M triangles, flat objects have 3 vertices each.
BYTES_PER_TRIANGLE = 400
# Light-sample elements (primary rays × light samples) one chunk may hold; also the renderer's cap
# (raytrace.renderer.MAX_CHUNK_SAMPLE_ELEMENTS), so that a pixel always fits in one chunk.
MAX_PIXEL_SAMPLE_ELEMENTS = 1 << 23
BYTES_PER_SAMPLE_ELEMENT = 160  # measured: ~150 B per (ray, sample) in a chunk of cornell's area light
ASCII_PLY_FACE_BYTES = 8  # "3 0 1 2\n": the shortest face line, for a header that claims more than fits
BINARY_PLY_FACE_BYTES = 13  # a uchar count and three int32 indices
OTHER_MESH_BYTES_PER_TRIANGLE = 32  # OBJ, STL, glTF …: a generous estimate from the file's size


def read_capped(path: Path, source: str, cap: int = MAX_SCENE_FILE_BYTES) -> bytes:
    """The bytes of a scene file, refused before reading when larger than ``cap`` (and never more than
    ``cap`` + 1 bytes read, should the file grow meanwhile).

    Raises
    ------
    SceneError
        Too large, or unreadable (``cannot read file: …``).
    """
    too_big = f"expected a scene file of at most {cap >> 20} MiB"
    try:
        size = os.stat(path).st_size
        if size > cap:
            raise SceneError(source, "", f"{too_big}, got {size / 2**20:.1f} MiB (it is not read)")
        with open(path, "rb") as f:
            data = f.read(cap + 1)
    except OSError as exc:
        raise SceneError(source, "", f"cannot read file: {exc.strerror or exc}") from None
    if len(data) > cap:
        raise SceneError(source, "", f"{too_big}, got more (it grew while it was read)")
    return data


def ply_header(path: Path) -> dict | None:
    """A PLY file's ``format`` and element counts (``{"format": "ascii", "vertex": 162, "face": 320}``), from
    its header alone; None where the file has no readable PLY header (the mesh loader then says why)."""
    try:
        with open(path, "rb") as f:
            head = f.read(MAX_PLY_HEADER_BYTES)
    except OSError:
        return None
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return None
    out: dict = {}
    for line in head[:end].decode("ascii", "replace").splitlines():
        words = line.split()
        if len(words) >= 2 and words[0] == "format":
            out["format"] = words[1]
        elif len(words) == 3 and words[0] == "element" and re.fullmatch(r"\d{1,30}", words[2]):
            out[words[1]] = out.get(words[1], 0) + int(words[2])
    return out


def mesh_triangles(path: Path) -> int:
    """Triangles a mesh file will give, estimated without loading it: a PLY's face count (no more than its
    size can hold), else its size over :data:`OTHER_MESH_BYTES_PER_TRIANGLE`."""
    try:
        size = os.stat(path).st_size
    except OSError:
        return 0  # the loader names the file it cannot read
    header = ply_header(path) if path.suffix.lower() == ".ply" else None
    if header is None:
        return size // OTHER_MESH_BYTES_PER_TRIANGLE + 1
    per_face = ASCII_PLY_FACE_BYTES if header.get("format") == "ascii" else BINARY_PLY_FACE_BYTES
    return min(header.get("face", 0), size // per_face + 1)


def object_triangles(obj, meshes: dict) -> int:
    """Triangles of one scene object (``meshes`` caches a mesh file's count by path)."""
    if obj.shape == "sphere":
        return 20 * 4 ** obj.subdivisions
    if obj.shape == "plane":
        return 2
    if obj.shape == "box":
        return 12
    if obj.path not in meshes:
        meshes[obj.path] = mesh_triangles(obj.path)
    return meshes[obj.path]


def check_triangles(source: str, objects) -> int:
    """Refuse a scene whose estimated triangles (:func:`object_triangles`) would not fit in half this
    machine's memory; returns the estimate."""
    meshes: dict = {}
    triangles = sum(object_triangles(o, meshes) for o in objects)
    have = checks.memory_bytes()  # looked up here: a test can give the machine less
    cap = have // 2 // BYTES_PER_TRIANGLE
    if triangles > cap:
        raise SceneError(source, "objects",
                         f"expected a scene whose geometry fits in memory: it needs ~{triangles:,} triangles "
                         f"(~{checks.gib(triangles * BYTES_PER_TRIANGLE)}); the cap is {cap:,} triangles (half of this "
                         f"machine's {checks.gib(have)}) — fewer objects, lower sphere subdivisions or a smaller mesh")
    return triangles


def light_samples_per_point(lights) -> int:
    """Light samples per shaded point, all lights together (an area light's ``samples``, one for any other
    light): the renderer's ``samples_per_point`` or more."""
    return sum(getattr(light, "samples", 1) for light in lights)


def check_samples_per_pixel(source: str, field: str, spp: int, lights) -> None:
    """Refuse ``spp`` × the lights' samples above :data:`MAX_PIXEL_SAMPLE_ELEMENTS` (one pixel's rays and
    their light samples are one chunk's arrays); ``field`` names what set them."""
    samples = light_samples_per_point(lights)
    product = spp * samples
    if product > MAX_PIXEL_SAMPLE_ELEMENTS:
        raise SceneError(source, field,
                         f"expected spp × light samples per point ≤ {MAX_PIXEL_SAMPLE_ELEMENTS:,} (one pixel's rays "
                         f"and light samples are traced together), got {spp} × {samples} = {product:,}, "
                         f"which needs ~{checks.gib(product * BYTES_PER_SAMPLE_ELEMENT)} per pixel — "
                         "lower the spp or the area lights' samples")
