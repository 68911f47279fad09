"""Making an output folder and its parents: bounded, whatever the depth the user asked for.

``Path.mkdir(parents=True)`` and ``os.makedirs`` recurse once per missing parent, so a path 1,500
folders deep is a ``RecursionError`` wrapped around 1,500 chained ``FileNotFoundError`` tracebacks;
and a path longer than the system allows is found only after its first few thousand bytes of
folders were made. Here the path's length is checked first (nothing is made when it is too long) and
the missing folders are made in a loop.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path


def _limit(path: Path, name: str, default: int) -> int:
    """``os.pathconf`` of the nearest existing ancestor of ``path`` (``default`` where unknown)."""
    for parent in (path, *path.parents):
        try:
            if parent.exists():
                return os.pathconf(parent, name)
        except (OSError, ValueError):  # a part too long to stat: look further up
            continue
    return default


def check_path_length(path: str | Path) -> Path:
    """``path`` (absolute) if the system can name it; else ``OSError(ENAMETOOLONG)`` naming a shortened ``path``.

    Raises
    ------
    OSError
        A name longer than ``NAME_MAX`` (255 bytes on Linux) or a path longer than ``PATH_MAX`` (4096).
    """
    path = Path(os.path.abspath(path))
    path_max = _limit(path, "PC_PATH_MAX", 4096)
    name_max = _limit(path, "PC_NAME_MAX", 255)
    size = len(os.fsencode(path))
    long_name = next((p for p in path.parts if len(os.fsencode(p)) > name_max), None)
    if size >= path_max or long_name is not None:
        shown = str(path) if len(str(path)) <= 120 else f"{str(path)[:60]}…{str(path)[-40:]}"
        what = (f"a folder name of {len(os.fsencode(long_name))} bytes (at most {name_max})" if long_name is not None
                else f"a path of {size} bytes (at most {path_max - 1})")
        raise OSError(errno.ENAMETOOLONG, f"File name too long: {what}", shown)
    return path


def make_folders(path: str | Path) -> Path:
    """Make the folder ``path`` and its missing parents (an existing folder is fine); returns it.

    Raises
    ------
    OSError
        The path is too long (:func:`check_path_length`, before anything is made), a parent is a file,
        read-only, or the disk is full — with the folder that could not be made as its ``filename``.
    """
    path = check_path_length(path)
    missing = []
    for p in (path, *path.parents):
        if p.is_dir():
            break
        missing.append(p)
    for p in reversed(missing):
        try:
            os.mkdir(p)
        except FileExistsError:
            if not p.is_dir():
                raise
    return path
