"""Parallel renders: a real Dask LocalCluster (2 worker processes on 127.0.0.1) and the local process pool.

Checks the same bytes as a serial render (tiled and whole), a worker killed mid-job and its job
retried, a failing scene reported as an error without losing the other results, bounded retries,
and Ctrl-C stopping the workers without waiting for running jobs.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from shadecheck.raytrace import render
from shadecheck.scenes.loader import load_scene
from shadecheck.validation.parallel import executors as dist
from shadecheck.validation.parallel.render_jobs import RenderRequest, render_all
from shadecheck.validation.parallel.executors import DaskExecutor, Job, LocalExecutor
from tests.support import ROOT, assert_same_render

pytestmark = pytest.mark.subprocess

distributed = pytest.importorskip("distributed")


# --- jobs that misbehave on purpose (module level: workers import them by reference) ----------

def crash_once(marker: str, value):
    """Kill the worker process the first time (no cleanup, like a segfault or the OOM killer)."""
    m = Path(marker)
    if not m.exists():
        m.write_text(str(os.getpid()))
        os._exit(13)
    return value, os.getpid()


def fail_counting(counter: str, times: int, value):
    """Raise the first ``times`` calls, counting every call in a file."""
    c = Path(counter)
    calls = int(c.read_text()) + 1 if c.exists() else 1
    c.write_text(str(calls))
    if calls <= times:
        raise RuntimeError(f"flaky call {calls}")
    return value


def bad_input(value):
    from shadecheck.scenes.errors import SceneError

    raise SceneError("scene.toml", "lights[0].intensity", f"expected a number, got {value!r}")


def sleep_then_mark(marker: str, seconds: float):
    time.sleep(seconds)
    Path(marker).write_text("finished")
    return seconds


def square(x):
    return x * x


def job_threads():
    return dist.worker_threads(), os.cpu_count()


# --- fixtures --------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def cluster():
    """Two single-threaded worker processes and a scheduler, all on loopback, closed whatever happens."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, silence_logs=logging.CRITICAL) as c:
        yield c


@pytest.fixture
def dask_executor(cluster):
    with DaskExecutor(cluster.scheduler_address) as ex:
        ex._client.wait_for_workers(2, timeout=30)  # a worker killed by a previous test is back
        yield ex


def scenes():
    """Small renders: an area light with spp > 1 that the tests cut into tiles, and two whole ones."""
    return [
        RenderRequest("cornell/raytrace", load_scene("cornell").with_overrides(width=64, height=48, spp=32,
                                                                              area_samples=2)),
        RenderRequest("spheres/raytrace", load_scene("spheres").with_overrides(width=48, height=36, spp=2)),
        RenderRequest("sun/raytrace/local", load_scene("sun").with_overrides(width=48, height=36), local_only=True),
    ]


# --- Dask ------------------------------------------------------------------------------------

def test_cluster_is_loopback_only(cluster):
    assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    workers = cluster.scheduler_info["workers"]
    assert len(workers) == 2 and all(a.startswith("tcp://127.0.0.1:") for a in workers)


def test_dask_renders_are_the_serial_bytes_tiled_and_whole(dask_executor):
    requests = scenes()
    got = dict(render_all(requests, dask_executor, tile_work=1 << 16))
    assert [r.key for r in got] and {r.key for r in got} == {r.key for r in requests}
    for request, outcome in got.items():
        assert outcome.ok, outcome.error
        serial = render(request.scene, local_only=request.local_only)
        assert_same_render(serial, outcome.value)
    tiled = {r.key: o.value.stats.get("tiles", 1) for r, o in got.items()}
    assert tiled["cornell/raytrace"] == 3  # 64×48 at spp 32 is three chunks: three tiles
    assert tiled["spheres/raytrace"] == 1


def test_dask_worker_killed_mid_job_is_retried_and_the_rest_arrive(dask_executor, tmp_path):
    marker = tmp_path / "crashed"
    jobs = [Job("crash", crash_once, (str(marker), "survived"))] + [Job(f"sq{i}", square, (i,)) for i in range(6)]
    outcomes = {o.key: o for o in dask_executor.run(jobs)}
    assert marker.exists()  # the first run really did kill its worker
    crashed_pid = int(marker.read_text())
    value, pid = outcomes["crash"].value
    assert outcomes["crash"].ok and value == "survived" and pid != crashed_pid
    assert all(outcomes[f"sq{i}"].value == i * i for i in range(6))


def test_dask_failing_scene_is_an_error_row_and_the_others_still_render(dask_executor, tmp_path, scene_file):
    mesh = tmp_path / "tri.ply"
    mesh.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                    "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                    "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    path = scene_file('[camera]\nposition = [0.3, 0.3, 3.0]\nlook_at = [0.3, 0.3, 0.0]\nwidth = 48\nheight = 36\n'
                      '[materials.m]\nkd = 0.5\n[[objects]]\nshape = "mesh"\npath = "tri.ply"\nmaterial = "m"\n'
                      '[[lights]]\ntype = "point"\nposition = [0.0, 0.0, 2.0]\nintensity = 1.0\n')
    broken = load_scene(str(path))
    mesh.unlink()  # gone by the time a worker builds the geometry
    requests = scenes()[1:] + [RenderRequest("broken/raytrace", broken)]
    got = {r.key: o for r, o in render_all(requests, dask_executor)}
    assert set(got) == {r.key for r in requests}
    assert not got["broken/raytrace"].ok and got["broken/raytrace"].error.startswith("SceneError: ")
    assert "tri.ply" in got["broken/raytrace"].error
    assert got["broken/raytrace"].attempts == 1  # bad input fails the same way again: not retried
    for r in requests[:-1]:
        assert got[r.key].ok and got[r.key].value.stats["hits"] > 0


def test_dask_raising_job_is_retried_a_bounded_number_of_times(dask_executor, tmp_path):
    jobs = [Job("flaky", fail_counting, (str(tmp_path / "flaky"), 1, "ok")),
            Job("hopeless", fail_counting, (str(tmp_path / "hopeless"), 99, "never"))]
    got = {o.key: o for o in dask_executor.run(jobs, max_attempts=3)}
    assert got["flaky"].ok and got["flaky"].value == "ok" and got["flaky"].attempts == 2
    assert not got["hopeless"].ok and got["hopeless"].attempts == 3
    assert got["hopeless"].error == "RuntimeError: flaky call 3"
    assert (tmp_path / "hopeless").read_text() == "3"  # ran exactly three times, then gave up


def test_jobs_share_the_cores_of_their_machine(cluster, dask_executor, pool):
    # Two single-threaded workers on one host: each job gets half the cores (at least one).
    (out,) = dask_executor.run([Job("t", job_threads)])
    threads, cores = out.value
    assert threads == max(1, cores // 2)
    (out,) = pool.run([Job("t", job_threads)])
    assert out.value[0] == max(1, cores // 2)
    workers = {"tcp://a:1": {"host": "a", "nthreads": 1}, "tcp://a:2": {"host": "a", "nthreads": 3},
               "tcp://b:1": {"host": "b", "nthreads": 2}}
    assert dist.host_shares(workers, {"tcp://a:1": 16, "tcp://a:2": 16, "tcp://b:1": 2}) == \
        {"tcp://a:1": 4, "tcp://a:2": 4, "tcp://b:1": 1}


# --- the store under concurrent writers -------------------------------------------------------

def write_many(path: str, which: float, times: int):
    """Write the same EXR path ``times`` times with an image and header that both say ``which``."""
    import numpy as np

    from shadecheck.shading.image_io import RenderImage, write_exr

    layer = np.full((36, 48, 3), which, np.float32)
    image = RenderImage(layer * 3, layer, layer, layer, np.full((36, 48), which, np.float32))
    for _ in range(times):
        write_exr(path, image, {"which": which})
    return which


def store_get(root: str, scene, variant: str):
    """What a worker does for a reference it lacks: render it and store it (no coordination)."""
    from shadecheck.validation.suite.store import ReferenceStore

    image, record = ReferenceStore(root).get(scene, variant, threads=1)
    return record.state, record.stored, image.beauty.tobytes()


def test_concurrent_writers_never_leave_a_mixed_or_corrupt_reference(tmp_path):
    import threading

    from shadecheck.shading.image_io import read_exr

    target = tmp_path / "ref.exr"
    write_many(str(target), 1.0, 1)
    with LocalExecutor(2) as ex:
        done = threading.Event()
        outcomes = []

        def consume():
            outcomes.extend(ex.run([Job("a", write_many, (str(target), 1.0, 40)),
                                    Job("b", write_many, (str(target), 2.0, 40))]))
            done.set()

        threading.Thread(target=consume, daemon=True).start()
        reads = set()
        while not done.is_set() or not reads:
            image, meta = read_exr(target)  # must always parse: never half-written
            which = meta["which"]
            assert (image.beauty == 3 * which).all() and (image.alpha == which).all()  # never mixed
            reads.add(which)
    assert sorted(o.value for o in outcomes) == [1.0, 2.0]
    assert not [p for p in tmp_path.iterdir() if p.name != "ref.exr"]  # no temporary file left


def test_two_workers_storing_the_same_missing_reference(tmp_path):
    from shadecheck.validation.suite.store import ReferenceStore

    scene = load_scene("spheres").with_overrides(width=48, height=36)
    root = str(tmp_path / "store")
    with LocalExecutor(2) as ex:
        got = [o.value for o in ex.run([Job(f"w{i}", store_get, (root, scene, "local")) for i in range(2)])]
    serial = render(scene, local_only=True).image.beauty.tobytes()
    assert all(state in ("missing", "current") for state, _, _ in got) and any(stored for _, stored, _ in got)
    assert all(pixels == serial for _, _, pixels in got)
    store = ReferenceStore(root)
    assert store.status(scene, "local").state == "current"  # the surviving file is whole, key intact
    image, record = store.get(scene, "local")
    assert record.state == "current" and image.beauty.tobytes() == serial


# --- local process pool ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def pool():
    with LocalExecutor(2) as ex:
        yield ex


def test_local_pool_renders_are_the_serial_bytes(pool):
    requests = scenes()
    got = dict(render_all(requests, pool, tile_work=1 << 16))
    for request, outcome in got.items():
        assert outcome.ok, outcome.error
        assert_same_render(render(request.scene, local_only=request.local_only), outcome.value)
    assert got[requests[0]].value.stats["tiles"] == 3


def test_local_pool_worker_death_is_retried_on_a_fresh_pool(pool, tmp_path):
    marker = tmp_path / "crashed"
    jobs = [Job("crash", crash_once, (str(marker), 7))] + [Job(f"sq{i}", square, (i,)) for i in range(5)]
    got = {o.key: o for o in pool.run(jobs)}
    assert int(marker.read_text()) != got["crash"].value[1]  # a new process ran the retry
    assert got["crash"].ok and got["crash"].value[0] == 7 and got["crash"].attempts == 2
    assert all(got[f"sq{i}"].ok and got[f"sq{i}"].value == i * i for i in range(5))


def test_local_pool_errors_bounded_and_bad_input_not_retried(pool, tmp_path):
    jobs = [Job("hopeless", fail_counting, (str(tmp_path / "n"), 99, None)),
            Job("bad", bad_input, (-1,)), Job("fine", square, (3,))]
    got = {o.key: o for o in pool.run(jobs, max_attempts=2)}
    assert got["hopeless"].attempts == 2 and (tmp_path / "n").read_text() == "2"
    assert got["bad"].attempts == 1
    assert got["bad"].error == "SceneError: scene.toml: lights[0].intensity: expected a number, got -1"
    assert got["fine"].value == 9


def test_ctrl_c_stops_the_local_workers_without_waiting(tmp_path):
    finished = [tmp_path / f"finished{i}" for i in range(2)]
    jobs = [Job("quick", square, (2,))] + [Job(f"slow{i}", sleep_then_mark, (str(f), 20.0))
                                           for i, f in enumerate(finished)]
    seen = []
    with pytest.raises(KeyboardInterrupt):
        with LocalExecutor(2) as ex:
            for outcome in ex.run(jobs):
                seen.append(outcome)
                procs = list(ex._pool._processes.values())  # started on demand: look now
                raise KeyboardInterrupt  # what Ctrl-C raises in the main thread
    assert [o.key for o in seen] == ["quick"] and seen[0].value == 4  # kept what had finished
    assert procs and not any(p.is_alive() for p in procs)
    assert not any(f.exists() for f in finished)  # the slow jobs were stopped, not waited for


def test_parallel_options_pick_the_executor():
    import argparse

    from shadecheck.validation.cli.options import add_parallel_options

    parser = argparse.ArgumentParser()
    add_parallel_options(parser)
    assert parser.parse_args([]).workers is None
    assert parser.parse_args(["--workers", "3"]).workers == 3
    assert parser.parse_args(["--scheduler", "tcp://127.0.0.1:1"]).scheduler == "tcp://127.0.0.1:1"
    with pytest.raises(SystemExit):
        parser.parse_args(["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"])
    with pytest.raises(SystemExit):
        parser.parse_args(["--workers", "0"])


# --- shadecheck references -------------------------------------------------------------------

SMALL = ["--width", "48", "--height", "36"]


def references(*argv):
    """Run ``shadecheck references ... --json`` in this process; (exit code, parsed JSON)."""
    import contextlib
    import io
    import json

    from shadecheck.validation.cli.main import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["references", *argv, "--json"])
    return code, json.loads(out.getvalue())


def stored_image(path):
    from shadecheck.shading.image_io import read_exr

    return read_exr(path)


def test_references_fill_the_store_with_the_serial_bytes_then_reuse_them(tmp_path):
    store = tmp_path / "store"
    code, out = references("spheres", "sun", *SMALL, "--store", str(store), "--workers", "2")
    # per scene: the model references of flat, gouraud and phong, the truth and its local twin
    assert code == 0 and out["counts"] == {"rendered": 10, "current": 0, "stale": 0, "error": 0}
    assert out["executor"] == "local (2 workers)"
    for row in out["rows"]:
        image, meta = stored_image(row["path"])
        scene = load_scene(row["scene"]).with_overrides(width=48, height=36)
        model = row["variant"] if row["variant"] in ("flat", "gouraud", "phong") else None
        serial = render(scene, local_only=row["variant"] == "local", shading=model)
        assert image.beauty.tobytes() == serial.image.beauty.tobytes()
        assert meta["scene_hash"] == scene.source_hash and meta["store"]["variant"] == row["variant"]
    code, again = references("spheres", "sun", *SMALL, "--store", str(store), "--workers", "2")
    assert code == 0 and again["counts"] == {"rendered": 0, "current": 10, "stale": 0, "error": 0}
    assert not list(store.rglob("*.tmp*"))


SCENE = """
[camera]
position = [0.0, 2.0, 4.0]
look_at = [0.0, 0.0, 0.0]
width = 48
height = 36
[materials.m]
kd = 0.5
[[objects]]
shape = "sphere"
material = "m"
[[lights]]
type = "point"
position = [1.0, 3.0, 2.0]
intensity = {intensity}
shadows = false
"""


def test_stale_references_are_left_alone_unless_update(tmp_path, scene_file):
    store = str(tmp_path / "store")
    path = scene_file(SCENE.format(intensity=1.0), "ball.toml")
    code, out = references(str(path), "--store", store, "--workers", "1", "--shading", "none")
    assert code == 0 and [r["state"] for r in out["rows"]] == ["rendered"]  # no shadows: local only
    ref = Path(out["rows"][0]["path"])
    before = ref.read_bytes()
    path.write_text(SCENE.format(intensity=0.5))  # same settings, new scene hash: stale
    code, out = references(str(path), "--store", store, "--workers", "1", "--shading", "none")
    assert code == 0 and out["rows"][0]["state"] == "stale" and "scene file" in out["rows"][0]["message"]
    assert ref.read_bytes() == before
    code, out = references(str(path), "--store", store, "--workers", "1", "--update", "--shading", "none")
    assert code == 0 and out["rows"][0]["state"] == "rendered"
    image, meta = stored_image(ref)
    assert meta["scene_hash"] == load_scene(str(path)).source_hash
    assert image.diffuse.max() > 0 and ref.read_bytes() != before


def test_references_on_the_dask_cluster_with_a_failing_scene(cluster, tmp_path, scene_file):
    store = tmp_path / "store"
    bad = scene_file(SCENE.format(intensity="[1.0, -2.0]"), "bad.toml")  # rejected by the loader
    for wrong in (str(bad), "no-such-scene"):  # bad input: one line on stderr, exit 2, nothing rendered
        proc = subprocess.run([sys.executable, "-m", "shadecheck", "references", "spheres", wrong, *SMALL,
                               "--store", str(store), "--scheduler", cluster.scheduler_address, "--json"],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2 and proc.stdout == "" and proc.stderr.startswith(f"shadecheck: {wrong}: ")
        assert proc.stderr.count("\n") == 1 and not store.exists()
    code, out = references("spheres", *SMALL, "--store", str(store),
                           "--scheduler", cluster.scheduler_address, "--shading", "gouraud")
    assert code == 0
    assert out["counts"] == {"rendered": 3, "current": 0, "stale": 0, "error": 0}
    assert out["executor"].startswith(f"dask ({cluster.scheduler_address}")
    for row in out["rows"]:
        if row["state"] == "rendered":
            scene = load_scene("spheres").with_overrides(width=48, height=36)
            model = "gouraud" if row["variant"] == "gouraud" else None
            serial = render(scene, local_only=row["variant"] == "local", shading=model)
            assert stored_image(row["path"])[0].diffuse.tobytes() == serial.image.diffuse.tobytes()


def test_ctrl_c_keeps_finished_references_and_stops_the_workers(tmp_path):
    """A real SIGINT to a real ``shadecheck references`` with a 10-second reference still rendering."""
    import signal
    import subprocess
    import sys

    import psutil

    slow = tmp_path / "slow.toml"
    slow.write_text(SLOW)
    store = tmp_path / "store"
    cmd = [sys.executable, "-m", "shadecheck", "references", str(slow), "spheres", "--store", str(store),
           "--workers", "2", "--shading", "none"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT)
    try:
        first = proc.stdout.readline()  # the first reference is stored: spheres, while slow renders
        assert first.split()[0] == "rendered" and "spheres/" in first, first
        children = psutil.Process(proc.pid).children(recursive=True)
        proc.send_signal(signal.SIGINT)
        rest, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    stored = [p.relative_to(store).parts[0] for p in store.rglob("*.exr")]
    assert "spheres" in stored and "slow" not in stored
    assert not list(store.rglob("*.tmp*"))
    for p in store.rglob("*.exr"):  # every kept file is whole and carries its key
        assert stored_image(p)[1]["scene_hash"]
    psutil.wait_procs(children, timeout=10)
    assert children and not any(c.is_running() and c.status() != psutil.STATUS_ZOMBIE for c in children)


SLOW = """
name = "slow"
[camera]
position = [0.0, 1.0, 3.9]
look_at = [0.0, 1.0, 0.0]
width = 16
height = 16
[render]
spp = 128
[materials.white]
kd = 0.73
ks = 0.2
n = 20.0
[[objects]]
shape = "box"
extents = [3.0, 3.0, 3.0]
material = "white"
translate = [0.0, 1.0, 0.0]
[[lights]]
type = "area"   # 128 rays × 1024 samples per pixel: about 10 s on one core, never finishes here
corner = [-0.25, 1.98, -0.25]
edge1 = [0.5, 0.0, 0.0]
edge2 = [0.0, 0.0, 0.5]
radiance = 12.0
samples = 1024
shadows = false
"""


# --- shadecheck validate --workers / --scheduler -----------------------------------------------

def validate(*argv):
    import contextlib
    import io
    import json

    from shadecheck.validation.cli.main import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["validate", "spheres", "cornell", "--engines", "raster", "--shading", "flat,phong",
                     *SMALL, "--no-report", "--json", *argv])
    return code, json.loads(out.getvalue())


def comparable(summary):
    """The verdicts and numbers of every comparison, without timings and store paths."""
    rows = []
    for r in summary["results"]:
        c = dict(r["comparison"] or {})
        c.pop("seconds", None)
        c.pop("labels", None)
        if c.get("approximation"):
            c["approximation"] = {k: v for k, v in c["approximation"].items() if k not in ("seconds", "labels")}
        rows.append((r["id"], r["status"], r["message"], c))
    return rows


def test_validate_on_workers_and_on_dask_gives_the_serial_summary(cluster, tmp_path):
    code1, serial = validate("--workers", "1", "--store", str(tmp_path / "a"))
    code2, pooled = validate("--workers", "2", "--store", str(tmp_path / "b"))
    code3, dasked = validate("--scheduler", cluster.scheduler_address, "--store", str(tmp_path / "c"))
    assert len(serial["results"]) == 4 and serial["counts"]["error"] == 0
    assert code1 == code2 == code3
    assert comparable(serial) == comparable(pooled) == comparable(dasked)
    # Every reference was rendered once, up front, and stored where the tasks found it.
    for store in ("a", "b", "c"):
        # 2 scenes × (the flat and phong model references, the truth and its local twin)
        assert len(list((tmp_path / store).rglob("*.exr"))) == 8
    states = {ref["state"] for r in pooled["results"] for ref in r["references"]}
    assert states == {"current"}
