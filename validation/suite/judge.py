"""Judge a test image against its scene: the verdict on the implementation and, beside it, the
cost of the approximation.

Two questions, never mixed:

1. **Is the rasterizer computing its shading mode correctly?** The test is compared with the
   *model-matched* reference — what its mode (``flat``, ``gouraud``, ``phong``) and the scene's
   pipeline conventions should give at the pixel centres — under one tight default
   (:data:`validation.comparison.tolerances.TIGHT`). Pixel centres within the test pipeline's
   precision of an edge (ties: either side is right, on both sides of every edge) are not judged —
   only exact ties on the grid where the sub-pixel grid is known (``subpixel_bits``).
2. **How far is that mode from the truth?** The mode's model reference (under the test's
   conventions) against the physical reference (per-pixel Phong with shadows, the scene's spp and
   area-light sampling — under a pipeline profile, the profile's own equation, :func:`truth_scene`,
   and beside it that truth's distance to the textbook model's): the same metrics and attribution
   (variation inside triangles, facets, silhouettes, shadows), as information — a gate only where the scene sets an
   ``[approximation_budget]``. It is the mode's cost, not the test's: a bug in the test cannot
   leak into it (that is the verdict's business), and a test that passes the verdict is within
   the verdict's gate of it. Being a function of the references alone, it is computed once per
   scene, mode and conventions and shared by every engine (``approximations``), and its FLIP is
   kept by content in the store (:mod:`validation.comparison.flip_cache`).

FLIP (``flip``): ``"auto"`` computes LDR-FLIP of the images as the report shows them (clamped,
sRGB) for the approximation's beauty and for a verdict that fails — a passing verdict's FLIP is
at rounding level (at most 9e-5 on the library), per-term FLIP was never above 1e-4 on a passing
verdict, and HDR-FLIP (an exposure sweep, 2 to 24 times LDR's cost) ranked the modes of every
library scene as LDR-FLIP does; ``"all"`` computes every one of them (HDR-FLIP where the
reference exceeds 1, every term, passing verdicts too); ``"none"`` none.

An engine without shading modes (``raytrace``, ``mitsuba``) is compared like for like with the
truth (with shadows where it casts them) and has no approximation line.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from shadecheck.scenes.conventions import DEFAULT_SHADING, EQUATION_CONVENTIONS, PROFILES
from shadecheck.scenes.model import RasterConventions
from shadecheck.shading.image_io import RenderImage
from shadecheck.validation.comparison.compare import REGION_CODES, ComparisonResult, as_inputs, compare
from shadecheck.validation.comparison.tolerances import INFORMATION, budget_for
from shadecheck.validation.comparison.truth_distance import truth_distance
from shadecheck.validation.engines import check_flip, engine_modes, engine_names
from shadecheck.validation.request import JudgeRequest

# A pipeline that states no precision is assumed to snap vertices to 1/256 pixel (8 sub-pixel
# bits, what GPUs commonly have): centres closer than that to an edge may show either triangle.
EDGE_TOLERANCE_PX = 2.0 ** -8


class FlipSettings(NamedTuple):
    """What one ``flip`` policy computes: :func:`compare`'s ``with_flip`` and ``flip_terms`` for the verdict
    and for the approximation, and whether HDR-FLIP is used where the reference exceeds 1."""

    verdict: bool | str
    verdict_terms: bool
    approximation: bool
    approximation_terms: bool
    hdr: bool


FLIP_SETTINGS = {"auto": FlipSettings("failing", False, True, False, False),
                 "all": FlipSettings(True, True, True, True, True),
                 "none": FlipSettings(False, False, False, False, False)}


def plan_casts_shadows(plan: dict | None) -> bool:
    return any(l.get("shadow_rays") for l in (plan or {}).get("lights", []))


def test_mode(metadata: dict, shading: str | None) -> str | None:
    """The shading mode a test is judged as: the argument, else its render's own, else Phong for
    an image of unknown origin; None for a renderer without modes (the ray tracer, Mitsuba)."""
    if shading is not None:
        return shading
    settings = metadata.get("settings") or {}
    if "shading" not in settings and metadata.get("engine") in engine_names() and not engine_modes(metadata["engine"]):
        return None
    return settings.get("shading") or DEFAULT_SHADING


def reference_variants(scene, mode: str | None, casts_shadows: bool) -> dict[str, str]:
    """Role → store variant of the references a test needs.

    ``model``: what the test is judged against; ``truth``: the physical reference of the
    approximation line; ``local``: the truth without shadow rays, naming the shadowed region.
    """
    shadowed = any(l.shadows for l in scene.lights)
    if mode is None:
        return {"model": "shadows" if casts_shadows and shadowed else "local"}
    roles = {"model": mode, "truth": "shadows" if shadowed else "local"}
    if shadowed:
        roles["local"] = "local"
    return roles


def scene_as_tested(scene, metadata: dict):
    """The scene under the pipeline conventions the test says it followed (its settings' ``raster``),
    so that its model reference computes what that pipeline should give — an engine whose pipeline
    fixes a convention (OpenGL's fixed function clamps vertex colours) states it there."""
    stated = (metadata.get("settings") or {}).get("raster")
    if not stated:
        return scene
    known = set(scene.raster.to_dict())  # the profile's name and every convention
    return scene.with_overrides(raster={k: v for k, v in stated.items() if k in known})


def truth_scene(tested):
    """The scene the truth is traced for: the tested pipeline's illumination equation (its profile's, with
    the equation conventions it overrides), per pixel with shadows; how the pipeline evaluates it
    (interpolation, clamping, the flat rule, the viewer, area sampling) is the mode's cost, so the truth
    keeps the textbook's values there — and tests that differ only in those share one truth."""
    raster = tested.raster
    return replace(tested, raster=RasterConventions(**raster.equation(), profile=raster.profile))


def textbook_scene(scene):
    """``scene`` under the textbook model: the truth a profile's truth is measured against."""
    return replace(scene, raster=RasterConventions())


def textbook_truths(scenes):
    """``(label, scene)`` → the textbook scenes whose truth the judge measures a profile's truth against,
    with their truth variant: ``[(label + " (textbook truth)", textbook scene, variant), ...]`` for each
    scene whose equation is not the textbook's (to render them ahead, as the other references)."""
    out = []
    for label, scene in scenes:
        if not scene.raster.equation_is_textbook:
            variant = reference_variants(scene, "phong", True)["truth"]
            out.append((f"{label} (textbook truth)", textbook_scene(scene), variant))
    return out


def equation_label(raster: RasterConventions) -> str:
    """The equation a truth computes, for people: ``threejs-phong``, or ``textbook with highlight = blinn-phong``
    where single equation conventions override the profile's."""
    base = PROFILES[raster.profile].values()
    extra = ", ".join(f"{k} = {getattr(raster, k)}" for k in EQUATION_CONVENTIONS if getattr(raster, k) != base[k])
    return f"{raster.profile} with {extra}" if extra else raster.profile


def edge_tolerance(metadata: dict) -> float:
    """The test pipeline's sub-pixel precision in pixels: its render's stats, else the default."""
    value = (metadata.get("stats") or {}).get("edge_tolerance_px")
    return float(value) if value is not None else EDGE_TOLERANCE_PX


def tie_rule(tested, metadata: dict, edge_tolerance_px: float | None) -> tuple[float, str]:
    """The band (px) the verdict exempts around edges, and the rule in words.

    A given ``edge_tolerance_px`` wins; else where the sub-pixel grid is known (the tested scene's
    ``subpixel_bits``, stated by the engine or set in ``[raster]``) the band is 0: only exact ties
    on that grid are exempt; else the test's stated precision (:func:`edge_tolerance`).
    """
    bits = tested.raster.subpixel_bits
    if edge_tolerance_px is not None:
        return edge_tolerance_px, f"centres within {edge_tolerance_px:.3g} px of an edge"
    if bits is not None:
        return 0.0, f"exact ties on the 1/{2 ** bits} px grid (subpixel_bits = {bits})"
    band = edge_tolerance(metadata)
    return band, f"centres within {band:.3g} px of an edge (no sub-pixel grid stated)"


def tie_mask(reference: RenderImage, tolerance_px: float) -> np.ndarray | None:
    """Pixels whose centre is an exact tie (edge distance 0) or within ``tolerance_px`` of any edge that can
    show there, on either side (the reference's ``edge_distance``, :mod:`raytrace.edge_ties`)."""
    if reference.edge_distance is None:
        return None
    return (reference.edge_distance == 0) | (reference.edge_distance < tolerance_px)


@dataclass
class Judgement:
    """The verdict (with the approximation attached), the images it compared and how they were obtained."""

    comparison: ComparisonResult
    reference: RenderImage
    truth: RenderImage | None
    records: list = field(default_factory=list)
    subject: object = None  # identify.Subject: the test as identification judges it (None without a mode)


def judge(test, scene, request: JudgeRequest, *, references, pixel_hits=None, flip_cache=None,
          approximations: dict | None = None, candidate_references=None) -> Judgement:
    """Judge ``test`` against the references of ``scene``.

    Parameters
    ----------
    test : RenderResult, RenderImage, EXR path or (H, W, 3) array
    scene : Scene, with its overrides (and pipeline conventions) applied
    request : JudgeRequest, how: the test's mode (default: read from the test, see :func:`test_mode`), the
        verdict's tolerances (over the scene's and the default), the labels, the test pipeline's sub-pixel
        precision ``edge_tolerance_px`` (default: its stats', else :data:`EDGE_TOLERANCE_PX`), the ``encoding``
        of an 8- or 16-bit test file, which comparisons compute FLIP (``flip``, see the module docstring) and
        whether a failing verdict searches the other model references the image matches (``identify``,
        :mod:`.identify`: ``auto`` stops at an exact match, ``all`` judges every candidate)
    references : callable ``(variant, scene) → (RenderImage, ReferenceRecord)``, e.g. from the store
    pixel_hits : (object_ids, depth), optional, for the edge attribution
    flip_cache : FlipCache, optional, FLIP results kept by content
    approximations : dict, optional, approximation lines already computed (shared between calls)
    candidate_references : callable like ``references``, optional, where those candidates come from
        (default ``references``)
    """
    flip, identify, tolerances = request.flip, request.identify, request.tolerances
    check_flip(flip)
    settings = FLIP_SETTINGS[flip]
    inputs = as_inputs(test, "test", request.encoding)
    mode = test_mode(inputs.metadata, request.shading)
    casts = plan_casts_shadows(inputs.metadata.get("plan"))
    tested = scene_as_tested(scene, inputs.metadata)
    truth_of = truth_scene(tested)
    roles = reference_variants(scene, mode, casts)
    images, records, record_of = {}, [], {}
    for role, variant in roles.items():
        # The model reference follows the test's conventions; the truth its equation (the profile's).
        image, record = references(variant, tested if role == "model" else truth_of)
        images[role], record_of[role] = image, record
        if record not in records:
            records.append(record)
    if "truth" in roles and not truth_of.raster.equation_is_textbook:
        # The profile's truth against the textbook's: what the pipeline's equation itself changes.
        image, record = references(roles["truth"], textbook_scene(scene))
        images["textbook-truth"] = image
        if record not in records:
            records.append(record)
    ids, depth = pixel_hits if pixel_hits is not None else (None, None)
    labels = {**(request.labels or {}), "shading": mode, "reference": records[0].path if records else None,
              "conventions": tested.raster.describe()}
    tolerance, rule = tie_rule(tested, inputs.metadata, request.edge_tolerance_px)
    ties = tie_mask(images["model"], tolerance) if mode is not None else None
    if ties is not None:
        labels["ties"] = rule
    verdict = compare(inputs, images["model"], scene=scene, shading=mode, tolerances=tolerances,
                      object_ids=ids, depth=depth, reference_has_shadows=casts if mode is None else False,
                      exempt=ties, with_flip=settings.verdict, flip_terms=settings.verdict_terms, labels=labels,
                      flip_cache=flip_cache, flip_hdr=settings.hdr)
    subject = None
    if mode is not None:
        from shadecheck.validation.suite.identify import Subject

        silhouettes = verdict.region_map == REGION_CODES["edge"] if verdict.region_map is not None else None
        subject = Subject(inputs, tested, mode, images["model"], verdict.tolerances,
                          lambda image: tie_mask(image, tolerance), verdict.terms, silhouettes)
    if request.identify != "none" and subject is not None and not verdict.passed:
        explain_verdicts([verdict], [subject], candidate_references or references,
                         exhaustive=request.identify == "all")
    truth = images.get("truth")
    if truth is not None:
        verdict.approximation = approximation(
            images, scene, mode, pixel_hits=(ids, depth), flip=flip, flip_cache=flip_cache, memo=approximations,
            labels={**labels, "role": "approximation", "truth": equation_label(truth_of.raster),
                    "reference": record_of["truth"].path})
    return Judgement(verdict, images["model"], truth, records, subject)


def explain_verdicts(verdicts: list, subjects: list, references, exhaustive: bool) -> None:
    """Attach to each failing verdict of ``verdicts`` the model references *all* ``subjects`` (the images of one
    pipeline, passing ones included) match at once (:func:`.identify.identify_all`)."""
    from shadecheck.validation.suite.identify import identify_all

    found = identify_all(list(subjects), references=references, exhaustive=exhaustive)
    for verdict in verdicts:
        if not verdict.passed:
            verdict.matches = [m.to_dict() for m in found.matches]
            verdict.identification = found.stats()


def approximation(images: dict, scene, mode: str, *, pixel_hits, flip: str = "auto", flip_cache=None,
                  memo: dict | None = None, labels: dict | None = None) -> ComparisonResult:
    """The mode's cost: its model reference (``images["model"]``) against the truth (``images["truth"]``,
    with ``images["local"]`` naming the shadowed region), gated only by the scene's approximation budget.
    With ``images["textbook-truth"]`` (a profile's truth is not the textbook's) the result's
    ``truth_distance`` says how far the truth is from it (labelled ``labels["truth"]``).

    ``memo`` (a dict kept across calls) holds each result with the images it was computed from; a
    result found there is returned as a copy with these ``labels`` and ``seconds`` 0 (its time is
    counted once, where it was computed).
    """
    budget = budget_for(scene, mode)
    settings = FLIP_SETTINGS[flip]
    model, truth, local = images["model"], images["truth"], images.get("local")
    textbook = images.get("textbook-truth")
    key = (id(model), id(truth), id(local), id(textbook), mode, repr(budget), flip)
    labels = {**(labels or {}), "test": f"model reference ({mode})"}
    found = memo.get(key) if memo is not None else None
    if found is not None:
        return replace(found[0], labels=labels, seconds=0.0)
    ids, depth = pixel_hits
    result = compare(model, truth, scene=scene, shading=mode, tolerances=budget or INFORMATION,
                     local_reference=local, object_ids=ids, depth=depth, gated=budget is not None,
                     role="approximation", with_flip=settings.approximation,
                     flip_terms=settings.approximation_terms, labels=labels, flip_cache=flip_cache,
                     flip_hdr=settings.hdr)
    if textbook is not None:
        result.truth_distance = truth_distance(truth.beauty, textbook.beauty, labels.get("truth") or "this")
    if memo is not None:
        memo[key] = (result, model, truth, local, textbook)  # the images stay alive, so their ids stay theirs
    return result
