"""Faults and hostile input, round two (issue #28), sizes and headers: nothing unbounded, nothing trusted unchecked.

A truncated PLY is one line, not a partial mesh; a test image's own header (``settings.raster`` …) is checked
as a scene's ``[raster]`` table is; options whose product would exhaust memory, geometry that would not fit,
and scene files too large to read are refused up front with the figure. Each test here failed on the code
before the fix (the memory-bound ones were run there under a ``ulimit -v``, where they ended in a
MemoryError traceback).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.integration.test_faults import FAST, SCENE, cli, one_line, write_scene


def ply_scene(folder: Path, ply: str) -> Path:
    """A scene of one mesh, ``mesh.ply`` (ASCII, the text given), beside it."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "mesh.ply").write_text(ply)
    text = SCENE.format(name="ply", intensity=1.0).replace(
        'shape = "sphere"\nradius = 0.6\nsubdivisions = 1', 'shape = "mesh"\npath = "mesh.ply"')
    (folder / "scene.toml").write_text(text)
    return folder / "scene.toml"


def ascii_ply(faces_declared: int | None = None, cut_faces: int = 0) -> str:
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=2)
    text = trimesh.exchange.ply.export_ply(mesh, encoding="ascii").decode()
    if faces_declared is not None:
        text = text.replace(f"element face {len(mesh.faces)}", f"element face {faces_declared}")
    if cut_faces:
        text = "".join(text.splitlines(True)[:-cut_faces])
    return text


# --- 4. a truncated PLY is one line, never a partial mesh ----------------------------------------------

@pytest.mark.parametrize("ply", [ascii_ply(cut_faces=100), ascii_ply(cut_faces=100)[:-5], ascii_ply(faces_declared=100_000)],
                         ids=["cut-in-the-face-list", "cut-mid-line", "header-declares-more"])
def test_a_truncated_ascii_ply_is_one_line(tmp_path, capsys, ply):
    scene = ply_scene(tmp_path, ply)
    code, _, err = cli(capsys, "validate", scene, *FAST, "--no-report", "--store", tmp_path / "refs")
    assert code == 2 and one_line(err), err
    assert "objects[0].path: cannot load mesh" in err and "truncated or malformed PLY" in err
    assert "320 faces" in err or "100000 faces" in err


def test_a_whole_ascii_ply_still_loads(tmp_path, capsys):
    scene = ply_scene(tmp_path, ascii_ply())
    code, _, err = cli(capsys, "render", scene, "--engine", "raster", "-o", tmp_path / "x.exr")
    assert code == 0, err


# --- 5. a test image's header is checked as the [raster] table is ---------------------------------------

@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    from shadecheck.validation.cli.main import main

    folder = tmp_path_factory.mktemp("header")
    scene = write_scene(folder)
    assert main(["render", str(scene), "--engine", "raster", "--shading", "phong", "-o", str(folder / "t.exr")]) == 0
    return scene, folder / "t.exr"


@pytest.mark.parametrize("field, value, expected", [
    ("interpolation", "sideways", "settings.raster.interpolation: expected one of 'perspective', 'screen', got 'sideways'"),
    ("facing", "upward", "settings.raster.facing: expected one of"),
    ("clamp", ["vertex"], "settings.raster.clamp: expected one of 'none', 'vertex', 'fragment', got ['vertex']"),
    ("subpixel_bits", -1, "settings.raster.subpixel_bits: expected an integer from"),
    ("subpixel_bits", "8", "settings.raster.subpixel_bits: expected an integer from"),
    ("profile", "no-such-profile", "settings.raster.profile:"),
    (None, "not a table", "settings.raster: expected a table, got 'not a table'"),
    (None, {"interpolation": {"a": 1}}, "settings.raster.interpolation: expected one of"),
])
def test_a_test_images_header_is_checked(tmp_path, capsys, rendered, field, value, expected):
    from shadecheck.shading.image_io import read_exr, write_exr

    scene, good = rendered
    image, meta = read_exr(good)
    if field is None:
        meta["settings"]["raster"] = value
    else:
        meta["settings"]["raster"][field] = value
    bad = tmp_path / "bad.exr"
    write_exr(bad, image, meta)
    code, out, err = cli(capsys, "compare", bad, scene, "--shading", "phong", "--store", tmp_path / "refs")
    assert code == 2 and one_line(err), err
    assert f"{bad}: {expected}" in err
    assert not (tmp_path / "refs").exists()  # no reference rendered, none stored under a bogus key


@pytest.mark.parametrize("where, value, field", [
    ("settings", "x", "settings: expected a table"),
    ("shading", "gouroud", "settings.shading: expected one of"),
    ("shadows", True, "settings.shadows: expected an array of true or false"),
    ("edge_tolerance_px", [1], "stats.edge_tolerance_px: expected a number ≥ 0"),
    ("plan_lights", [1, 2], "plan.lights[0]: expected a table"),
])
def test_the_other_header_fields_a_comparison_reads_are_checked(tmp_path, capsys, rendered, where, value, field):
    from shadecheck.shading.image_io import read_exr, write_exr

    scene, good = rendered
    image, meta = read_exr(good)
    if where == "settings":
        meta["settings"] = value
    elif where == "edge_tolerance_px":
        meta.setdefault("stats", {})["edge_tolerance_px"] = value
    elif where == "plan_lights":
        meta.setdefault("plan", {})["lights"] = value
    else:
        meta["settings"][where] = value
    bad = tmp_path / "bad.exr"
    write_exr(bad, image, meta)
    code, _, err = cli(capsys, "compare", bad, scene, "--store", tmp_path / "refs")
    assert code == 2 and one_line(err) and f"{bad}: {field}" in err, err


def test_a_good_header_still_passes(tmp_path, capsys, rendered):
    scene, good = rendered
    code, _, err = cli(capsys, "compare", good, scene, "--shading", "phong", "--store", tmp_path / "refs")
    assert code == 0, err


# --- 7. options whose product is unbounded ---------------------------------------------------------------

def test_spp_times_area_samples_is_refused_up_front_with_the_product(tmp_path, capsys):
    code, out, err = cli(capsys, "render", "cornell", "--engine", "raytrace", "--width", 32, "--height", 24,
                         "--spp", 4096, "--area-samples", 65536, "-o", tmp_path / "x.exr")
    assert code == 2 and one_line(err), err
    assert "--spp × --area-samples: expected spp × light samples per point ≤ 8,388,608" in err
    assert "4096 × 65536 = 268,435,456" in err and "GiB" in err
    assert not (tmp_path / "x.exr").exists()


def test_the_product_is_checked_in_a_scene_file_and_through_the_api():
    import shadecheck
    from shadecheck.scenes.errors import SceneError

    with pytest.raises(SceneError, match=r"--area-samples: expected spp × light samples per point"):
        shadecheck.load_scene("cornell", spp=4096, area_samples=65536)
    text = SCENE.format(name="s", intensity=1.0) + (
        "[render]\nspp = 4096\n[[lights]]\ntype = \"area\"\ncorner = [0, 2, 0]\nedge1 = [1, 0, 0]\n"
        "edge2 = [0, 0, 1]\nsamples = 65536\n")
    with pytest.raises(SceneError, match=r"render\.spp: expected spp × light samples per point ≤ 8,388,608 .*"
                                         r"4096 × 65537 = 268,439,552"):
        shadecheck.scenes.loader.loads_scene(text, "s.toml")
    assert shadecheck.load_scene("cornell", spp=128, area_samples=65536).render.spp == 128  # = the cap: fine


def test_renders_under_the_cap_are_unchanged():
    """The chunk grid (and so every pixel) of ordinary settings is the one the renderer always had."""
    from shadecheck.raytrace import renderer

    assert renderer.MAX_CHUNK_SAMPLE_ELEMENTS == 1 << 23
    assert renderer.chunk_ranges(320 * 240, 4, 16)[:2] == [(0, 8192), (8192, 16384)]
    assert renderer.chunk_ranges(32 * 24, 128, 65536)[:2] == [(0, 1), (1, 2)]


# --- 8. geometry is estimated and refused up front ----------------------------------------------------------

SIXTEEN_GIB = 16 << 30


def test_sixty_fine_spheres_are_refused_with_the_triangle_count(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("shadecheck.scenes.checks.memory_bytes", lambda: SIXTEEN_GIB)
    spheres = "".join(f'[[objects]]\nshape = "sphere"\nsubdivisions = 8\ntranslate = [{i}, 0, 0]\nmaterial = "ball"\n'
                      for i in range(60))
    path = write_scene(tmp_path)
    path.write_text(path.read_text() + spheres)
    code, _, err = cli(capsys, "render", path, "--engine", "raster", "-o", tmp_path / "x.exr")
    assert code == 2 and one_line(err), err
    assert f"{path}: objects: expected a scene whose geometry fits in memory: it needs ~78,643,280 triangles" in err
    assert "the cap is 21,474,836 triangles (half of this machine's 16.0 GiB)" in err


def test_one_mesh_named_twenty_thousand_times_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("shadecheck.scenes.checks.memory_bytes", lambda: SIXTEEN_GIB)
    scene = write_scene(tmp_path / "src")
    scene.write_text(scene.read_text().replace("subdivisions = 1", "subdivisions = 6"))  # 81,920 triangles
    out = tmp_path / "ex"
    assert cli(capsys, "export", scene, "-o", out)[0] == 0
    doc = json.loads((out / "scene.json").read_text())
    sphere = next(o for o in doc["objects"] if "sphere" in o["mesh"])
    doc["objects"] = [sphere] * 20_000
    (out / "scene.json").write_text(json.dumps(doc))
    code, _, err = cli(capsys, "render", out, "--engine", "raster", "-o", tmp_path / "x.exr")
    assert code == 2 and one_line(err), err
    assert f"{out / 'scene.json'}: objects: expected a scene whose geometry fits in memory" in err


def test_a_ply_header_claiming_billions_of_faces_is_estimated_by_its_size(tmp_path):
    from shadecheck.scenes.limits import mesh_triangles

    (tmp_path / "m.ply").write_text(ascii_ply(faces_declared=10**12))
    size = (tmp_path / "m.ply").stat().st_size
    assert mesh_triangles(tmp_path / "m.ply") == size // 8 + 1


# --- 9. scene files have a size cap, checked before reading ------------------------------------------------

@pytest.mark.parametrize("kind", ["toml", "json"])
def test_a_huge_scene_file_is_refused_by_its_size(tmp_path, capsys, kind):
    if kind == "toml":
        path = write_scene(tmp_path)
        with open(path, "a") as f:
            f.write("# " + "x" * (33 << 20) + "\n")
        arg = path
    else:
        scene = write_scene(tmp_path / "src")
        arg = tmp_path / "ex"
        assert cli(capsys, "export", scene, "-o", arg)[0] == 0
        path = arg / "scene.json"
        doc = json.loads(path.read_text())
        doc["description"] = "x" * (33 << 20)
        path.write_text(json.dumps(doc))
    code, _, err = cli(capsys, "render", arg, "--engine", "raster", "-o", tmp_path / "x.exr")
    assert code == 2 and one_line(err), err
    assert f"{path}: expected a scene file of at most 32 MiB, got 33.0 MiB (it is not read)" in err
