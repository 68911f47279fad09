"""The TOML scene format: defaults, built-in library, and one-line errors naming file and field."""

from __future__ import annotations

import math

import pytest

from shadecheck.scenes import SceneError, builtin_names, load_scene
from shadecheck.scenes.geometry import build_geometry

BASE = """
[camera]
position = [0, 1, 5]
look_at = [0, 0, 0]
width = 40
height = 30
[materials.m]
kd = 0.5
[[objects]]
shape = "sphere"
material = "m"
[[lights]]
type = "point"
position = [2, 4, 3]
"""


def test_defaults_follow_the_documented_contract(scene_from_toml):
    s = scene_from_toml(BASE)
    assert s.camera.up == (0.0, 1.0, 0.0) and s.camera.fov == 40.0
    assert s.ambient == (0.0, 0.0, 0.0)
    m = s.materials["m"]
    assert m.kd == (0.5, 0.5, 0.5) and m.ka == (0.0,) * 3 and m.ks == (0.0,) * 3 and m.n == 1.0
    obj = s.objects[0]
    assert obj.normals == "smooth" and obj.subdivisions == 3 and obj.radius == 1.0
    light = s.lights[0]
    assert light.intensity == (1.0, 1.0, 1.0) and light.attenuation == (1.0, 0.0, 0.0) and light.shadows
    assert s.render.spp == 1 and s.render.seed == 0
    assert s.name == "test"


def test_area_light_defaults_to_quadratic_attenuation(scene_from_toml):
    s = scene_from_toml(BASE + """
[[lights]]
type = "area"
corner = [0, 3, 0]
edge1 = [1, 0, 0]
edge2 = [0, 0, 1]
""")
    assert s.lights[1].attenuation == (0.0, 0.0, 1.0) and s.lights[1].samples == 16


def test_directional_light_direction_is_normalised(scene_from_toml):
    s = scene_from_toml(BASE + '[[lights]]\ntype = "directional"\ndirection = [0, -2, 0]\n')
    assert s.lights[1].direction == (0.0, -1.0, 0.0)


def test_builtin_library_has_the_required_scenes_and_all_load():
    names = builtin_names()
    for required in ("spheres", "cornell", "sun", "lowpoly", "torus", "disco"):
        assert required in names
    for name in names:
        scene = load_scene(name)
        assert scene.description, f"{name} needs a one-line description"
        assert len(scene.source_hash) == 64
        geometry = build_geometry(scene)
        assert geometry.triangle_count > 0


def test_scene_hash_covers_mesh_files(tmp_path):
    import shutil

    from shadecheck.scenes.loader import LIBRARY

    shutil.copytree(LIBRARY / "meshes", tmp_path / "meshes")
    (tmp_path / "torus.toml").write_text((LIBRARY / "torus.toml").read_text())
    before = load_scene(tmp_path / "torus.toml").source_hash
    with open(tmp_path / "meshes" / "torus.ply", "a") as f:
        f.write("\n")
    assert load_scene(tmp_path / "torus.toml").source_hash != before


@pytest.mark.parametrize(
    "patch, field, expected",
    [
        ('[[lights]]\ntype = "point"\nposition = [0, 1, 0]\nintensity = [1, -2]\n', "lights[1].intensity",
         "expected 3 numbers ≥ 0, got [1, -2]"),
        ('[[lights]]\ntype = "point"\nposition = [0, 1, 0]\nintensity = nan\n', "lights[1].intensity", "got nan"),
        ('[[lights]]\ntype = "spot"\n', "lights[1].type", "expected one of 'point', 'directional', 'area'"),
        ('[[lights]]\ntype = "directional"\ndirection = [0, 0, 0]\n', "lights[1].direction", "non-zero"),
        ('[[lights]]\ntype = "area"\ncorner = [0, 1, 0]\nedge1 = [1, 0, 0]\nedge2 = [2, 0, 0]\n',
         "lights[1].edge2", "not parallel"),
        ('[[objects]]\nshape = "sphere"\nmaterial = "gold"\n', "objects[1].material", "unknown material 'gold'"),
        ('[[objects]]\nshape = "mesh"\nmaterial = "m"\npath = "nope.ply"\n', "objects[1].path", "mesh file not found"),
        ('[[objects]]\nshape = "sphere"\nmaterial = "m"\ncolour = 1\n', "objects[1].colour", "unknown field"),
        ('[[objects]]\nshape = "box"\nmaterial = "m"\nextents = [1, 2]\n', "objects[1].extents", "expected 3 numbers > 0"),
    ],
)
def test_bad_fields_are_named_in_one_line(scene_from_toml, patch, field, expected):
    with pytest.raises(SceneError) as err:
        scene_from_toml(BASE + patch, name="bad.toml")
    line = str(err.value)
    assert "\n" not in line
    assert line.startswith(f"bad.toml: {field}: "), line
    assert expected in line


def test_zero_resolution_and_bad_toml(scene_from_toml):
    with pytest.raises(SceneError, match=r"^bad.toml: camera.width: expected an integer ≥ 1, got 0$"):
        scene_from_toml(BASE.replace("width = 40", "width = 0"), name="bad.toml")
    with pytest.raises(SceneError, match=r"^bad.toml: invalid TOML"):
        scene_from_toml("[camera\n", name="bad.toml")


def test_overrides_change_only_what_is_asked(scene_from_toml):
    s = scene_from_toml(BASE).with_overrides(width=8, spp=4, shadows=False)
    assert (s.camera.width, s.camera.height, s.render.spp) == (8, 30, 4)
    assert not s.lights[0].shadows
    assert math.isclose(s.camera.fov, 40.0)
