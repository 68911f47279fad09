"""Image I/O: multi-layer float32 OpenEXR (HDR, unclamped) and clamped sRGB PNG previews.

Every file is written to a temporary name in the target directory and renamed into place,
so an interrupted write never leaves a half-written or mixed file.
"""

from __future__ import annotations

import contextlib
import errno
import glob
import json
import os
import re
import socket
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from shadecheck.shading.folders import make_folders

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


def current_umask() -> int:
    """This process's umask, read without changing it (``/proc/self/status`` on Linux; elsewhere the
    set-and-restore dance, which is not thread-safe but brief)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def as_if_created(path: str | Path, directory: bool = False) -> None:
    """Give ``path`` the permissions ``open``/``mkdir`` would have given it under the umask:
    :func:`tempfile.mkstemp` and :func:`tempfile.mkdtemp` create 0600 / 0700 whatever the umask,
    which a renamed file would keep (a shared store, or workers under another user, could not read
    it)."""
    os.chmod(path, (0o777 if directory else 0o666) & ~current_umask())


def real_output_folder(folder: str | Path) -> Path:
    """The absolute, link-free folder an output path (``--report``, ``export -o``) names.

    A symbolic link to a folder is written *through*: the real folder is staged beside and renamed
    into place, and the link is left as it was (renaming the link's path would replace the link by a
    folder, and leave its target stale). ``.`` and ``sub/..`` resolve as the system resolves them.

    Raises
    ------
    ValueError
        A link that cannot be followed to an end (a loop): one line naming ``folder``.
    """
    real = Path(os.path.realpath(os.path.abspath(folder)))
    if os.path.islink(real):  # realpath stops where a loop of links starts
        raise ValueError(f"{folder}: is a symbolic link that cannot be followed (a loop of links)")
    return real


def atomic_write(path: str | Path, write: Callable[[str], None]) -> None:
    """Call ``write(tmp_path)`` and rename the result onto ``path``; on failure leave ``path`` alone.

    The temporary ``.NAME.HOST.PID.XXXX.tmpSUFFIX`` sits beside ``path`` (so the rename is
    atomic) and is removed on any exception; one left by a killed writer is swept by the next
    write of the same path.
    """
    path = Path(path)
    try:
        make_folders(path.parent)
        _sweep_dead_temporaries(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{temp_host()}.{os.getpid()}.",
                                   suffix=".tmp" + path.suffix, dir=path.parent)
    except OSError as exc:  # name the file the user asked for, not our temporary
        raise OSError(exc.errno, f"cannot write here: {exc.strerror}", str(path)) from None
    os.close(fd)
    try:
        try:
            write(tmp)
            as_if_created(tmp)
            os.replace(tmp, path)
        except OSError as exc:  # a full disk, a quota: name the file the user asked for
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        except RuntimeError as exc:  # OpenEXR's C++ errors (a full disk among them) arrive as RuntimeError
            raise library_write_error(exc, path) from None
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def library_write_error(exc: RuntimeError, path: str | Path) -> OSError:
    """An image library's RuntimeError while writing ``path``, as the OSError it stands for: ENOSPC when
    the disk is full (OpenEXR says so in its message), else EIO with the library's first sentence."""
    text = " ".join(str(exc).split())
    for code in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES):
        if os.strerror(code).lower() in text.lower():
            return OSError(code, os.strerror(code), str(path))
    return OSError(errno.EIO, f"write failed ({text.split('. ')[0]})", str(path))


CHECK_KEY = "shadecheck_check"  # the channel list and a SHA-256 of the pixels, verified on every read


class DamagedImage(ValueError):
    """An EXR whose pixels or channel list are not what its writer recorded (a bit flip, a renamed
    channel, a truncated file): never to be trusted. The message is one line naming the file."""


def pixel_checksum(channels: dict[str, np.ndarray]) -> dict:
    """The exact channel list and a SHA-256 over every channel's name, shape and float32 bytes."""
    import hashlib

    h = hashlib.sha256()
    for name in sorted(channels):
        data = np.ascontiguousarray(channels[name], dtype=np.float32)
        h.update(f"{name}:{data.shape}".encode())
        h.update(data.tobytes())
    return {"channels": sorted(channels), "sha256": h.hexdigest()}


def _verify(path, channels: dict[str, np.ndarray], raw) -> None:
    """Raise DamagedImage when the header's check does not describe ``channels``."""
    try:
        check = json.loads(raw)
        wanted_channels, wanted_sum = list(check["channels"]), str(check["sha256"])
    except (TypeError, ValueError, KeyError):
        raise DamagedImage(f"{path}: damaged header (its pixel checksum cannot be read)") from None
    got = pixel_checksum(channels)
    if got["channels"] != wanted_channels:
        missing = sorted(set(wanted_channels) - set(got["channels"]))
        extra = sorted(set(got["channels"]) - set(wanted_channels))
        raise DamagedImage(f"{path}: damaged channel list (missing {', '.join(missing) or 'none'}; "
                           f"unexpected {', '.join(extra) or 'none'})")
    if got["sha256"] != wanted_sum:
        raise DamagedImage(f"{path}: damaged pixels (their checksum does not match the header's)")


_QUIET_LOCK = threading.Lock()


@contextlib.contextmanager
def library_output_captured():
    """Send what C++ libraries print to file descriptors 1 and 2 (OpenEXR's "Warning: Exception raised
    reading pixel data …") into a buffer instead of the terminal: ``--json`` keeps stdout pure JSON and
    an error stays our one line. Yields a list that holds the captured text afterwards."""
    captured: list[str] = []
    with _QUIET_LOCK:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (AttributeError, ValueError, OSError):
                pass
        try:
            saved = [os.dup(1), os.dup(2)]
        except OSError:  # no such descriptors (an embedding): nothing to protect
            yield captured
            return
        with tempfile.TemporaryFile() as sink:
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            try:
                yield captured
            finally:
                os.dup2(saved[0], 1)
                os.dup2(saved[1], 2)
                os.close(saved[0])
                os.close(saved[1])
                sink.seek(0)
                captured.append(sink.read().decode("utf-8", "replace"))


def library_message(exc: BaseException, captured: list[str]) -> str:
    """One line for an OpenEXR failure: its exception, or the more telling line it printed."""
    printed = [line.strip() for line in "".join(captured).splitlines() if line.strip()]
    detail = next((line.split(") ", 1)[-1] for line in printed if "EXR_ERR" in line), None)
    text = " ".join(str(exc).split())
    if detail:
        return f"the file is truncated or damaged ({' '.join(detail.split())})"
    if "Unable to open" in text or "file has 0 parts" in text:
        return "the file is truncated or not an OpenEXR image"
    return text


def write_exr(path: str | Path, image: RenderImage, metadata: dict) -> None:
    """Write R, G, B, A and the term layers (``ambient``, ``diffuse``, ``specular``, and
    ``depth_cue`` when present) as float32 EXR.

    ``metadata`` (JSON-serialisable) is stored in the header attribute ``shadecheck``; the attribute
    ``shadecheck_check`` holds the exact channel list and a SHA-256 of the pixels
    (:func:`pixel_checksum`), verified by every read.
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
        CHECK_KEY: json.dumps(pixel_checksum(channels), sort_keys=True),
    }
    atomic_write(path, lambda tmp: OpenEXR.File(header, channels).write(tmp))


def _open_exr(path, read=lambda f: f, **kwargs):
    """``read(OpenEXR.File(path, **kwargs))`` with the library's printing captured; its failures (it
    raises RuntimeError or ValueError for truncated or corrupt files, sometimes only when the pixels
    are touched) as one DamagedImage line."""
    import OpenEXR

    with library_output_captured() as captured:
        try:
            return read(OpenEXR.File(str(path), **kwargs))
        except (FileNotFoundError, PermissionError):
            raise
        except Exception as exc:
            error = exc
    raise DamagedImage(f"{path}: {library_message(error, captured)}") from None


def read_exr_metadata(path: str | Path) -> dict:
    """The ``shadecheck`` metadata of an EXR without reading its pixels ({} if it has none)."""
    header = _open_exr(path, header_only=True).header()
    raw = header.get(HEADER_KEY)
    try:
        return json.loads(raw) if isinstance(raw, str) else {}
    except ValueError:
        raise DamagedImage(f"{path}: damaged header (its shadecheck metadata is not JSON)") from None


def has_checksum(path: str | Path) -> bool:
    """Whether the EXR's header carries a pixel checksum (every file :func:`write_exr` wrote does)."""
    return isinstance(_open_exr(path, header_only=True).header().get(CHECK_KEY), str)


def read_exr_channels(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """Every channel of an EXR as (H, W) float32, and its ``shadecheck`` metadata ({} if none).

    Raises
    ------
    DamagedImage
        Truncated or corrupt, or (for a file with a ``shadecheck_check``) pixels or a channel list
        that differ from what was written.
    """
    def pixels(f):
        return {name: np.asarray(c.pixels, dtype=np.float32) for name, c in f.channels().items()}, f.header()

    channels, header = _open_exr(path, pixels, separate_channels=True)
    if CHECK_KEY in header:
        _verify(path, channels, header[CHECK_KEY])
    raw = header.get(HEADER_KEY)
    try:
        metadata = json.loads(raw) if isinstance(raw, str) else {}
    except ValueError:
        raise DamagedImage(f"{path}: damaged header (its shadecheck metadata is not JSON)") from None
    return channels, metadata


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
