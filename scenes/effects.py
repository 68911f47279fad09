"""A scene without one of its effects: what an image that lacks a term entirely should have shown.

Identification (:mod:`validation.suite.identify`) tries "the depth cue is not applied" and "no ambient
light" as candidates (:data:`scenes.conventions.MISSING_EFFECTS`). They are not conventions — no real
pipeline *computes* a scene without its fog; a page that forgets ``material.fog = true`` does — so they
are scene changes, made here, for the candidate's reference only. The changed scene has its own name
and content hash, so its references are stored beside the scene's, never over them.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace

from shadecheck.scenes.conventions import MISSING_EFFECTS
from shadecheck.scenes.model import Scene


def has_effect(scene: Scene, effect: str) -> bool:
    """Whether ``scene`` has ``effect`` at all (a candidate without it would change nothing otherwise)."""
    if effect == "depth-cue":
        return scene.depth_cue is not None
    if effect == "ambient":
        return any(float(c) != 0.0 for c in scene.ambient)
    raise KeyError(f"unknown effect {effect!r} (expected one of: {', '.join(MISSING_EFFECTS)})")


def without(scene: Scene, effects) -> Scene:
    """``scene`` with each of ``effects`` (names of :data:`MISSING_EFFECTS`) removed.

    The result's ``name`` gains ``/without-EFFECT`` and its ``source_hash`` is re-derived (empty stays
    empty: a scene with no file is never stored), so a reference store keys it apart from the scene.
    """
    effects = tuple(sorted(effects))
    if not effects:
        return scene
    for effect in effects:
        if not has_effect(scene, effect):
            raise ValueError(f"the scene has no {effect} to remove")
        if effect == "depth-cue":
            scene = replace(scene, depth_cue=None)
        elif effect == "ambient":
            scene = replace(scene, ambient=(0.0, 0.0, 0.0))
    tag = "/".join(f"without-{e}" for e in effects)
    digest = (hashlib.sha256(f"{scene.source_hash}:{tag}".encode()).hexdigest() if scene.source_hash else "")
    return replace(scene, name=f"{scene.name}/{tag}", source_hash=digest)
