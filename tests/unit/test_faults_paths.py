"""Faults and hostile input, round two (issue #28), paths: nothing outside what the user named is read or written.

An export folder is rebuilt from ``scene.json`` and its meshes alone (no ``../``, no absolute path, no
symbolic link out of it); a scene's name never takes its references out of the store or into the FLIP
cache; a ``--report`` or ``export -o`` that is a symbolic link to a folder is written through, the link
kept. Each test here failed on the code before the fix.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from tests.integration.test_faults import FAST, cli, one_line, write_scene


def exported(tmp_path: Path, capsys, name: str = "ex") -> Path:
    scene = write_scene(tmp_path / "src")
    out = tmp_path / name
    code, _, err = cli(capsys, "export", scene, "-o", out)
    assert code == 0, err
    return out


def set_mesh(folder: Path, mesh: str, index: int = 0) -> None:
    doc = json.loads((folder / "scene.json").read_text())
    doc["objects"][index]["mesh"] = mesh
    (folder / "scene.json").write_text(json.dumps(doc))


# --- 1. an export folder never reads outside itself ----------------------------------------------------

@pytest.mark.parametrize("how", ["dotdot", "absolute", "symlinked-file", "symlinked-folder"])
def test_an_export_never_reads_a_mesh_outside_its_folder(tmp_path, capsys, how):
    out = exported(tmp_path, capsys)
    mesh = sorted((out / "meshes").iterdir())[0]
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    stolen = outside / mesh.name
    stolen.write_bytes(mesh.read_bytes())  # a valid mesh: refused for where it is, not for what it holds
    if how == "dotdot":
        set_mesh(out, f"../elsewhere/{mesh.name}")
    elif how == "absolute":
        set_mesh(out, str(stolen))
    elif how == "symlinked-file":
        mesh.unlink()
        mesh.symlink_to(stolen)
    else:  # meshes/ itself a link to a folder elsewhere
        for p in (out / "meshes").iterdir():
            (outside / p.name).write_bytes(p.read_bytes())
        for p in (out / "meshes").iterdir():
            p.unlink()
        (out / "meshes").rmdir()
        (out / "meshes").symlink_to(outside, target_is_directory=True)
    code, _, err = cli(capsys, "render", out, "--engine", "raster", "-o", tmp_path / "x.exr")
    assert code == 2 and one_line(err), err
    assert f"{out / 'scene.json'}: objects[0].mesh: expected a path inside the export folder" in err
    assert not (tmp_path / "x.exr").exists()


def test_a_link_inside_the_export_folder_is_fine(tmp_path, capsys):
    out = exported(tmp_path, capsys)
    mesh = sorted((out / "meshes").iterdir())[0]
    (out / "meshes" / "alias.ply").symlink_to(mesh.name)
    set_mesh(out, "meshes/alias.ply")
    code, _, err = cli(capsys, "render", out, "--engine", "raster", "-o", tmp_path / "x.exr")
    assert code == 0, err


def test_a_toml_scene_may_still_name_meshes_beside_it(tmp_path):
    """Only an export is confined: a TOML scene names its meshes where its author keeps them."""
    import shadecheck

    folder = tmp_path / "scenes"
    folder.mkdir()
    (tmp_path / "shared").mkdir()
    from shadecheck.scenes.loader import LIBRARY

    mesh = LIBRARY / "meshes" / "torus.ply"
    (tmp_path / "shared" / mesh.name).write_bytes(mesh.read_bytes())
    text = write_scene(folder).read_text().replace(
        'shape = "sphere"\nradius = 0.6\nsubdivisions = 1', f'shape = "mesh"\npath = "../shared/{mesh.name}"')
    (folder / "scene.toml").write_text(text)
    scene = shadecheck.load_scene(folder / "scene.toml")
    assert scene.objects[0].path == (tmp_path / "shared" / mesh.name).resolve()


# --- 2. a scene's name never writes outside its store folder -------------------------------------------

@pytest.mark.parametrize("name", ["..", ".", ".flip", "../../escape", "/abs", "x" * 300])
def test_a_scene_name_keeps_its_references_inside_the_store(tmp_path, capsys, name):
    scene = write_scene(tmp_path / "scene", name=name)
    store = tmp_path / "deep" / "store"
    code, _, err = cli(capsys, "validate", scene, *FAST, "--no-report", "--store", store, "--json")
    assert code == 0, err
    written = [p for p in tmp_path.rglob("*.exr")]
    assert written
    for p in written:
        rel = p.resolve().relative_to(store.resolve())  # inside the store ...
        assert len(rel.parts) == 2 and not rel.parts[0].startswith(".")  # ... in a scene folder, not the cache
        assert len(rel.parts[0]) <= 100


def test_a_file_named_dot_dot_dot_toml_stays_in_the_store(tmp_path, capsys):
    scene = write_scene(tmp_path / "scene", file="...toml")
    text = scene.read_text().replace('name = "small"\n', "")  # its name is then its stem, ".."
    scene.write_text(text)
    store = tmp_path / "store"
    code, _, err = cli(capsys, "validate", scene, *FAST, "--no-report", "--store", store, "--json")
    assert code == 0, err
    assert {p.resolve().parent.parent for p in tmp_path.rglob("*.exr")} == {store.resolve()}


def test_safe_names_of_ordinary_scenes_are_unchanged():
    """Existing stores keep their folders: only names that started with a dot or were too long change."""
    from shadecheck.validation.suite.store import safe_name

    assert [safe_name(n) for n in ("spheres", "hard/grazing", "a b", "x.export", "..", ".flip")] == \
        ["spheres", "hard_grazing", "a_b", "x.export", "__", "_flip"]


# --- 3. a symbolic link as the output folder is written through ------------------------------------------

def _link_to_folder(tmp_path: Path, name: str) -> tuple[Path, Path]:
    target = tmp_path / f"{name}-target"
    target.mkdir()
    link = tmp_path / name
    link.symlink_to(target, target_is_directory=True)
    return link, target


def test_a_report_link_is_written_through_and_kept(tmp_path, capsys):
    scene = write_scene(tmp_path / "scene")
    link, target = _link_to_folder(tmp_path, "report")
    for _ in range(2):  # the second run replaces the first run's report, behind the same link
        code, _, err = cli(capsys, "validate", scene, *FAST, "--report", link, "--store", tmp_path / "refs")
        assert code == 0, err
        assert link.is_symlink() and Path(os.readlink(link)) == target
        assert (target / "index.html").is_file() and (target / "summary.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["refs", "report", "report-target", "scene"]


def test_an_export_link_is_written_through_and_leaves_nothing_behind(tmp_path, capsys):
    scene = write_scene(tmp_path / "scene")
    link, target = _link_to_folder(tmp_path, "ex")
    for _ in range(2):
        code, _, err = cli(capsys, "export", scene, "-o", link)
        assert code == 0, err
        assert link.is_symlink() and Path(os.readlink(link)) == target
        assert sorted(os.listdir(target)) == ["meshes", "scene.glb", "scene.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ex", "ex-target", "scene"]  # no .ex.old.PID


def test_a_loop_of_links_as_the_output_is_one_line(tmp_path, capsys):
    scene = write_scene(tmp_path / "scene")
    loop = tmp_path / "loop"
    loop.symlink_to(loop)
    code, _, err = cli(capsys, "export", scene, "-o", loop)
    assert code == 2 and one_line(err) and "cannot be followed" in err
    code, _, err = cli(capsys, "validate", scene, *FAST, "--report", loop, "--store", tmp_path / "refs")
    assert code == 2 and one_line(err) and "cannot be followed" in err
    assert loop.is_symlink()
