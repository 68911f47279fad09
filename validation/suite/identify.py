"""Images explained: when an image fails the model reference it was judged by, which other one it matches.

A failing verdict says that the image is not what its mode and conventions should compute; often it is
exactly what *another* pipeline rule computes — a Gouraud mode that lights per fragment, flat shading by
the provoking vertex, three.js's profile, a PNG holding linear values. :func:`identify` tries the other
model references that could have produced the image, each judged by the same gate (the verdict's
tolerances and quantization allowance, exact ties exempt: :func:`comparison.compare.gate`) and says which match, with one line per kind of match.

The search is bounded and data-driven (nothing here spells a convention's values; new conventions and
profiles in :mod:`scenes.conventions` are searched automatically). The candidates, in the order tried:

1. for an 8- or 16-bit image, the other encodings (sRGB ↔ linear) under the stated model — no render;
2. the other shading modes under the stated conventions;
3. each value of each convention, one at a time from the stated ones, in the stated mode;
4. each profile (all its conventions at once) in every mode.

That is at most ``(E − 1) + (M − 1) + Σ_c (|choices_c| − 1) + P·M`` candidates (E encodings, M modes, P
profiles; 33 with today's registry): :func:`search_bound`. A candidate whose reference is bit-identical to
the stated one (a convention that changes nothing in this scene) or to an earlier candidate's is not
judged again, and the search stops at the first exact match (it passes and its max error is at most
:data:`EXACT`) unless ``exhaustive``. Candidate references come through the same ``references`` callable
as the verdict's — the reference store, under their own keys — so a second identification renders nothing.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field

import numpy as np

from shadecheck.validation.engines import IDENTIFY_POLICIES
from shadecheck.scenes.conventions import CONVENTIONS, GRID_CONVENTIONS, PROFILES
from shadecheck.scenes.conventions import SHADING_MODES
from shadecheck.shading.image_io import srgb_decode

# A match this close (max threshold error) is the answer: rounding level of a float render (the numpy
# rasterizer is within 1e-5 of its model reference, GL on llvmpipe 3e-5), 0 for an 8-bit file.
EXACT = 1e-4
BEST = 3  # matches reported, best first
POLICIES = IDENTIFY_POLICIES

# What each mode computes, for the one-line explanation of a mode match.
MODE_WORDS = {"phong": "lights per fragment (interpolated normals)",
              "gouraud": "lights per vertex and interpolates the colours",
              "flat": "lights once per triangle"}


@dataclass(frozen=True)
class Candidate:
    """One model reference that could have produced the image.

    ``conventions`` holds only the values that differ from the stated ones; ``encoding`` is None when the
    image is decoded as stated; ``kind`` is ``encoding``, ``mode``, ``convention`` or ``profile``.
    """

    shading: str
    kind: str
    conventions: tuple[tuple[str, str], ...] = ()
    profile: str | None = None
    encoding: str | None = None


@dataclass
class Match:
    """A candidate judged: its ``max_error`` (threshold error, beauty) and whether it ``passed`` the gate."""

    candidate: Candidate
    max_error: float
    passed: bool
    percent_over_fail: float
    explanation: str

    @property
    def name(self) -> str:
        """``phong``, ``flat = provoking``, ``profile threejs-phong (flat)``, ``encoding linear`` …"""
        c = self.candidate
        if c.kind == "encoding":
            return f"encoding {c.encoding}"
        if c.kind == "profile":
            return f"profile {c.profile} ({c.shading})"
        if c.kind == "convention":
            return ", ".join(f"{k} = {v}" for k, v in c.conventions)
        return c.shading

    def to_dict(self) -> dict:
        c = self.candidate
        return {"shading": c.shading, "profile": c.profile, "conventions": dict(c.conventions),
                "encoding": c.encoding, "max_error": float(self.max_error), "passed": bool(self.passed),
                "percent_over_fail": float(self.percent_over_fail), "kind": c.kind, "name": self.name,
                "explanation": self.explanation}


@dataclass
class Identification:
    """What :func:`identify` found and what it cost."""

    matches: list[Match]
    bound: int
    judged: int
    identical: int
    rendered: int
    reused: int
    exact: bool
    seconds: float
    notes: list[str] = field(default_factory=list)

    def stats(self) -> dict:
        return {"bound": self.bound, "judged": self.judged, "identical_references": self.identical,
                "references_rendered": self.rendered, "references_reused": self.reused,
                "stopped_at_exact_match": self.exact, "seconds": self.seconds, "notes": list(self.notes)}


def search_bound(mode: str, stated: dict, encodings: tuple[str, ...] = ()) -> int:
    """How many candidates :func:`candidates` can give at most (see the module docstring)."""
    return len(candidates(mode, stated, encodings))


def candidates(mode: str, stated: dict, encodings: tuple[str, ...] = ()) -> list[Candidate]:
    """Every candidate for an image judged in ``mode`` under the ``stated`` conventions, in the order tried.

    Parameters
    ----------
    mode : str, the mode the image was judged in
    stated : dict, convention name → value, the conventions it was judged under
    encodings : tuple of str, the other encodings its integer codes may have (empty for a float image)
    """
    out = [Candidate(mode, "encoding", encoding=e) for e in encodings]
    out += [Candidate(m, "mode") for m in SHADING_MODES if m != mode]
    for name, convention in CONVENTIONS.items():
        out += [Candidate(mode, "convention", ((name, v),)) for v in convention.values if v != stated.get(name)]
    seen = {(c.shading, c.conventions) for c in out if c.kind != "encoding"}
    for profile in PROFILES.values():
        # The GPU's grid stays the stated one: a profile says what a pipeline computes, not its precision.
        diff = tuple((k, v) for k, v in profile.values().items()
                     if k in stated and stated[k] != v and k not in GRID_CONVENTIONS)
        # The stated mode first: a pipeline's profile is likelier than a profile in another mode.
        for m in sorted(SHADING_MODES, key=lambda x: x != mode):
            if (m, diff) in seen or (not diff and m == mode):
                continue  # the same model as a candidate above (or as the stated one)
            seen.add((m, diff))
            out.append(Candidate(m, "profile", diff, profile.name))
    return out


def explain(c: Candidate, mode: str, stated: dict, stated_encoding: str | None) -> str:
    """One line per kind of match: what the pipeline evidently computes."""
    if c.kind == "encoding":
        if c.encoding == "linear":
            return (f"the file holds linear values, not {stated_encoding} codes: judge it with --encoding linear "
                    "(or encode it as sRGB, as 8-bit images should be)")
        return f"the file holds {c.encoding} codes, not {stated_encoding} values: judge it with --encoding {c.encoding}"
    if c.kind == "mode":
        return f"this pipeline {MODE_WORDS.get(c.shading, 'computes ' + c.shading)} in its {mode} mode"
    if c.kind == "convention":
        (name, value), = c.conventions
        conv = CONVENTIONS[name]
        return (f"this pipeline computes {name} = {value}, not {stated.get(name)} ({conv.help}): judge it with "
                f"{conv.option} {value}")
    profile = PROFILES[c.profile]
    where = f" in its {mode} mode" if c.shading == mode else f", and {MODE_WORDS.get(c.shading, c.shading)} in its {mode} mode"
    return f"this pipeline follows the {profile.name} profile ({profile.description}){where}: judge it with --profile {profile.name}"


def _digest(image, with_layers: bool) -> str:
    h = hashlib.sha1(np.ascontiguousarray(image.beauty).tobytes())
    if with_layers:
        for name in image.term_names:
            h.update(np.ascontiguousarray(image.layer(name)).tobytes())
    return h.hexdigest()


def _redecoded(inputs, encoding: str):
    """``inputs`` (an 8- or 16-bit file) with its codes decoded as ``encoding``."""
    from dataclasses import replace

    from shadecheck.shading.image_io import RenderImage

    codes, bits, _ = inputs.quantization
    values = codes.astype(np.float64) / float((1 << bits) - 1)
    linear = (srgb_decode(values) if encoding == "srgb" else values).astype(np.float32)
    old = inputs.image
    image = RenderImage(linear, old.ambient, old.diffuse, old.specular, old.alpha, old.depth_cue)
    return replace(inputs, image=image, quantization=(codes, bits, encoding))


def identify(inputs, scene, mode: str, stated_reference, *, references, tolerances, ties,
             terms: dict | None = None, exhaustive: bool = False, silhouettes=None) -> Identification:
    """The other model references ``inputs`` matches, best first (at most :data:`BEST`).

    Parameters
    ----------
    inputs : comparison.compare.Inputs, the test as the verdict judged it
    scene : Scene, under the conventions the test was judged by (the stated ones)
    mode : str, the mode it was judged in
    stated_reference : RenderImage, the model reference the verdict used
    references : callable ``(variant, scene) → (RenderImage, ReferenceRecord)``, e.g. the store
    tolerances : Tolerances, the verdict's gate (:func:`comparison.compare.gate`)
    ties : callable ``(RenderImage) → (H, W) bool or None``, the pixels not judged against that reference
        (exact edge ties within the test pipeline's precision, as the verdict's)
    terms : dict, optional, the verdict's per-term metrics: negative test values fail every candidate alike
    exhaustive : bool, judge every candidate (no stop at the first exact match)
    silhouettes : (H, W) bool, optional, the verdict's silhouette pixels, where the allowance applies
        (:func:`comparison.compare.excusable`): a candidate passes only as the verdict would
    """
    from shadecheck.validation.comparison.compare import gate

    t0 = time.perf_counter()
    stated = scene.raster.to_dict()
    quantized = inputs.quantization is not None
    stated_encoding = inputs.quantization[2] if quantized else None
    if quantized:
        from shadecheck.validation.comparison.image_files import ENCODINGS

        encodings = tuple(e for e in ENCODINGS if e != stated_encoding)
    else:
        encodings = ()
    todo = candidates(mode, stated, encodings)
    layers = inputs.has_layers
    seen = {_digest(stated_reference, layers)}
    judged: list[Match] = []
    notes: list[str] = []
    identical = rendered = reused = 0
    exact = False
    for c in todo:
        test = _redecoded(inputs, c.encoding) if c.kind == "encoding" else inputs
        if c.kind == "encoding":
            image = stated_reference
        else:
            try:
                variant_scene = scene.with_overrides(raster=dict(c.conventions)) if c.conventions else scene
                image, record = references(c.shading, variant_scene)
            except Exception as exc:  # a rule this scene cannot follow: that candidate is out, not the verdict
                notes.append(f"{Match(c, 0.0, False, 0.0, '').name}: no reference ({type(exc).__name__}: {exc})")
                continue
            if record is not None and getattr(record, "state", "current") == "current":
                reused += 1
            else:
                rendered += 1
            digest = _digest(image, layers)
            if digest in seen:
                identical += 1
                continue
            seen.add(digest)
        failures, beauty = gate(test, image, tolerances, exempt=ties(image), terms=terms, silhouettes=silhouettes)
        m = Match(c, float(beauty.max_error), not failures, float(beauty.percent_over_fail),
                  explain(c, mode, stated, stated_encoding))
        judged.append(m)
        if m.passed and m.max_error <= EXACT and not exhaustive:
            exact = True
            break
    ranked = sorted(judged, key=lambda m: (not m.passed, m.max_error))
    return Identification(ranked[:BEST], len(todo), len(judged), identical, rendered, reused, exact,
                          time.perf_counter() - t0, notes)
