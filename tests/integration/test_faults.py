"""Faults and hostile input (issue #20): nothing lost, nothing run, nothing left hanging.

A full disk (a small tmpfs where root may mount one, else an injected ENOSPC), kill -9 of the
``validate`` parent with a check for orphans, a server on loopback that is not Dask, hostile names
through ``--external``, damaged references, NaN in test images, limits on overrides, clear lines.
Nothing here touches any address but 127.0.0.1, and every process a test starts is gone at its end.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from shadecheck.validation.cli.main import main
from tests.support import cli

pytestmark = pytest.mark.subprocess

SCENE = """
name = "{name}"
[camera]
position = [0.0, 1.2, 4.0]
look_at = [0.0, 0.4, 0.0]
width = 48
height = 36
[ambient]
intensity = 0.1
[materials.ball]
ka = 0.2
kd = [0.8, 0.3, 0.2]
ks = 0.5
n = 20.0
[[objects]]
shape = "sphere"
radius = 0.6
subdivisions = 1
translate = [0.0, 0.6, 0.0]
material = "ball"
[[lights]]
type = "point"
position = [2.0, 3.0, 2.5]
intensity = {intensity}
shadows = false
"""
FAST = ("--engines", "raster", "--shading", "phong")


def write_scene(folder: Path, name: str = "small", intensity: float = 1.0, file: str = "scene.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / file
    path.write_text(SCENE.format(name=name.replace("\\", "\\\\").replace('"', '\\"'), intensity=intensity))
    return path


def run(*args, cwd=None, timeout=180, env=None):
    return subprocess.run([sys.executable, "-m", "shadecheck", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout, env={**os.environ, **(env or {})})


def one_line(err: str) -> bool:
    return err.count("\n") == 1 and "Traceback" not in err


@contextlib.contextmanager
def small_tmpfs(path: Path, size: str = "160k"):
    """A tmpfs of ``size`` at ``path`` (root only); skips where it cannot be mounted."""
    path.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({proc.stderr.strip() or 'not root'}): the injected ENOSPC "
                    "tests cover a full disk instead")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def fill(folder: Path, leave_bytes: int = 0) -> None:
    """Fill the file system of ``folder`` up to ``leave_bytes`` free."""
    st = os.statvfs(folder)
    free = st.f_bavail * st.f_frsize - leave_bytes
    if free > 0:
        with open(folder / "ballast", "wb") as f:
            with contextlib.suppress(OSError):
                f.write(b"\0" * free)


# --- 1. export never deletes a user's files; -o . works ---------------------------------------------------

def test_export_refuses_a_folder_holding_other_files_and_keeps_them(tmp_path, capsys):
    scene = write_scene(tmp_path)
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "thesis.txt").write_text("three years of work")
    code, _, err = cli(capsys, "export", scene, "-o", out)
    assert code == 2 and one_line(err) and "not empty and is not a previous export" in err and "thesis.txt" in err
    assert (out / "thesis.txt").read_text() == "three years of work" and sorted(os.listdir(out)) == ["thesis.txt"]
    code, _, err = cli(capsys, "export", scene, "-o", out / "thesis.txt")  # a file in the way
    assert code == 2 and one_line(err) and "is not a folder" in err


def test_export_into_the_working_folder_works_and_repeats(tmp_path, capsys, monkeypatch):
    scene = write_scene(tmp_path / "scene")
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    for _ in range(2):  # the second time it replaces its own previous export
        code, out, err = cli(capsys, "export", scene, "-o", ".")
        assert code == 0, err
        assert sorted(os.listdir(here)) == ["meshes", "scene.glb", "scene.json"]
    assert Path.cwd() == here and here.is_dir()


# --- 2. the report: checked first, staged, the JSON summary whatever happens -------------------------------

def test_a_report_path_that_is_a_file_is_refused_before_any_work(tmp_path, capsys):
    scene = write_scene(tmp_path)
    (tmp_path / "notadir").write_text("x")
    code, out, err = cli(capsys, "validate", scene, *FAST, "--report", tmp_path / "notadir",
                         "--store", tmp_path / "refs", "--json")
    assert code == 2 and one_line(err) and "--report" in err and "is not a folder" in err
    assert not (tmp_path / "refs").exists()  # nothing was rendered


def test_compare_checks_its_report_folder_first_and_stages_it(tmp_path, capsys):
    scene = write_scene(tmp_path)
    assert cli(capsys, "render", scene, "--engine", "raster", "--shading", "phong", "-o", tmp_path / "t.exr")[0] == 0
    (tmp_path / "notadir").write_text("x")
    args = ("compare", tmp_path / "t.exr", scene, "--shading", "phong", "--store", tmp_path / "refs", "--json")
    code, out, err = cli(capsys, *args, "--report", tmp_path / "notadir")
    assert code == 2 and out == "" and one_line(err) and "--report" in err and not (tmp_path / "refs").exists()
    code, out, err = cli(capsys, *args, "--report", tmp_path / "report")
    assert code == 0 and json.loads(out)["report"] == str(tmp_path / "report" / "index.html")
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_a_report_folder_holding_other_files_is_refused(tmp_path, capsys):
    scene = write_scene(tmp_path)
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    code, _, err = cli(capsys, "validate", scene, *FAST, "--report", tmp_path / "mine", "--store", tmp_path / "r")
    assert code == 2 and one_line(err) and "not a previous report" in err
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep" and not (tmp_path / "r").exists()


def test_a_read_only_report_parent_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    import tempfile

    scene = write_scene(tmp_path)
    real = tempfile.mkdtemp

    def read_only(*args, dir=None, **kwargs):  # as root, a chmod does not stop us: inject EROFS
        if dir is not None and Path(dir) == tmp_path / "ro":
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(dir))
        return real(*args, dir=dir, **kwargs)

    monkeypatch.setattr(tempfile, "mkdtemp", read_only)
    (tmp_path / "ro").mkdir()
    code, _, err = cli(capsys, "validate", scene, *FAST, "--report", tmp_path / "ro" / "report",
                       "--store", tmp_path / "refs")
    assert code == 2 and one_line(err) and "Read-only file system" in err
    assert not (tmp_path / "refs").exists()


def test_a_report_that_cannot_be_written_keeps_the_old_one_and_prints_the_summary(tmp_path, capsys, monkeypatch):
    scene = write_scene(tmp_path)
    report = tmp_path / "report"
    args = ("validate", scene, *FAST, "--report", report, "--store", tmp_path / "refs", "--json", "--workers", "1")
    assert cli(capsys, *args)[0] == 0
    before = {p.relative_to(report): p.read_bytes() for p in report.rglob("*") if p.is_file()}
    from shadecheck.validation.report import html

    def full_disk(path, write):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(html, "atomic_write", full_disk)
    code, out, err = cli(capsys, *args)
    data = json.loads(out)  # every result, although the report failed
    assert code == 2 and data["counts"]["pass"] == 1 and "No space left on device" in data["report_error"]
    assert err.strip().splitlines()[-1].startswith("shadecheck: could not write the report: ")
    after = {p.relative_to(report): p.read_bytes() for p in report.rglob("*") if p.is_file()}
    assert after == before  # the previous report, whole and unmixed
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".report")] == []  # no staging left


def test_a_full_disk_under_the_report_leaves_the_previous_one_whole(tmp_path):
    scene = write_scene(tmp_path)
    with small_tmpfs(tmp_path / "disk", "400k") as disk:
        report = disk / "report"
        args = ("validate", scene, *FAST, "--report", report, "--store", tmp_path / "refs", "--json")
        first = run(*args)
        assert first.returncode == 0, first.stderr
        before = {p.relative_to(report): p.read_bytes() for p in report.rglob("*") if p.is_file()}
        fill(disk, leave_bytes=4096)
        proc = run(*args[:2], "--engines", "raster,gl", "--shading", "flat,gouraud,phong", *args[6:])
        data = json.loads(proc.stdout)
        assert proc.returncode == 2 and data["counts"]["error"] == 0 and "report_error" in data
        assert "No space left on device" in proc.stderr.splitlines()[-1] and "Traceback" not in proc.stderr
        assert {p.relative_to(report): p.read_bytes() for p in report.rglob("*") if p.is_file()} == before
        assert sorted(p.name for p in disk.iterdir()) == ["ballast", "report"]


# --- 3. hostile names through --external: nothing is ever run by a shell --------------------------------

RECORDER = """
import json, sys
json.dump(sys.argv[1:], open(sys.argv[1], "w"))
sys.exit(3)
"""


def hostile(tmp_path: Path) -> list[str]:
    marker = tmp_path / "PWNED"
    return [f"$(touch {marker})", f"`touch {marker}`", f"'; touch {marker}; '", f'"; touch {marker}; "',
            f"x\" '$(touch {marker})' \"", f"a b\t$HOME;|&<>*?{{}}"]


@pytest.mark.parametrize("index", range(6))
def test_hostile_names_in_every_placeholder_quoted_or_not_stay_one_argument(tmp_path, capsys, monkeypatch, index):
    name = hostile(tmp_path)[index]
    scene = write_scene(tmp_path / "scene", name=name)
    recorder = tmp_path / "recorder.py"
    recorder.write_text(RECORDER)
    log = tmp_path / "argv.json"
    # {export} and {output} live under TMPDIR: give that a hostile name too.
    tmp = tmp_path / f"tmp {name.replace('/', '_')}"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)
    words = ["{scene}", '"{scene}"', "'{scene}'", "{export}", '"{output}"', "'{output_png}'", "{shading}",
             "{width}x{height}", "pre-{scene}-post"]
    command = f"mine={sys.executable} {recorder} {log} " + " ".join(words)
    code, out, _ = cli(capsys, "validate", scene, "--external", command, "--shading", "phong", "--no-report",
                       "--store", tmp_path / "refs", "--workers", "1", "--json")
    (row,) = json.loads(out)["results"]
    assert row["status"] == "error" and "exited with status 3" in row["message"]
    argv = json.loads(log.read_text())
    assert argv[0] == str(log) and argv[1:4] == [name, name, name]
    assert Path(argv[4]).name == "export" and argv[4].startswith(str(tmp))
    assert Path(argv[5]).name == "output.exr" and Path(argv[6]).name == "output.png"
    assert argv[7:] == ["phong", "48x36", f"pre-{name}-post"]
    assert not (tmp_path / "PWNED").exists()


def test_the_argument_vector_is_split_before_substitution():
    from shadecheck.validation.interop.external import command_argv, parse_external

    assert command_argv("""prog "{scene}" '{scene}' {scene} a{{b}}""", {"scene": "$(x) 'y' \"z\""}) == [
        "prog", "$(x) 'y' \"z\"", "$(x) 'y' \"z\"", "$(x) 'y' \"z\"", "a{b}"]
    with pytest.raises(ValueError, match="cannot split"):
        parse_external("""mine=prog "{scene}""")  # an unclosed quote


# --- 4. a TCP service that is not Dask ------------------------------------------------------------------

@contextlib.contextmanager
def loopback_server(greeting: bytes | None):
    """A TCP server on 127.0.0.1 that sends ``greeting`` to each connection (None: nothing, like HTTP)."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    server.settimeout(0.2)
    stop = threading.Event()
    held = []

    def serve():
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            held.append(conn)
            if greeting is not None:
                with contextlib.suppress(OSError):
                    conn.sendall(greeting)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    finally:
        stop.set()
        thread.join(2)
        for c in held:
            c.close()
        server.close()


@pytest.mark.parametrize("greeting, expected", [
    (None, "sent no Dask handshake"),
    (b"HTTP/1.0 200 OK\r\n\r\n" + b"\xff" * 64, "bytes that are not Dask's protocol"),
    (b"\xff" * 16, "bytes that are not Dask's protocol"),  # a length prefix of 2^64: no 3 EiB allocation
])
def test_a_server_that_is_not_dask_is_one_line_within_seconds(tmp_path, greeting, expected):
    pytest.importorskip("distributed")
    scene = write_scene(tmp_path)
    with loopback_server(greeting) as address:
        t0 = time.monotonic()
        proc = run("validate", scene, *FAST, "--no-report", "--store", tmp_path / "refs", "--scheduler", address,
                   timeout=60)
        seconds = time.monotonic() - t0
    assert proc.returncode == 2 and one_line(proc.stderr) and expected in proc.stderr, proc.stderr
    assert "Exception ignored" not in proc.stderr and seconds < 20


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:notaport", "tcp://:8786", "127.0.0.1"])
def test_a_malformed_scheduler_address_is_one_line_at_once(tmp_path, address):
    pytest.importorskip("distributed")
    scene = write_scene(tmp_path)
    t0 = time.monotonic()
    proc = run("validate", scene, *FAST, "--no-report", "--store", tmp_path / "refs", "--scheduler", address)
    assert proc.returncode == 2 and one_line(proc.stderr) and "malformed scheduler address" in proc.stderr
    assert "Exception ignored" not in proc.stderr and time.monotonic() - t0 < 20


# --- 5. a timed-out external program takes its whole process group with it ------------------------------

SPAWNER = """
import subprocess, sys, time
child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
open(sys.argv[1], "w").write(str(child.pid))
time.sleep(120)
"""


def test_a_timed_out_external_program_leaves_no_process_behind(tmp_path, capsys):
    psutil = pytest.importorskip("psutil")
    scene = write_scene(tmp_path)
    spawner = tmp_path / "spawner.py"
    spawner.write_text(SPAWNER)
    pid_file = tmp_path / "child.pid"
    code, out, _ = cli(capsys, "validate", scene, "--external", f"slow={sys.executable} {spawner} {pid_file}",
                       "--external-timeout", "2", "--shading", "phong", "--no-report", "--store", tmp_path / "r",
                       "--workers", "1", "--json")
    (row,) = json.loads(out)["results"]
    assert row["status"] == "error" and "timed out after 2 s" in row["message"]
    child = int(pid_file.read_text())
    deadline = time.monotonic() + 5
    while psutil.pid_exists(child) and psutil.Process(child).status() != psutil.STATUS_ZOMBIE:
        if time.monotonic() > deadline:
            os.kill(child, signal.SIGKILL)
            pytest.fail("the external program's own child outlived the timeout")
        time.sleep(0.1)


def test_external_programs_still_running_at_exit_are_killed(tmp_path):
    psutil = pytest.importorskip("psutil")
    code = f"""
import sys, threading, time
from shadecheck.validation.interop import external
t = threading.Thread(target=external.run_group, args=([sys.executable, {str(tmp_path / 'spawner.py')!r},
                     {str(tmp_path / 'child.pid')!r}],), kwargs={{"cwd": ".", "timeout": 120}}, daemon=True)
t.start()
import os
while not os.path.exists({str(tmp_path / 'child.pid')!r}): time.sleep(0.05)
time.sleep(0.2)
"""  # the interpreter exits while the program runs: atexit kills its group
    (tmp_path / "spawner.py").write_text(SPAWNER)
    subprocess.run([sys.executable, "-c", code], timeout=60, check=True)
    child = int((tmp_path / "child.pid").read_text())
    deadline = time.monotonic() + 5
    while psutil.pid_exists(child) and psutil.Process(child).status() != psutil.STATUS_ZOMBIE:
        if time.monotonic() > deadline:
            os.kill(child, signal.SIGKILL)
            pytest.fail("a program started by --external outlived our process")
        time.sleep(0.1)


# --- 6. kill -9 of the validate parent: no orphans ------------------------------------------------------

def test_kill_9_of_the_validate_parent_leaves_no_orphans(tmp_path):
    psutil = pytest.importorskip("psutil")
    scene = write_scene(tmp_path)
    slow = write_scene(tmp_path / "slow", name="slow")
    slow.write_text(slow.read_text().replace("width = 48", "width = 480").replace("height = 36", "height = 360"))
    proc = subprocess.Popen([sys.executable, "-m", "shadecheck", "validate", str(scene), str(slow), "--engines",
                             "raster", "--spp", "16", "--workers", "2", "--no-report", "--store",
                             str(tmp_path / "refs")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    parent = psutil.Process(proc.pid)
    family: list = []
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:  # the forkserver, the resource tracker and both workers
            family = parent.children(recursive=True)
            if sum("forkserver" in " ".join(p.cmdline()) for p in family if p.is_running()) >= 3:
                break
            time.sleep(0.2)
        else:
            pytest.fail(f"the workers never started: {[p.cmdline() for p in family]}")
        time.sleep(0.5)
        family = parent.children(recursive=True)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        gone, alive = psutil.wait_procs(family, timeout=10)
        assert not alive, [p.cmdline()[:4] for p in alive]
    finally:
        for p in [parent, *family]:
            with contextlib.suppress(psutil.Error):
                p.kill()


# --- 7. a full disk while storing: like a read-only store ----------------------------------------------

def test_a_full_disk_while_storing_compares_anyway_with_two_workers(tmp_path):
    scene = write_scene(tmp_path)
    with small_tmpfs(tmp_path / "disk", "64k") as disk:
        fill(disk)
        proc = run("validate", scene, "--engines", "raster", "--workers", "2", "--no-report", "--store",
                   disk / "refs", "--json")
        data = json.loads(proc.stdout)
        assert proc.returncode == 0 and data["counts"]["pass"] == 3 and "Traceback" not in proc.stderr
        assert "could not store it: " in proc.stderr and "No space left on device" in proc.stderr
        assert f"{disk / 'refs'}" in proc.stderr  # the file is named
        out = run("render", scene, "-o", disk / "x.exr")
        assert out.returncode == 2 and one_line(out.stderr)
        assert out.stderr == f"shadecheck: {disk / 'x.exr'}: No space left on device\n"
        assert sorted(os.listdir(disk)) in (["ballast"], ["ballast", "refs"])


def test_openexr_running_out_of_space_is_an_oserror_naming_the_file(tmp_path, capsys, monkeypatch):
    import OpenEXR

    scene = write_scene(tmp_path)

    def no_space(self, path):
        raise RuntimeError(f'Failed to write pixel data to image file "{path}". No space left on device.')

    monkeypatch.setattr(OpenEXR.File, "write", no_space)
    code, out, err = cli(capsys, "validate", scene, *FAST, "--workers", "1", "--no-report", "--store",
                         tmp_path / "refs", "--json")
    (row,) = json.loads(out)["results"]
    assert code == 0 and row["status"] == "pass"
    assert "could not store it: " in err and "No space left on device" in err and str(tmp_path / "refs") in err
    code, _, err = cli(capsys, "render", scene, "-o", tmp_path / "x.exr")
    assert code == 2 and err == f"shadecheck: {tmp_path / 'x.exr'}: No space left on device\n"
    assert not list(tmp_path.glob(".x.exr*"))


# --- 8. a scene with no objects -------------------------------------------------------------------------

def test_a_scene_with_no_objects_gets_a_verdict(tmp_path, capsys):
    text = SCENE.format(name="empty", intensity=1.0)
    empty = tmp_path / "empty.toml"
    empty.write_text(text[:text.index("[[objects]]")] + text[text.index("[[lights]]"):])
    code, out, err = cli(capsys, "validate", empty, *FAST, "--no-report", "--store", tmp_path / "refs", "--json",
                         "--workers", "1")
    (row,) = json.loads(out)["results"]
    assert code == 0 and row["status"] == "pass", row["message"]
    assert cli(capsys, "render", empty, "--engine", "raster", "--shading", "phong", "-o", tmp_path / "t.exr")[0] == 0
    code, out, err = cli(capsys, "compare", tmp_path / "t.exr", empty, "--shading", "phong", "--store",
                         tmp_path / "refs")
    assert code == 0 and out.startswith("PASS") and "Traceback" not in err


# --- 9. NaN or inf anywhere in a test image -------------------------------------------------------------

@pytest.mark.parametrize("layer, channel", [("diffuse", "diffuse.R"), ("A", "A"), ("beauty", "R"),
                                            ("specular", "specular.B")])
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_nan_or_inf_in_any_layer_of_a_test_image_is_bad_input(tmp_path, capsys, layer, channel, value):
    from shadecheck import load_scene, render
    from shadecheck.shading.image_io import write_exr

    scene = write_scene(tmp_path)
    result = render(load_scene(scene), engine="raster", shading="phong")
    image = result.image
    if layer == "A":
        image.alpha[3, 4] = value
    elif layer == "beauty":
        image.beauty[3, 4, 0] = value
    else:
        getattr(image, layer)[..., "RGB".index(channel[-1])] = value
    write_exr(tmp_path / "test.exr", image, result.header_metadata())
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and no RuntimeWarning on the way
        code, out, err = cli(capsys, "compare", tmp_path / "test.exr", scene, "--shading", "phong", "--store",
                             tmp_path / "refs")
    assert code == 2 and out == "" and one_line(err)
    assert err.startswith(f"shadecheck: {tmp_path / 'test.exr'}: layer {layer} (channel {channel}): ")
    assert "NaN or inf" in err


def test_an_inf_pixel_in_an_array_warns_nothing():
    import shadecheck

    ref = np.full((36, 48, 3), 0.2, np.float32)
    test = ref.copy()
    test[0, 0, 0], test[1, 1, 1] = np.inf, np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = shadecheck.compare(test, ref)
    assert not result.passed and "NaN or inf" in " ".join(result.failures)


# --- 10. --json stays JSON when a stored reference is damaged -------------------------------------------

def test_json_stdout_stays_json_when_a_stored_reference_is_damaged(tmp_path):
    scene = write_scene(tmp_path)
    args = ("validate", scene, *FAST, "--no-report", "--store", tmp_path / "refs", "--json", "--workers", "1")
    assert run(*args).returncode == 0
    for stored in (tmp_path / "refs").rglob("*.exr"):  # cut every stored file through its pixel data
        data = stored.read_bytes()
        stored.write_bytes(data[: len(data) - 40])
    proc = run(*args)
    data = json.loads(proc.stdout)  # nothing but JSON on stdout (OpenEXR prints its warnings to fd 1)
    assert proc.returncode == 0 and data["counts"]["pass"] == 1
    assert "DAMAGED" in proc.stderr and "Warning: Exception raised" not in proc.stderr + proc.stdout
    assert "EXR_ERR" not in proc.stderr.replace("EXR_ERR_", "")  # only our lines, quoting the library


# --- 11. two scene files with the same name ------------------------------------------------------------

def test_two_scene_files_with_the_same_name_never_share_a_reference(tmp_path, capsys):
    a = write_scene(tmp_path / "a", name="same")
    b = write_scene(tmp_path / "b", name="same", intensity=0.5)
    store = tmp_path / "refs"
    for _ in range(2):
        for scene in (a, b):
            code, out, err = cli(capsys, "validate", scene, *FAST, "--no-report", "--store", store, "--json",
                                 "--workers", "1")
            assert code == 0 and "STALE" not in err, err
    assert len(list(store.rglob("*.exr"))) == 4  # local and phong of each


# --- 12. permissions follow the umask -------------------------------------------------------------------

def test_store_files_and_export_folders_follow_the_umask(tmp_path, capsys):
    scene = write_scene(tmp_path)
    old = os.umask(0o022)
    try:
        code, _, err = cli(capsys, "validate", scene, *FAST, "--report", tmp_path / "report", "--store",
                           tmp_path / "refs", "--workers", "1")
        assert code == 0, err
        assert cli(capsys, "export", scene, "-o", tmp_path / "export")[0] == 0
    finally:
        os.umask(old)
    for f in (tmp_path / "refs").rglob("*.exr"):
        assert stat.S_IMODE(f.stat().st_mode) == 0o644, f
    for d in (tmp_path / "export", tmp_path / "report"):
        assert stat.S_IMODE(d.stat().st_mode) == 0o755, d
    assert stat.S_IMODE((tmp_path / "report" / "summary.json").stat().st_mode) == 0o644


# --- 13, 14. checksummed references: damaged ones never trusted, rewritten without --update -------------

@pytest.fixture
def stored(tmp_path):
    from shadecheck.scenes.loader import load_scene
    from shadecheck.validation.suite.store import ReferenceStore

    scene = load_scene(write_scene(tmp_path))
    store = ReferenceStore(tmp_path / "refs")
    image, record = store.get(scene, "local")
    assert record.stored
    return scene, store, image, Path(record.path)


def test_a_renamed_channel_is_damaged_and_rewritten_without_update(stored):
    import OpenEXR

    scene, store, image, path = stored
    f = OpenEXR.File(str(path), separate_channels=True)
    channels = {("diffuse.S" if k == "diffuse.R" else k): v.pixels for k, v in f.channels().items()}
    header = {k: v for k, v in f.header().items() if k in ("shadecheck", "shadecheck_check")}
    OpenEXR.File({**header, "compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                 channels).write(str(path))
    assert store.status(scene, "local").state == "current"  # the header alone looks fine ...
    got, record = store.get(scene, "local")  # ... the read finds it out
    assert record.state == "damaged" and "diffuse.R" in record.reason and "DAMAGED" in record.message
    assert record.stored  # rewritten although update=False
    np.testing.assert_array_equal(got.diffuse, image.diffuse)
    assert store.get(scene, "local")[1].state == "current"


def test_no_single_bit_flip_of_a_stored_reference_is_trusted(stored):
    scene, store, image, path = stored
    original = path.read_bytes()
    rng = np.random.default_rng(20)
    positions = list(rng.choice(len(original) * 8, size=48, replace=False))
    for name in (b"ambient.G", b"diffuse.R", b"specular.B", b"A\x00"):  # every bit of some channel names
        at = original.index(name)
        positions += range(at * 8, (at + len(name)) * 8)
    from shadecheck.raytrace import render

    rendered = render(scene, local_only=True)
    for bit in positions:
        data = bytearray(original)
        data[bit // 8] ^= 1 << (bit % 8)
        path.write_bytes(bytes(data))
        got, record = store.get(scene, "local", render=lambda *a, **k: rendered)
        for layer in ("beauty", "ambient", "diffuse", "specular", "alpha"):
            np.testing.assert_array_equal(getattr(got, layer), getattr(image, layer), err_msg=f"bit {bit}")
        if record.state == "current":  # a flip the pixels never see (padding, an unused header byte)
            continue
        assert record.state in ("damaged", "stale") and record.state != "current"


def test_a_truncated_reference_is_rewritten_without_update(stored):
    scene, store, image, path = stored
    path.write_bytes(path.read_bytes()[:300])
    got, record = store.get(scene, "local")
    assert record.state == "damaged" and record.stored and "DAMAGED" in record.message
    np.testing.assert_array_equal(got.beauty, image.beauty)
    assert store.status(scene, "local").state == "current"


# --- 15. bad mesh contents and bad scenes: exit 2 before anything renders ----------------------------------

def mesh_scene(tmp_path: Path, mesh_name: str, mesh: bytes) -> Path:
    (tmp_path / mesh_name).write_bytes(mesh)
    text = SCENE.format(name="meshy", intensity=1.0).replace(
        'shape = "sphere"\nradius = 0.6\nsubdivisions = 1', f'shape = "mesh"\npath = "{mesh_name}"')
    path = tmp_path / "meshy.toml"
    path.write_text(text)
    return path


ZERO_AREA_OBJ = b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"
NAN_OBJ = b"v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n"


@pytest.mark.parametrize("mesh", [ZERO_AREA_OBJ, NAN_OBJ, b"\x00\x01garbage"])
def test_bad_mesh_contents_stop_validate_before_anything_renders(tmp_path, capsys, mesh):
    scene = mesh_scene(tmp_path, "bad.obj", mesh)
    code, out, err = cli(capsys, "validate", scene, *FAST, "--no-report", "--store", tmp_path / "refs", "--json")
    assert code == 2 and out == "" and one_line(err) and f"{scene}: objects[0]" in err
    assert not (tmp_path / "refs").exists()


def test_references_with_a_bad_or_missing_scene_exits_2_on_stderr(tmp_path):
    bad = mesh_scene(tmp_path, "bad.obj", ZERO_AREA_OBJ)
    for scene in (bad, tmp_path / "missing.toml"):
        proc = run("references", write_scene(tmp_path / "good"), scene, "--store", tmp_path / "refs",
                   "--workers", "1")
        assert proc.returncode == 2 and proc.stdout == "" and one_line(proc.stderr)
        assert proc.stderr.startswith(f"shadecheck: {scene}") and not (tmp_path / "refs").exists()


# --- 16. clear lines ------------------------------------------------------------------------------------

def box_ply() -> bytes:
    import trimesh

    return trimesh.exchange.ply.export_ply(trimesh.creation.box(), encoding="ascii")


def test_a_truncated_ascii_ply_is_one_clear_line(tmp_path, capsys):
    data = box_ply()
    body = data.index(b"end_header") + 11
    for cut, name in ((body + 40, "body.ply"), (data.index(b"end_header") - 20, "header.ply")):
        scene = mesh_scene(tmp_path, name, data[:cut])
        code, _, err = cli(capsys, "render", scene, "-o", tmp_path / "x.exr")
        assert code == 2 and one_line(err)
        assert f"cannot load mesh {tmp_path / name}: not a valid PLY file, truncated or malformed" in err


def test_an_obj_with_a_latin1_comment_loads(tmp_path, capsys):
    import trimesh

    obj = b"# caf\xe9 au lait\n" + trimesh.exchange.obj.export_obj(trimesh.creation.box()).encode()
    scene = mesh_scene(tmp_path, "latin.obj", obj)
    code, out, err = cli(capsys, "render", scene, "--engine", "raster", "-o", tmp_path / "x.exr")
    assert code == 0, err


def test_a_truncated_exr_is_our_one_line_only(tmp_path):
    scene = write_scene(tmp_path)
    assert run("render", scene, "--engine", "raster", "--shading", "phong", "-o", tmp_path / "t.exr").returncode == 0
    data = (tmp_path / "t.exr").read_bytes()
    for cut in (len(data) // 2, len(data) - 30):
        (tmp_path / "cut.exr").write_bytes(data[:cut])
        proc = run("compare", tmp_path / "cut.exr", scene, "--shading", "phong", "--store", tmp_path / "refs",
                   "--json")
        assert proc.returncode == 2 and proc.stdout == "" and one_line(proc.stderr), proc.stderr + proc.stdout
        assert proc.stderr.startswith(f"shadecheck: {tmp_path / 'cut.exr'}: cannot read it as OpenEXR: the file is ")


def test_a_misspelt_shading_names_the_modes():
    import shadecheck
    from shadecheck.validation.comparison.compare import ComparisonError

    img = np.full((8, 8, 3), 0.5, np.float32)
    with pytest.raises(ComparisonError, match=r"unknown shading mode 'gouroud' \(expected one of: flat, gouraud, "
                                              r"phong\)"):
        shadecheck.compare(img, img, shading="gouroud")


def test_a_greyscale_png_against_a_colour_reference_is_one_line(tmp_path, capsys):
    from PIL import Image

    scene = write_scene(tmp_path)
    assert cli(capsys, "render", scene, "--engine", "raster", "--shading", "phong", "-o", tmp_path / "t.png")[0] == 0
    Image.open(tmp_path / "t.png").convert("L").save(tmp_path / "grey.png")
    code, out, err = cli(capsys, "compare", tmp_path / "grey.png", scene, "--shading", "phong", "--store",
                         tmp_path / "refs")
    assert code == 2 and one_line(err) and "a greyscale image, but the reference is in colour" in err
    assert "silhouette" not in out + err


def test_a_huge_width_reads_as_the_option(tmp_path, capsys):
    scene = write_scene(tmp_path)
    code, _, err = cli(capsys, "render", scene, "--width", "100000000", "-o", tmp_path / "x.exr")
    assert code == 2 and one_line(err)
    assert err.startswith("shadecheck: command line: --width/--height: expected a resolution whose buffers fit")


# --- 17. overrides obey the scene file's limits ---------------------------------------------------------

@pytest.mark.parametrize("option, value, expected", [
    ("--seed", "-1", "--seed: expected an integer ≥ 0 ≤ 4294967295, got -1"),
    ("--seed", "4294967296", "--seed: expected an integer ≥ 0 ≤ 4294967295, got 4294967296"),
    ("--spp", "100000", "--spp: expected an integer ≥ 1 ≤ 4096, got 100000"),
    ("--area-samples", "10000000", "--area-samples: expected an integer ≥ 1 ≤ 65536, got 10000000"),
])
def test_overrides_obey_the_scene_files_limits(tmp_path, capsys, option, value, expected):
    scene = write_scene(tmp_path)
    for command in (("render", scene, "-o", tmp_path / "x.exr"),
                    ("validate", scene, *FAST, "--no-report", "--store", tmp_path / "refs")):
        code, _, err = cli(capsys, *command, option, value)
        assert code == 2 and err == f"shadecheck: command line: {expected}\n"
    assert not (tmp_path / "refs").exists() and not (tmp_path / "x.exr").exists()


def test_the_api_overrides_obey_the_same_limits():
    import shadecheck
    from shadecheck.scenes.errors import SceneError

    with pytest.raises(SceneError, match="--spp"):
        shadecheck.load_scene("spheres", spp=5000)
    assert shadecheck.load_scene("spheres", seed=np.int64(7)).render.seed == 7


def test_workers_are_capped(tmp_path, capsys, monkeypatch):
    from shadecheck.validation.parallel import distributed
    from shadecheck.validation.engines import MAX_WORKERS

    scene = write_scene(tmp_path)
    with pytest.raises(SystemExit) as exit_:  # argparse's own exit, one line
        main(["validate", str(scene), *FAST, "--workers", "1000", "--no-report"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and one_line(err) and f"at most {MAX_WORKERS} worker processes" in err

    def no_pool(*a, **k):
        raise AssertionError("a pool for one task")

    monkeypatch.setattr(distributed, "make_executor", no_pool)  # one task: no process is started for it
    code, out, err = cli(capsys, "validate", scene, *FAST, "--workers", "32", "--no-report", "--store",
                         tmp_path / "refs", "--json")
    assert code == 0, err
