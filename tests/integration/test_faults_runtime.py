"""Faults and hostile input, round two (issue #28, items 10-18): caps, types, depth, the environment, stops.

Each test holds one promise of docs/faults-runtime.md: a count over its cap, a list where a name belongs, a
file nested thousands deep, a path thousands of folders long, a bad environment variable, a page that fails,
Ctrl-C, a scheduler address that is not TCP, a one-pixel image, Mitsuba's log and the messages that name
the option the user gave. Bad input is one line and exit 2, never a traceback.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import skip_optional
from tests.integration.test_faults import FAST, cli, fill, one_line, run, small_tmpfs, write_scene

pytestmark = pytest.mark.subprocess


# --- 10. counts have caps, refused with one line before anything runs ----------------------------------

@pytest.mark.parametrize("args, expected", [
    (("crosscheck", "spheres", "--seeds", "1000000000"), "--seeds: expected an integer from 2 to 256"),
    (("crosscheck", "spheres", "--spp", "1000000000"), "--spp: expected an integer from 1 to 4096"),
    (("crosscheck", "spheres", "--raytrace-spp", "1000000000"), "--raytrace-spp: expected an integer from 1 to 4096"),
    (("validate", "spheres", "--turntable", "1000000"), "--turntable: expected an integer from 2 to 360"),
    (("validate", "spheres", "--crosscheck", "--crosscheck-spp", "1000000000"),
     "--crosscheck-spp: expected an integer from 1 to 4096"),
    (("validate", "spheres", "--external-timeout", "inf"), "--external-timeout: expected seconds > 0 and ≤ 86400"),
    (("validate", "spheres", "--external-timeout", "nan"), "--external-timeout: expected seconds > 0 and ≤ 86400"),
    (("validate", "spheres", "--external-timeout", "1e300"), "--external-timeout: expected seconds > 0 and ≤ 86400"),
])
def test_counts_over_their_caps_are_one_line_naming_the_option(tmp_path, capsys, args, expected):
    store = tmp_path / "refs"
    extra = ("--no-report", "--store", store, *FAST) if args[0] == "validate" else ()
    code, out, err = cli(capsys, *args, *extra)
    assert code == 2 and one_line(err) and err.startswith(f"shadecheck: {expected}"), err
    assert out == "" and not store.exists()


def test_the_api_holds_the_same_caps():
    import shadecheck
    from shadecheck.validation.engines import InvalidArgument

    for kwargs, argument in (({"seeds": 10**9}, "seeds"), ({"spp": 10**9}, "spp"),
                             ({"raytrace_spp": 10**9}, "raytrace_spp"), ({"seeds": True}, "seeds")):
        with pytest.raises(InvalidArgument) as exc:
            shadecheck.crosscheck("spheres", **kwargs)
        assert exc.value.argument == argument
    for kwargs, argument in (({"turntable": 10**6}, "turntable"), ({"crosscheck_spp": 10**9}, "crosscheck_spp"),
                             ({"external_timeout": float("inf")}, "external_timeout")):
        with pytest.raises(InvalidArgument) as exc:
            shadecheck.validate(["spheres"], engines=["raster"], **kwargs)
        assert exc.value.argument == argument


# --- 11. a list or a table where a name belongs ---------------------------------------------------------

@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("export") / "spheres"
    assert run("export", "spheres", "-o", out).returncode == 0
    return out


def damaged_export(exported: Path, folder: Path, change) -> Path:
    shutil.copytree(exported, folder)
    data = json.loads((folder / "scene.json").read_text())
    change(data)
    (folder / "scene.json").write_text(json.dumps(data))
    return folder


@pytest.mark.parametrize("value", [["point"], {"a": 1}])
@pytest.mark.parametrize("where", ["lights[0].type", "depth_cue.mode"])
def test_a_list_or_table_as_a_name_in_scene_json_is_one_line(exported, tmp_path, capsys, where, value):
    def change(data):
        if where == "lights[0].type":
            data["lights"][0]["type"] = value
        else:
            data["depth_cue"] = {"mode": value, "color": [0, 0, 0], "near": 1.0, "far": 9.0}

    folder = damaged_export(exported, tmp_path / "x", change)
    code, _, err = cli(capsys, "render", folder, "-o", tmp_path / "x.exr")
    assert code == 2 and one_line(err) and f"scene.json: {where}: expected one of" in err, err


def test_the_choice_check_takes_no_unhashable_value():
    from shadecheck.scenes.checks import _Reader
    from shadecheck.scenes.errors import SceneError

    with pytest.raises(SceneError, match="expected one of 'a', 'b', got \\[1\\]"):
        _Reader("f.toml").choice([1], "x", {"a": None, "b": None})  # a dict of names: a lookup, not a scan


# --- 12. thousands of levels of nesting; paths thousands of folders deep ----------------------------------

@pytest.mark.parametrize("name, text", [
    ("deep.toml", "a = " + "[" * 5000 + "]" * 5000 + "\n"),
    ("deep2.toml", 'name = "x"\n[camera]\nposition = [0, 0, 1]\nlook_at = [0, 0, 0]\n[validation]\nx = '
     + "[" * 900 + "]" * 900 + "\n"),
    ("deep.json", '{"format": "shadecheck scene", "camera": ' + "[" * 100000 + "]" * 100000 + "}"),
])
def test_nesting_thousands_deep_is_one_line_naming_the_file(tmp_path, capsys, name, text):
    path = tmp_path / name
    path.write_text(text)
    code, _, err = cli(capsys, "render", path, "-o", tmp_path / "x.exr")
    assert code == 2 and one_line(err) and err == f"shadecheck: {path}: nested too deeply (arrays or " \
        f"{'objects' if name.endswith('json') else 'tables'} thousands of levels deep; a scene needs a few)\n", err


def deep(tmp_path: Path, levels: int = 1500, name: str = "d") -> Path:
    return tmp_path.joinpath(*[name] * levels)


def remove_tree(top: Path) -> None:
    """``shutil.rmtree`` without recursion (it recurses per level: pytest's clean-up of 1,500 levels would not)."""
    stack = [top]
    while stack:
        folder = stack[-1]
        children = [Path(e.path) for e in os.scandir(folder) if e.is_dir(follow_symlinks=False)]
        if children:
            stack.extend(children)
            continue
        for e in os.scandir(folder):
            os.unlink(e.path)
        os.rmdir(folder)
        stack.pop()


def test_an_output_1500_folders_deep_is_written(tmp_path, capsys):
    out = deep(tmp_path) / "export"  # about 3,000 bytes: within PATH_MAX, but 1,500 recursive mkdir calls
    try:
        code, _, err = cli(capsys, "export", write_scene(tmp_path), "-o", out)
        assert code == 0 and (out / "scene.json").is_file(), err[-400:]
    finally:
        if (tmp_path / "d").exists():
            remove_tree(tmp_path / "d")


@pytest.mark.parametrize("option", ["--report", "-o", "--store"])
def test_an_output_path_too_long_for_the_system_is_one_line_and_makes_nothing(tmp_path, capsys, option):
    scene = write_scene(tmp_path / "scene")
    target = deep(tmp_path, name="dd") / "out"  # about 4,500 bytes: over PATH_MAX
    if option == "-o":
        args = ("export", scene, "-o", target)
    elif option == "--report":
        args = ("validate", scene, *FAST, "--store", tmp_path / "refs", "--report", target)
    else:
        args = ("validate", scene, *FAST, "--no-report", "--store", target)
    code, out, err = cli(capsys, *args)
    assert code == 2 and one_line(err) and "File name too long" in err and "Traceback" not in err, err[-600:]
    assert len(err) < 600 and not (tmp_path / "dd").exists()


# --- 18. messages that name what the user gave ------------------------------------------------------------

def test_a_bad_mesh_in_an_export_names_the_field_as_scene_json_spells_it(exported, tmp_path, capsys):
    folder = tmp_path / "x"
    shutil.copytree(exported, folder)
    (folder / "meshes" / "00_plane.ply").write_bytes(b"garbage")
    for command in (("render", folder, "-o", tmp_path / "x.exr"),
                    ("validate", folder, *FAST, "--no-report", "--store", tmp_path / "refs")):
        code, _, err = cli(capsys, *command)
        assert code == 2 and one_line(err) and "scene.json: objects[0].mesh: cannot load mesh" in err, err


@contextlib.contextmanager
def read_only_mount(path: Path):
    """A read-only tmpfs at ``path`` (root only: root writes through chmod); skips where none can be mounted."""
    path.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(path)], capture_output=True,
                          text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a read-only tmpfs here ({proc.stderr.strip() or 'not root'})")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_export_on_a_read_only_disk_names_the_output_folder(tmp_path, capsys):
    scene = write_scene(tmp_path)
    with read_only_mount(tmp_path / "ro") as ro:
        code, _, err = cli(capsys, "export", scene, "-o", ro / "out")
    assert code == 2 and one_line(err), err
    assert err == f"shadecheck: {ro / 'out'}: cannot export here: Read-only file system\n", err


def test_export_on_a_full_disk_names_the_file(tmp_path, capsys):
    scene = write_scene(tmp_path)
    with small_tmpfs(tmp_path / "full", size="48k") as full:
        fill(full, leave_bytes=8 << 10)
        code, _, err = cli(capsys, "export", scene, "-o", full / "out")
        left = sorted(os.listdir(full))
    assert code == 2 and one_line(err) and "No space left on device" in err, err
    named = err.removeprefix("shadecheck: ").split(": ")[0]
    assert named.startswith(str(full / "out") + "/") and Path(named).suffix in (".ply", ".glb", ".json"), err
    assert left == ["ballast"]  # nothing half-written is left


# --- 17. Mitsuba's log goes to stderr: crosscheck --json stays JSON ----------------------------------------

NOISY_MITSUBA = """
import sys
import mitsuba as mi
from shadecheck.validation.groundtruth import mitsuba_engine
plain = mitsuba_engine.render_diffuse

def render_diffuse(loaded, seed):  # a WARN as Mitsuba logs it (a degenerate mesh, an odd film) on every render
    mi.Log(mi.LogLevel.Warn, "planted warning")
    return plain(loaded, seed)

mitsuba_engine.render_diffuse = render_diffuse
from shadecheck.validation.cli.main import main
sys.exit(main(sys.argv[1:]))
"""


def test_mitsuba_warnings_never_reach_stdout(tmp_path):
    try:
        from shadecheck.validation.groundtruth.mitsuba_variant import choose_variant

        choose_variant()
    except ImportError as exc:
        skip_optional(f"Mitsuba cannot run here: {exc}")
    proc = subprocess.run([sys.executable, "-c", NOISY_MITSUBA, "crosscheck", "spheres", "--json", "--seeds", "2",
                           "--spp", "4", "--raytrace-spp", "1", "--width", "16", "--height", "12"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode in (0, 1), proc.stderr[-800:]
    assert json.loads(proc.stdout)["scene"] == "spheres"  # stdout is the one JSON object and nothing else
    assert "planted warning" in proc.stderr and "\x1b[" not in proc.stdout


# --- 16. images one pixel wide or tall -------------------------------------------------------------------

@pytest.mark.parametrize("size", [("--height", "1"), ("--width", "1")])
def test_validate_a_one_pixel_image_gives_verdicts(tmp_path, capsys, size):
    scene = write_scene(tmp_path)
    code, out, err = cli(capsys, "validate", scene, "--engines", "raster", "--shading", "phong,flat", *size,
                         "--no-report", "--store", tmp_path / "refs", "--json")
    data = json.loads(out)
    assert code == 0 and [r["status"] for r in data["results"]] == ["pass", "pass"], err
    assert all("FLIP needs images of at least 2×2" in r["comparison"]["labels"]["flip"] for r in data["results"])


def test_compare_a_one_pixel_row_skips_flip_and_says_so(tmp_path, capsys):
    import numpy as np

    import shadecheck

    scene = write_scene(tmp_path)
    image = tmp_path / "row.exr"
    assert cli(capsys, "render", scene, "--engine", "raster", "--height", "1", "-o", image)[0] == 0
    code, out, err = cli(capsys, "compare", image, scene, "--height", "1", "--store", tmp_path / "refs")
    assert code == 0 and "Traceback" not in err and out.startswith("PASS"), err
    column = shadecheck.load_scene(scene, width=1)  # one column through the ball
    dark = np.asarray(shadecheck.render(column, "raster").image.beauty) * 0.5  # failing: a verdict that shows FLIP
    result = shadecheck.compare(dark, column, shading="phong", store=tmp_path / "refs")
    assert not result.passed and result.beauty.flip_mean is None
    assert "FLIP not computed: FLIP needs images of at least 2×2 pixels, this one is 1×36" in result.summary()


# --- 15. a scheduler address that is not tcp:// -------------------------------------------------------------

def closed_port() -> int:
    import socket

    with socket.socket() as s:  # bound, never listening: connecting is refused at once
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("scheme, expected", [
    ("tls", "cannot reach the Dask scheduler at tls://127.0.0.1:{port}: Connection refused"),
    ("ws", "cannot reach the Dask scheduler at ws://127.0.0.1:{port}: Connection refused"),
    ("inproc", "an in-process scheduler lives inside one Python process"),
    ("ucx", "UCX comms are not supported"),
    ("gopher", "unknown scheme"),
])
def test_a_scheduler_address_that_is_not_tcp_is_one_line_and_nothing_after(tmp_path, scheme, expected):
    pytest.importorskip("distributed")
    port = closed_port()
    proc = run("validate", write_scene(tmp_path), *FAST, "--no-report", "--store", tmp_path / "refs",
               "--scheduler", f"{scheme}://127.0.0.1:{port}", timeout=120)
    assert proc.returncode == 2 and one_line(proc.stderr), proc.stderr[-1500:]
    assert proc.stderr.startswith("shadecheck: --scheduler: ") and expected.format(port=port) in proc.stderr
    assert "Exception ignored" not in proc.stderr and not (tmp_path / "refs").exists()


# --- 13. the three.js engine: its settings checked, its page failures one line ------------------------------

@pytest.mark.parametrize("value", ["abc", "-1", "nan", "inf", "0", "1e9"])
def test_a_bad_threejs_timeout_is_one_line_naming_the_variable(tmp_path, capsys, monkeypatch, value):
    monkeypatch.setenv("SHADECHECK_THREEJS_TIMEOUT", value)
    code, _, err = cli(capsys, "render", write_scene(tmp_path), "--engine", "threejs", "-o", tmp_path / "x.exr")
    assert code == 2 and err == ("shadecheck: SHADECHECK_THREEJS_TIMEOUT: expected seconds > 0 and ≤ 3600, "
                                 f"got {value!r}\n"), err


def test_a_bad_planted_mistake_is_one_line_naming_the_variable(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SHADECHECK_THREEJS_MISTAKE", "bogus")
    code, _, err = cli(capsys, "render", write_scene(tmp_path), "--engine", "threejs", "-o", tmp_path / "x.exr")
    assert code == 2 and one_line(err) and err.startswith("shadecheck: SHADECHECK_THREEJS_MISTAKE: expected one of")


def threejs_here():
    from shadecheck.validation.interop.threejs import browser

    reason = browser.missing()
    if reason is not None:
        skip_optional(f"threejs engine unavailable: {reason}")
    return browser


def test_a_page_that_times_out_is_one_line(tmp_path):
    threejs_here()
    proc = run("render", write_scene(tmp_path), "--engine", "threejs", "-o", tmp_path / "x.exr",
               env={"SHADECHECK_THREEJS_TIMEOUT": "0.01"})
    assert proc.returncode == 1 and one_line(proc.stderr), proc.stderr[-1500:]
    assert proc.stderr == "shadecheck: render failed: the three.js page did not finish within 0.01 s\n"
    assert not (tmp_path / "x.exr").exists()


def test_a_broken_three_dir_is_one_line_at_once(tmp_path):
    browser = threejs_here()
    broken = tmp_path / "three"
    shutil.copytree(browser.three_dir(), broken)
    (broken / "build" / "three.module.js").write_text("this is not JavaScript (((\n")
    proc = run("render", write_scene(tmp_path), "--engine", "threejs", "-o", tmp_path / "x.exr",
               env={"SHADECHECK_THREE_DIR": str(broken)}, timeout=100)  # not the page's 120 s
    assert proc.returncode == 1 and one_line(proc.stderr), proc.stderr[-1500:]
    assert proc.stderr.startswith(f"shadecheck: render failed: the three.js page failed to start (is {broken} ")


# --- 14. Ctrl-C: never lost, and a stuck three.js render stops in seconds ------------------------------------

SIGINT_AT_EXIT = """
import atexit, os, signal, sys, time
from shadecheck.validation.cli.main import main
sys.argv = ["shadecheck", "scenes"]
code = main()
# A SIGINT that lands while the process winds down (a worker pool or a thread joined at exit): the
# command has finished, the user pressed Ctrl-C before the process ended.
atexit.register(lambda: (os.kill(os.getpid(), signal.SIGINT), time.sleep(0.2)))
sys.exit(code)
"""


def test_a_sigint_during_the_exit_is_status_130():
    proc = subprocess.run([sys.executable, "-c", SIGINT_AT_EXIT], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 130, (proc.returncode, proc.stderr[-800:])
    assert proc.stderr.endswith("shadecheck: interrupted\n") and "Traceback" not in proc.stderr
    assert "spheres" in proc.stdout  # the command's own output is kept


SWALLOWED = """
import sys
from shadecheck.validation.cli import main as cli
import shadecheck

def list_scenes(**kwargs):  # a library call that catches Ctrl-C and carries on (as a pool's shutdown may)
    import os, signal
    try:
        os.kill(os.getpid(), signal.SIGINT)
        import time; time.sleep(1)
    except KeyboardInterrupt:
        pass
    return []

shadecheck.list_scenes = list_scenes
sys.argv = ["shadecheck", "scenes"]
sys.exit(cli.main())
"""


def test_a_sigint_swallowed_below_the_command_is_still_status_130():
    proc = subprocess.run([sys.executable, "-c", SWALLOWED], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 130, (proc.returncode, proc.stdout[-300:], proc.stderr[-800:])
    assert "shadecheck: interrupted" in proc.stderr and "Traceback" not in proc.stderr


def test_ctrl_c_during_a_stuck_threejs_page_stops_in_seconds(tmp_path):
    import signal

    psutil = pytest.importorskip("psutil")
    browser = threejs_here()
    stuck = tmp_path / "three"
    shutil.copytree(browser.three_dir(), stuck)
    (stuck / "build" / "three.module.js").write_text("while (true) {}\n")  # the page never gets ready
    proc = subprocess.Popen([sys.executable, "-m", "shadecheck", "render", str(write_scene(tmp_path)), "--engine",
                             "threejs", "-o", str(tmp_path / "x.exr")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "SHADECHECK_THREE_DIR": str(stuck), "SHADECHECK_THREEJS_TIMEOUT": "600"})
    try:
        me = psutil.Process(proc.pid)
        for _ in range(600):  # the stated point: Chromium is running the stuck page
            if any("chrom" in c.name().lower() for c in me.children(recursive=True)):
                break
            psutil.wait_procs([me], timeout=0.2)
        else:
            pytest.fail("Chromium never started")
        children = me.children(recursive=True)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)  # was 35-60 s: two 30 s joins of the stuck browser thread
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err, err[-800:]
    _, alive = psutil.wait_procs(children, timeout=10)
    assert not [c for c in alive if c.status() != psutil.STATUS_ZOMBIE], alive
