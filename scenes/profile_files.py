"""Saved profiles: a pipeline's fingerprint as a TOML file, taken wherever a profile name is taken.

``shadecheck compare … --identify --save-profile FILE.toml`` writes one (:func:`write_profile_file`);
``--profile FILE.toml``, ``[raster] profile = "FILE.toml"`` (relative to the scene file), the API's
``profile=`` and the pytest fixture's read it (:func:`read_profile_file`). The file::

    [profile]
    name = "my-engine"
    description = "…"
    base = "threejs-phong"          # a built-in profile (scenes.conventions.PROFILES)

    [conventions]                   # the values that differ from the base profile's
    flat = "fragment"

    [[evidence]]                    # what the fingerprint was found on
    image = "flat.png"
    scene = "spheres"
    shading = "flat"
    max_error = 3.99e-06

A saved profile is its base profile with its conventions over it: under it a scene's conventions are
``RasterConventions.from_profile(base, conventions)`` (so references, reports and keys are the same as
for those options given by hand). A damaged file is one :class:`SceneError` naming the file and the field.
"""

from __future__ import annotations

import math
import os
import tempfile
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from shadecheck.scenes.conventions import CONVENTIONS, PROFILES, unknown_profile
from shadecheck.scenes.errors import SceneError

SUFFIX = ".toml"
MAX_BYTES = 1 << 20  # a profile is a few hundred bytes; a larger file is not one
EVIDENCE_KEYS = {"image": str, "scene": str, "shading": str, "max_error": float}


@dataclass(frozen=True)
class SavedProfile:
    """A profile file's contents: ``name``, ``description``, the ``base`` profile, the ``conventions`` over it
    and the ``evidence`` (``[{"image", "scene", "shading", "max_error"}]``); ``path`` where it was read."""

    name: str
    description: str
    base: str
    conventions: dict
    evidence: list = field(default_factory=list)
    path: Path | None = None

    def values(self) -> dict:
        """Every convention's value under this profile."""
        return {**PROFILES[self.base].values(), **self.conventions}

    def raster(self) -> dict:
        """The ``raster`` overrides that give these conventions: ``{"profile": base, **conventions}``."""
        return {"profile": self.base, **self.conventions}


def is_profile_file(name) -> bool:
    """Whether a profile argument names a file (it ends in ``.toml``) rather than a built-in profile."""
    return isinstance(name, (str, Path)) and str(name).lower().endswith(SUFFIX)


def _fail(path, field_name: str, message: str) -> SceneError:
    return SceneError(str(path), field_name, message)


def read_profile_file(path: str | Path, relative_to: str | Path | None = None) -> SavedProfile:
    """Read and check a saved profile (``path`` relative to the folder ``relative_to`` when given).

    Raises
    ------
    SceneError
        Unreadable, not TOML, an unknown field or convention, a bad value or type: one line naming the file
        and the field.
    """
    p = Path(path)
    if relative_to is not None and not p.is_absolute():
        p = Path(relative_to) / p
    try:
        if p.stat().st_size > MAX_BYTES:
            raise _fail(p, "", f"expected a profile file of at most {MAX_BYTES} bytes, got {p.stat().st_size}")
        raw = p.read_bytes()
    except OSError as exc:
        raise _fail(p, "", f"cannot read the profile file: {exc.strerror or exc}") from None
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise _fail(p, "", "expected a UTF-8 TOML profile file") from None
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise _fail(p, "", f"invalid TOML: {exc}") from None
    return parse_profile(doc, p)


def _table(doc, key: str, path, allowed: set | None, required: bool = True) -> dict:
    if key not in doc:
        if required:
            raise _fail(path, key, "missing (expected a table)")
        return {}
    t = doc[key]
    if not isinstance(t, dict):
        raise _fail(path, key, f"expected a table, got {type(t).__name__}")
    for k in t:
        if allowed is not None and k not in allowed:
            raise _fail(path, f"{key}.{k}", f"unknown field (expected one of: {', '.join(sorted(allowed))})")
    return t


def _string(t: dict, key: str, where: str, path, default: str | None = None) -> str:
    value = t.get(key, default)
    if not isinstance(value, str) or not value.strip():
        raise _fail(path, where, f"expected a non-empty string, got {value!r}")
    return value


def parse_profile(doc: dict, path) -> SavedProfile:
    """A parsed TOML document as a :class:`SavedProfile` (checked as :func:`read_profile_file` says)."""
    for k in doc:
        if k not in ("profile", "conventions", "evidence"):
            raise _fail(path, k, "unknown table (expected profile, conventions, evidence)")
    head = _table(doc, "profile", path, {"name", "description", "base"})
    name = _string(head, "name", "profile.name", path)
    description = _string(head, "description", "profile.description", path, default=name)
    base = head.get("base", "textbook")
    if not isinstance(base, str) or base not in PROFILES:
        raise _fail(path, "profile.base", unknown_profile(base))
    table = _table(doc, "conventions", path, set(CONVENTIONS), required=False)
    conventions = {}
    for key, value in table.items():
        convention = CONVENTIONS[key]
        if convention.kind == "integer" and value == "unset":
            conventions[key] = None
            continue
        try:
            conventions[key] = convention.parse(value)
        except ValueError:
            raise _fail(path, f"conventions.{key}", f"expected {convention.expected}, got {value!r}") from None
    evidence = doc.get("evidence", [])
    if not isinstance(evidence, list):
        raise _fail(path, "evidence", f"expected an array of tables ([[evidence]]), got {type(evidence).__name__}")
    rows = []
    for i, row in enumerate(evidence):
        where = f"evidence[{i}]"
        if not isinstance(row, dict):
            raise _fail(path, where, f"expected a table, got {type(row).__name__}")
        for k, v in row.items():
            kind = EVIDENCE_KEYS.get(k)
            if kind is None:
                raise _fail(path, f"{where}.{k}", f"unknown field (expected one of: {', '.join(EVIDENCE_KEYS)})")
            ok = (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
                  if kind is float else isinstance(v, str))
            if not ok:
                expected = "a number ≥ 0" if kind is float else "a string"
                raise _fail(path, f"{where}.{k}", f"expected {expected}, got {v!r}")
        rows.append(dict(row))
    return SavedProfile(name, description, base, conventions, rows, Path(path))


def _quoted(text: str) -> str:
    """A TOML basic string."""
    out = text.replace("\\", "\\\\").replace('"', '\\"')
    return '"' + "".join(c if c.isprintable() else f"\\u{ord(c):04x}" for c in out) + '"'


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if isinstance(v, int) else f"{v:.6g}"
    return _quoted(str(v))


def profile_text(saved: SavedProfile) -> str:
    """The TOML text of ``saved`` (what :func:`parse_profile` reads back as the same profile)."""
    lines = ["# A pipeline's fingerprint, written by shadecheck compare --save-profile.",
             "# Judge with it: --profile THIS_FILE (or [raster] profile = \"THIS_FILE\", profile= in the API).",
             "", "[profile]", f"name = {_quoted(saved.name)}", f"description = {_quoted(saved.description)}",
             f"base = {_quoted(saved.base)}", "", "[conventions]"]
    for key, value in saved.conventions.items():
        lines.append(f"{key} = {_value('unset' if value is None else value)}")
    for row in saved.evidence:
        lines += ["", "[[evidence]]"] + [f"{k} = {_value(v)}" for k, v in row.items()]
    return "\n".join(lines) + "\n"


def check_destination(path: str | Path) -> Path:
    """Where a profile may be saved: a ``.toml`` path in an existing folder, not a folder, and not a file that
    is something else (a user's file is never replaced; a previous profile file may be).

    Raises
    ------
    ValueError, the one-line reason
    """
    p = Path(path)
    if not is_profile_file(p):
        raise ValueError(f"{p}: expected a file name ending in {SUFFIX}")
    if not p.parent.is_dir():
        raise ValueError(f"{p}: no such folder {str(p.parent)!r}")
    if p.is_symlink() or (p.exists() and not p.is_file()):
        raise ValueError(f"{p}: exists and is not a regular file")
    if p.exists():
        try:
            read_profile_file(p)
        except SceneError:
            raise ValueError(f"{p}: exists and is not a profile file (it is not replaced)") from None
    return p


def write_profile_file(path: str | Path, saved: SavedProfile) -> Path:
    """Write ``saved`` to ``path`` atomically (a temporary sibling, then renamed over it); returns the path.

    Raises
    ------
    ValueError
        ``path`` may not be written (:func:`check_destination`).
    OSError
        The disk refused (nothing half-written is left).
    """
    p = check_destination(path)
    text = profile_text(saved)
    parse_profile(tomllib.loads(text), p)  # what is written reads back
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return p


def profile_raster(profile, relative_to: str | Path | None = None) -> dict:
    """The ``raster`` overrides a profile argument stands for: ``{"profile": NAME}`` for a built-in profile,
    the file's base and conventions for a saved one (:func:`read_profile_file`)."""
    if is_profile_file(profile):
        return read_profile_file(profile, relative_to).raster()
    return {"profile": profile}
