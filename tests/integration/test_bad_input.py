"""Bad input: every malformed scene exits 2 with one line naming the file and the field path.

Two parts. The catalogue below is every kind of malformed scene the issue lists, each with
the field path its error must name, run through ``shadecheck render`` (in-process for
speed, plus a few real subprocesses). The fuzz tests mutate valid scene documents with
hypothesis: a few hundred through the loader, the geometry builder and a tiny render in
this process, and a couple of dozen through the real CLI in subprocesses — each must
either succeed or fail with exactly that one line, never a traceback or a partial output.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shadecheck.raytrace import render
from shadecheck.scenes.errors import SceneError
from shadecheck.scenes.geometry import build_geometry
from shadecheck.scenes.loader import load_scene
from tests.support import cli

pytestmark = pytest.mark.subprocess

SCENE = """\
[camera]
position = [0.0, 1.0, 4.0]
look_at = [0.0, 0.0, 0.0]
width = 24
height = 18

[ambient]
intensity = 0.1

[materials.m]
ka = 0.2
kd = [0.5, 0.6, 0.7]
ks = 0.3
n = 10.0

[[objects]]
shape = "sphere"
radius = 0.8
subdivisions = 2
material = "m"

[[objects]]
shape = "mesh"
path = "tri.obj"
material = "m"

[[lights]]
type = "point"
position = [2.0, 3.0, 2.0]
intensity = [1.0, 1.0, 1.0]

[[lights]]
type = "directional"
direction = [0.0, -1.0, 0.0]
intensity = 0.5

[[lights]]
type = "area"
corner = [-0.5, 2.0, -0.5]
edge1 = [1.0, 0.0, 0.0]
edge2 = [0.0, 0.0, 1.0]
radiance = 1.0
samples = 4
"""

TRIANGLE = "v -1 -1 -1\nv 1 -1 -1\nv 0 1 -1\nf 1 2 3\n"


@pytest.fixture
def workdir(tmp_path):
    (tmp_path / "tri.obj").write_text(TRIANGLE)
    return tmp_path


def assert_one_line_error(code, err, path, field, out_dir, output):
    assert code == 2, err
    assert "Traceback" not in err
    assert err.count("\n") == 1 and err.endswith("\n"), f"expected one line, got {err!r}"
    prefix = f"shadecheck: {path}: {field}" if field else f"shadecheck: {path}: "
    assert err.startswith(prefix), f"expected {prefix!r}, got {err!r}"
    assert not output.exists()
    leftovers = [p.name for p in out_dir.iterdir() if p.name.startswith(".") or p.suffix in (".exr", ".png")]
    assert leftovers == [], f"partial or temporary output left behind: {leftovers}"


def patched(old, new):
    assert old in SCENE, old
    return SCENE.replace(old, new, 1)


# Every malformed scene of the issue, with the field path its message must name.
CATALOGUE = {
    "bad TOML syntax": (patched("width = 24", "width = = 24"), ""),
    "unknown top-level key": ("colour = 3\n" + SCENE, "colour"),
    "unknown nested key": (patched("width = 24", "width = 24\nwidht = 3"), "camera.widht"),
    "wrong type": (patched("radius = 0.8", 'radius = "big"'), "objects[0].radius"),
    "wrong type of table": (patched("[ambient]\nintensity = 0.1", "[ambient]\nintensity = {r = 1}"), "ambient.intensity"),
    "wrong vector length": (patched("position = [0.0, 1.0, 4.0]", "position = [0.0, 1.0]"), "camera.position"),
    "NaN coefficient": (patched("ks = 0.3", "ks = nan"), "materials.m.ks"),
    "inf intensity": (patched("intensity = [1.0, 1.0, 1.0]", "intensity = [1.0, inf, 1.0]"), "lights[0].intensity"),
    "beyond float32": (patched("position = [2.0, 3.0, 2.0]", "position = [2.0, 3.0, 1e39]"), "lights[0].position"),
    "negative intensity": (patched("intensity = 0.5", "intensity = -0.5"), "lights[1].intensity"),
    "negative coefficient": (patched("kd = [0.5, 0.6, 0.7]", "kd = [0.5, -0.6, 0.7]"), "materials.m.kd"),
    "negative radiance": (patched("radiance = 1.0", "radiance = -1.0"), "lights[2].radiance"),
    "zero-length direction": (patched("direction = [0.0, -1.0, 0.0]", "direction = [0.0, 0.0, 0.0]"),
                              "lights[1].direction"),
    "edge1 parallel to edge2": (patched("edge2 = [0.0, 0.0, 1.0]", "edge2 = [-2.0, 0.0, 0.0]"), "lights[2].edge2"),
    "unknown material": (patched('material = "m"', 'material = "gold"'), "objects[0].material"),
    "missing mesh file": (patched('path = "tri.obj"', 'path = "nowhere.obj"'), "objects[1].path"),
    "mesh with NaN vertices": (patched('path = "tri.obj"', 'path = "nan.obj"'), "objects[1].path"),
    "unparseable mesh file": (patched('path = "tri.obj"', 'path = "garbage.ply"'), "objects[1].path"),
    "mesh of degenerate triangles only": (patched('path = "tri.obj"', 'path = "line.obj"'), "objects[1]"),
    "width 0": (patched("width = 24", "width = 0"), "camera.width"),
    "height 0": (patched("height = 18", "height = 0"), "camera.height"),
    "resolution beyond memory": (patched("width = 24", "width = 3000000").replace("height = 18", "height = 3000000"),
                                 "camera.width"),
    "zero attenuation": (patched('intensity = [1.0, 1.0, 1.0]', 'intensity = [1.0, 1.0, 1.0]\nattenuation = [0, 0, 0]'),
                         "lights[0].attenuation"),
    "camera up along the view": (patched("look_at = [0.0, 0.0, 0.0]", "look_at = [0.0, 0.0, 0.0]\nup = [0.0, -1.0, -4.0]"),
                                 "camera.up"),
    "lights not an array of tables": ("lights = 3\n" + SCENE.split("[[lights]]")[0], "lights"),
    "key with a line break": (SCENE.replace("[ambient]\n", '[ambient]\n"a\\nb" = 1\n'), "ambient.a\\nb"),
    # The lecture's remaining options (Blinn-Phong, viewer attenuation, depth cue).
    "unknown highlight model": (patched("n = 10.0", 'n = 10.0\nspecular_model = "cook-torrance"'),
                                "materials.m.specular_model"),
    "highlight model of the wrong type": (patched("n = 10.0", "n = 10.0\nspecular_model = 2"),
                                          "materials.m.specular_model"),
    "unknown attenuation distance": (patched('intensity = [1.0, 1.0, 1.0]',
                                             'intensity = [1.0, 1.0, 1.0]\nattenuation_distance = "camera"'),
                                     "lights[0].attenuation_distance"),
    "attenuated directional light by its own distance": (
        patched("intensity = 0.5", 'intensity = 0.5\nattenuation = "quadratic"'), "lights[1].attenuation"),
    "depth cue far = near": (SCENE + '[depth_cue]\nmode = "linear"\nnear = 2.0\nfar = 2.0\n', "depth_cue.far"),
    "depth cue far < near": (SCENE + '[depth_cue]\nmode = "linear"\nnear = 3.0\nfar = 2.0\n', "depth_cue.far"),
    "depth cue without far": (SCENE + '[depth_cue]\nnear = 1.0\n', "depth_cue.far"),
    "negative fog density": (SCENE + '[depth_cue]\nmode = "exponential"\ndensity = -0.1\n', "depth_cue.density"),
    "unknown depth cue mode": (SCENE + '[depth_cue]\nmode = "cubic"\ndensity = 0.1\n', "depth_cue.mode"),
    "depth cue field of another mode": (SCENE + '[depth_cue]\nmode = "exponential2"\ndensity = 0.1\nnear = 1.0\n',
                                        "depth_cue.near"),
    "depth cue colour of the wrong type": (SCENE + '[depth_cue]\nmode = "exponential"\ndensity = 0.1\ncolor = "grey"\n',
                                           "depth_cue.color"),
    "depth cue not a table": (SCENE.replace("[camera]", "depth_cue = 3\n[camera]", 1), "depth_cue"),
}


def mesh_files(workdir):
    (workdir / "nan.obj").write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (workdir / "garbage.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\n\x00\x01 garbage")
    (workdir / "line.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")


@pytest.mark.parametrize("case", CATALOGUE)
def test_malformed_scene_exits_2_with_one_line_naming_file_and_field(case, workdir, capsys):
    text, field = CATALOGUE[case]
    mesh_files(workdir)
    path = workdir / "scene.toml"
    path.write_text(text)
    out_dir = workdir / "out"
    out_dir.mkdir()
    output = out_dir / "image.exr"
    code, _, err = cli(capsys, "render", path, "-o", output)
    assert_one_line_error(code, err, path, field, out_dir, output)


def test_the_unmodified_scene_renders(workdir, capsys):
    """The catalogue's base scene is valid: each error above comes from its one change."""
    output = workdir / "ok.exr"
    code, _, err = cli(capsys, "render", _write(workdir, SCENE), "-o", output)
    assert code == 0, err
    assert output.is_file()


def _write(workdir, text, name="scene.toml"):
    path = workdir / name
    path.write_text(text)
    return path


def test_unreadable_mesh_file(workdir, capsys, monkeypatch):
    mesh = workdir / "tri.obj"
    os.chmod(mesh, 0)
    try:
        try:
            mesh.read_bytes()
        except PermissionError:
            pass
        else:  # root reads a mode-000 file: deny it the way the kernel would for anyone else
            import shadecheck.scenes.loader as scenes_loader

            real_access = os.access
            monkeypatch.setattr(scenes_loader.os, "access",
                                lambda p, mode: False if os.path.samefile(p, mesh) else real_access(p, mode))
        path = _write(workdir, SCENE)
        output = workdir / "out.exr"
        code, _, err = cli(capsys, "render", path, "-o", output)
        assert_one_line_error(code, err, path, "objects[1].path", workdir, output)
        assert "not readable" in err
    finally:
        os.chmod(mesh, 0o644)


def test_unreadable_scene_file_and_unknown_builtin(workdir, capsys):
    directory = workdir / "dir.toml"
    directory.mkdir()
    code, _, err = cli(capsys, "render", directory, "-o", workdir / "o.exr")
    assert code == 2 and err.count("\n") == 1 and str(directory) in err
    code, _, err = cli(capsys, "render", "hard/no_such_case", "-o", workdir / "o.exr")
    assert code == 2 and err.count("\n") == 1 and "hard/no_such_case" in err
    binary = _write(workdir, "", "binary.toml")
    binary.write_bytes(b"\xff\xfe\x00garbage")
    code, _, err = cli(capsys, "render", binary, "-o", workdir / "o.exr")
    assert code == 2 and err.count("\n") == 1 and err.startswith(f"shadecheck: {binary}: expected a UTF-8")


@pytest.mark.parametrize("case", ["wrong type", "mesh with NaN vertices", "resolution beyond memory"])
def test_malformed_scene_in_a_real_subprocess(case, workdir):
    text, field = CATALOGUE[case]
    mesh_files(workdir)
    path = _write(workdir, text)
    output = workdir / "out" / "image.png"
    r = cli_subprocess(["render", path, "-o", output], workdir)
    output.parent.mkdir(exist_ok=True)
    assert_one_line_error(r.returncode, r.stderr, path, field, output.parent, output)


def cli_subprocess(args, cwd):
    return subprocess.run([sys.executable, "-m", "shadecheck", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


# --- fuzzing: mutated valid scene documents ----------------------------------------------------

def toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def to_toml(doc: dict) -> str:
    """A TOML document of top-level keys with inline tables (enough for any scene document)."""
    return "".join(f"{toml_key(k)} = {toml_value(v)}\n" for k, v in doc.items())


def base_documents() -> list[dict]:
    import tomllib

    doc = tomllib.loads(SCENE)
    plane = {"camera": {"position": [0.3, 2.0, 3.0], "look_at": [0, 0, 0], "fov": 50.0, "width": 20, "height": 16},
             "materials": {"a": {"kd": 0.5, "ks": [0.2, 0.3, 0.4], "n": 0.0}, "b": {"ka": 1.0}},
             "objects": [{"shape": "plane", "size": [4.0, 4.0], "material": "a", "rotate": [10, 0, 0]},
                         {"shape": "box", "extents": [0.5, 0.5, 0.5], "material": "b", "translate": [0, 0.25, 0],
                          "normals": "flat"}],
             "lights": [{"type": "point", "position": [0, 1e-9, 0], "attenuation": "linear", "shadows": False}],
             "render": {"spp": 2, "seed": 7, "area_estimator": "analytic"}, "name": "fuzz", "description": "d"}
    return [doc, plane]


# Values that are wrong (or edge cases) somewhere in a scene; none is valid yet expensive.
POOL = [math.nan, math.inf, -math.inf, -1, 0, 0.0, -0.0, 1e39, 1e-300, 1e300, 2**63 - 1, -2**63, True, False,
        "", "x", "plane", "sphere", "point", "area", "quadratic", "\n", "m", [], [0], [1, 2], [1, 2, 3, 4],
        [math.nan, 0, 0], [0, 0, 0], [1, 1, 1], [-1, 0, 0], [1e39, 0, 0], {}, {"a": 1}, 1.5, 3, 0.5,
        [{"type": "point"}], {"type": "area", "corner": [0, 0, 0], "edge1": [1, 0, 0], "edge2": [2, 0, 0]}]


def paths(node, prefix=()):
    """Every (container path, key) in a document, tables and arrays alike."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    for key, value in items:
        yield prefix, key
        yield from paths(value, prefix + (key,))


def get(node, path):
    for key in path:
        node = node[key]
    return node


@st.composite
def mutated_documents(draw):
    import copy

    doc = copy.deepcopy(draw(st.sampled_from(base_documents())))
    for _ in range(draw(st.integers(1, 3))):
        where = draw(st.sampled_from(list(paths(doc)) + [((), "objects"), ((), "camera")]))
        container = get(doc, where[0])
        key = where[1]
        op = draw(st.sampled_from(["replace", "replace", "replace", "delete", "unknown", "wrap"]))
        if op == "replace":
            if isinstance(container, list) and key >= len(container):
                continue
            container[key] = copy.deepcopy(draw(st.sampled_from(POOL)))
        elif op == "delete":
            if isinstance(container, dict):
                container.pop(key, None)
            elif key < len(container):
                del container[key]
        elif op == "unknown" and isinstance(container, dict):
            container[draw(st.sampled_from(["colour", "Width", "a b", "ä", "x\ny"]))] = copy.deepcopy(
                draw(st.sampled_from(POOL)))
        elif op == "wrap" and isinstance(container, dict) and key in container:
            container[key] = [container[key]]
    text = to_toml(doc)
    if draw(st.integers(0, 9)) == 0:  # sometimes break the syntax itself
        at = draw(st.integers(0, len(text) - 1))
        text = text[:at] + draw(st.sampled_from(["", "=", "[", "\"", "\n[x]\n", "\\"])) + text[at + 1:]
    return text


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutated_documents())
def test_fuzz_loader_geometry_and_render_accept_or_raise_one_clear_line(workdir, text):
    path = _write(workdir, text, "fuzz.toml")
    try:
        scene = load_scene(path)
        geometry = build_geometry(scene)
    except SceneError as exc:
        message = str(exc)
        assert "\n" not in message and message.startswith(f"{path}: "), message
        return
    assert np.isfinite(geometry.vertices).all() and np.isfinite(geometry.vertex_normals).all()
    assert np.isfinite(geometry.face_normals).all() and np.isfinite(geometry.extent)
    image = render(scene.with_overrides(width=6, height=4, spp=1), threads=1).image
    for layer in ("beauty", "ambient", "diffuse", "specular", "alpha"):
        values = image.layer(layer)
        assert np.isfinite(values).all() and (values >= 0).all(), layer


CLI_FUZZ_CASES = 20


@settings(max_examples=1, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.lists(mutated_documents(), min_size=CLI_FUZZ_CASES, max_size=CLI_FUZZ_CASES))
def test_fuzz_cli_exits_0_with_output_or_2_with_one_line(workdir, texts):
    """20 mutated documents through the real CLI, two subprocesses at a time."""
    jobs = []
    for k, text in enumerate(texts):
        case = workdir / f"case{k}"
        case.mkdir(exist_ok=True)
        (case / "tri.obj").write_text(TRIANGLE)
        jobs.append((_write(case, text), case / "out.exr"))
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(lambda job: cli_subprocess(["render", job[0], "-o", job[1]], job[0].parent), jobs))
    outcomes = {0: 0, 2: 0}
    for (path, output), r, text in zip(jobs, results, texts):
        assert "Traceback" not in r.stderr and "Warning" not in r.stderr.replace("shadecheck: warning", ""), (
            text, r.stderr)
        assert r.returncode in (0, 2), (text, r.returncode, r.stderr)
        outcomes[r.returncode] += 1
        if r.returncode == 0:
            assert output.is_file(), text
        else:
            assert r.stderr.count("\n") == 1 and r.stderr.startswith(f"shadecheck: {path}: "), (text, r.stderr)
            assert not output.exists(), text
        assert sorted(p.name for p in path.parent.iterdir()) == sorted(
            ["tri.obj", path.name] + (["out.exr"] if r.returncode == 0 else [])), "temporary files left"
    assert outcomes[2] > 0
