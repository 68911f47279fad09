"""Image I/O: multi-layer float32 OpenEXR (HDR, unclamped) and clamped sRGB PNG previews.

Every file is written to a temporary name in the target directory and renamed into place,
so an interrupted write never leaves a half-written or mixed file.
"""

from __future__ import annotations

import glob
import json
import os
import re
import socket
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

LAYERS = ("ambient", "diffuse", "specular")  # the three Phong terms every render has
OPTIONAL_LAYERS = ("depth_cue",)  # layers only a scene that asks for them has
HEADER_KEY = "shadecheck"  # one EXR string attribute holding the metadata as JSON


@dataclass
class RenderImage:
    """The layers of one render; beauty is their sum.

    Attributes
    ----------
    beauty, ambient, diffuse, specular : (H, W, 3) float32, linear radiometry
    alpha : (H, W) float32, the fraction of the pixel's primary rays that hit a surface
    depth_cue : (H, W, 3) float32 or None, (1 − f)·color of depth cueing (None: no fog); the
        three terms are then already multiplied by f
    edge_distance : (H, W) float32 or None, a model reference's distance in pixels from each
        pixel centre to the nearest edge of the triangle seen there (``inf`` where none is);
        the comparison does not judge centres closer than the test pipeline's tolerance
    """

    beauty: np.ndarray
    ambient: np.ndarray
    diffuse: np.ndarray
    specular: np.ndarray
    alpha: np.ndarray
    depth_cue: np.ndarray | None = None
    edge_distance: np.ndarray | None = None

    @classmethod
    def from_layers(cls, layers: dict[str, np.ndarray], alpha: np.ndarray) -> "RenderImage":
        """From the term layers (``ambient``, ``diffuse``, ``specular``, optionally ``depth_cue``),
        adding them up left to right into the beauty."""
        beauty = layers["ambient"] + layers["diffuse"] + layers["specular"]
        cue = layers.get("depth_cue")
        if cue is not None:
            beauty = beauty + cue
        return cls(beauty, layers["ambient"], layers["diffuse"], layers["specular"], alpha, cue)

    @property
    def term_names(self) -> tuple[str, ...]:
        """The term layers this image has: the three Phong terms, then any optional ones present."""
        return LAYERS + tuple(n for n in OPTIONAL_LAYERS if getattr(self, n) is not None)

    def layer(self, name: str) -> np.ndarray:
        """A layer by name; an optional layer this image lacks reads as zeros."""
        value = getattr(self, name)
        return np.zeros_like(self.beauty) if value is None else value

    @property
    def shape(self) -> tuple[int, int]:
        return self.alpha.shape


def temp_host() -> str:
    """This machine's name as it appears in temporary file names (letters, digits, dashes)."""
    return re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname()) or "host"


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # e.g. EPERM: it exists, it is someone else's
        return True
    return True


def _sweep_dead_temporaries(path: Path) -> None:
    """Remove the temporaries of ``path`` left by writers on this host that no longer run.

    A writer killed by SIGKILL cannot clean up; its ``.NAME.HOST.PID.*.tmp*`` file would
    stay forever. Temporaries of live processes, or of other hosts sharing the directory,
    are left alone.
    """
    prefix = f".{path.name}.{temp_host()}."
    for stale in path.parent.glob(glob.escape(prefix) + "*.tmp" + glob.escape(path.suffix)):
        pid = stale.name[len(prefix):].split(".", 1)[0]
        if pid.isdigit() and int(pid) != os.getpid() and not _process_alive(int(pid)):
            try:
                stale.unlink()
            except OSError:
                pass


def atomic_write(path: str | Path, write: Callable[[str], None]) -> None:
    """Call ``write(tmp_path)`` and rename the result onto ``path``; on failure leave ``path`` alone.

    The temporary ``.NAME.HOST.PID.XXXX.tmpSUFFIX`` sits beside ``path`` (so the rename is
    atomic) and is removed on any exception; one left by a killed writer is swept by the next
    write of the same path.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _sweep_dead_temporaries(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{temp_host()}.{os.getpid()}.",
                                   suffix=".tmp" + path.suffix, dir=path.parent)
    except OSError as exc:  # name the file the user asked for, not our temporary
        raise OSError(exc.errno, f"cannot write here: {exc.strerror}", str(path)) from None
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_exr(path: str | Path, image: RenderImage, metadata: dict) -> None:
    """Write R, G, B, A and the term layers (``ambient``, ``diffuse``, ``specular``, and
    ``depth_cue`` when present) as float32 EXR.

    ``metadata`` (JSON-serialisable) is stored in the header attribute ``shadecheck``.
    """
    import OpenEXR

    channels = {}
    for prefix, rgb in [("", image.beauty)] + [(f"{n}.", image.layer(n)) for n in image.term_names]:
        for c, name in enumerate("RGB"):
            channels[prefix + name] = np.ascontiguousarray(rgb[..., c], dtype=np.float32)
    channels["A"] = np.ascontiguousarray(image.alpha, dtype=np.float32)
    if image.edge_distance is not None:
        channels["edge_distance"] = np.ascontiguousarray(image.edge_distance, dtype=np.float32)
    header = {
        "compression": OpenEXR.ZIP_COMPRESSION,
        "type": OpenEXR.scanlineimage,
        HEADER_KEY: json.dumps(metadata, sort_keys=True),
    }
    atomic_write(path, lambda tmp: OpenEXR.File(header, channels).write(tmp))


def read_exr_metadata(path: str | Path) -> dict:
    """The ``shadecheck`` metadata of an EXR without reading its pixels ({} if it has none)."""
    import OpenEXR

    header = OpenEXR.File(str(path), header_only=True).header()
    raw = header.get(HEADER_KEY)
    return json.loads(raw) if isinstance(raw, str) else {}


def read_exr_channels(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """Every channel of an EXR as (H, W) float32, and its ``shadecheck`` metadata ({} if none)."""
    import OpenEXR

    f = OpenEXR.File(str(path), separate_channels=True)
    channels = {name: np.asarray(c.pixels, dtype=np.float32) for name, c in f.channels().items()}
    raw = f.header().get(HEADER_KEY)
    return channels, (json.loads(raw) if isinstance(raw, str) else {})


def read_exr(path: str | Path) -> tuple[RenderImage, dict]:
    """Read an EXR written by :func:`write_exr` (or any RGB[A] EXR; missing layers are zero)."""
    ch, metadata = read_exr_channels(path)
    if not all(k in ch for k in "RGB"):
        raise ValueError(f"{path}: expected R, G, B channels, found {sorted(ch)}")
    shape = ch["R"].shape

    def rgb(prefix: str) -> np.ndarray:
        if prefix + "R" not in ch:
            return np.zeros(shape + (3,), np.float32)
        return np.stack([ch[prefix + c] for c in "RGB"], axis=-1)

    image = RenderImage(
        beauty=rgb(""), ambient=rgb("ambient."), diffuse=rgb("diffuse."), specular=rgb("specular."),
        alpha=ch.get("A", np.ones(shape, np.float32)),
        depth_cue=rgb("depth_cue.") if "depth_cue.R" in ch else None,
        edge_distance=ch.get("edge_distance"),
    )
    return image, metadata


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Linear [0, 1] values to sRGB-encoded [0, 1] (the IEC 61966-2-1 curve)."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """sRGB-encoded [0, 1] values to linear [0, 1] (the IEC 61966-2-1 curve, float64): the inverse of
    :func:`srgb_encode`."""
    x = np.asarray(encoded, np.float64)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def png_preview(rgb: np.ndarray) -> tuple[np.ndarray, int]:
    """Clamp and sRGB-encode (H, W, 3) linear float to uint8; also return the overflowed pixel count."""
    overflow = int(np.any(rgb > 1.0, axis=-1).sum())
    return (srgb_encode(np.nan_to_num(rgb)) * 255 + 0.5).astype(np.uint8), overflow


def write_png_rgb8(path: str | Path, rgb8: np.ndarray) -> None:
    """Write already encoded (H, W, 3) uint8 pixels as a PNG, atomically."""
    from PIL import Image

    atomic_write(path, lambda tmp: Image.fromarray(np.ascontiguousarray(rgb8), "RGB").save(tmp, format="PNG"))


def write_png(path: str | Path, rgb: np.ndarray) -> int:
    """Write a clamped sRGB PNG preview of linear (H, W, 3) values; return how many pixels overflowed 1."""
    data, overflow = png_preview(rgb)
    write_png_rgb8(path, data)
    return overflow
