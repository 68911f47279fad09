"""Images explained: when an image fails the model reference it was judged by, which other one it matches.

A failing verdict says that the image is not what its mode and conventions should compute; often it is
exactly what *another* pipeline rule computes — a Gouraud mode that lights per fragment, flat shading by
the provoking vertex, three.js's profile, a PNG holding linear values — or several at once (Babylon.js's
flat mode is Blinn-Phong *and* lit per fragment). :func:`identify` searches the model references that
could have produced the image, each judged by the same gate (the verdict's tolerances and quantization
allowance, exact ties exempt: :func:`comparison.compare.gate`), and says which match: the *fingerprint*,
every convention that differs from the stated ones, with the options that judge the image as it is.

The search is bounded and data-driven (nothing here spells a convention's values: every convention of
:data:`scenes.conventions.CONVENTIONS` and every profile joins automatically). It runs in two stages:

1. **One change from the stated model**, cheapest first: for an 8- or 16-bit image the other encodings
   (no render); the other shading modes; each value of each convention, one at a time; each effect the
   scene has that the image may lack entirely (:data:`~scenes.conventions.MISSING_EFFECTS`: the depth cue,
   the ambient light — a scene changed for the reference, :func:`scenes.effects.without`); each profile
   (all its conventions at once) in each mode *that pipeline has* (:attr:`Profile.modes`).
2. **Best-first combinations** (greedy): from the candidate with the lowest error (the RMSE of the
   beauty, over every image given), every single change again — each convention value (or back to the
   stated one), each missing effect, each mode — and on to the best of those while the error falls, at
   most :data:`MAX_STEPS` steps (so up to 1 + :data:`MAX_STEPS` − 1 changes beyond a profile's jump).

Bounds: at most :data:`MAX_CANDIDATES` candidates and :data:`MAX_SECONDS` seconds (the search says when it
stopped at one). A candidate whose references are bit-identical to the stated ones (a convention that changes
nothing in this scene) or to an earlier candidate's is not judged again, and the search stops at the first
exact match (it passes and its max error is at most :data:`EXACT`) — in ``exhaustive`` mode only once the
first stage is complete. Candidate references come through the same ``references`` callable as the
verdict's — the reference store, under their own keys — so a second identification renders nothing.

Exact ties: the images may not tell several models apart (``clamp = none``, ``clamp = fragment`` and
``GL_SEPARATE_SPECULAR_COLOR`` are one image where no vertex colour exceeds 1 in a part). The search never
picks among them by the order it tried them: a profile is judged even when its reference is bit-identical to an
earlier single change (and, when the search stops at an exact match, the profiles after it still are); the
model a profile computes (its match pruned to the rules the images show) ranks first (:func:`_rank`: a
documented pipeline) and its explanation names that profile; the tie is reported
(:attr:`Identification.undetermined`, :func:`ambiguity`), and a saved profile is refused when no profile is
among the ties (validation/tools.py).

Several images of one pipeline (:func:`identify_all`, ``compare IMG1 IMG2 … SCENE``) are judged together:
a candidate passes only where it passes *every* image, so a convention that fits some of them is never
advised when another row explains all. Advice ("judge it with …") is given for passing candidates only.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from shadecheck.validation.engines import IDENTIFY_POLICIES
from shadecheck.scenes.conventions import CONVENTIONS, GRID_CONVENTIONS, MISSING_EFFECTS, PROFILES
from shadecheck.scenes.conventions import SHADING_MODES
from shadecheck.shading.image_io import srgb_decode

# A match this close (max threshold error) is the answer: rounding level of a float render (the numpy
# rasterizer is within 1e-5 of its model reference, GL on llvmpipe 3e-5), 0 for an 8-bit file.
EXACT = 1e-4
BEST = 3  # matches reported, best first
POLICIES = IDENTIFY_POLICIES
# The search's bounds: greedy steps of the second stage, candidates judged in all, seconds in all.
MAX_STEPS = 4
MAX_CANDIDATES = 160
MAX_SECONDS = 300.0

# What each mode computes, for the one-line explanation of a mode match.
MODE_WORDS = {"phong": "lights per fragment (interpolated normals)",
              "gouraud": "lights per vertex and interpolates the colours",
              "flat": "lights once per triangle"}


@dataclass(frozen=True)
class Candidate:
    """One model reference that could have produced the image.

    ``conventions`` holds only the values that differ from the stated ones (registry order); ``encoding`` is
    None when the image is decoded as stated; ``effects`` the scene's effects the reference leaves out;
    ``shading`` None: each image in its own mode; ``kind`` is ``encoding``, ``mode``, ``convention``,
    ``effect``, ``profile`` or ``combination`` (a state of the greedy stage, ``steps`` from the stated one).
    """

    shading: str | None
    kind: str
    conventions: tuple[tuple[str, object], ...] = ()
    profile: str | None = None
    encoding: str | None = None
    effects: tuple[str, ...] = ()
    steps: int = 1

    @property
    def key(self) -> tuple:
        """What determines the references and the decoding (two candidates with one key are one model)."""
        return (self.shading, self.conventions, self.encoding, self.effects)


@dataclass(frozen=True)
class Subject:
    """One image to explain, as its verdict judged it.

    ``inputs`` (comparison.compare.Inputs), the ``scene`` under the stated conventions, its ``mode``, the
    stated model ``reference`` (RenderImage), ``tolerances`` (the verdict's gate), ``ties`` (callable
    ``RenderImage → (H, W) bool or None``: the pixels not judged against a reference) and the verdict's
    per-term ``terms`` (negative test values fail every candidate alike) and ``silhouettes`` ((H, W) bool, the
    verdict's silhouette pixels, where the allowance applies (:func:`comparison.compare.excusable`): a candidate
    passes only as the verdict would).
    """

    inputs: object
    scene: object
    mode: str
    reference: object
    tolerances: object
    ties: Callable
    terms: dict | None = None
    silhouettes: object = None


@dataclass
class Match:
    """A candidate judged: its ``max_error`` (threshold error, beauty; the largest over the images), whether it
    ``passed`` the gate on every image, and ``score`` (the beauty's RMSE over them: what the search minimizes)."""

    candidate: Candidate
    max_error: float
    passed: bool
    percent_over_fail: float
    explanation: str
    score: float = 0.0
    fingerprint: dict = field(default_factory=dict)
    profiles: list = field(default_factory=list)  # the profiles that compute this model (exact matches only)

    @property
    def name(self) -> str:
        """``phong``, ``flat = provoking``, ``profile threejs-phong (flat)``, ``encoding linear``,
        ``without depth-cue``, ``phong: highlight = blinn-phong, flat = fragment`` …"""
        c = self.candidate
        if c.kind == "encoding":
            return f"encoding {c.encoding}"
        if c.kind == "profile":
            return f"profile {c.profile} ({c.shading})"
        parts = [f"{k} = {_shown(v)}" for k, v in c.conventions] + [f"without {e}" for e in c.effects]
        if c.encoding is not None:
            parts.append(f"encoding {c.encoding}")
        if c.kind == "mode" or not parts:
            return str(c.shading)
        head = f"{c.shading}: " if c.kind == "combination" and c.shading else ""
        return head + ", ".join(parts)

    def to_dict(self) -> dict:
        c = self.candidate
        return {"shading": c.shading, "profile": c.profile, "conventions": dict(c.conventions),
                "encoding": c.encoding, "effects": list(c.effects), "max_error": float(self.max_error),
                "passed": bool(self.passed), "percent_over_fail": float(self.percent_over_fail), "kind": c.kind,
                "name": self.name, "explanation": self.explanation, "rmse": float(self.score),
                "steps": c.steps, "profiles": list(self.profiles),
                **({"fingerprint": self.fingerprint} if self.fingerprint else {})}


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
    steps: int = 0
    images: int = 1
    stopped: str = ""
    undetermined: list[str] = field(default_factory=list)
    differing: list[str] = field(default_factory=list)  # the conventions the tied models differ in

    def stats(self) -> dict:
        return {"bound": self.bound, "judged": self.judged, "identical_references": self.identical,
                "references_rendered": self.rendered, "references_reused": self.reused,
                "stopped_at_exact_match": self.exact, "seconds": self.seconds, "notes": list(self.notes),
                "greedy_steps": self.steps, "images": self.images, "stopped": self.stopped,
                "undetermined": list(self.undetermined),
                "ambiguity": ambiguity(self.undetermined, bool(self.matches[0].profiles), self.differing)
                if self.undetermined else ""}


def _shown(value) -> str:
    return "unset" if value is None else str(value)


def _ordered(conventions: dict) -> tuple:
    """A conventions dict as a candidate holds it: registry order, hashable."""
    return tuple((k, conventions[k]) for k in CONVENTIONS if k in conventions)


def profile_diff(profile, stated: dict) -> tuple:
    """A profile's conventions where they differ from ``stated`` (the GPU's grid stays the stated one: a
    profile says what a pipeline computes, not its precision)."""
    return tuple((k, v) for k, v in profile.values().items()
                 if k in stated and stated[k] != v and k not in GRID_CONVENTIONS)


def search_bound(mode: str, stated: dict, encodings: tuple[str, ...] = (), effects: tuple[str, ...] = ()) -> int:
    """How many candidates the search can judge at most: the first stage, then :data:`MAX_STEPS` − 1 greedy
    steps of single changes, capped at :data:`MAX_CANDIDATES` (see the module docstring)."""
    singles = sum(len(c.values) for c in CONVENTIONS.values()) + len(effects) + len(SHADING_MODES)
    first = len(candidates(mode, stated, encodings, effects))
    return min(MAX_CANDIDATES, first + (MAX_STEPS - 1) * singles)


def candidates(mode: str | None, stated: dict, encodings: tuple[str, ...] = (),
               effects: tuple[str, ...] = ()) -> list[Candidate]:
    """The first stage's candidates for images judged in ``mode`` under the ``stated`` conventions, in order.

    Parameters
    ----------
    mode : str, the mode the images were judged in (None: several modes, no mode candidates)
    stated : dict, convention name → value, the conventions they were judged under
    encodings : tuple of str, the other encodings their integer codes may have (empty for float images)
    effects : tuple of str, the effects of :data:`MISSING_EFFECTS` the scene has (each may be missing)
    """
    out = [Candidate(mode, "encoding", encoding=e) for e in encodings]
    out += [Candidate(m, "mode") for m in SHADING_MODES if mode is not None and m != mode]
    for name, convention in CONVENTIONS.items():
        out += [Candidate(mode, "convention", ((name, v),)) for v in convention.values if v != stated.get(name)]
    out += [Candidate(mode, "effect", effects=(e,)) for e in effects]
    seen = {(c.shading, c.conventions) for c in out if c.kind in ("mode", "convention")}
    for profile in PROFILES.values():
        diff = profile_diff(profile, stated)
        # The stated mode first: a pipeline's profile is likelier than a profile in another mode; only the
        # modes the pipeline has (MeshLambertMaterial has no Gouraud mode: that is threejs-gouraud).
        modes = [mode] if mode is None else sorted(SHADING_MODES, key=lambda x: x != mode)
        for m in modes:
            if m is not None and m not in profile.modes:
                continue
            if (m, diff) in seen or (not diff and m == mode):
                continue  # the same model as a candidate above (or as the stated one)
            seen.add((m, diff))
            out.append(Candidate(m, "profile", diff, profile.name))
    return out


def neighbours(c: Candidate, stated: dict, effects: tuple[str, ...], several_modes: bool) -> list[Candidate]:
    """Every candidate one change away from ``c`` (the greedy stage): each other value of each convention
    (its stated value removes the change), each effect not yet left out, each other mode."""
    current = dict(c.conventions)
    out = []
    for name, convention in CONVENTIONS.items():
        value_now = current.get(name, stated.get(name))
        for v in convention.values:
            if v == value_now:
                continue
            changed = {**current, name: v}
            if v == stated.get(name):
                del changed[name]
            out.append(replace(c, kind="combination", conventions=_ordered(changed), profile=None,
                               steps=c.steps + 1))
    for e in effects:
        if e not in c.effects:
            out.append(replace(c, kind="combination", effects=tuple(sorted(c.effects + (e,))), profile=None,
                               steps=c.steps + 1))
    if not several_modes:
        out += [replace(c, kind="combination", shading=m, profile=None, steps=c.steps + 1)
                for m in SHADING_MODES if m != c.shading]
    return out


def closest_profile(values: dict, mode: str | None) -> tuple[str, dict]:
    """The profile (having ``mode``) that ``values`` (every convention) differ least from, and those
    differences: ``(name, {convention: value})`` — what a saved profile builds on."""
    best = None
    for profile in PROFILES.values():
        if mode is not None and mode not in profile.modes:
            continue
        base = profile.values()
        diff = {k: v for k, v in values.items() if v != base[k]}
        if best is None or len(diff) < len(best[1]):
            best = (profile.name, diff)
    return best


def fingerprint(c: Candidate, stated_values: dict, stated_mode: str | None, stated_encoding: str | None) -> dict:
    """Every convention a passing candidate changes, the profile it is closest to and the options that judge
    the image as it is: ``{"differs", "profile", "overrides", "options", "effects", "shading"}``."""
    values = {**stated_values, **dict(c.conventions)}
    mode = c.shading if c.shading is not None else stated_mode
    base, overrides = closest_profile(values, mode)
    options = [f"--profile {base}"] + [f"{CONVENTIONS[k].option} {v}" for k, v in overrides.items() if v is not None]
    if mode is not None:  # the mode the images are judged in (a PNG states none: phong otherwise)
        options.insert(0, f"--shading {mode}")
    if c.encoding is not None:
        options.append(f"--encoding {c.encoding}")
    differs = {k: {"value": v, "stated": stated_values.get(k)} for k, v in c.conventions}
    return {"differs": differs, "profile": base, "overrides": overrides, "options": " ".join(options),
            "effects": list(c.effects), "shading": mode, "stated_encoding": stated_encoding}


def explain(c: Candidate, mode: str | None, stated: dict, stated_encoding: str | None,
            options: str | None = None) -> str:
    """One line per kind of (passing) match: what the pipeline evidently computes, and how to judge it."""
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
        return (f"this pipeline computes {name} = {_shown(value)}, not {_shown(stated.get(name))} ({conv.help}): "
                f"judge it with {conv.option} {value}")
    if c.kind == "effect":
        (effect,) = c.effects
        return (f"{MISSING_EFFECTS[effect]}: the image lacks the scene's {effect} entirely — a set-up mistake, not a "
                "convention (the pipeline must apply it, e.g. three.js's MeshGouraudMaterial needs "
                "material.fog = true)" if effect == "depth-cue" else
                f"{MISSING_EFFECTS[effect]}: the image lacks the scene's {effect} entirely — a set-up mistake, "
                "not a convention (the pipeline must apply it)")
    if c.kind == "profile":
        profile = PROFILES[c.profile]
        where = (" in each image's mode" if mode is None else f" in its {mode} mode" if c.shading == mode
                 else f", and {MODE_WORDS.get(c.shading, c.shading)} in its {mode} mode")
        return (f"this pipeline follows the {profile.name} profile ({profile.description}){where}: judge it with "
                f"--profile {profile.name}")
    parts = [f"{k} = {_shown(v)} (not {_shown(stated.get(k))})" for k, v in c.conventions]
    if c.shading != mode and c.shading is not None:
        parts.insert(0, f"it {MODE_WORDS.get(c.shading, 'computes ' + c.shading)} in its {mode} mode")
    if c.encoding is not None:
        parts.append(f"the file holds {c.encoding} values")
    text = f"this pipeline differs from the stated model in {len(parts)}: " + ", ".join(parts) if parts else ""
    if c.effects:
        missing = "; ".join(MISSING_EFFECTS[e] for e in c.effects) + " (a set-up mistake, not a convention)"
        text = f"{text}; and {missing}" if text else missing
    return f"{text}: judge it with {options}" if options and c.conventions else text


def _digest(image, with_layers: bool) -> str:
    h = hashlib.sha1(np.ascontiguousarray(image.beauty).tobytes())
    if with_layers:
        for name in image.term_names:
            h.update(np.ascontiguousarray(image.layer(name)).tobytes())
    return h.hexdigest()


def _redecoded(inputs, encoding: str):
    """``inputs`` (an 8- or 16-bit file) with its codes decoded as ``encoding``."""
    from shadecheck.shading.image_io import RenderImage

    codes, bits, _ = inputs.quantization
    values = codes.astype(np.float64) / float((1 << bits) - 1)
    linear = (srgb_decode(values) if encoding == "srgb" else values).astype(np.float32)
    old = inputs.image
    image = RenderImage(linear, old.ambient, old.diffuse, old.specular, old.alpha, old.depth_cue)
    return replace(inputs, image=image, quantization=(codes, bits, encoding))


def identify(inputs, scene, mode: str, stated_reference, *, references, tolerances, ties,
             terms: dict | None = None, exhaustive: bool = False, silhouettes=None) -> Identification:
    """The other model references ``inputs`` matches, best first (at most :data:`BEST`): :func:`identify_all`
    of one image.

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
    exhaustive : bool, judge every first-stage candidate (no stop at the first exact match before)
    silhouettes : (H, W) bool, optional, the verdict's silhouette pixels (:class:`Subject`)
    """
    subject = Subject(inputs, scene, mode, stated_reference, tolerances, ties, terms, silhouettes)
    return identify_all([subject], references=references, exhaustive=exhaustive)


class _Search:
    """The state of one search: what was judged, what it cost, and the bounds (see :func:`identify_all`)."""

    def __init__(self, subjects: list[Subject], references, max_candidates: int, max_seconds: float):
        self.subjects, self.references = subjects, references
        self.max_candidates, self.max_seconds = max_candidates, max_seconds
        self.t0 = time.perf_counter()
        self.layers = all(s.inputs.has_layers for s in subjects)
        # digest → the kind of the first candidate with those references ("stated": the verdict's own)
        self.seen = {(None, tuple(_digest(s.reference, self.layers) for s in subjects)): "stated"}
        self.keys: set = set()
        self.judged: list[Match] = []
        self.notes: list[str] = []
        self.identical = self.rendered = self.reused = self.tried = 0
        self.stopped = ""

    def out_of_bounds(self) -> bool:
        if self.tried >= self.max_candidates:
            self.stopped = f"stopped at the bound of {self.max_candidates} candidates"
        elif time.perf_counter() - self.t0 > self.max_seconds:
            self.stopped = f"stopped at the bound of {self.max_seconds:g} s"
        return bool(self.stopped)

    def images_for(self, c: Candidate):
        """Each subject's reference under ``c`` (None and a note when the scene cannot follow it)."""
        from shadecheck.scenes.effects import without

        images = []
        for s in self.subjects:
            if c.conventions == () and c.effects == () and c.shading in (None, s.mode):
                images.append(s.reference)  # an encoding candidate: the stated model
                continue
            try:
                variant_scene = s.scene.with_overrides(raster=dict(c.conventions)) if c.conventions else s.scene
                variant_scene = without(variant_scene, c.effects)
                image, record = self.references(c.shading or s.mode, variant_scene)
            except Exception as exc:  # a rule this scene cannot follow: that candidate is out, not the verdict
                self.notes.append(f"{Match(c, 0.0, False, 0.0, '').name}: no reference ({type(exc).__name__}: {exc})")
                return None
            if record is not None and getattr(record, "state", "current") == "current":
                self.reused += 1
            else:
                self.rendered += 1
            images.append(image)
        return images

    def exact_everywhere(self, c: Candidate) -> bool:
        """Whether ``c`` matches every image exactly (passes, max error ≤ :data:`EXACT`); not counted as judged."""
        from shadecheck.validation.comparison.compare import gate

        images = self.images_for(c)
        if images is None:
            return False
        for s, image in zip(self.subjects, images):
            test = _redecoded(s.inputs, c.encoding) if c.encoding is not None else s.inputs
            failures, beauty = gate(test, image, s.tolerances, exempt=s.ties(image), terms=s.terms,
                                    silhouettes=s.silhouettes)
            if failures or float(beauty.max_error) > EXACT:
                return False
        return True

    def judge(self, c: Candidate) -> Match | None:
        """``c`` judged on every image (None: already judged, bit-identical to an earlier one, or no reference)."""
        from shadecheck.validation.comparison.compare import gate

        if c.key in self.keys:
            return None
        self.keys.add(c.key)
        self.tried += 1
        images = self.images_for(c)
        if images is None:
            return None
        # Bit-identical references are one model only under one decoding of the test.
        digest = (c.encoding, tuple(_digest(im, self.layers) for im in images))
        owner = self.seen.get(digest)
        # A profile bit-identical to an earlier single change is still judged: the same model, but a documented
        # pipeline, reported under its name (identification prefers it among exact matches: :func:`_rank`).
        if owner is not None and not (c.kind == "profile" and owner not in ("profile", "stated")):
            self.identical += 1
            return None
        self.seen.setdefault(digest, c.kind)
        passed, worst, over, squares = True, 0.0, 0.0, []
        for s, image in zip(self.subjects, images):
            test = _redecoded(s.inputs, c.encoding) if c.encoding is not None else s.inputs
            failures, beauty = gate(test, image, s.tolerances, exempt=s.ties(image), terms=s.terms,
                                    silhouettes=s.silhouettes)
            passed = passed and not failures
            worst, over = max(worst, float(beauty.max_error)), max(over, float(beauty.percent_over_fail))
            squares.append(float(beauty.rmse) ** 2)
        m = Match(c, worst, passed, over, "", float(np.sqrt(np.mean(squares))))
        self.judged.append(m)
        return m


def _exact(m: Match | None) -> bool:
    return m is not None and m.passed and m.max_error <= EXACT


def _backing(judged: list[Match]) -> dict:
    """Model key → the profiles whose exact match, pruned by :func:`_simplest`, is that model: the documented
    pipelines that compute what the images show (a profile pruned to nothing shows none of its rules: its mode)."""
    out: dict = {}
    for m in judged:
        if _exact(m) and m.candidate.kind == "profile" and m.candidate.conventions:
            out.setdefault(m.candidate.key, []).append(m.candidate.profile)
    return out


def _rank(m: Match) -> tuple:
    """Best first: passing, then exact matches — among those a model some profile computes first (a documented
    pipeline explains the images as well as any other flip of the stated conventions, and is the likelier: see
    :func:`_backing`), then the fewest changes — then the lowest max error. Ties keep the order judged (a single
    change before the profile that is the same model: its advice is the precise one)."""
    exact = _exact(m)
    return (not m.passed, not exact, exact and not m.profiles, 0.0 if exact else m.max_error,
            m.candidate.steps, len(m.candidate.conventions))


def undetermined(matches: list[Match]) -> list[str]:
    """The names of the exact matches when there are several: models the images cannot tell apart (empty when
    one model, or none, matches exactly)."""
    ties = [m.name for m in matches if _exact(m)]
    return ties if len(ties) > 1 else []


def differing(matches: list[Match]) -> list[str]:
    """The conventions (registry order) whose values differ among the exact matches: what a deciding image must
    exercise."""
    exact = [dict(m.candidate.conventions) for m in matches if _exact(m)]
    return [k for k in CONVENTIONS if len({repr(c.get(k)) for c in exact}) > 1]


def ambiguity(ties: list[str], profile_first: bool, conventions: list[str] = ()) -> str:
    """The line that says which models the images do not tell apart, what is advised and how to decide."""
    where = (f"one where {', '.join(conventions)} act{'s' if len(conventions) == 1 else ''} "
             "(shadecheck profiles --all says what each does)" if conventions else "one where they differ")
    return (f"these images do not tell apart {'; '.join(ties)} (each matches every image exactly): "
            + ("the first is advised: a profile computes it (a documented pipeline); " if profile_first else
               "none is advised over the others (--save-profile saves none); ")
            + f"to decide, add an image of a scene where they differ (compare IMG1 IMG2 … SCENE): {where}")


def _greedy(search: _Search, stated: dict, effects: tuple[str, ...], several_modes: bool,
            max_steps: int) -> tuple[int, bool]:
    """The second stage: from the lowest-error candidate so far, every single change, on to the best of them while
    the error falls (at most ``max_steps`` − 1 steps). Returns the steps taken and whether an exact match was found."""
    steps = 0
    current = min(search.judged, key=lambda m: m.score, default=None)
    while current is not None and steps < max_steps - 1 and not search.out_of_bounds():
        step: list[Match] = []
        for c in neighbours(current.candidate, stated, effects, several_modes):
            if search.out_of_bounds():
                break
            m = search.judge(c)
            if m is not None:
                step.append(m)
                if _exact(m):
                    return steps + 1, True
        best = min(step, key=lambda m: m.score, default=None)
        if best is None or best.score >= current.score:
            break  # no single change lowers the error: the search has converged
        current, steps = best, steps + 1
    return steps, False


def _simplest(search: _Search, m: Match) -> None:
    """Drop from an exact match each convention the images do not determine — one whose absence still matches
    every image exactly (``facing`` without a sub-pixel grid, a profile's rules the scene never reaches) — one
    pass in registry order, so the fingerprint names only what the images show. A profile's match stays that
    profile's (its reference passes exactly, so ``--profile`` is right advice); its conventions shrink."""
    if not _exact(m) or (len(m.candidate.conventions) < 2 and m.candidate.kind != "profile"):
        return
    current = m.candidate
    for name, _ in m.candidate.conventions:
        fewer = tuple(kv for kv in current.conventions if kv[0] != name)
        if not fewer and not current.effects and current.encoding is None and current.shading in (None, *{
                s.mode for s in search.subjects}):
            continue  # nothing left: that is the stated model, which the verdict failed
        trial = replace(current, conventions=fewer)  # a profile's match stays that profile's (its advice holds)
        if search.exact_everywhere(trial):
            current = trial
    m.candidate = current


def _first_stage(search: _Search, first_stage: list[Candidate], exhaustive: bool) -> bool:
    """The first stage's candidates judged in order; whether it stopped at an exact match (never when
    ``exhaustive``)."""
    for at, c in enumerate(first_stage):
        if search.out_of_bounds():
            break
        if _exact(search.judge(c)) and not exhaustive:
            # A convention's flip may tie with a documented pipeline (clamp = none with GL_SEPARATE_SPECULAR_COLOR
            # where no vertex colour exceeds 1): the profiles still, so the one that computes the image is found.
            # (A mode, an encoding or a missing effect is the answer as it is: no profile judged, no cost.)
            for p in first_stage[at + 1:] if c.kind == "convention" else ():
                if p.kind == "profile" and not search.out_of_bounds():
                    search.judge(p)
            return True
    return False


def _ranked(search: _Search) -> list[Match]:
    """Every judged match pruned (:func:`_simplest`), marked with the profiles that compute it, best first
    (:func:`_rank`), one row per model (a profile and its single change may meet: the better kept)."""
    for m in search.judged:
        _simplest(search, m)  # exact matches only: what the images show, before they are ranked
    backing = _backing(search.judged)
    for m in search.judged:
        m.profiles = backing.get(m.candidate.key, []) if _exact(m) else []
    keys: set = set()
    return [m for m in sorted(search.judged, key=_rank) if not (m.candidate.key in keys or keys.add(m.candidate.key))]


def identify_all(subjects: list[Subject], *, references, exhaustive: bool = False,
                 max_candidates: int = MAX_CANDIDATES, max_seconds: float = MAX_SECONDS,
                 max_steps: int = MAX_STEPS) -> Identification:
    """The model references every image of ``subjects`` matches at once, best first (at most :data:`BEST`).

    Parameters
    ----------
    subjects : list of Subject, the images of one pipeline (one scene), each as its verdict judged it
    references : callable ``(variant, scene) → (RenderImage, ReferenceRecord)``, e.g. the store
    exhaustive : bool, judge every first-stage candidate before the greedy stage
    max_candidates, max_seconds, max_steps : the search's bounds (module docstring)

    Returns
    -------
    Identification, its matches' explanations and fingerprints only for those that pass
    """
    from shadecheck.scenes.effects import has_effect

    first = subjects[0]
    stated = first.scene.raster.values()
    modes = {s.mode for s in subjects}
    mode = first.mode if len(modes) == 1 else None
    quantized = {s.inputs.quantization[2] if s.inputs.quantization is not None else None for s in subjects}
    stated_encoding = next(iter(quantized)) if len(quantized) == 1 else None
    if stated_encoding is not None:
        from shadecheck.validation.comparison.image_files import ENCODINGS

        encodings = tuple(e for e in ENCODINGS if e != stated_encoding)
    else:
        encodings = ()
    effects = tuple(e for e in MISSING_EFFECTS if has_effect(first.scene, e))
    search = _Search(subjects, references, max_candidates, max_seconds)
    exact = _first_stage(search, candidates(mode, stated, encodings, effects), exhaustive)
    steps = 0
    exact = exact or any(_exact(m) for m in search.judged)
    if not exact:
        steps, exact = _greedy(search, stated, effects, mode is None, max_steps)
    ranked = _ranked(search)
    ties = undetermined(ranked)
    top = ranked[:BEST]
    for m in top:  # advice only where the candidate passes (a failing one says nothing about the pipeline)
        if m.passed:
            m.fingerprint = fingerprint(m.candidate, stated, mode, stated_encoding) if m.candidate.conventions else {}
            m.explanation = explain(m.candidate, mode, stated, stated_encoding, m.fingerprint.get("options"))
            if m.candidate.kind != "profile" and m.profiles:  # the same model under a documented pipeline's name
                m.explanation += (f" — in what these images show, that is the {m.profiles[0]} profile "
                                  f"(--profile {m.profiles[0]})")
        else:
            m.explanation = "does not pass the gate: this is not what the pipeline computes"
    bound = search_bound(mode, stated, encodings, effects)
    return Identification(top, bound, len(search.judged), search.identical, search.rendered, search.reused,
                          exact, time.perf_counter() - search.t0, search.notes, steps, len(subjects),
                          search.stopped, ties, differing(ranked) if ties else [])
