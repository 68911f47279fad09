"""``compare(test, reference)``: one test image judged against its reference, as data.

The result holds every metric for the beauty and for each term layer (ambient, diffuse,
specular, and depth cue when present), the verdict under two-stage tolerances with the
reasons, and the attribution of the error to interior / silhouette-edge / shadowed pixels.
Pixels the reference marks as undecidable for the test's pipeline (``exempt``: exact edge
ties) take the reference's value and are counted, never judged. The same function measures
the approximation's cost (a test against the physical truth, where ``local_reference``
names the shadowed region and the share missing shadows cost); a validation attaches that
result to the verdict as :attr:`ComparisonResult.approximation`. Nothing here prints:
reports, the CLI and the pytest plugin present the result.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from shadecheck.shading.image_io import RenderImage

from shadecheck.validation.engines import ComparisonError  # noqa: F401 - raised here, caught by front ends
from shadecheck.validation.comparison.attribution import (
    REGIONS,
    Attribution,
    attribute,
    edge_mask,
    region_masks,
    shadow_mask,
    term_error_maps,
)
from shadecheck.validation.comparison.metrics import MIN_FLIP_SIDE, ImageMetrics, flip, image_metrics, json_number
from shadecheck.validation.comparison.quantization import quantized_pair
from shadecheck.validation.comparison.tolerances import Tolerances, tolerances_for
from shadecheck.validation.comparison.truth_distance import TruthDistance

# Region codes of ComparisonResult.region_map (the report colours them).
REGION_CODES = {name: code for code, name in enumerate(("background", "interior", "edge", "shadowed"))}


def _is_grey(rgb: np.ndarray) -> bool:
    """Whether an (H, W, 3) image has R = G = B everywhere (to float32 rounding)."""
    return bool(np.allclose(rgb[..., 0], rgb[..., 1], atol=1e-6) and np.allclose(rgb[..., 1], rgb[..., 2], atol=1e-6))


@dataclass
class Inputs:
    """A test or reference image as compare() sees it."""

    image: RenderImage
    alpha: np.ndarray | None  # None: coverage unknown (a bare RGB array, an image without alpha)
    has_layers: bool  # False: only the beauty is meaningful
    metadata: dict
    label: str
    quantization: tuple | None = None  # (codes, bits, encoding) of an 8- or 16-bit image file
    grey: bool = False  # a file with one value per pixel (grey or Y), read into R = G = B


def as_inputs(x, what: str, encoding: str = "srgb") -> Inputs:
    """Accept a RenderResult, a RenderImage, an image path (EXR, PNG, JPEG, TIFF) or an (H, W, 3) array
    (or Inputs, unchanged). ``encoding`` says how an integer image file's codes map to values."""
    from shadecheck.validation.comparison.image_files import ImageFileError, read_image
    from shadecheck.shading.result import RenderResult

    if isinstance(x, Inputs):
        return x
    if isinstance(x, RenderResult):
        return Inputs(x.image, x.image.alpha, x.has_layers, x.metadata(), f"{x.engine} render of {x.scene}",
                      x.quantization)
    if isinstance(x, RenderImage):
        return Inputs(x, x.alpha, True, {}, what)
    if isinstance(x, (str, Path)):
        try:
            f = read_image(x, encoding)
        except ImageFileError as exc:
            raise ComparisonError(f"{what}: {exc}") from None
        # Layers only where the file has them under this project's names, and not in a baseline
        # written from a bare RGB array ("layers": false).
        layers = f.has_layers and bool(f.metadata.get("layers", True))
        quantization = (f.codes, f.bits, f.encoding) if f.codes is not None else None
        return Inputs(f.image, f.alpha, layers, f.metadata, str(x), quantization, f.grey)
    arr = np.asarray(x)
    if arr.ndim != 3 or arr.shape[-1] != 3:
        raise ComparisonError(f"{what}: expected a RenderResult, RenderImage, image path or (H, W, 3) array, "
                              f"got {type(x).__name__} of shape {getattr(arr, 'shape', '?')}")
    arr = arr.astype(np.float32)
    zeros = np.zeros_like(arr)
    image = RenderImage(arr, zeros, zeros, zeros, np.ones(arr.shape[:2], np.float32))
    return Inputs(image, None, False, {}, what)


@dataclass
class ShadowEffect:
    """What the shadows a rasterizer does not simulate would cost: full reference vs local one.

    Reported beside the verdict, never in it.

    Attributes
    ----------
    shadowed_pixels : int, pixels the shadow rays darkened
    shadowed_percent : float
    rmse, max_abs : float, between the two references
    pixels_over_fail, percent_over_fail : int, float, at the comparison's ``fail`` threshold
    """

    shadowed_pixels: int
    shadowed_percent: float
    rmse: float
    max_abs: float
    pixels_over_fail: int
    percent_over_fail: float

    def to_dict(self) -> dict:
        return {k: json_number(v) for k, v in asdict(self).items()}

    def describe(self) -> str:
        if not self.shadowed_pixels:
            return "no pixel is in shadow: missing shadows cost nothing here"
        return (f"missing shadows would add: {self.shadowed_percent:.2f} % of pixels shadowed, "
                f"{self.percent_over_fail:.2f} % over fail, RMSE {self.rmse:.4g}, max {self.max_abs:.3g} "
                f"(not part of the verdict: the rasterizer is judged against the reference without shadows)")


@dataclass
class ComparisonResult:
    """One test image against its reference.

    Attributes
    ----------
    passed : bool
    failures : list of str, why it failed (empty when it passed)
    beauty : ImageMetrics
    terms : dict, term → ImageMetrics (only when both inputs have the layers)
    tolerances : Tolerances
    attribution : Attribution
    shadow_effect : ShadowEffect or None, when a full reference was given
    reference_has_shadows : bool, whether the reference itself was rendered with shadow rays
    width, height : int
    seconds : float, time the comparison took
    labels : dict, free-form context (scene, engine, shading, reference path)
    exempt_pixels : int, pixels not judged (exact edge ties the test's pipeline may break either way)
    approximation : ComparisonResult or None, the same test against the physical truth: what the
        mode and conventions cost (information; ``gated`` only with an approximation budget)
    gated : bool, whether ``passed`` is a verdict (False for an approximation without a budget)
    truth_distance : TruthDistance or None, on an approximation under a pipeline whose equation is not the
        textbook's (a profile): that truth against the textbook model's (:mod:`.truth_distance`)
    matches : list of dict or None, for a failing verdict the other model references the test matches, best
        first (``shading``, ``profile``, ``conventions``, ``encoding``, ``max_error``, ``passed``, ``explanation``;
        :mod:`validation.suite.identify`); None when no search ran (a passing verdict never has one)
    identification : dict or None, what that search tried and cost
    interior_over_fail : dict or None, the pixels over ``fail`` at no silhouette or tie (they fail the
        verdict whatever ``failpercent`` allows: :func:`interior_failures`): count, first pixels, bounding box
    error_map : (H, W) float32, beauty threshold error (not in ``to_dict``)
    flip_map : (H, W) float32 or None, FLIP error (not in ``to_dict``)
    region_map : (H, W) uint8, :data:`REGION_CODES` (not in ``to_dict``)
    """

    passed: bool
    failures: list[str]
    beauty: ImageMetrics
    terms: dict[str, ImageMetrics]
    tolerances: Tolerances
    attribution: Attribution
    shadow_effect: ShadowEffect | None
    reference_has_shadows: bool
    width: int
    height: int
    seconds: float
    labels: dict = field(default_factory=dict)
    exempt_pixels: int = 0
    approximation: "ComparisonResult | None" = None
    gated: bool = True
    truth_distance: "TruthDistance | None" = None
    matches: list | None = None
    identification: dict | None = None
    interior_over_fail: dict | None = None
    error_map: np.ndarray | None = field(default=None, repr=False)
    flip_map: np.ndarray | None = field(default=None, repr=False)
    region_map: np.ndarray | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """Everything but the arrays, JSON-ready."""
        return {
            "passed": self.passed, "failures": list(self.failures),
            "beauty": self.beauty.to_dict(),
            "terms": {k: v.to_dict() for k, v in self.terms.items()},
            "tolerances": self.tolerances.to_dict(),
            "attribution": self.attribution.to_dict(),
            "shadow_effect": self.shadow_effect.to_dict() if self.shadow_effect else None,
            "reference_has_shadows": self.reference_has_shadows,
            "width": self.width, "height": self.height, "seconds": self.seconds,
            "labels": dict(self.labels), "exempt_pixels": self.exempt_pixels, "gated": self.gated,
            "approximation": self.approximation.to_dict() if self.approximation is not None else None,
            "truth_vs_textbook": self.truth_distance.to_dict() if self.truth_distance is not None else None,
            **({"matches": [dict(m) for m in self.matches]} if self.matches is not None else {}),
            **({"identify": dict(self.identification)} if self.identification is not None else {}),
            **({"interior_over_fail": {k: v for k, v in self.interior_over_fail.items() if k != "reason"}}
               if self.interior_over_fail is not None else {}),
        }

    def matches_line(self) -> str | None:
        """The identification in one line (``matches phong (max 1.4e-05): …``), or None without one."""
        return None if self.matches is None else describe_matches(self.matches)

    @property
    def verdict_passed(self) -> bool:
        """The implementation verdict and, when budgeted, the approximation's: both must hold."""
        budget_ok = self.approximation is None or not self.approximation.gated or self.approximation.passed
        return self.passed and budget_ok

    def summary(self, with_cause: bool = True) -> str:
        """One line: verdict, the numbers that decided it, (``with_cause``) the attributed cause, and
        the approximation's cost beside it."""
        b = self.beauty
        head = "PASS" if self.passed else "FAIL"
        flip = f", FLIP {b.flip_mean:.4f}" if b.flip_mean is not None else ""
        if "flip" in self.labels and not self.passed:  # a failing verdict would show FLIP: say why it has none
            flip = f", FLIP {self.labels['flip']}"
        psnr = "∞" if b.psnr == float("inf") else f"{b.psnr:.1f}"
        line = (f"{head}: {b.percent_over_fail:.3g} % of pixels over fail {self.tolerances.fail:g} "
                f"(allowed {self.tolerances.failpercent:g} %), max error {b.max_error:.3g} "
                f"(hardfail {self.tolerances.hardfail:g}), RMSE {b.rmse:.3g}, PSNR {psnr} dB{flip}")
        if self.labels.get("ties"):  # how many pixels the tie rule left unjudged
            line += f", {self.exempt_pixels} tie pixels not judged"
        if self.interior_over_fail is not None:  # how many and where, whatever the share says
            i = self.interior_over_fail
            (x0, y0, x1, y1), (x, y) = i["box"], i["first"][0]
            line += (f", {i['pixels']} interior pixel{'' if i['pixels'] == 1 else 's'} over fail (none allowed) "
                     f"at x {x0}–{x1}, y {y0}–{y1}, first x {x}, y {y}")
        if with_cause and self.attribution.significant and not self.passed:
            line += f"; mostly {self.attribution.dominant}: {self.attribution.cause}"
        if self.matches is not None:
            line += f"; {self.matches_line()}"
        if self.approximation is not None:
            line += f" | {self.approximation.cost_line(with_cause)}"
        return line

    def cost_line(self, with_cause: bool = True) -> str:
        """The approximation's line: how far the test is from the truth (and its budget's verdict)."""
        b = self.beauty
        budget = ""
        if self.gated:
            budget = (" — within the approximation budget" if self.passed else
                      f" — OVER the approximation budget (fail {self.tolerances.fail:g}, "
                      f"{self.tolerances.failpercent:g} %)")
        truth = self.labels.get("truth") or "textbook"
        truth = "truth" if truth == "textbook" else f"{truth} truth"
        line = (f"approximation: {b.percent_over_fail:.3g} % of pixels over {self.tolerances.fail:g} from the "
                f"{truth}, RMSE {b.rmse:.3g}, max {b.max_abs:.3g}{budget}")
        if self.truth_distance is not None:
            line += f"; {self.truth_distance.describe()}"
        if with_cause and self.attribution.significant:
            line += f"; mostly {self.attribution.dominant}: {self.attribution.cause}"
        return line

    def message(self) -> str:
        """Several lines for a test failure: verdict reasons, metrics, per-term and per-region error."""
        lines = [self.summary(with_cause=True).split(" | ")[0]]
        lines += [f"  - {f}" for f in self.failures]
        lines.append(f"  tolerances: {self.tolerances.describe()}")
        for name, m in self.terms.items():
            lines.append(f"  {name:<9} RMSE {m.rmse:.3g}, max {m.max_abs:.3g}, {m.percent_over_fail:.3g} % over fail"
                         + (f", {m.negative_pixels} negative pixels" if m.negative_pixels else ""))
        for name, r in self.attribution.regions.items():
            if r.pixels:
                lines.append(f"  {name:<10} {r.pixels} px, {100 * r.error_share:.1f} % of the error, "
                             f"{r.failing_pixels} failing, RMSE {r.rmse:.3g}")
        if self.attribution.worst.get("error"):
            lines.append(f"  worst pixel: {describe_worst(self.attribution.worst)}")
        if self.exempt_pixels or self.labels.get("ties"):
            lines.append(f"  {self.exempt_pixels} pixels at edge ties not judged (either side is right; "
                         f"{self.labels.get('ties') or 'exact ties'})")
        for m in self.matches or ():
            lines.append(f"  {'matches' if m['passed'] else 'fails  '} {m['name']} (max error {m['max_error']:.3g}, "
                         f"{m['percent_over_fail']:.3g} % over fail): {m['explanation']}")
        if self.shadow_effect is not None:
            lines.append(f"  shadows: {self.shadow_effect.describe()}")
        if self.approximation is not None:
            lines.append(f"  {self.approximation.cost_line()}")
            lines += [f"    - {f}" for f in self.approximation.failures if self.approximation.gated]
            if self.approximation.shadow_effect is not None:
                lines.append(f"    shadows: {self.approximation.shadow_effect.describe()}")
        return "\n".join(lines)


def describe_matches(matches: list[dict]) -> str:
    """One line for the console and the summary: the best passing match and why, else the closest."""
    passing = [m for m in matches if m["passed"]]
    if passing:
        best = passing[0]
        also = [m["name"] for m in passing[1:]]
        tail = f" (also passes: {', '.join(also)})" if also else ""
        return f"matches {best['name']} (max {best['max_error']:.2g}): {best['explanation']}{tail}"
    if not matches:
        return "no other model reference differs from the stated one here"
    closest = matches[0]
    return (f"no other model reference passes either (closest: {closest['name']}, max {closest['max_error']:.2g}, "
            f"{closest['percent_over_fail']:.3g} % over fail)")


def describe_worst(w: dict) -> str:
    """``x 12, y 30 (edge): test [0.1, 0.2, 0.3] vs reference [...], error 0.41, mostly specular``."""
    rgb = lambda v: "[" + ", ".join(f"{c:.3g}" for c in v) + "]"  # noqa: E731
    term = f", mostly {w['term']}" if w.get("term") else ""
    return (f"x {w['x']}, y {w['y']} ({w['region']}): test {rgb(w['test'])} vs reference {rgb(w['reference'])}, "
            f"error {w['error']:.3g}{term}")


def verdict(metrics: ImageMetrics, tol: Tolerances, terms: dict[str, ImageMetrics] | None = None) -> list[str]:
    """The reasons a comparison fails under ``tol`` (empty: it passes).

    ``metrics`` is the beauty's; ``terms`` the per-term metrics (checked for negative values).
    """
    reasons = []
    if metrics.nonfinite_pixels:
        reasons.append(f"{metrics.nonfinite_pixels} test pixels are NaN or inf")
    if metrics.percent_over_fail > tol.failpercent:
        reasons.append(f"{metrics.percent_over_fail:.3g} % of pixels ({metrics.pixels_over_fail}) have error "
                       f"> fail {tol.fail:g}; at most {tol.failpercent:g} % allowed")
    if metrics.max_error > tol.hardfail:
        reasons.append(f"max error {metrics.max_error:.3g} > hardfail {tol.hardfail:g}")
    if tol.flip is not None and metrics.flip_mean is not None and metrics.flip_mean > tol.flip:
        reasons.append(f"mean FLIP {metrics.flip_mean:.4f} > {tol.flip:g}")
    if tol.nonnegative:
        for name, m in (terms or {}).items():
            if m.negative_pixels:
                reasons.append(f"{m.negative_pixels} pixels have negative {name} values "
                               f"(no term of the Phong model can be negative)")
        if not terms and metrics.negative_pixels:
            reasons.append(f"{metrics.negative_pixels} pixels have negative values")
    return reasons


def _settings_have_shadows(meta: dict) -> bool:
    shadows = (meta.get("settings") or {}).get("shadows")
    return bool(shadows) and any(shadows)


@dataclass(frozen=True)
class CompareRequest:
    """How one test image is judged against its reference: everything but the two images, checked once.

    Attributes
    ----------
    tolerances : Tolerances or dict, optional
        Default: :func:`validation.comparison.tolerances.tolerances_for` of ``scene`` and
        ``shading`` (a dict overrides individual fields of that).
    scene : Scene, optional
        Gives the tolerances its ``[validation]`` table sets and, when its camera matches
        the image size, the objects at the pixel centres for the edge attribution.
    shading : str, optional
        The test's shading mode (tolerances, and the name of the interior cause).
    shadow_reference : optional, same kinds as the reference
        The reference *with* shadow rays, when the reference is the local one: gives the
        shadowed region and the separate :class:`ShadowEffect` line.
    local_reference : optional, same kinds as the reference
        The reference *without* shadow rays, when the reference is the full one (the truth an
        approximation is measured against): names the shadowed region for the attribution and
        gives the :class:`ShadowEffect` of the shadows the test leaves out.
    object_ids, depth : (H, W), optional
        From :func:`raytrace.pixel_hits.pixel_center_hits` (computed from ``scene`` if absent).
    reference_has_shadows : bool, optional
        Default: read from the reference's metadata (its settings' ``shadows``).
    exempt : (H, W) bool, optional
        Pixels not judged: they take the reference's value in every layer and are counted
        in ``exempt_pixels`` (exact edge ties the test's pipeline may break either way).
    gated : bool
        False: the result is information (an approximation without a budget), ``passed`` no verdict.
    role : {"implementation", "approximation"}
        Whether the reference is what the test's mode should compute or the physical truth
        (words the attributed cause, see :func:`attribute`). Only an implementation verdict holds
        interior pixels to the fail threshold (:func:`interior_failures`).
    with_flip : bool or "failing"
        Compute FLIP for the beauty: always, never, or (``"failing"``) only when the comparison fails
        or its tolerances gate on FLIP — a passing comparison's FLIP is at rounding level (at most
        9e-5 on the library) and costs more than every other metric together.
    flip_terms : bool
        Also compute FLIP for each term (when the beauty's is computed).
    labels : dict, optional
        Context copied into the result (scene, engine, shading, …).
    flip_cache : FlipCache, optional
        Where FLIP results are looked up by content and kept (:mod:`.flip_cache`).
    flip_hdr : bool
        HDR-FLIP (an exposure sweep) where the reference exceeds 1; False: LDR-FLIP of both images as
        an 8-bit preview shows them (clamped to [0, 1], sRGB), several times cheaper.
    """

    tolerances: Tolerances | dict | None = None
    scene: object = None
    shading: str | None = None
    shadow_reference: object = None
    local_reference: object = None
    object_ids: np.ndarray | None = field(default=None, repr=False)
    depth: np.ndarray | None = field(default=None, repr=False)
    reference_has_shadows: bool | None = None
    exempt: np.ndarray | None = field(default=None, repr=False)
    gated: bool = True
    role: str = "implementation"
    with_flip: bool | str = True
    flip_terms: bool = True
    labels: dict | None = None
    flip_cache: object = None
    flip_hdr: bool = True

    def __post_init__(self):
        if isinstance(self.with_flip, str) and self.with_flip != "failing":
            raise ValueError(f"with_flip must be True, False or 'failing', got {self.with_flip!r}")
        if self.shadow_reference is not None and self.local_reference is not None:
            raise ComparisonError("give shadow_reference (reference is the local one) or local_reference "
                                  "(reference has shadows), not both")


@dataclass
class Prepared:
    """A comparison's inputs read, checked and aligned (:func:`prepare`): what the gate and the explanation use.

    ``test_image`` holds the reference's values at exempt pixels and, for an 8- or 16-bit file, the
    quantization allowance; ``masks`` are the :data:`REGIONS`; ``excused`` the pixels the allowance may cover
    (:func:`excusable`).
    """

    request: CompareRequest
    test: Inputs
    reference: Inputs
    tolerances: Tolerances
    test_image: RenderImage
    ref_image: RenderImage
    test_alpha: np.ndarray | None
    masks: dict
    excused: np.ndarray | None
    effect: ShadowEffect | None
    reference_has_shadows: bool
    n_exempt: int
    n_quantized: int | None
    t0: float

    @property
    def flip_defined(self) -> bool:
        """FLIP's filters need 2×2 pixels: a one-pixel row or column has no FLIP."""
        return min(self.reference.image.shape) >= MIN_FLIP_SIDE

    def flip_fn(self, test_rgb, ref_rgb):
        if not self.flip_defined:
            return None, None, None
        evaluate = self.request.flip_cache.flip if self.request.flip_cache is not None else flip
        return evaluate(test_rgb, ref_rgb, None if self.request.flip_hdr else "LDR")


@dataclass
class Gated:
    """The gate's outcome (:func:`gate_prepared`): the verdict's reasons and the metrics they were read from."""

    failures: list[str]
    beauty: ImageMetrics
    error: np.ndarray
    flip_map: np.ndarray | None
    terms: dict[str, ImageMetrics]
    term_maps: dict[str, np.ndarray]
    names: tuple
    interior: dict | None


def compare(test, reference, request: CompareRequest | None = None, /, **options) -> ComparisonResult:
    """Judge ``test`` against ``reference``: :func:`prepare`, :func:`gate_prepared`, :func:`explain`.

    Parameters
    ----------
    test, reference : RenderResult, RenderImage, image path (EXR, PNG, JPEG, TIFF: :func:`as_inputs`), or
        (H, W, 3) float array; an 8- or 16-bit test file is judged with its quantization allowed
    request : CompareRequest, optional
        How to judge; else built from ``options`` (its fields by name: ``tolerances``, ``scene``, ``shading``,
        ``exempt``, ``with_flip``, …).

    Raises
    ------
    ComparisonError
        Different image sizes, an unreadable file, an array of the wrong shape.
    """
    if request is None:
        request = CompareRequest(**options)
    elif options:
        raise TypeError(f"compare: give a request or its fields, not both ({', '.join(options)})")
    prepared = prepare(test, reference, request)
    return explain(prepared, gate_prepared(prepared))


def _check_sizes(t: Inputs, r: Inputs, extras) -> None:
    if t.image.beauty.shape != r.image.beauty.shape:
        th, tw = t.image.shape
        rh, rw = r.image.shape
        raise ComparisonError(f"test is {tw}×{th} pixels but the reference is {rw}×{rh}")
    if t.grey and not r.grey and not _is_grey(r.image.beauty):
        raise ComparisonError(f"{t.label}: a greyscale image, but the reference is in colour (save the render "
                              "as RGB; a grey file cannot show the colours it is judged on)")
    for extra in extras:
        if extra is not None and extra.image.beauty.shape != r.image.beauty.shape:
            raise ComparisonError(f"the {extra.label} and the reference differ in size")


def prepare(test, reference, request: CompareRequest) -> Prepared:
    """Read and check both images (and the shadow or local reference), choose the tolerances, apply the
    quantization allowance and the exempt pixels, and find the regions and the pixels at edges."""
    t0 = time.perf_counter()
    q = request
    t = as_inputs(test, "test")
    r = as_inputs(reference, "reference")
    s = as_inputs(q.shadow_reference, "shadow reference") if q.shadow_reference is not None else None
    lo = as_inputs(q.local_reference, "local reference") if q.local_reference is not None else None
    _check_sizes(t, r, (s, lo))
    tol = q.tolerances if isinstance(q.tolerances, Tolerances) else tolerances_for(q.scene, q.shading,
                                                                                     overrides=q.tolerances)
    has_shadows = q.reference_has_shadows
    if has_shadows is None:
        has_shadows = _settings_have_shadows(r.metadata)
    test_image, test_alpha_in, ref_image = t.image, t.alpha, r.image
    n_quantized = None
    if t.quantization is not None:  # an 8- or 16-bit file: its quantization is no error
        codes, bits, encoding = t.quantization
        beauty_t, beauty_r, n_quantized = quantized_pair(codes, bits, encoding, t.image.beauty, r.image.beauty)
        test_image = RenderImage(beauty_t, t.image.ambient, t.image.diffuse, t.image.specular, t.image.alpha)
        ref_image = RenderImage(beauty_r, r.image.ambient, r.image.diffuse, r.image.specular, r.image.alpha,
                                r.image.depth_cue, r.image.edge_distance)
    exempt = q.exempt
    n_exempt = 0
    if exempt is not None and exempt.any():
        test_image = _with_reference_at(test_image, ref_image, exempt, t.has_layers)
        test_alpha_in = None if t.alpha is None else np.where(exempt, r.image.alpha, t.alpha)
        n_exempt = int(exempt.sum())
    h, w = r.image.shape
    object_ids, depth = q.object_ids, q.depth
    if object_ids is None and q.scene is not None and (q.scene.camera.height, q.scene.camera.width) == (h, w):
        from shadecheck.raytrace.pixel_hits import pixel_center_hits  # Embree only when no hits were given

        object_ids, depth = pixel_center_hits(q.scene)
    ref_alpha = r.alpha if r.alpha is not None else (test_alpha_in if test_alpha_in is not None
                                                     else np.ones((h, w), np.float32))
    test_alpha = test_alpha_in if r.alpha is not None else None
    edges = edge_mask(ref_alpha, test_alpha, object_ids, depth)
    shadowed = effect = None
    if lo is not None:
        shadowed = shadow_mask(lo.image, r.image)
        has_shadows = True
        effect = _shadow_effect(r.image, lo.image, shadowed, tol.fail)
    if s is not None:
        shadowed = shadow_mask(r.image, s.image)
        effect = _shadow_effect(s.image, r.image, shadowed, tol.fail)
    masks = region_masks(ref_alpha, test_alpha, edges, shadowed)
    # The rule needs the geometry: the reference's edge distances (a model reference) and what each centre sees.
    judged = q.role == "implementation" and q.gated and object_ids is not None
    excused = excusable(ref_image, edges, exempt) if judged else None
    return Prepared(q, t, r, tol, test_image, ref_image, test_alpha, masks, excused, effect, bool(has_shadows),
                    n_exempt, n_quantized, t0)


def gate_prepared(p: Prepared) -> Gated:
    """The verdict: the beauty's and each term's metrics under the tolerances (:func:`verdict`), and no interior
    pixel over the fail threshold (:func:`interior_failures`). FLIP only where the request asks for it now."""
    q, tol = p.request, p.tolerances
    flip_now = (tol.flip is not None) if q.with_flip == "failing" else bool(q.with_flip)
    beauty, error, flip_map = image_metrics(p.test_image.beauty, p.ref_image.beauty, tol.fail, with_flip=flip_now,
                                            flip_fn=p.flip_fn)
    terms: dict[str, ImageMetrics] = {}
    term_maps: dict[str, np.ndarray] = {}
    layers = p.test.has_layers and p.reference.has_layers
    names = tuple(dict.fromkeys(p.test_image.term_names + p.reference.image.term_names)) if layers else ()
    if layers:
        term_maps = term_error_maps(p.test_image, p.reference.image, names)
        for name in names:
            terms[name], _, _ = image_metrics(p.test_image.layer(name), p.reference.image.layer(name), tol.fail,
                                              with_flip=flip_now and q.flip_terms, error=term_maps[name],
                                              flip_fn=p.flip_fn)
    failures = verdict(beauty, tol, terms)
    interior = interior_failures(error, p.excused, tol.fail) if p.excused is not None else None
    if interior is not None:
        failures.append(interior["reason"])
    return Gated(failures, beauty, error, flip_map, terms, term_maps, names, interior)


def explain(p: Prepared, g: Gated) -> ComparisonResult:
    """The result: the attribution of the error to the regions, the region map, and for a failing verdict
    (``with_flip = "failing"``) how visible the failure is (FLIP)."""
    q = p.request
    failures, beauty, terms, flip_map = g.failures, g.beauty, g.terms, g.flip_map
    negative = {name: m.negative_pixels for name, m in terms.items()}
    attribution: Attribution = attribute(g.error, (p.test_image.beauty, p.ref_image.beauty), p.masks, p.tolerances.fail,
                                         term_errors=g.term_maps, negative_pixels=negative, shading=q.shading,
                                         reference_has_shadows=p.reference_has_shadows, role=q.role,
                                         passed=q.gated and not failures)
    h, w = p.reference.image.shape
    region_map = np.zeros((h, w), np.uint8)
    for name in REGIONS:
        region_map[p.masks[name]] = REGION_CODES[name]
    if q.with_flip == "failing" and failures and beauty.flip_mean is None:
        # A failing comparison's FLIP says how visible the failure is: worth its cost here.
        flip_map, beauty.flip_mean, beauty.flip_mode = p.flip_fn(p.test_image.beauty, p.ref_image.beauty)
        for name in g.names if q.flip_terms else ():
            _, terms[name].flip_mean, terms[name].flip_mode = p.flip_fn(p.test_image.layer(name),
                                                                        p.reference.image.layer(name))
    t = p.test
    return ComparisonResult(
        passed=not failures, failures=failures, beauty=beauty, terms=terms, tolerances=p.tolerances,
        attribution=attribution, shadow_effect=p.effect, reference_has_shadows=p.reference_has_shadows,
        width=w, height=h, seconds=time.perf_counter() - p.t0,
        labels={"test": t.label, "reference": p.reference.label, **(q.labels or {}),
                **({} if p.flip_defined else {"flip": f"not computed: FLIP needs images of at least {MIN_FLIP_SIDE}×"
                                                      f"{MIN_FLIP_SIDE} pixels, this one is {w}×{h}"}),
                **({"quantized": {"bits": t.quantization[1], "encoding": t.quantization[2],
                                  "pixels_within_half_a_code": p.n_quantized}} if t.quantization else {})},
        exempt_pixels=p.n_exempt, gated=q.gated, interior_over_fail=g.interior,
        error_map=g.error, flip_map=flip_map, region_map=region_map,
    )


def excusable(reference: RenderImage, edges: np.ndarray, exempt: np.ndarray | None) -> np.ndarray | None:
    """The pixels the ``failpercent`` allowance may cover: those at a silhouette or a tie; (H, W) bool.

    * **silhouette** (``edges``, :func:`.attribution.edge_mask`): within a pixel of a discontinuity of what the
      pixel centres see — a neighbour sees another object, the depth jumps (a self-occluding rim), or the
      coverage (alpha) differs between neighbours or between test and reference. Visibility decides these
      pixels, and a pipeline's coverage rule may rightly differ there by a sub-pixel amount.
    * **tie** (``exempt``): centres on a projected triangle edge within the test pipeline's precision
      (:mod:`raytrace.edge_ties`, the judge's tie mask) — on every triangle edge, mesh-internal ones too.

    A centre merely near a mesh-internal edge is interior: the triangle it shows is decided (it is no tie), and a
    model-matched reference computes its value as the pipeline should to ~1e-5. Counting every centre within a
    pixel of any triangle edge would excuse most of a finely tessellated sphere at small sizes (a missing
    highlight on ``spheres`` at 64×48: 44 of 44 failing pixels).

    None when the reference knows no geometry (no ``edge_distance``: an image of unknown origin, a baseline);
    :func:`prepare` asks only when it also knows the objects at the pixel centres (``object_ids``: given, or
    from the scene). Without both the allowance covers any pixel, as before.
    """
    if reference.edge_distance is None:
        return None
    return edges if exempt is None else edges | exempt


# How many of an interior failure's pixels the verdict line names.
FIRST_PIXELS = 3


def interior_failures(error: np.ndarray, excused: np.ndarray, fail: float) -> dict | None:
    """The pixels over ``fail`` that no silhouette or tie excuses (:func:`excusable`), or None when none is.

    Parameters
    ----------
    error : (H, W) float32, the threshold error (exempt pixels already 0)
    excused : (H, W) bool
    fail : float

    Returns
    -------
    dict or None
        ``pixels`` (count), ``first`` (the first :data:`FIRST_PIXELS` as ``[x, y]`` in row-major order),
        ``box`` (``[x0, y0, x1, y1]``, inclusive), ``max_error`` and ``reason`` (the verdict's line).
    """
    over = (error > fail) & ~excused
    n = int(over.sum())
    if not n:
        return None
    ys, xs = np.nonzero(over)
    first = [[int(x), int(y)] for y, x in zip(ys[:FIRST_PIXELS], xs[:FIRST_PIXELS])]
    box = [int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())]
    worst = float(error[over].max())
    where = "; ".join(f"x {x}, y {y}" for x, y in first) + ("; …" if n > FIRST_PIXELS else "")
    reason = (f"{n} interior pixel{'' if n == 1 else 's'} (at no silhouette or tie) {'has' if n == 1 else 'have'} "
              f"error > fail {fail:g} (max {worst:.3g}): at {where}, within x {box[0]}–{box[2]}, "
              f"y {box[1]}–{box[3]}; the allowance covers only silhouettes and ties")
    return {"pixels": n, "first": first, "box": box, "max_error": worst, "reason": reason}


def gate(test: Inputs, reference: RenderImage, tolerances: Tolerances, *, exempt: np.ndarray | None = None,
         terms: dict[str, ImageMetrics] | None = None,
         silhouettes: np.ndarray | None = None) -> tuple[list[str], ImageMetrics]:
    """:func:`compare`'s verdict alone — the same quantization allowance, exempt pixels and :func:`verdict` on the
    beauty's metrics, without the attribution, per-term metrics or FLIP — for judging many references cheaply
    (an identification's candidates). FLIP is not evaluated, so a ``flip`` tolerance does not gate here.

    Parameters
    ----------
    test : Inputs
    reference : RenderImage
    tolerances : Tolerances, the gate
    exempt : (H, W) bool, optional, pixels not judged (they take the reference's value)
    terms : dict, optional, the test's per-term metrics from a full comparison: their negative values (a
        property of the test alone) fail the gate as in :func:`compare`
    silhouettes : (H, W) bool, optional, the full comparison's silhouette pixels (its ``region_map`` edge
        region), which the allowance covers (:func:`excusable`); without them the allowance covers any pixel

    Returns
    -------
    failures : list of str, empty when it passes
    beauty : ImageMetrics
    """
    test_beauty, ref_beauty = test.image.beauty, reference.beauty
    if test_beauty.shape != ref_beauty.shape:
        raise ComparisonError("test and reference differ in size")
    if test.quantization is not None:
        codes, bits, encoding = test.quantization
        test_beauty, ref_beauty, _ = quantized_pair(codes, bits, encoding, test_beauty, ref_beauty)
    if exempt is not None and exempt.any():
        test_beauty = np.where(exempt[..., None], ref_beauty, test_beauty)
    beauty, error, _ = image_metrics(test_beauty, ref_beauty, tolerances.fail, with_flip=False)
    failures = verdict(beauty, tolerances, terms)
    # The same rule as compare's gate: an interior pixel over fail is never excused.
    excused = excusable(reference, silhouettes, exempt) if silhouettes is not None else None
    interior = interior_failures(error, excused, tolerances.fail) if excused is not None else None
    if interior is not None:
        failures.append(interior["reason"])
    return failures, beauty


def _shadow_effect(with_shadows, without, shadowed: np.ndarray, fail: float) -> ShadowEffect:
    m, _, _ = image_metrics(with_shadows.beauty, without.beauty, fail, with_flip=False)
    return ShadowEffect(int(shadowed.sum()), 100.0 * float(shadowed.mean()), m.rmse, m.max_abs,
                        m.pixels_over_fail, m.percent_over_fail)


def _with_reference_at(test: RenderImage, reference: RenderImage, where: np.ndarray, layers: bool) -> RenderImage:
    """``test`` with the reference's values at ``where`` (H, W) in the beauty and (``layers``) every term layer."""
    def take(name):
        a, b = test.layer(name), reference.layer(name)
        return np.where(where[..., None], b, a)

    out = RenderImage(take("beauty"), test.ambient, test.diffuse, test.specular, test.alpha, test.depth_cue)
    if layers:
        out.ambient, out.diffuse, out.specular = take("ambient"), take("diffuse"), take("specular")
        if test.depth_cue is not None or reference.depth_cue is not None:
            out.depth_cue = take("depth_cue")
    return out
