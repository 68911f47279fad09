"""Validating a rasterizer nobody here wrote: export, compare, external programs, plugin engines."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys

import numpy as np
import pytest

import shadecheck
from shadecheck.scenes.geometry import build_geometry
from shadecheck.validation.cli.main import main
from tests.support import DATA, TESTS, cli, need_fixed_function

pytestmark = pytest.mark.subprocess

MINI = DATA / "mini.toml"
RENDERER = TESTS / "independent_renderer.py"


def independent(export_dir, output, shading, bug=""):
    env = {**os.environ, "SHADECHECK_TEST_BUG": bug}
    subprocess.run([sys.executable, str(RENDERER), str(export_dir), str(output), shading], check=True, env=env)


# --- export ------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "mini"
    assert main(["export", str(MINI), "-o", str(out)]) == 0
    return out


def test_export_writes_the_scene_as_the_reference_sees_it(exported):
    data = json.loads((exported / "scene.json").read_text())
    scene = shadecheck.load_scene(MINI)
    geometry = build_geometry(scene)
    assert data["name"] == "mini" and data["scene_hash"] == scene.source_hash
    cam = data["camera"]
    assert (cam["width"], cam["height"], cam["fov_y"]) == (64, 48, 40.0) and 0 < cam["near"] < cam["far"]
    assert set(data["materials"]["glossy"]) == {"ka", "kd", "ks", "n", "specular_model"}
    assert data["materials"]["glossy"]["specular_model"] == "blinn-phong"
    assert [o["normals"] for o in data["objects"]] == ["flat", "smooth", "flat"]
    assert [l["type"] for l in data["lights"]] == ["point", "directional"]
    assert data["lights"][0]["attenuation"] == [1.0, 0.1, 0.02] and data["raster"]["interpolation"] == "perspective"
    # The meshes are the reference's triangles: float32 exact, with its normals (flat: unshared corners).
    import trimesh

    for i, obj in enumerate(data["objects"]):
        mesh = trimesh.load(exported / obj["mesh"], process=False)
        faces = geometry.faces[geometry.face_object == i]
        expected = geometry.vertices[faces.reshape(-1)]
        assert np.array_equal(np.asarray(mesh.vertices, np.float32)[mesh.faces.reshape(-1)], expected)
        normals = np.asarray(mesh._cache["vertex_normals"], np.float32)[mesh.faces.reshape(-1)]
        assert np.array_equal(normals, geometry.vertex_normals[faces.reshape(-1)])
        if obj["normals"] == "flat":
            assert len(mesh.vertices) == 3 * len(mesh.faces)


def test_the_exported_matrices_put_pixel_centres_where_the_rays_go(exported):
    data = json.loads((exported / "scene.json").read_text())
    scene = shadecheck.load_scene(MINI)
    from shadecheck.shading.camera import PinholeCamera

    camera = PinholeCamera.from_scene(scene.camera)
    w, h = scene.camera.width, scene.camera.height
    px, py = camera.sample_positions(0, w * h, 1, 0)
    points = camera.position + 3.7 * camera.directions(px, py).astype(np.float64)  # any depth along each ray
    clip = np.c_[points, np.ones(len(points))] @ (np.asarray(data["camera"]["projection"])
                                                  @ np.asarray(data["camera"]["view"])).T
    ndc = clip[:, :3] / clip[:, 3:]
    window_x, window_y = (ndc[:, 0] + 1) * w / 2, (ndc[:, 1] + 1) * h / 2  # GL's window, y up
    np.testing.assert_allclose(window_x, px, atol=1e-4)
    np.testing.assert_allclose(window_y, h - py, atol=1e-4)  # reference row 0 is GL's top row
    assert (np.abs(ndc[:, 2]) < 1).all()  # inside near/far


def test_the_glb_has_camera_lights_and_coefficients(exported):
    raw = (exported / "scene.glb").read_bytes()
    length = struct.unpack("<I", raw[12:16])[0]
    tree = json.loads(raw[20:20 + length])
    (camera,) = tree["cameras"]
    assert camera["perspective"]["aspectRatio"] == pytest.approx(64 / 48)
    assert camera["perspective"]["yfov"] == pytest.approx(np.radians(40.0))
    lights = tree["extensions"]["KHR_lights_punctual"]["lights"]
    assert [l["type"] for l in lights] == ["point", "directional"] and "KHR_lights_punctual" in tree["extensionsUsed"]
    extras = [m["extras"] for m in tree["meshes"]]
    assert any(e.get("specular_model") == "blinn-phong" and e["n"] == 40.0 for e in extras)


def test_an_area_light_is_exported_with_its_fixed_sample_points(tmp_path):
    assert main(["export", "cornell", "-o", str(tmp_path / "c"), "--area-samples", "4"]) == 0
    light = json.loads((tmp_path / "c" / "scene.json").read_text())["lights"][0]
    assert light["type"] == "area" and len(light["sample_points"]) == 4
    assert all(np.allclose(p["emitter_normal"], [0, -1, 0]) for p in light["sample_points"])
    total = np.sum([p["intensity"] for p in light["sample_points"]], axis=0)
    np.testing.assert_allclose(total, np.asarray(light["radiance"]) * light["area"])


def test_export_to_an_unwritable_place_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = cli(capsys, "export", MINI, "-o", blocker / "sub")
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err


def test_export_says_what_a_pipeline_cannot_render(tmp_path, capsys):
    # fog: a lamp attenuated by the viewer distance with a two-term attenuation; cornell: an area light.
    code, out, _ = cli(capsys, "export", "fog", "-o", tmp_path / "fog")
    lines = [line for line in out.splitlines() if "cannot render" in line]
    # one line per pipeline that cannot render the scene: every browser or VTK pipeline, for the lamp
    assert code == 0 and sorted(line.split()[1] for line in lines) == ["babylon", "threejs", "vtk"]
    three = next(line for line in lines if line.startswith("export: threejs "))
    assert three.startswith("export: threejs cannot render fog as exported: lights[0]: ")
    assert "distance to the viewer" in three and "[1, 0.08, 0]" in three and "one term" in three
    code, out, _ = cli(capsys, "export", "cornell", "-o", tmp_path / "cornell", "--json")
    assert code == 0 and "Lambertian emitter" in json.loads(out)["cannot_render"]["threejs"]
    code, out, _ = cli(capsys, "export", "spheres", "-o", tmp_path / "spheres", "--json")
    # three.js renders it in every mode; babylon and vtk in every mode they have (no gouraud)
    told = json.loads(out)["cannot_render"]
    assert code == 0 and "threejs" not in told and all("no gouraud mode" in told[e] for e in ("babylon", "vtk"))
    code, out, _ = cli(capsys, "export", "spheres", "-o", tmp_path / "spheres")
    assert code == 0 and "threejs cannot render" not in out


def test_the_export_summary_carries_what_a_pipeline_cannot_render(tmp_path):
    import shadecheck

    summary = shadecheck.export("fog", tmp_path / "fog")
    assert set(summary.cannot_render) == {"threejs", "babylon", "vtk"}
    assert summary.to_dict()["cannot_render"] == summary.cannot_render
    assert "lights[0]" in summary.cannot_render["threejs"]
    lambert = shadecheck.export("spheres", tmp_path / "lambert", profile="threejs-lambert")
    assert lambert.cannot_render["threejs"].startswith("no gouraud mode: MeshLambertMaterial")
    assert set(shadecheck.export("lowpoly", tmp_path / "lowpoly").cannot_render) == {"babylon", "vtk"}  # gouraud


# --- an independent renderer, through compare and --external ------------------------------------------

@pytest.mark.parametrize("shading", ["phong", "gouraud", "flat"])
@pytest.mark.parametrize("suffix", [".exr", ".png"])
def test_an_independent_renderer_reading_only_the_export_passes_compare(exported, tmp_path, capsys, shading, suffix):
    out = tmp_path / f"image{suffix}"
    independent(exported, out, shading)
    code, stdout, err = cli(capsys, "compare", out, MINI, "--shading", shading, "--store", tmp_path / "refs", "--json")
    assert code == 0, stdout + err
    (row,) = json.loads(stdout)["results"]
    assert row["status"] == "pass" and row["comparison"]["approximation"] is not None
    if suffix == ".png":  # its quantization was allowed, nothing else
        assert row["comparison"]["labels"]["quantized"]["bits"] == 8


@pytest.mark.parametrize("bug", ["no-specular", "no-ambient"])
def test_its_planted_bugs_fail_compare(exported, tmp_path, capsys, bug):
    out = tmp_path / "image.png"
    independent(exported, out, "phong", bug)
    code, stdout, _ = cli(capsys, "compare", out, MINI, "--shading", "phong", "--store", tmp_path / "refs")
    assert code == 1 and stdout.startswith("FAIL")


def external(bug="", output="{output}"):
    return f"mini={sys.executable} {RENDERER} {{export}} {output} {{shading}}", {"SHADECHECK_TEST_BUG": bug}


def test_external_programs_run_end_to_end(tmp_path, capsys, monkeypatch):
    spec, env = external(output="{output_png}")
    code, stdout, err = cli(capsys, "validate", MINI, "--external", spec, "--store", tmp_path / "refs",
                            "--report", tmp_path / "report", "--workers", "2", "--json")
    data = json.loads(stdout)
    assert code == 0, [r["message"] for r in data["results"]]
    assert [(r["engine"], r["shading"], r["status"]) for r in data["results"]] == [
        ("mini", m, "pass") for m in ("flat", "gouraud", "phong")]  # only the external ran (no --engines given)
    assert (tmp_path / "report" / "index.html").is_file()


@pytest.mark.parametrize("bug, expected", [
    ("fail", "exited with status 3; stderr: renderer: giving up on purpose"),
    ("nothing", "wrote neither {output} (EXR) nor {output_png} (PNG)"),
    ("sleep", "timed out after 2 s"),
])
def test_a_failing_external_program_is_an_error_row(tmp_path, capsys, monkeypatch, bug, expected):
    spec, env = external(bug)
    monkeypatch.setenv("SHADECHECK_TEST_BUG", bug)
    code, stdout, _ = cli(capsys, "validate", MINI, "--external", spec, "--shading", "phong", "--external-timeout",
                          "2", "--store", tmp_path / "refs", "--no-report", "--workers", "1", "--json")
    (row,) = json.loads(stdout)["results"]
    assert code == 1 and row["status"] == "error" and expected in row["message"]


@pytest.mark.parametrize("text", ["noequals", "=cmd", "bad name=cmd", "x=run {nope}"])
def test_a_bad_external_option_is_one_line(tmp_path, capsys, text):
    code, _, err = cli(capsys, "validate", MINI, "--external", text, "--no-report", "--store", tmp_path)
    assert code == 2 and err.count("\n") == 1 and err.startswith("shadecheck: --external:")


# --- compare: formats, quantization, bad input ----------------------------------------------------------

@pytest.fixture(scope="module")
def gouraud(tmp_path_factory):
    """The numpy rasterizer's Gouraud render of mini and its reference store."""
    folder = tmp_path_factory.mktemp("compare")
    scene = shadecheck.load_scene(MINI)
    return shadecheck.render(scene, engine="raster", shading="gouraud"), folder


def encode8(linear):
    from shadecheck.shading.image_io import srgb_encode

    return (srgb_encode(linear) * 255 + 0.5).astype(np.uint8)


def test_an_exr_with_layers_is_judged_per_term(gouraud, capsys):
    result, folder = gouraud
    result.save(folder / "g.exr")
    code, stdout, _ = cli(capsys, "compare", folder / "g.exr", MINI, "--store", folder / "refs", "--json")
    row = json.loads(stdout)["results"][0]
    assert code == 0 and set(row["comparison"]["terms"]) == {"ambient", "diffuse", "specular"}
    assert row["shading"] == "gouraud"  # read from the file's own header


@pytest.mark.parametrize("fmt", ["png8", "png16", "tiff8", "tiff16", "linear-png16"])
def test_integer_images_pass_with_their_quantization_and_fail_beyond_it(gouraud, capsys, fmt):
    import png
    import tifffile

    from shadecheck.shading.image_io import srgb_encode

    result, folder = gouraud
    linear = np.clip(result.image.beauty, 0, 1)
    bits = 16 if fmt.endswith("16") else 8
    scale = (1 << bits) - 1
    values = linear if fmt.startswith("linear") else srgb_encode(linear)
    codes = (values * scale + 0.5).astype(np.uint16 if bits == 16 else np.uint8)
    path = folder / f"{fmt}.{'tif' if 'tiff' in fmt else 'png'}"
    off = codes.copy()
    off[10:20, 10:30] = np.minimum(off[10:20, 10:30].astype(int) + 2 * (scale // 255), scale)  # two 8-bit codes

    def write(p, c):
        if "tiff" in fmt:
            tifffile.imwrite(p, c)
        else:
            png.from_array(c.reshape(c.shape[0], -1), "RGB" if bits == 8 else "RGB;16").save(p)

    write(path, codes)
    extra = ["--encoding", "linear"] if fmt.startswith("linear") else []
    code, stdout, err = cli(capsys, "compare", path, MINI, "--shading", "gouraud", "--store", folder / "refs", *extra)
    assert code == 0, stdout + err
    write(path, off)
    code, stdout, _ = cli(capsys, "compare", path, MINI, "--shading", "gouraud", "--store", folder / "refs", *extra)
    assert code == 1, stdout


def test_a_jpeg_is_read_and_its_compression_error_counts(gouraud, capsys):
    from PIL import Image

    result, folder = gouraud
    path = folder / "g.jpg"
    Image.fromarray(encode8(np.clip(result.image.beauty, 0, 1))).save(path, quality=100, subsampling=0)
    code, stdout, _ = cli(capsys, "compare", path, MINI, "--shading", "gouraud", "--store", folder / "refs", "--json")
    row = json.loads(stdout)["results"][0]
    assert code in (0, 1) and row["comparison"]["labels"]["quantized"]["bits"] == 8
    assert row["comparison"]["beauty"]["rmse"] < 0.02  # close, but a lossy format is judged as it is


def test_compare_bad_input_is_one_line(gouraud, capsys, tmp_path):
    result, folder = gouraud
    small = folder / "small.png"
    from PIL import Image

    Image.fromarray(np.zeros((10, 12, 3), np.uint8)).save(small)
    (tmp_path / "junk.png").write_bytes(b"not an image")
    for image, message in ((small, "test is 12×10 pixels but the reference is 64×48"),
                           (tmp_path / "junk.png", "cannot read it as PNG"),
                           (tmp_path / "missing.exr", "no such image file"),
                           (tmp_path / "x.bmp", "no such image file")):
        code, _, err = cli(capsys, "compare", image, MINI, "--store", folder / "refs")
        assert code == 2 and err.count("\n") == 1 and message in err and str(image) in err, err


# --- the fixed-function pipeline -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def ff():
    return need_fixed_function()


def test_the_opengl_engine_passes_validate_where_it_can_render(ff, tmp_path):
    names = ["spheres", "lowpoly", "torus", "sun", "highlights", "cornell", "disco", "fog", "mini"]
    run = shadecheck.validate([n if n != "mini" else MINI for n in names], engines=["opengl"],
                              shadings=["flat", "gouraud", "phong"], overrides={"width": 64, "height": 48},
                              store=tmp_path / "refs")
    status = {(r.scene_name, r.task.shading): r for r in run.results}
    for name in ("spheres", "lowpoly", "torus", "sun", "highlights", "mini"):
        for mode in ("flat", "gouraud"):
            assert status[(name, mode)].status == "pass", status[(name, mode)].message
        assert status[(name, "phong")].status == "unavailable" and "lights vertices only" in status[(name, "phong")].message
    assert "GL_MAX_LIGHTS is 8" in status[("cornell", "gouraud")].message  # 16 area samples
    assert "GL_MAX_LIGHTS is 8" in status[("disco", "gouraud")].message  # 40 point lights
    assert "depth cueing" in status[("fog", "gouraud")].message
    # Judged by the conventions its pipeline fixes, which its render states
    r = status[("spheres", "gouraud")]
    assert r.test["settings"]["raster"]["clamp"] == "vertex" and r.test["settings"]["raster"]["highlight"] == "blinn-phong"
    assert r.comparison.beauty.max_error < 1e-4


FF_CONVENTIONS = ["--clamp", "vertex", "--flat", "provoking", "--highlight", "blinn-phong"]


@pytest.mark.parametrize("suffix", [".exr", ".png"])
def test_opengl_images_pass_compare(ff, tmp_path, capsys, suffix):
    for shading in ("gouraud", "flat"):
        out = tmp_path / f"ff-{shading}{suffix}"
        assert main(["render", str(MINI), "--engine", "opengl", "--shading", shading, "-o", str(out)]) == 0
        capsys.readouterr()
        # An EXR says its conventions in its header; a PNG's are stated on the command line.
        extra = FF_CONVENTIONS + ["--shading", shading] if suffix == ".png" else []
        code, stdout, err = cli(capsys, "compare", out, MINI, "--store", tmp_path / "refs", *extra)
        assert code == 0, stdout + err


def _ff_image(scene, shading="gouraud"):
    from shadecheck.validation.engines import render_with

    return render_with("opengl", scene, shading=shading).image.beauty


@pytest.mark.parametrize("mistake", ["missing specular", "moved light", "doubled exponent", "wrong viewer",
                                     "Blinn-Phong judged as Phong"])
def test_planted_mistakes_in_an_opengl_image_fail(ff, tmp_path, mistake):
    from dataclasses import replace

    scene = shadecheck.load_scene(MINI)
    judged = scene.with_overrides(raster={"clamp": "vertex", "flat": "provoking", "highlight": "blinn-phong"})
    if mistake == "missing specular":
        drawn = replace(scene, materials={k: replace(m, ks=(0.0, 0.0, 0.0)) for k, m in scene.materials.items()})
    elif mistake == "moved light":
        light = replace(scene.lights[0], position=(2.3, 3.0, 2.5))
        drawn = replace(scene, lights=(light,) + scene.lights[1:])
    elif mistake == "doubled exponent":
        drawn = replace(scene, materials={k: replace(m, n=min(2 * m.n, 128.0)) for k, m in scene.materials.items()})
    elif mistake == "wrong viewer":
        drawn = scene.with_overrides(raster={"viewer": "infinite"})
    else:
        drawn = scene
        judged = judged.with_overrides(raster={"highlight": "scene"})
    image = _ff_image(drawn)
    result = shadecheck.compare(image, judged, shading="gouraud", store=tmp_path / "refs")
    assert not result.passed, (mistake, result.summary())
    assert shadecheck.compare(_ff_image(scene), judged.with_overrides(raster={"highlight": "blinn-phong"}),
                              shading="gouraud", store=tmp_path / "refs").passed  # the clean image passes


# --- plugin engines --------------------------------------------------------------------------------------

PLUGIN = '''
from shadecheck.validation.engines import render_with


def engine(scene, *, shading=None, local_only=False, threads=None, progress=None):
    """A plugin engine: the numpy rasterizer under another name."""
    result = render_with("raster", scene, shading=shading, progress=progress)
    result.engine = "toyraster"
    return result
'''


@pytest.fixture(scope="module")
def plugin_site(tmp_path_factory):
    """A throwaway package with two shadecheck.engines entry points (one broken), pip-installed into a folder."""
    root = tmp_path_factory.mktemp("plugin")
    pkg = root / "pkg"
    (pkg / "toyplugin").mkdir(parents=True)
    (pkg / "toyplugin" / "__init__.py").write_text(PLUGIN)
    (pkg / "toyplugin" / "broken.py").write_text("import no_such_module_here\n")
    (pkg / "pyproject.toml").write_text(
        '[build-system]\nrequires = ["setuptools>=68"]\nbuild-backend = "setuptools.build_meta"\n'
        '[project]\nname = "toyplugin"\nversion = "0.1"\n'
        '[project.entry-points."shadecheck.engines"]\n'
        'toyraster = "toyplugin:engine"\nbrokenengine = "toyplugin.broken:engine"\n'
        '[tool.setuptools]\npackages = ["toyplugin"]\n')
    site = root / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--target", str(site), str(pkg)], check=True, capture_output=True)
    return site


def run_with(site, *args):
    env = {**os.environ, "PYTHONPATH": str(site) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-m", "shadecheck", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=300)


def test_a_plugin_engine_is_found_listed_and_validated(plugin_site, tmp_path):
    doctor = run_with(plugin_site, "doctor")
    assert "ok   engine toyraster" in doctor.stdout and "plugin toyplugin" in doctor.stdout
    assert "MISSING engine brokenengine" in doctor.stdout and "no_such_module_here" in doctor.stdout
    run = run_with(plugin_site, "validate", MINI, "--engines", "toyraster,brokenengine,raster", "--shading", "phong",
                   "--store", tmp_path / "refs", "--no-report", "--workers", "1")
    rows = {line.split()[2]: line.split()[0] for line in run.stdout.splitlines() if line.startswith(("PASS", "UNAV"))}
    assert rows == {"toyraster": "PASS", "brokenengine": "UNAVAILABLE", "raster": "PASS"}, run.stdout + run.stderr
    assert run.returncode == 0  # an unavailable plugin never breaks the others
