"""Any program as an engine: ``validate --external NAME=COMMAND``.

For each scene and shading mode the scene is exported (:mod:`.export`) and COMMAND runs with the
placeholders ``{export}`` (that folder), ``{output}`` (the EXR it must write; or it writes
``{output_png}``, an 8-bit sRGB PNG), ``{shading}``, ``{width}``, ``{height}`` and ``{scene}``
(the scene's name). The command is never given to a shell: it is split into words first (POSIX
shell rules, :func:`shlex.split`), then each placeholder is replaced inside its word, so a value
is always part of one argument whatever it contains or however the user quoted it
(``prog "{scene}"`` and ``prog {scene}`` are the same). A user who wants pipes or redirections
writes ``sh -c '...'`` and passes values as ``"$1"`` (``sh -c 'prog "$1"' _ {scene}``).

The program runs in its own process group (session); on a timeout, or when this process ends
while it runs, the whole group is killed, so nothing it started outlives it. A non-zero exit, a
timeout or a missing or unreadable output is an error, with the tail of the program's stderr;
the engine's image is then judged like any other (a PNG with its quantization allowed).
"""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import threading
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from shadecheck.scenes.model import Scene
from shadecheck.shading.result import RenderResult
from shadecheck.shading.settings import rasterizer_settings
from shadecheck.validation.request import PLACEHOLDERS, parse_external  # noqa: F401 - checked with the request

DEFAULT_TIMEOUT = 300.0
STDERR_TAIL = 800  # characters of the program's stderr kept in an error


class ExternalEngineError(RuntimeError):
    """An external program that failed (exit status, timeout, no output): one line with its stderr's tail."""


def command_argv(command: str, values: dict) -> list[str]:
    """The argument vector of ``command`` with ``values`` substituted: split first, replace inside each
    word, so no value can add, split or quote words (nothing here is ever run by a shell).

    ``{{`` and ``}}`` are literal braces, as in :meth:`str.format`.
    """
    text = {k: str(v) for k, v in values.items()}
    return [word.format_map(text) for word in shlex.split(command)]


# The process groups of the programs running now, killed if this process exits while they run.
_RUNNING: set[int] = set()
_RUNNING_LOCK = threading.Lock()


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def _kill_running() -> None:
    with _RUNNING_LOCK:
        groups = list(_RUNNING)
    for pgid in groups:
        _kill_group(pgid)


import atexit  # noqa: E402 - registered beside what it cleans up

atexit.register(_kill_running)


def run_group(argv: list[str], *, cwd, timeout: float) -> subprocess.CompletedProcess:
    """Run ``argv`` (no shell) in a new session; on a timeout or any exception here (Ctrl-C, SIGTERM)
    kill its whole process group, so no child or grandchild of it survives.

    Raises
    ------
    subprocess.TimeoutExpired
        With whatever stderr the program wrote.
    OSError
        The program cannot be started (not found, not executable).
    """
    proc = subprocess.Popen(argv, cwd=cwd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, errors="replace", start_new_session=True)
    with _RUNNING_LOCK:
        _RUNNING.add(proc.pid)
    try:
        try:
            stdout, stderr = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            _kill_group(proc.pid)
            stdout, stderr = proc.communicate()
            raise subprocess.TimeoutExpired(argv, timeout, stdout, stderr) from None
        finally:
            _kill_group(proc.pid)  # what the program left running in its group goes with it
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    finally:
        with _RUNNING_LOCK:
            _RUNNING.discard(proc.pid)
    return subprocess.CompletedProcess(argv, proc.returncode, stdout, stderr)


def _tail(text: str) -> str:
    text = " ".join(text.strip().split())
    return text if len(text) <= STDERR_TAIL else "…" + text[-STDERR_TAIL:]


@dataclass(frozen=True)
class ExternalEngine:
    """An engine that runs ``command`` (see the module docstring); picklable, so workers can run it."""

    name: str
    command: str
    timeout: float = DEFAULT_TIMEOUT

    def __call__(self, scene: Scene, *, shading=None, local_only=False, threads=None, progress=None) -> RenderResult:
        from shadecheck.validation.comparison.image_files import ImageFileError, read_image
        from shadecheck.validation.interop.export import export

        mode = shading or "phong"
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix=f"shadecheck-{self.name}-") as tmp:
            work = Path(tmp)
            export(scene, work / "export")
            exr, png = work / "output.exr", work / "output.png"
            values = {"export": work / "export", "output": exr, "output_png": png, "shading": mode,
                      "width": scene.camera.width, "height": scene.camera.height, "scene": scene.name}
            argv = command_argv(self.command, values)
            command = shlex.join(argv)
            try:
                proc = run_group(argv, cwd=work, timeout=self.timeout)
            except OSError as exc:
                raise ExternalEngineError(f"{self.name}: cannot run {argv[0]!r}: {exc.strerror or exc}") from None
            except subprocess.TimeoutExpired as exc:
                stderr = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else (exc.stderr or "")
                raise ExternalEngineError(f"{self.name} timed out after {self.timeout:g} s"
                                          + (f"; stderr: {_tail(stderr)}" if stderr.strip() else "")) from None
            t1 = time.perf_counter()
            if proc.returncode != 0:
                raise ExternalEngineError(f"{self.name} exited with status {proc.returncode}"
                                          + (f"; stderr: {_tail(proc.stderr)}" if proc.stderr.strip() else ""))
            output = exr if exr.is_file() else png if png.is_file() else None
            if output is None:
                raise ExternalEngineError(f"{self.name} wrote neither {{output}} (EXR) nor {{output_png}} (PNG)"
                                          + (f"; stderr: {_tail(proc.stderr)}" if proc.stderr.strip() else ""))
            try:
                f = read_image(output, "srgb")
            except ImageFileError as exc:
                raise ExternalEngineError(f"{self.name}'s output is not a usable image: {exc}") from None
        h, w = f.image.shape
        if (w, h) != (scene.camera.width, scene.camera.height):
            raise ExternalEngineError(f"{self.name} wrote a {w}×{h} image, the scene is "
                                      f"{scene.camera.width}×{scene.camera.height}")
        settings = rasterizer_settings(scene, mode)
        stats = {"command": command, "output": output.suffix, "returncode": proc.returncode,
                 "seconds": {"run": t1 - t0, "total": time.perf_counter() - t0}}
        if progress is not None:
            progress(w * h)
        notes = [f"{self.name}: stdout: {_tail(proc.stdout)}"] if proc.stdout.strip() else []
        return RenderResult(scene=scene.name, scene_hash=scene.source_hash, engine=self.name, image=f.image,
                            plan={}, stats=stats, settings=settings, seconds=t1 - t0, notes=notes,
                            has_layers=f.has_layers,
                            quantization=(f.codes, f.bits, f.encoding) if f.codes is not None else None)
