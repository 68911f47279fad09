"""Error attribution: *where* a test image differs from its reference, and what that points to.

Every pixel falls in exactly one region (priority in this order):

- ``edge``: silhouette-edge pixels — the object seen at the pixel centre differs from a
  neighbour's (or the depth jumps by more than :data:`DEPTH_JUMP`), or test and reference
  coverage (alpha) differ: errors here are visibility, not shading;
- ``shadowed``: pixels the full reference (with shadow rays) has darker than the local one —
  what a rasterizer without shadows cannot reproduce;
- ``interior``: every other covered pixel: errors here are shading (interpolation, the equation);
- ``background``: pixels no object covers, in both images.

For each region the share of the total error, of the failing pixels and the per-term error
are reported, and the region that holds most failing pixels (most error when none fail)
names the likely cause: "Gouraud interpolation", "visibility at edges", "shadows the
rasterizer does not simulate", or — when test values are negative — a missing max(0, ·).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from shadecheck.validation.comparison.metrics import json_number, threshold_error

REGIONS = ("interior", "edge", "shadowed", "background")
TERMS = ("ambient", "diffuse", "specular")
# Neighbouring pixel centres on one object whose hit distances differ by more than this
# fraction lie on either side of a self-occluding silhouette (a torus's inner rim).
DEPTH_JUMP = 0.1
# A pixel is shadowed when shadow rays removed more than this share of its direct light
# (or this much absolute radiance, whichever is larger).
SHADOW_FRACTION = 1e-3
SHADOW_ABSOLUTE = 1e-4


def _neighbours_differ(a: np.ndarray, differ) -> np.ndarray:
    """True where ``differ(a[p], a[q])`` for any of the 8 neighbours q of p."""
    h, w = a.shape
    pad = np.pad(a, 1, mode="edge")
    out = np.zeros((h, w), bool)
    for dy in (-1, 0, 1):  # eight shifted views, not a loop over pixels
        for dx in (-1, 0, 1):
            if dy or dx:
                out |= differ(a, pad[1 + dy:1 + dy + h, 1 + dx:1 + dx + w])
    return out


def edge_mask(reference_alpha: np.ndarray, test_alpha: np.ndarray | None = None,
              object_ids: np.ndarray | None = None, depth: np.ndarray | None = None) -> np.ndarray:
    """Silhouette-edge pixels (see the module docstring).

    Parameters
    ----------
    reference_alpha : (H, W) float32, reference coverage
    test_alpha : (H, W) float32, optional
    object_ids, depth : (H, W), optional
        What each pixel centre sees (:func:`raytrace.pixel_hits.pixel_center_hits`); without them
        only coverage edges (alpha differing between neighbours) are found.

    Returns
    -------
    (H, W) bool
    """
    edges = _neighbours_differ(reference_alpha, lambda a, b: np.abs(a - b) > 1e-3)
    if test_alpha is not None:
        edges |= np.abs(test_alpha - reference_alpha) > 1e-3
    if object_ids is not None:
        edges |= _neighbours_differ(object_ids, lambda a, b: a != b)
    if depth is not None:
        finite = np.where(np.isfinite(depth), depth, 0)

        def jump(a, b):
            with np.errstate(invalid="ignore"):
                return (a > 0) & (b > 0) & (np.abs(a - b) > DEPTH_JUMP * np.minimum(a, b))

        edges |= _neighbours_differ(finite, jump)
    return edges


def shadow_mask(local_reference, shadow_reference) -> np.ndarray:
    """Pixels whose direct light (diffuse + specular) the shadow rays reduced: (H, W) bool.

    Parameters
    ----------
    local_reference, shadow_reference : RenderImage
        The reference without and with shadow rays.
    """
    local = (local_reference.diffuse + local_reference.specular).sum(axis=-1)
    full = (shadow_reference.diffuse + shadow_reference.specular).sum(axis=-1)
    return (local - full) > np.maximum(SHADOW_ABSOLUTE, SHADOW_FRACTION * local)


def region_masks(reference_alpha: np.ndarray, test_alpha: np.ndarray | None, edges: np.ndarray,
                 shadowed: np.ndarray | None) -> dict[str, np.ndarray]:
    """Partition the image into :data:`REGIONS` (each pixel in exactly one)."""
    covered = reference_alpha > 0
    if test_alpha is not None:
        covered |= test_alpha > 0
    shadowed = np.zeros_like(edges) if shadowed is None else shadowed
    masks = {"edge": edges}
    masks["shadowed"] = shadowed & ~edges
    masks["interior"] = covered & ~edges & ~masks["shadowed"]
    masks["background"] = ~covered & ~edges & ~masks["shadowed"]
    return {name: masks[name] for name in REGIONS}


@dataclass
class RegionError:
    """The error inside one region.

    Attributes
    ----------
    pixels : int
    percent_of_image : float
    error_share : float, this region's share (0–1) of the summed threshold error of the image
    failing_pixels : int, pixels over ``fail``
    failing_share : float, share (0–1) of all failing pixels
    rmse : float, over the region's pixels and channels (beauty)
    max_error : float, largest threshold error in the region
    term_error : dict, per term the mean threshold error of that layer over the region
    """

    pixels: int
    percent_of_image: float
    error_share: float
    failing_pixels: int
    failing_share: float
    rmse: float
    max_error: float
    term_error: dict[str, float]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["max_error"] = json_number(d["max_error"])
        return d


@dataclass
class Attribution:
    """Where the error is and what it points to.

    Attributes
    ----------
    regions : dict, region name → :class:`RegionError`
    dominant : str, the region with most failing pixels (most error if none fail)
    term : str or None, the term with most error in that region
    cause : str, one sentence for the report
    negative_pixels : dict, per term the test pixels with negative values
    significant : bool, whether any pixel is over ``fail``
    worst : dict, the pixel with the largest error: ``x``, ``y`` (column, row), ``region``,
        ``error``, ``test`` and ``reference`` beauty RGB, ``term`` (the layer that differs most there)
    """

    regions: dict[str, RegionError]
    dominant: str
    term: str | None
    cause: str
    negative_pixels: dict[str, int] = field(default_factory=dict)
    significant: bool = False
    worst: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "regions": {k: v.to_dict() for k, v in self.regions.items()},
            "dominant": self.dominant, "term": self.term, "cause": self.cause,
            "negative_pixels": dict(self.negative_pixels), "significant": self.significant,
            "worst": {k: json_number(v) if not isinstance(v, list) else [json_number(x) for x in v]
                      for k, v in self.worst.items()},
        }


def _cause(dominant: str, term: str | None, shading: str | None, reference_has_shadows: bool,
           negative: dict[str, int], role: str = "implementation") -> str:
    """One sentence for the report. ``role`` "implementation": the test is judged against what its
    mode should compute, so an error is a bug; "approximation": against the truth, so it is what
    the mode costs (interpolation, facets, silhouettes, shadows)."""
    what = f" ({term} term)" if term else ""
    if dominant == "edge":
        text = ("silhouettes: coverage or depth order differs where objects meet" if role == "approximation" else
                "visibility at silhouette edges: coverage or depth order differs where objects meet")
    elif dominant == "shadowed" and reference_has_shadows:
        text = "shadows the rasterizer does not simulate (the reference casts shadow rays)"
    elif dominant == "background":
        text = "background pixels (no object covers them) differ: clear colour or stray fragments"
    elif role == "implementation":
        mode = f"{shading} " if shading else ""
        text = (f"the {mode}shading differs inside triangles{what}: the equation, its inputs or the mode's "
                "interpolation is not what the mode should compute")
    elif shading == "gouraud":
        text = f"Gouraud interpolation: lighting computed at the vertices misses variation inside triangles{what}"
    elif shading == "flat":
        text = f"flat shading: facets, one normal and one lighting evaluation per triangle{what}"
    else:
        text = f"shading of interior pixels{what}"
        if dominant == "shadowed":
            text += " (in areas the full reference has in shadow)"
    if negative.get("diffuse", 0):
        text = (f"negative diffuse values in {negative['diffuse']} pixels: light from behind the surface "
                f"is not clamped (a missing max(0, N·L)); " + text)
    if negative.get("specular", 0):
        text = (f"negative specular values in {negative['specular']} pixels (a missing max(0, R·V) "
                f"or N·L > 0 test); " + text)
    return text


def _nothing_wrong(shading: str | None, failing: int, dominant: str) -> str:
    """The cause of a passing verdict: nothing is wrong (a few pixels over ``fail`` are within the allowance)."""
    what = f"the {shading} shading is" if shading else "the image is"
    text = f"nothing is wrong: {what} what it should compute, within the gate"
    if failing:
        text += (f" ({failing} pixel{'s' if failing != 1 else ''} over fail, within the allowed share, "
                 f"mostly {dominant})")
    return text


def attribute(error: np.ndarray, beauties: tuple[np.ndarray, np.ndarray],
              masks: dict[str, np.ndarray], fail: float, *,
              term_errors: dict[str, np.ndarray] | None = None,
              negative_pixels: dict[str, int] | None = None,
              shading: str | None = None, reference_has_shadows: bool = False,
              role: str = "implementation", passed: bool | None = None) -> Attribution:
    """Split the error by region and name its likely cause.

    Parameters
    ----------
    error : (H, W) float32, the beauty threshold-error map
    beauties : (test, reference) beauty, each (H, W, 3) float32
    masks : dict of (H, W) bool, from :func:`region_masks`
    fail : float, the per-pixel threshold
    term_errors : dict of (H, W) float32, optional, per-term threshold-error maps
    negative_pixels : dict, optional, per term the count of negative test pixels
    shading : str, optional, the test's shading mode (names the interior cause)
    reference_has_shadows : bool
        Whether the reference was rendered with shadow rays (a like-for-like rasterizer
        comparison uses one without, so shadowed pixels are then ordinary shading).
    role : {"implementation", "approximation"}
        What the reference is: what the test's mode should compute (errors are bugs) or the
        physical truth (errors are the approximation's cost); it words the cause.
    passed : bool, optional
        Whether the comparison passed its gate. A passing implementation verdict has nothing wrong, and its
        cause says so (the regions and the worst pixel are still reported).
    """
    finite_err = np.where(np.isfinite(error), error, np.float32(1e6)).astype(np.float64)
    total = float(finite_err.sum())
    failing = error > fail
    n_failing = int(failing.sum())
    n = error.size
    test_beauty, ref_beauty = beauties
    diff2 = ((np.nan_to_num(test_beauty.astype(np.float64), posinf=1e6, neginf=-1e6) - ref_beauty) ** 2).sum(axis=-1)
    term_errors = term_errors or {}
    regions = {}
    for name, mask in masks.items():
        count = int(mask.sum())
        region_fail = int((failing & mask).sum())
        regions[name] = RegionError(
            pixels=count,
            percent_of_image=100.0 * count / max(1, n),
            error_share=float(finite_err[mask].sum() / total) if total > 0 else 0.0,
            failing_pixels=region_fail,
            failing_share=region_fail / n_failing if n_failing else 0.0,
            rmse=float(np.sqrt(diff2[mask].sum() / (3 * count))) if count else 0.0,
            max_error=float(error[mask].max()) if count else 0.0,
            term_error={t: float(np.nan_to_num(e[mask], posinf=1e6).mean()) if count else 0.0
                        for t, e in term_errors.items()},
        )
    key = (lambda r: regions[r].failing_pixels) if n_failing else (lambda r: regions[r].error_share)
    dominant = max(REGIONS, key=key) if masks else "interior"
    term = None
    region_terms = regions[dominant].term_error if dominant in regions else {}
    if region_terms and max(region_terms.values()) > 0:
        term = max(region_terms, key=region_terms.get)
    negative = {t: int(c) for t, c in (negative_pixels or {}).items() if c}
    worst = _worst_pixel(finite_err, test_beauty, ref_beauty, masks, term_errors)
    nothing_wrong = bool(passed) and role == "implementation"
    cause = (_nothing_wrong(shading, n_failing, dominant) if nothing_wrong
             else _cause(dominant, term, shading, reference_has_shadows, negative, role))
    if not nothing_wrong and term and worst.get("term") and worst["term"] != term and worst["region"] == dominant:
        # Spread-out error and peak error can come from different terms (Gouraud: the diffuse
        # gradient everywhere, the missed highlight at one spot); say both.
        cause += f"; the largest single error is in the {worst['term']} term"
    return Attribution(regions, dominant, term, cause, negative, n_failing > 0, worst)


def _worst_pixel(err, test_beauty, ref_beauty, masks, term_errors) -> dict:
    if err.size == 0:
        return {}
    y, x = (int(i) for i in np.unravel_index(int(np.argmax(err)), err.shape))
    region = next((name for name, m in masks.items() if m[y, x]), "interior")
    term = max(term_errors, key=lambda t: float(np.nan_to_num(term_errors[t][y, x], posinf=1e6))) \
        if term_errors else None
    return {"x": x, "y": y, "region": region, "error": float(err[y, x]),
            "test": [float(v) for v in test_beauty[y, x]], "reference": [float(v) for v in ref_beauty[y, x]],
            "term": term}


def term_error_maps(test, reference, terms=TERMS) -> dict[str, np.ndarray]:
    """Per-term threshold-error maps of two RenderImages: term → (H, W) float32."""
    return {t: threshold_error(test.layer(t), reference.layer(t)) for t in terms}
