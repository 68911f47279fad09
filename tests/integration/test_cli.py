"""The shadecheck CLI as a user runs it: a real subprocess, JSON output, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.subprocess

SCENE = """
[camera]
position = [0, 2, 4]
look_at = [0, 0, 0]
width = 32
height = 24
[materials.m]
kd = 0.5
ks = 0.3
n = 10
[[objects]]
shape = "sphere"
material = "m"
[[lights]]
type = "point"
position = [2, 4, 3]
intensity = [1, 1, 1]
"""


def shadecheck(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "shadecheck", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


def test_render_json_reports_output_plan_and_stats(tmp_path, scene_file):
    path = scene_file(SCENE)
    out = tmp_path / "o.exr"
    r = shadecheck("render", path, "-o", out, "--json", "--spp", "2", "--seed", "3")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["output"] == str(out) and out.is_file()
    assert info["engine"] == "raytrace" and info["seconds"] > 0
    assert info["stats"]["primary_rays"] == 32 * 24 * 2
    assert isinstance(info["stats"]["shadow_rays"], int) and info["stats"]["shadow_rays"] > 0
    assert info["plan"]["specular"] is True and info["settings"]["seed"] == 3


def test_no_shadows_flag_casts_no_shadow_rays(tmp_path, scene_file):
    r = shadecheck("render", scene_file(SCENE), "-o", tmp_path / "o.png", "--json", "--no-shadows")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["stats"]["shadow_rays"] == 0 and "overflow_pixels" in info["stats"]


@pytest.mark.parametrize("patch, message", [
    (("intensity = [1, 1, 1]", "intensity = [1, -2]"), "lights[0].intensity: expected 3 numbers ≥ 0, got [1, -2]"),
    (("material = \"m\"", "material = \"x\""), "objects[0].material: unknown material 'x'"),
    (("width = 32", "width = 32\nwidht = 3"), "camera.widht: unknown field"),
])
def test_bad_input_exits_2_with_one_line_and_no_output(tmp_path, scene_file, patch, message):
    path = scene_file(SCENE.replace(*patch))
    out = tmp_path / "o.exr"
    r = shadecheck("render", path, "-o", out)
    assert r.returncode == 2
    assert r.stderr.startswith(f"shadecheck: {path}: {message}") and r.stderr.count("\n") == 1
    assert "Traceback" not in r.stderr and not out.exists()
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left either


def test_unknown_scene_name_is_one_line():
    r = shadecheck("render", "no_such_scene", "-o", "x.exr")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "no_such_scene" in r.stderr


def test_scenes_lists_builtins_with_descriptions():
    r = shadecheck("scenes")
    assert r.returncode == 0
    lines = r.stdout.strip().splitlines()
    assert len(lines) >= 6
    assert all(len(line.split(None, 1)) == 2 for line in lines)


def test_doctor_reports_embree():
    r = shadecheck("doctor", "--json")
    info = json.loads(r.stdout)
    assert info["embree"]["ok"] is True
    assert {"opengl-egl", "mitsuba"} <= set(info)


def test_bad_option_is_one_line_exit_2():
    r = shadecheck("render", "spheres", "-o", "x.exr", "--width", "0")
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "--width: expected a positive integer, got '0'" in r.stderr


def test_unwritable_output_is_one_line_naming_the_file(tmp_path):
    r = shadecheck("render", "spheres", "-o", "/proc/shadecheck-test.exr", "--width", "8", "--height", "6")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "/proc/shadecheck-test.exr" in r.stderr


IMPORTS_AFTER = """
import sys
from shadecheck.validation.cli.main import main
try:
    code = main({argv!r})
except SystemExit as exc:
    code = exc.code
heavy = sorted(m for m in ("numpy", "trimesh", "embreex", "moderngl", "flip_evaluator", "mitsuba") if m in sys.modules)
print(str(code) + "|" + ",".join(heavy))
"""


@pytest.mark.parametrize("argv", [["--help"], ["render", "--help"], ["validate", "--help"],
                                  ["render", "BAD", "-o", "x.png"], ["render", "nosuch.toml", "-o", "x.png"],
                                  ["render", "spheres", "-o", "x.jpg"], ["bogus"]])
def test_help_and_bad_input_exit_before_any_heavy_import(tmp_path, argv):
    """Start-up is what every --help and every bad-input exit pays (bench row "start-up" times it):
    they must not import numpy, trimesh or any engine — only the named subcommand's module loads."""
    bad = tmp_path / "bad.toml"
    bad.write_text('[camera]\nposition = [0, 0, 1]\nlook_at = [0, 0, 0]\nfov = -3\n')
    argv = [str(bad) if a == "BAD" else a for a in argv]
    r = subprocess.run([sys.executable, "-c", IMPORTS_AFTER.format(argv=argv)], capture_output=True, text=True,
                       cwd=tmp_path, timeout=120)
    code, heavy = r.stdout.strip().splitlines()[-1].split("|")
    assert code in ("0", "2"), r.stdout + r.stderr
    assert heavy == "", f"{argv} imported {heavy}"
    if code == "2":
        assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
