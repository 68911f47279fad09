"""The export is a scene: compare, validate and render take an export folder (or its scene.json), and
scene.glb carries materials and lights a glTF viewer can use."""

from __future__ import annotations

import json
import math
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

import shadecheck
from shadecheck.scenes.errors import SceneError
from shadecheck.validation.cli.main import main
from shadecheck.validation.engines import render_with
from shadecheck.validation.interop.export import GLTF_DIELECTRIC_F0, gltf_roughness
from tests.support import DATA, cli

MINI = DATA / "mini.toml"


@pytest.fixture(scope="module")
def export_dir(tmp_path_factory):
    """mini, exported at 48×36 with a stated convention: the export carries both."""
    out = tmp_path_factory.mktemp("exp") / "mini_export"
    assert main(["export", str(MINI), "-o", str(out), "--width", "48", "--height", "36", "--flat", "provoking"]) == 0
    return out


def test_an_export_loads_as_the_scene_it_was_exported_from(export_dir):
    source = shadecheck.load_scene(MINI, width=48, height=36).with_overrides(raster={"flat": "provoking"})
    for arg in (export_dir, export_dir / "scene.json", str(export_dir)):
        scene = shadecheck.load_scene(arg)
        assert (scene.camera.width, scene.camera.height) == (48, 36) and scene.raster == source.raster
        assert scene.name == "mini.export" and scene.materials == source.materials
        assert scene.lights == source.lights and scene.ambient == source.ambient
    # Its references are what the source scene's are (the meshes are the reference's own triangles).
    exported = shadecheck.load_scene(export_dir)
    for mode in ("flat", "gouraud", "phong"):
        a = render_with("raytrace", source, local_only=True, shading=mode).image
        b = render_with("raytrace", exported, local_only=True, shading=mode).image
        assert np.abs(a.beauty - b.beauty).max() <= 1e-6
    truth_a, truth_b = render_with("raytrace", source).image, render_with("raytrace", exported).image
    assert np.abs(truth_a.beauty - truth_b.beauty).max() <= 1e-6


def test_its_store_key_is_its_content_and_a_moved_folder_keeps_it(export_dir, tmp_path):
    scene = shadecheck.load_scene(export_dir)
    source = shadecheck.load_scene(MINI)
    assert scene.source_hash and scene.source_hash != source.source_hash
    moved = tmp_path / "elsewhere" / "renamed"
    shutil.copytree(export_dir, moved)
    again = shadecheck.load_scene(moved)
    assert again.source_hash == scene.source_hash and again.name == scene.name
    # Its references live apart from the source scene's: no stale collision either way.
    from shadecheck.validation.suite.store import ReferenceStore

    store = ReferenceStore(tmp_path / "store")
    assert store.path_for(scene, "phong").parent != store.path_for(source, "phong").parent
    _, first = store.get(scene, "gouraud")
    _, second = store.get(again, "gouraud")
    assert first.state == "missing" and second.state == "current"
    # Editing a mesh changes the key.
    ply = next((moved / "meshes").glob("*.ply"))
    ply.write_bytes(ply.read_bytes() + b"\n")
    assert shadecheck.load_scene(moved).source_hash != scene.source_hash


def test_the_export_keeps_validation_tables_and_names_its_source(tmp_path, scene_file):
    text = MINI.read_text() + "\n[validation]\nfail = 0.02\n[approximation_budget.gouraud]\nfail = 0.05\n"
    path = scene_file(text.replace('name = "mini"', 'name = "tol"'), "tol.toml")
    # The mesh-free scene file lives in tmp_path: export it from there.
    assert main(["export", str(path), "-o", str(tmp_path / "e")]) == 0
    data = json.loads((tmp_path / "e" / "scene.json").read_text())
    source = shadecheck.load_scene(path)
    assert data["source"] == {"path": str(source.path), "name": "tol", "scene_hash": source.source_hash}
    scene = shadecheck.load_scene(tmp_path / "e")
    assert scene.validation == {"fail": 0.02} and scene.approximation_budget == {"gouraud": {"fail": 0.05}}


def test_render_compare_and_validate_take_an_export(export_dir, tmp_path, capsys):
    image = tmp_path / "flat.exr"
    code, out, err = cli(capsys, "render", export_dir, "--engine", "raster", "--shading", "flat", "-o", image)
    assert code == 0 and "mini.export" in out
    store = tmp_path / "store"
    for target in (export_dir, export_dir / "scene.json"):
        code, out, err = cli(capsys, "compare", image, target, "--shading", "flat", "--store", store)
        assert code == 0 and out.startswith("PASS") and "mini.export" in out, out + err
    # The export's size and conventions are the default: no --width/--height/--flat to retype; a PNG (no header
    # stating its conventions) judged under another convention is identified.
    png = tmp_path / "flat.png"
    assert cli(capsys, "render", export_dir, "--engine", "raster", "--shading", "flat", "-o", png)[0] == 0
    assert cli(capsys, "compare", png, export_dir, "--shading", "flat", "--store", store)[0] == 0
    code, out, _ = cli(capsys, "compare", png, export_dir, "--shading", "flat", "--flat", "centroid", "--store", store)
    assert code == 1 and "matches flat = provoking" in out
    code, out, err = cli(capsys, "validate", export_dir, export_dir / "scene.json", "--engines", "raster",
                         "--shading", "flat,gouraud", "--store", store, "--no-report", "--workers", 1, "--json")
    data = json.loads(out)
    assert code == 0 and data["counts"]["pass"] == 4, err


@pytest.mark.parametrize("damage, field", [
    (lambda d: d["lights"][0].update(intensity=[1, -2, 3]), "lights[0].intensity"),
    (lambda d: d["camera"].update(fov_y="wide"), "camera.fov_y"),
    (lambda d: d["objects"][1].update(mesh="meshes/none.ply"), "objects[1].mesh"),
    (lambda d: d["raster"].update(flat="sideways"), "raster.flat"),
    (lambda d: d.update(materials=[]), "materials"),
    (lambda d: d.update(format="something else"), "format"),
    (lambda d: d.update(ambient="dim"), "ambient"),
])
def test_a_damaged_scene_json_is_one_line_naming_the_file_and_field(export_dir, tmp_path, capsys, damage, field):
    broken = tmp_path / "broken"
    shutil.copytree(export_dir, broken)
    data = json.loads((broken / "scene.json").read_text())
    damage(data)
    (broken / "scene.json").write_text(json.dumps(data))
    with pytest.raises(SceneError) as info:
        shadecheck.load_scene(broken)
    assert info.value.field == field and info.value.source.endswith("scene.json")
    code, out, err = cli(capsys, "render", broken, "-o", tmp_path / "x.png")
    assert code == 2 and err.count("\n") == 1 and f"scene.json: {field}:" in err and "Traceback" not in err
    assert not (tmp_path / "x.png").exists()


def test_unreadable_json_is_one_line(tmp_path, capsys):
    (tmp_path / "bad.json").write_text('{"format": "shadecheck scene", ')
    code, _, err = cli(capsys, "compare", tmp_path / "x.png", tmp_path / "bad.json")
    assert code == 2 and err.count("\n") == 1 and "bad.json: invalid JSON" in err


def _gltf(path: Path) -> dict:
    raw = path.read_bytes()
    length = struct.unpack("<I", raw[12:16])[0]
    return json.loads(raw[20:20 + length])


def test_the_glb_materials_are_dielectrics_with_the_coefficients_in_extras(export_dir):
    tree = _gltf(export_dir / "scene.glb")
    scene = shadecheck.load_scene(MINI)
    by_name = {m["name"]: m for m in tree["materials"]}
    assert set(by_name) == set(scene.materials) and "KHR_materials_specular" in tree["extensionsUsed"]
    for name, m in scene.materials.items():
        g = by_name[name]
        pbr = g["pbrMetallicRoughness"]
        assert pbr["metallicFactor"] == 0 and pbr["baseColorFactor"] == pytest.approx(list(np.clip(m.kd, 0, 1)) + [1])
        assert pbr["roughnessFactor"] == pytest.approx(gltf_roughness(m.n, m.specular_model))
        spec = g["extensions"]["KHR_materials_specular"]
        f0 = np.minimum(np.asarray(spec["specularColorFactor"]) * GLTF_DIELECTRIC_F0, 1) * spec["specularFactor"]
        np.testing.assert_allclose(f0, np.minimum(m.ks, 1), atol=1e-12)
        assert g["extras"]["kd"] == list(m.kd) and g["extras"]["n"] == m.n
        assert g["extras"]["specular_model"] == m.specular_model
    # Each mesh primitive points at its object's material.
    objects = {o["name"]: o["material"] for o in json.loads((export_dir / "scene.json").read_text())["objects"]}
    for mesh in tree["meshes"]:
        for prim in mesh["primitives"]:
            assert tree["materials"][prim["material"]]["name"] == objects[mesh["name"]]
    # A rougher lobe for a lower exponent; Phong's (R·V)^n is Blinn-Phong's (N·H)^4n.
    assert gltf_roughness(1, "blinn-phong") > gltf_roughness(100, "blinn-phong") > 0
    assert gltf_roughness(10, "phong") == pytest.approx(gltf_roughness(40, "blinn-phong"))
    assert gltf_roughness(0, "blinn-phong") == 1.0
    import trimesh

    loaded = trimesh.load(export_dir / "scene.glb")
    assert all(type(g.visual.material).__name__ == "PBRMaterial" for g in loaded.geometry.values())


def test_the_glb_lights_carry_the_falloff_glTF_can_express(tmp_path, scene_file):
    text = MINI.read_text().replace('attenuation = [1.0, 0.1, 0.02]', 'attenuation = [0.0, 0.0, 0.5]')
    text += '\n[[lights]]\ntype = "point"\nposition = [-2.0, 2.0, 1.0]\nintensity = [0.5, 0.25, 0.1]\n'
    path = scene_file(text, "lights.toml")
    assert main(["export", str(path), "-o", str(tmp_path / "e")]) == 0
    lights = _gltf(tmp_path / "e" / "scene.glb")["extensions"]["KHR_lights_punctual"]["lights"]
    quadratic, sun, constant = lights
    # Quadratic: exact, glTF's inverse square with π·I/c2 (glTF's Lambert is kd/π).
    assert quadratic["intensity"] == pytest.approx(math.pi * 1.2 / 0.5) and quadratic["extras"]["falloff_exact"]
    assert sun["type"] == "directional" and sun["intensity"] == pytest.approx(math.pi * 0.3)
    assert sun["extras"]["falloff_exact"]
    # No attenuation: glTF cannot say it; matched at the distance to the scene's centre, and said so.
    d = constant["extras"]["falloff_matched_at"]
    assert not constant["extras"]["falloff_exact"] and d > 0
    assert constant["intensity"] == pytest.approx(math.pi * 0.5 * d * d)
    assert constant["color"] == pytest.approx([1.0, 0.5, 0.2])
    assert constant["extras"]["shadecheck_intensity"] == [0.5, 0.25, 0.1]
