"""FLIP results kept by content: the same two images are never evaluated twice.

FLIP is the slowest metric by far (0.05 s LDR, 0.1 s HDR for 320×240 on two cores, every other
metric of a comparison together takes a few milliseconds). The images it is asked about recur:
the approximation line compares a mode's model reference with the truth, both deterministic
functions of the stored references, in every run and for every engine. So a result is keyed
by a hash of exactly what FLIP sees — both images' bytes and shape, the mode and pixels per
degree — and of the FLIP version, and kept in memory and, when given a folder (the reference
store's ``.flip/``), on disk. Such a key cannot go stale: other images give another key.
Deleting the folder is always safe; a damaged entry is recomputed and rewritten.
"""

from __future__ import annotations

import hashlib
import json
from collections import OrderedDict
from pathlib import Path

import numpy as np

from shadecheck.shading.image_io import atomic_write
from shadecheck.validation.comparison.metrics import flip, flip_mode

CACHE_VERSION = 1
MEMORY_ENTRIES = 64  # about 0.3 MB each at 320×240


def _flip_version() -> str:
    try:
        from importlib.metadata import version

        return version("flip_evaluator")
    except Exception:  # noqa: BLE001 - not installed: flip() says so when it is called
        return "unknown"


class FlipCache:
    """:func:`metrics.flip` with its results kept by content.

    Parameters
    ----------
    folder : path, optional
        Where results are kept between runs (created on first write); None: memory only.
    write : bool
        False: only read from ``folder`` (a read-only store).
    """

    def __init__(self, folder: str | Path | None = None, write: bool = True):
        self.folder = Path(folder) if folder is not None else None
        self.write = write
        self._memory: OrderedDict[str, tuple[np.ndarray, float, str]] = OrderedDict()
        self._version = _flip_version()
        self.hits = 0
        self.misses = 0

    def key(self, test: np.ndarray, ref: np.ndarray, mode: str, ppd: float | None) -> str:
        h = hashlib.blake2b(digest_size=20)
        h.update(json.dumps([CACHE_VERSION, self._version, mode, ppd, list(test.shape)]).encode())
        for image in (test, ref):
            h.update(np.ascontiguousarray(image, np.float32).data)
        return h.hexdigest()

    def flip(self, test: np.ndarray, ref: np.ndarray, mode: str | None = None,
             ppd: float | None = None) -> tuple[np.ndarray, float, str]:
        """Same arguments and results as :func:`metrics.flip` (the map is read-only)."""
        mode = mode or flip_mode(ref)
        key = self.key(test, ref, mode, ppd)
        found = self._memory.get(key)
        if found is None and self.folder is not None:
            found = self._read(self.folder / f"{key}.npz", test.shape[:2])
        if found is None:
            self.misses += 1
            error_map, mean, mode = flip(test, ref, mode, ppd)
            error_map.flags.writeable = False
            found = (error_map, mean, mode)
            if self.folder is not None and self.write:
                self._write(self.folder / f"{key}.npz", found)
        else:
            self.hits += 1
        self._memory[key] = found
        self._memory.move_to_end(key)
        while len(self._memory) > MEMORY_ENTRIES:
            self._memory.popitem(last=False)
        return found

    @staticmethod
    def _read(path: Path, shape: tuple[int, int]) -> tuple[np.ndarray, float, str] | None:
        try:
            with np.load(path, allow_pickle=False) as data:
                error_map = np.asarray(data["map"], np.float32)
                mean, mode = float(data["mean"]), str(data["mode"])
        except Exception:  # noqa: BLE001 - missing, truncated or foreign: recompute it
            return None
        if error_map.shape != tuple(shape) or mode not in ("LDR", "HDR"):
            return None
        error_map.flags.writeable = False
        return error_map, mean, mode

    @staticmethod
    def _write(path: Path, result: tuple[np.ndarray, float, str]) -> None:
        error_map, mean, mode = result
        try:  # temporary file + rename: concurrent workers writing the same entry never mix
            atomic_write(path, lambda tmp: np.savez_compressed(tmp, map=error_map, mean=np.float64(mean),
                                                               mode=np.str_(mode)))
        except OSError:  # a read-only store still compares; it only recomputes next time
            pass
