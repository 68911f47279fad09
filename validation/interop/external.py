"""Any program as an engine: ``validate --external NAME=COMMAND``.

For each scene and shading mode the scene is exported (:mod:`.export`) and COMMAND runs with the
placeholders ``{export}`` (that folder), ``{output}`` (the EXR it must write; or it writes
``{output_png}``, an 8-bit sRGB PNG), ``{shading}``, ``{width}``, ``{height}`` and ``{scene}``
(the scene's name), each path shell-quoted. A non-zero exit, a timeout or a missing or unreadable
output is an error, with the tail of the program's stderr; the engine's image is then judged like
any other (a PNG with its quantization allowed).
"""

from __future__ import annotations

import shlex
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from shadecheck.scenes.model import Scene
from shadecheck.shading.result import RenderResult
from shadecheck.shading.settings import render_settings

DEFAULT_TIMEOUT = 300.0
PLACEHOLDERS = ("export", "output", "output_png", "shading", "width", "height", "scene")
STDERR_TAIL = 800  # characters of the program's stderr kept in an error


class ExternalEngineError(RuntimeError):
    """An external program that failed (exit status, timeout, no output): one line with its stderr's tail."""


def parse_external(text: str) -> tuple[str, str]:
    """``NAME=COMMAND`` → (name, command); ValueError with the reason for anything else."""
    name, sep, command = text.partition("=")
    name = name.strip()
    if not sep or not name or not command.strip():
        raise ValueError(f"expected NAME=COMMAND, got {text!r}")
    if not name.replace("-", "").replace("_", "").isalnum():
        raise ValueError(f"the engine name {name!r} must be letters, digits, '-' or '_'")
    try:
        command.format(**{k: "" for k in PLACEHOLDERS})
    except (KeyError, IndexError, ValueError) as exc:
        raise ValueError(f"{name}: unknown placeholder in the command ({exc}); the placeholders are "
                         + ", ".join("{" + k + "}" for k in PLACEHOLDERS)) from None
    return name, command.strip()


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
            values = {"export": shlex.quote(str(work / "export")), "output": shlex.quote(str(exr)),
                      "output_png": shlex.quote(str(png)), "shading": mode, "width": scene.camera.width,
                      "height": scene.camera.height, "scene": shlex.quote(scene.name)}
            command = self.command.format(**values)
            try:
                proc = subprocess.run(command, shell=True, cwd=work, capture_output=True, text=True,
                                      timeout=self.timeout)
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
        settings = {**render_settings(scene, local_only=True), "shading": mode, "raster": scene.raster.to_dict()}
        stats = {"command": command, "output": output.suffix, "returncode": proc.returncode,
                 "seconds": {"run": t1 - t0, "total": time.perf_counter() - t0}}
        if progress is not None:
            progress(w * h)
        notes = [f"{self.name}: stdout: {_tail(proc.stdout)}"] if proc.stdout.strip() else []
        return RenderResult(scene=scene.name, scene_hash=scene.source_hash, engine=self.name, image=f.image,
                            plan={}, stats=stats, settings=settings, seconds=t1 - t0, notes=notes,
                            has_layers=f.has_layers,
                            quantization=(f.codes, f.bits, f.encoding) if f.codes is not None else None)
