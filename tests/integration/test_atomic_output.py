"""No data loss: outputs are replaced atomically, interrupted writes leave the old file, stale references are refused.

The writer is interrupted three ways: an exception inside it (in this process), SIGTERM to
a ``shadecheck render`` subprocess stopped mid-write, and SIGKILL, which no program can
catch — its hidden temporary is swept by the next write to the same path.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from shadecheck.raytrace import render
from shadecheck.scenes.loader import load_scene
from shadecheck.shading.image_io import read_exr, read_exr_metadata
from tests.support import ROOT

pytestmark = pytest.mark.subprocess

SCENE = """
[camera]
position = [0.0, 1.5, 4.0]
look_at = [0.0, 0.3, 0.0]
width = 24
height = 18
[ambient]
intensity = 0.1
[materials.m]
ka = 0.2
kd = [0.6, 0.5, 0.4]
ks = 0.3
n = 12
[[objects]]
shape = "sphere"
radius = 0.7
subdivisions = 2
material = "m"
[[objects]]
shape = "plane"
size = [6.0, 6.0]
material = "m"
translate = [0.0, -0.7, 0.0]
[[lights]]
type = "point"
position = [2.0, 3.0, 2.0]
intensity = 1.0
"""


def leftovers(directory: Path, keep: set[str]) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name not in keep)


@pytest.fixture
def scene(scene_file):
    return load_scene(scene_file(SCENE))


def brighter(scene):
    return replace(scene, lights=(replace(scene.lights[0], intensity=(3.0, 3.0, 3.0)),))


@pytest.mark.parametrize("suffix", [".exr", ".png"])
def test_existing_output_is_replaced_by_a_rename(scene, tmp_path, suffix):
    out = tmp_path / f"image{suffix}"
    render(scene).save(out)
    old_inode, old_bytes = out.stat().st_ino, out.read_bytes()
    render(brighter(scene)).save(out)
    # A new file was renamed into place (new inode), not the old one rewritten in place.
    assert out.stat().st_ino != old_inode and out.read_bytes() != old_bytes
    assert leftovers(tmp_path, {out.name, "scene.toml"}) == []


def test_a_reader_never_sees_a_partial_or_mixed_file(scene, tmp_path):
    out = tmp_path / "image.exr"
    a, b = render(scene), render(brighter(scene))
    a.save(out)
    expected = [a.image.beauty.tobytes(), b.image.beauty.tobytes()]
    stop, seen, errors = threading.Event(), set(), []

    def reader():
        while not stop.is_set():
            try:
                image, meta = read_exr(out)
            except Exception as exc:  # a partial file would fail to parse
                errors.append(repr(exc))
                return
            seen.add(expected.index(image.beauty.tobytes()))  # ValueError if mixed
            assert meta["scene"] == a.scene

    thread = threading.Thread(target=reader)
    thread.start()
    try:
        for k in range(30):
            (b if k % 2 == 0 else a).save(out)
    finally:
        stop.set()
        thread.join()
    assert errors == [] and seen  # every read was one whole file or the other


@pytest.mark.parametrize("suffix", [".exr", ".png"])
def test_an_exception_inside_the_writer_keeps_the_previous_file(scene, tmp_path, monkeypatch, suffix):
    out = tmp_path / f"image{suffix}"
    render(scene).save(out)
    before = out.read_bytes()

    def half_then_fail(path, *args, **kwargs):
        Path(path).write_bytes(before[: len(before) // 2])  # a partial file at the temporary name ...
        raise OSError(28, "No space left on device")  # ... then the disk fills up

    if suffix == ".exr":
        import OpenEXR

        monkeypatch.setattr(OpenEXR.File, "write", lambda self, path: half_then_fail(path))
    else:
        from PIL import Image

        monkeypatch.setattr(Image.Image, "save", lambda self, fp, *a, **k: half_then_fail(fp))
    with pytest.raises(OSError, match="No space left"):
        render(brighter(scene)).save(out)
    assert out.read_bytes() == before
    assert leftovers(tmp_path, {out.name, "scene.toml"}) == []


CHILD = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    import OpenEXR
    from shadecheck.validation.cli.main import main

    scene, output, marker = sys.argv[1:4]
    real_write = OpenEXR.File.write

    def stalled_write(self, path):
        real_write(self, path)
        data = Path(path).read_bytes()
        Path(path).write_bytes(data[: len(data) // 2])  # half written ...
        Path(marker).touch()                             # ... tell the parent ...
        time.sleep(120)                                  # ... and hang there until killed

    OpenEXR.File.write = stalled_write
    sys.exit(main(["render", scene, "-o", output]))
""")


def start_stalled_render(scene_path, out, tmp_path):
    marker = tmp_path / "mid-write"
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    child = subprocess.Popen([sys.executable, str(script), str(scene_path), str(out), str(marker)],
                             stderr=subprocess.PIPE, text=True, cwd=ROOT)
    deadline = time.monotonic() + 120
    while not marker.exists():
        assert child.poll() is None, child.stderr.read()
        assert time.monotonic() < deadline, "the child never reached the writer"
        time.sleep(0.05)
    return child, marker


def test_sigterm_mid_write_keeps_the_previous_file_and_leaves_no_partial_file(scene, tmp_path):
    out = tmp_path / "out" / "image.exr"
    render(scene).save(out)
    before = out.read_bytes()
    child, marker = start_stalled_render(scene.path, out, tmp_path)
    assert any(p.name.startswith(".image.exr.") for p in out.parent.iterdir())  # the partial temporary exists
    child.send_signal(signal.SIGTERM)
    _, err = child.communicate(timeout=60)
    assert child.returncode == 128 + signal.SIGTERM and "Traceback" not in err, err
    assert err.strip() == "shadecheck: terminated"
    assert out.read_bytes() == before
    assert leftovers(out.parent, {"image.exr"}) == []


def test_sigkill_mid_write_keeps_the_previous_file_and_the_next_write_sweeps_the_temporary(scene, tmp_path):
    out = tmp_path / "out" / "image.exr"
    render(scene).save(out)
    before = out.read_bytes()
    child, _ = start_stalled_render(scene.path, out, tmp_path)
    child.kill()  # SIGKILL: no handler runs, the temporary stays behind
    child.communicate(timeout=60)
    assert out.read_bytes() == before
    stale = leftovers(out.parent, {"image.exr"})
    assert len(stale) == 1 and stale[0].startswith(".image.exr.") and ".tmp" in stale[0]
    read_exr_metadata(out)  # the visible file is the whole previous one
    render(brighter(scene)).save(out)  # the next write of that path removes the dead writer's temporary
    assert leftovers(out.parent, {"image.exr"}) == []
    assert out.read_bytes() != before


def test_a_live_writers_temporary_is_not_swept(scene, tmp_path):
    """Only temporaries of dead processes on this host are removed, never a concurrent writer's."""
    out = tmp_path / "image.exr"
    render(scene).save(out)
    from shadecheck.shading import image_io

    live = out.parent / f".image.exr.{image_io.temp_host()}.{os.getppid()}.abcd.tmp.exr"
    other_host = out.parent / ".image.exr.some-other-host.1.abcd.tmp.exr"
    live.write_bytes(b"in progress")
    other_host.write_bytes(b"in progress elsewhere")
    render(brighter(scene)).save(out)
    assert live.exists() and other_host.exists()


# --- a reference whose header does not match its scene is never used silently ---------------

def test_reference_with_a_mismatching_header_is_never_used_silently(scene, scene_file, tmp_path):
    store_module = pytest.importorskip("shadecheck.validation.suite.store")
    store = store_module.ReferenceStore(tmp_path / "refs")
    image, record = store.get(scene, "local")
    assert record.state == "missing" and record.stored
    path = Path(record.path)
    # Plant a file whose pixels are garbage and whose header names another scene's hash.
    other = load_scene(scene_file(SCENE.replace("intensity = 1.0", "intensity = 2.0"), "other.toml"))
    fake = render(other, local_only=True)
    fake.image.beauty[:] = 123.0
    from shadecheck.shading.image_io import write_exr

    write_exr(path, fake.image, fake.metadata())
    assert store.status(scene, "local").state == "stale"
    got, record = store.get(scene, "local")
    assert record.state == "stale" and "STALE" in record.message and "hash" in record.reason
    assert not np.any(got.beauty == 123.0)  # re-rendered, not the planted pixels
    np.testing.assert_array_equal(got.beauty, image.beauty)
    assert read_exr(path)[0].beauty.max() == 123.0  # and the planted file was left alone (no --update)
    # Changing the scene file itself (same path) makes the stored reference stale too.
    changed = load_scene(scene_file(SCENE.replace("ks = 0.3", "ks = 0.4")))
    assert changed.source_hash != scene.source_hash
    _, record = store.get(changed, "local")
    assert record.state in ("stale", "missing") and record.state != "current"
