"""The reference store: ray-traced reference EXRs on disk, keyed by what determines their pixels.

A reference is ``ROOT/SCENE/VARIANT-DIGEST.exr``: ``VARIANT`` is ``shadows`` (the truth: the
physical model with shadow rays), ``local`` (the same without shadow rays), or a shading mode
``flat`` / ``gouraud`` / ``phong`` (the model reference: what a rasterizer in that mode and the
scene's pipeline conventions should compute, the one it is judged against); ``DIGEST`` is a
short hash of the render settings (conventions included) and of the scene file's resolved path, so
two scene files that share a name never share a reference (and an edited file finds its old
references, stale). An export folder (a ``scene.json``, a snapshot made to be moved and handed
around) is keyed by its content instead, so a moved or copied export keeps its references. The key that decides whether a stored file may be reused is
read back from the EXR header that :func:`shading.image_io.write_exr` wrote: the scene's
SHA-256 (scene file and meshes), the engine and the settings. A file whose key does not
match is **stale**: it is never used; the reference is re-rendered and the caller is told.

Every stored file carries its exact channel list and a SHA-256 of its pixels in its header
(:func:`shading.image_io.write_exr`), verified on every read: a **damaged** file (truncated, a
flipped bit, a renamed channel, no checksum, an unreadable header) is never used, and is
re-rendered and rewritten automatically (it holds nothing anyone could want to keep).

Policy: a missing or damaged reference is rendered and stored; a stale one is re-rendered for the run and only rewritten with ``update=True``
(``validate --update``), so a reference someone keeps on purpose is never silently
replaced. Writes are atomic (temporary file + rename), so concurrent workers writing the
same reference never leave a half-written or mixed file.
"""

from __future__ import annotations

import hashlib
import json
import re
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

from shadecheck.scenes.conventions import SHADING_MODES
from shadecheck.shading.image_io import RenderImage, read_exr, read_exr_metadata, write_exr

REFERENCE_ENGINE = "raytrace"
# variant → (local_only, shading) of the ray tracer
# variant → (local illumination only, the model-matched shading mode or None for the truth)
VARIANTS = {"shadows": (False, None), "local": (True, None), **{mode: (True, mode) for mode in SHADING_MODES}}
MODEL_VARIANTS = SHADING_MODES
STORE_VERSION = 2  # 2: pixel checksum and channel list in the header


def _normal(x):
    """JSON round trip, so a key built here compares equal to one read from a header."""
    return json.loads(json.dumps(x, sort_keys=True))


def reference_settings(scene, variant: str) -> dict:
    """The settings part of a reference's key (``raytrace.renderer.render_settings``)."""
    from shadecheck.raytrace.renderer import render_settings

    local_only, shading = VARIANTS[variant]
    return _normal(render_settings(scene, local_only=local_only, shading=shading))


def reference_key(scene, variant: str) -> dict:
    """Everything that must match for a stored reference to be reused."""
    return {"scene_hash": scene.source_hash, "engine": REFERENCE_ENGINE,
            "settings": reference_settings(scene, variant)}


def key_of(metadata: dict) -> dict:
    """The key part of an EXR's ``shadecheck`` metadata."""
    return {"scene_hash": metadata.get("scene_hash"), "engine": metadata.get("engine"),
            "settings": _normal(metadata.get("settings"))}


def key_mismatch(stored: dict, wanted: dict) -> str | None:
    """Why ``stored`` is not ``wanted`` in words, or None when they match."""
    if stored == wanted:
        return None
    reasons = []
    if stored.get("scene_hash") != wanted["scene_hash"]:
        old, new = (stored.get("scene_hash") or "none")[:12], wanted["scene_hash"][:12]
        reasons.append(f"the scene file or its meshes changed (hash {old}… → {new}…)")
    if stored.get("engine") != wanted["engine"]:
        reasons.append(f"engine {stored.get('engine')!r} ≠ {wanted['engine']!r}")
    s_old, s_new = stored.get("settings") or {}, wanted["settings"]
    changed = sorted(k for k in set(s_old) | set(s_new) if s_old.get(k) != s_new.get(k))
    if changed:
        reasons.append("settings changed: " + ", ".join(f"{k} {s_old.get(k)!r} → {s_new.get(k)!r}" for k in changed))
    return "; ".join(reasons) or "the key differs"


@dataclass
class StoreStatus:
    """What the store holds for one reference: ``state`` is ``current``, ``missing``, ``stale`` (another
    key: left alone without ``update``) or ``damaged`` (unreadable or failing its checksum: rewritten)."""

    state: str
    path: Path
    reason: str = ""


@dataclass
class ReferenceRecord:
    """How a reference was obtained for one run.

    Attributes
    ----------
    scene, variant : str
    path : str, its place in the store
    state : str, ``current`` (reused), ``missing`` or ``stale`` (both rendered)
    stored : bool, whether this run wrote the file
    reason : str, why it was stale
    seconds : float, time to read or render it
    message : str, one line for the user
    metadata : dict, the reference's header (plan, stats, settings)
    """

    scene: str
    variant: str
    path: str
    state: str
    stored: bool
    reason: str
    seconds: float
    message: str
    metadata: dict = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict:
        return asdict(self)


def _has_check(path) -> bool:
    from shadecheck.shading.image_io import has_checksum

    return has_checksum(path)


def _short(exc: BaseException, path) -> str:
    """An error's one line without the file name it starts with (the record names the file)."""
    text = " ".join(str(exc).split())
    prefix = f"{path}: "
    return text[len(prefix):] if text.startswith(prefix) else text


MAX_FOLDER_NAME = 100  # characters of a scene's folder name; longer names keep a digest of the rest


def safe_name(name: str) -> str:
    """A scene's name as one folder name that stays inside the folder it is made in.

    Characters other than letters, digits, ``.``, ``_`` and ``-`` become ``_``; leading dots become
    ``_`` too, so that ``..`` and ``.`` never leave or alias the store and ``.flip`` (the FLIP cache)
    or any hidden entry is never a scene's folder; a long name is cut, with a digest of the whole.
    """
    safe = re.sub(r"[^A-Za-z0-9._-]", "_", name)
    stripped = safe.lstrip(".")
    safe = "_" * (len(safe) - len(stripped)) + stripped
    if len(safe) > MAX_FOLDER_NAME:
        safe = safe[:MAX_FOLDER_NAME - 13] + "-" + hashlib.sha256(name.encode("utf-8", "surrogatepass")).hexdigest()[:12]
    return safe or "_"


class ReferenceStore:
    """Reference EXRs under ``root`` (created on first write)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)

    def path_for(self, scene, variant: str) -> Path:
        path = getattr(scene, "path", None)  # resolved by the loader
        where = None if path is None else scene.source_hash if Path(path).suffix == ".json" else str(path)
        key = {"settings": reference_settings(scene, variant), "scene_file": where}
        digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()
        return self.root / safe_name(scene.name) / f"{variant}-{digest[:12]}.exr"

    def status(self, scene, variant: str) -> StoreStatus:
        """Whether the stored reference can be reused, without reading its pixels."""
        path = self.path_for(scene, variant)
        if not scene.source_hash:
            return StoreStatus("stale", path, "the scene has no source hash, so no stored file can be trusted")
        if not path.is_file():
            return StoreStatus("missing", path)
        try:
            meta = read_exr_metadata(path)
            checked = _has_check(path)
        except PermissionError as exc:  # someone else's file: not ours to rewrite
            return StoreStatus("stale", path, f"unreadable ({exc.strerror})")
        except Exception as exc:  # a truncated, damaged or foreign file
            return StoreStatus("damaged", path, f"unreadable header ({_short(exc, path)})")
        if not checked:
            return StoreStatus("damaged", path, "no pixel checksum in its header (damaged, or written before "
                                                "store version 2)")
        reason = key_mismatch(key_of(meta), reference_key(scene, variant))
        return StoreStatus("stale", path, reason) if reason else StoreStatus("current", path)

    def get(self, scene, variant: str, *, update: bool = False, write: bool = True,
            render: Callable | None = None, threads: int | None = None,
            progress=None) -> tuple[RenderImage, ReferenceRecord]:
        """The reference image of ``scene``: reused when current, otherwise rendered.

        Parameters
        ----------
        variant : {"shadows", "local", "flat", "gouraud", "phong"}
        update : bool
            Rewrite a stale stored file (``--update``); without it a stale file is left alone.
        write : bool
            False never writes (a read-only store): missing references are rendered for the run only.
        render : callable, optional
            ``render(scene, local_only=..., shading=..., threads=..., progress=...) -> RenderResult``;
            default: the ``raytrace`` engine.

        Returns
        -------
        image : RenderImage
        record : ReferenceRecord
        """
        if variant not in VARIANTS:
            raise ValueError(f"unknown reference variant {variant!r} (expected one of {', '.join(VARIANTS)})")
        label = f"reference {scene.name}/{variant}"
        status = self.status(scene, variant)
        t0 = time.perf_counter()
        if status.state == "current":
            try:
                image, meta = read_exr(status.path)
            except PermissionError as exc:
                status = StoreStatus("stale", status.path, f"unreadable ({exc.strerror})")
            except Exception as exc:  # DamagedImage: a checksum or channel list that does not match
                status = StoreStatus("damaged", status.path, _short(exc, status.path))
            else:
                # Check the key again on the data actually read: another process may have
                # replaced the file between the header check and the read.
                reason = key_mismatch(key_of(meta), reference_key(scene, variant))
                if reason is None:
                    seconds = time.perf_counter() - t0
                    return image, ReferenceRecord(scene.name, variant, str(status.path), "current", False, "",
                                                  seconds, f"{label}: reused {status.path}", meta)
                status = StoreStatus("stale", status.path, reason)
        result = self._render(scene, variant, render, threads, progress)
        seconds = time.perf_counter() - t0
        store_it = write and (status.state in ("missing", "damaged") or update) and bool(scene.source_hash)
        stored = False
        note = ""
        if store_it:
            try:
                write_exr(status.path, result.image, {**result.header_metadata(), "store": {"version": STORE_VERSION,
                                                                                     "variant": variant}})
                stored = True
            except OSError as exc:  # read-only, full disk (OpenEXR's RuntimeError arrives as ENOSPC)
                note = f"; could not store it: {exc.filename or status.path}: {exc.strerror or exc}"
        if status.state == "missing":
            where = f" and stored at {status.path}" if stored else " for this run (not stored)"
            message = f"{label}: missing, rendered in {seconds:.2f} s{where}{note}"
        elif status.state == "damaged":
            done = f"rewritten {status.path}" if stored else "not rewritten"
            message = f"{label}: DAMAGED ({status.reason}); re-rendered in {seconds:.2f} s and {done}{note}"
        elif stored:
            message = f"{label}: STALE ({status.reason}); re-rendered in {seconds:.2f} s and rewritten {status.path}"
        else:
            hint = "; run with --update to rewrite it" if write and scene.source_hash else ""
            message = (f"{label}: STALE ({status.reason}); re-rendered in {seconds:.2f} s for this run, "
                       f"the stored file was left alone{hint}{note}")
        return result.image, ReferenceRecord(scene.name, variant, str(status.path), status.state, stored,
                                             status.reason, seconds, message, result.metadata())

    @staticmethod
    def _render(scene, variant, render, threads, progress):
        local_only, shading = VARIANTS[variant]
        if render is None:
            from shadecheck.validation.engines import render_with

            return render_with(REFERENCE_ENGINE, scene, local_only=local_only, shading=shading, threads=threads,
                               progress=progress)
        return render(scene, local_only=local_only, shading=shading, threads=threads, progress=progress)
