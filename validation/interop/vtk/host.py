"""One VTK worker process per process (:mod:`.worker`), started on the first render and reused.

VTK runs in its own process so that its EGL context and its libraries never share a process with the
gl engine's moderngl context (both would make their context current on the same thread). The worker
is a plain subprocess (``python -m …worker``, never a shell), so it also works from a daemonic
multiprocessing worker, which may not start multiprocessing children. It reads requests from a pipe
and ends when the pipe closes: when this process closes it (``atexit``, a multiprocessing finalizer)
or dies. Each render has a hard timeout: past it the worker is killed (the next render starts a new
one) and the render fails with the reason.
"""

from __future__ import annotations

import atexit
import importlib.util
import json
import os
import select
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

DEFAULT_TIMEOUT = 120.0  # seconds a render may take, the worker's start (VTK's import, ~3 s) included
WORKER = "shadecheck.validation.interop.vtk.worker"


class RenderFailed(RuntimeError):
    """The worker could not render an export (its error, or the timeout)."""


def vtk_version() -> str | None:
    """The installed vtk's version, without importing it (None: not installed)."""
    if importlib.util.find_spec("vtk") is None:
        return None
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("vtk")
    except PackageNotFoundError:
        return "?"


def missing() -> str | None:
    """What this machine lacks to run the engine (None: nothing), as one line."""
    if vtk_version() is None:
        return "the Python package vtk is not installed (pip install 'shadecheck[vtk]', or pip install vtk)"
    return None


class _Worker:
    def __init__(self):
        self._lock = threading.Lock()
        self._proc: subprocess.Popen | None = None
        self._stderr = None
        self._pid = os.getpid()

    def _start(self) -> None:
        self._stderr = tempfile.TemporaryFile()
        env = {**os.environ, "VTK_DEFAULT_OPENGL_WINDOW": "vtkEGLRenderWindow"}
        self._proc = subprocess.Popen([sys.executable, "-m", WORKER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=self._stderr, env=env, close_fds=True)
        self._pid = os.getpid()

    def _stderr_tail(self) -> str:
        try:
            self._stderr.seek(0)
            text = self._stderr.read().decode("utf-8", "replace")
        except (OSError, ValueError, AttributeError):
            return ""
        return " ".join(text.split())[-400:]

    def _read(self, n: int, deadline: float) -> bytes:
        out = bytearray()
        fd = self._proc.stdout.fileno()
        while len(out) < n:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                raise TimeoutError
            chunk = os.read(fd, min(n - len(out), 1 << 20))
            if not chunk:
                raise EOFError
            out += chunk
        return bytes(out)

    def _read_line(self, deadline: float) -> bytes:
        out = bytearray()
        while not out.endswith(b"\n"):
            out += self._read(1, deadline)
        return bytes(out)

    def render(self, request: dict, timeout: float) -> tuple[dict, bytes]:
        with self._lock:
            if self._proc is None or self._proc.poll() is not None or self._pid != os.getpid():
                self._start()
            deadline = time.monotonic() + timeout
            try:
                self._proc.stdin.write((json.dumps(request) + "\n").encode("utf-8"))
                self._proc.stdin.flush()
                info = json.loads(self._read_line(deadline))
                pixels = self._read(int(info.get("nbytes", 0)), deadline)
            except TimeoutError:
                self._kill()
                raise RenderFailed(f"the VTK worker did not finish within {timeout:g} s") from None
            except (EOFError, BrokenPipeError, ValueError) as exc:
                tail = self._stderr_tail()
                self._kill()
                raise RenderFailed(f"the VTK worker stopped ({type(exc).__name__})"
                                   + (f": {tail}" if tail else "")) from None
        if not info.get("ok"):
            raise RenderFailed(info.get("error", "unknown error"))
        return info, pixels

    def _kill(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(10)

    def close(self) -> None:
        proc = self._proc
        if proc is None or self._pid != os.getpid():
            return
        try:
            proc.stdin.close()  # the worker ends at the end of its input
            proc.wait(10)
        except (OSError, subprocess.TimeoutExpired):
            self._kill()
        self._proc = None


_worker = _Worker()


def render(export_dir: Path, mode: str, *, mistake: str | None = None,
           timeout: float = DEFAULT_TIMEOUT) -> tuple[dict, bytes]:
    """Render the export in ``export_dir`` in ``mode``: the worker's answer and float32 RGBA bytes (rows top first).

    Raises
    ------
    RenderFailed
        The worker failed (its error), stopped, or took longer than ``timeout`` seconds.
    """
    return _worker.render({"export": str(Path(export_dir).resolve()), "mode": mode, "mistake": mistake}, timeout)


def close() -> None:
    """End this process's worker (it starts again on the next render)."""
    _worker.close()


atexit.register(close)
try:  # multiprocessing workers leave through os._exit, past atexit: their finalizers still run
    from multiprocessing import util as _mp_util

    _mp_util.Finalize(None, close, exitpriority=10)
except Exception:  # pragma: no cover - multiprocessing is always there on CPython
    pass
