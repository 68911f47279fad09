"""Image-difference metrics: the numbers a comparison is judged by, as plain functions of arrays.

All inputs are linear float32 (H, W, 3) images (beauty or one term layer). The per-pixel
**threshold error** that the ``fail``/``hardfail`` tolerances are applied to is

    e = max over R, G, B of |test − ref| / max(1, |ref|)

i.e. an absolute error in linear units for ordinary values and a relative one where the
reference is HDR (above 1), so an overflowing highlight is judged by the same numbers as
a mid-grey wall. Non-finite test values get e = inf: a NaN can never pass.
FLIP (NVIDIA's perceptual metric, ``flip_evaluator``) is wrapped so that its ``sys.exit``
on bad arguments becomes a :class:`FlipError` instead of ending the process.
"""

from __future__ import annotations

import contextlib
import io
import math
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np

# Mean relative error adds this to |ref| so that black pixels do not divide by zero
# (the same guard Mitsuba's render tests use).
RELATIVE_EPSILON = 0.01
# PSNR peak: linear 1.0, display white.
PSNR_PEAK = 1.0
# Test values below this count as negative (a correct renderer clamps to exactly 0; this
# leaves room for the float rounding of a GPU's interpolators).
NEGATIVE = -1e-6


# The smallest image side FLIP is defined on (its filters); a comparison of a thinner image has no FLIP.
MIN_FLIP_SIDE = 2


class FlipError(ValueError):
    """FLIP could not evaluate the images (it would have called ``sys.exit``); the message says why."""


def _check_pair(test: np.ndarray, ref: np.ndarray) -> None:
    if test.shape != ref.shape:
        raise ValueError(f"image shapes differ: test {test.shape}, reference {ref.shape}")
    if test.ndim != 3 or test.shape[-1] != 3:
        raise ValueError(f"expected (H, W, 3) images, got {test.shape}")


def threshold_error(test: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The per-pixel error the tolerances apply to (see the module docstring).

    Parameters
    ----------
    test, ref : (H, W, 3) float32

    Returns
    -------
    (H, W) float32, ``inf`` where the test pixel is not finite
    """
    _check_pair(test, ref)
    with np.errstate(invalid="ignore", over="ignore"):
        diff = np.subtract(test, ref, dtype=np.float32)
        np.abs(diff, out=diff)
        diff /= np.maximum(np.float32(1), np.abs(ref, dtype=np.float32))
        err = channel_max(diff)
    if not (np.isfinite(test).all() and np.isfinite(ref).all()):
        finite = channel_all(np.isfinite(test)) & channel_all(np.isfinite(ref))
        err = np.where(finite, err, np.float32(np.inf)).astype(np.float32)
    return err


def channel_max(x: np.ndarray) -> np.ndarray:
    """(H, W, 3) → (H, W): the largest channel (numpy's reduction over a length-3 axis is 10× slower)."""
    return np.maximum(np.maximum(x[..., 0], x[..., 1]), x[..., 2])


def channel_min(x: np.ndarray) -> np.ndarray:
    """(H, W, 3) → (H, W): the smallest channel."""
    return np.minimum(np.minimum(x[..., 0], x[..., 1]), x[..., 2])


def channel_all(x: np.ndarray) -> np.ndarray:
    """(H, W, 3) bool → (H, W): every channel true."""
    return x[..., 0] & x[..., 1] & x[..., 2]


def _finite(x: np.ndarray) -> np.ndarray:
    return np.nan_to_num(x.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)


@dataclass(frozen=True)
class Differences:
    """The value-difference metrics of one image pair (see :func:`differences`)."""

    rmse: float
    max_abs: float
    mean_rel: float
    test: np.ndarray  # (H, W, 3), the test with non-finite values as 0 where there are any
    reference: np.ndarray  # the same for the reference
    finite_test: np.ndarray  # (H, W, 3) bool

    @property
    def psnr(self) -> float:
        return psnr_of(self.rmse)


def psnr_of(rmse_value: float, peak: float = PSNR_PEAK) -> float:
    """PSNR in dB of an RMSE against ``peak``; ``inf`` for 0."""
    return math.inf if rmse_value == 0 else float(20 * math.log10(peak / rmse_value))


def differences(test: np.ndarray, ref: np.ndarray, epsilon: float = RELATIVE_EPSILON) -> Differences:
    """RMSE and mean relative error over all pixels and channels (non-finite values count as 0), and the
    largest |test − ref| (``inf`` if a test value is not finite), from one float64 difference."""
    _check_pair(test, ref)
    finite_test = np.isfinite(test)
    test_ok = bool(finite_test.all())
    if test_ok and bool(np.isfinite(ref).all()):
        t, r = test, ref
    else:
        t, r = _finite(test), _finite(ref)
    denominator = np.abs(r, dtype=np.float64)
    denominator += epsilon
    diff = np.subtract(t, r, dtype=np.float64)
    np.abs(diff, out=diff)
    flat = diff.reshape(-1)
    n = max(1, flat.size)
    rmse_value = math.sqrt(float(np.dot(flat, flat)) / n)
    max_abs = float(flat.max(initial=0.0)) if test_ok else math.inf
    mean_rel = float(np.divide(diff, denominator, out=diff).sum() / n)
    return Differences(rmse_value, max_abs, mean_rel, t, r, finite_test)


def rmse(test: np.ndarray, ref: np.ndarray) -> float:
    """Root-mean-square error over all pixels and channels (non-finite values count as 0)."""
    return differences(test, ref).rmse


def psnr(test: np.ndarray, ref: np.ndarray, peak: float = PSNR_PEAK) -> float:
    """Peak signal-to-noise ratio in dB against ``peak``; ``inf`` for identical images."""
    return psnr_of(rmse(test, ref), peak)


def max_abs_error(test: np.ndarray, ref: np.ndarray) -> float:
    """Largest |test − ref| over all pixels and channels (``inf`` if a test value is not finite)."""
    return differences(test, ref).max_abs


def mean_relative_error(test: np.ndarray, ref: np.ndarray, epsilon: float = RELATIVE_EPSILON) -> float:
    """Mean over pixels and channels of |test − ref| / (|ref| + epsilon)."""
    return differences(test, ref, epsilon).mean_rel


def percentile_error(error: np.ndarray, q: float = 99.0) -> float:
    """The ``q``-th percentile of a per-pixel error map (H, W), rounded up to an actual pixel's value."""
    # np.percentile's method "higher" (never interpolates, so an inf pixel cannot turn into inf − inf = nan),
    # without its generic machinery: the ceil((n − 1)·q/100)-th smallest value.
    if not error.size:
        return 0.0
    flat = error.reshape(-1)
    k = min(flat.size - 1, math.ceil((flat.size - 1) * q / 100.0))
    return float(np.partition(flat, k)[k])


def to_flip_input(rgb: np.ndarray, mode: str) -> np.ndarray:
    """Prepare a linear image for FLIP: clamp to ≥ 0 (HDR) or to [0, 1] and sRGB-encode (LDR)."""
    from shadecheck.shading.image_io import srgb_encode

    x = np.nan_to_num(rgb.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    if mode == "HDR":
        return np.ascontiguousarray(np.maximum(x, 0), np.float32)
    return np.ascontiguousarray(srgb_encode(x), np.float32)


def flip_mode(ref: np.ndarray) -> str:
    """``"HDR"`` when the reference has values above 1 (FLIP then sweeps exposures), else ``"LDR"``."""
    return "HDR" if float(np.nan_to_num(ref).max(initial=0.0)) > 1.0 else "LDR"


def flip(test: np.ndarray, ref: np.ndarray, mode: str | None = None,
         ppd: float | None = None) -> tuple[np.ndarray, float, str]:
    """NVIDIA FLIP between two linear images.

    Parameters
    ----------
    test, ref : (H, W, 3) float32, linear
    mode : {"LDR", "HDR"}, optional
        Default: :func:`flip_mode` of the reference.
    ppd : float, optional
        Pixels per degree of visual angle (FLIP's default, 67, is a 0.7 m viewing distance
        from a 24" 4K monitor); must be > 0.

    Returns
    -------
    error_map : (H, W) float32 in [0, 1]
    mean : float
    mode : str

    Raises
    ------
    FlipError
        Where ``flip_evaluator`` would print a message and call ``sys.exit`` (or raises).
    """
    import flip_evaluator

    _check_pair(test, ref)
    mode = mode or flip_mode(ref)
    if mode not in ("LDR", "HDR"):
        raise FlipError(f"FLIP mode must be 'LDR' or 'HDR', got {mode!r}")
    if min(test.shape[:2]) < MIN_FLIP_SIDE:
        raise FlipError(f"FLIP needs images of at least {MIN_FLIP_SIDE}×{MIN_FLIP_SIDE} pixels, got "
                        f"{test.shape[1]}×{test.shape[0]}")
    parameters = {} if ppd is None else {"ppd": float(ppd)}
    said = io.StringIO()
    try:
        # flip_evaluator prints its complaint to stdout and exits; keep stdout clean for --json.
        with contextlib.redirect_stdout(said):
            error_map, mean, _params = flip_evaluator.evaluate(
                to_flip_input(ref, mode), to_flip_input(test, mode), mode, applyMagma=False,
                parameters=parameters)
    except SystemExit:
        raise FlipError(f"FLIP refused its input: {said.getvalue().strip() or 'no reason given'}") from None
    except (RuntimeError, ValueError, TypeError) as exc:
        raise FlipError(f"FLIP failed: {exc}") from None
    error_map = np.asarray(error_map, np.float32).reshape(test.shape[:2])
    return error_map, float(mean), mode


@dataclass
class ImageMetrics:
    """Every number of one test-vs-reference image pair (beauty or one term).

    Attributes
    ----------
    rmse, psnr, max_abs, mean_rel : float
        Over all pixels and channels; ``psnr`` is ``inf`` for identical images.
    p99 : float, 99th percentile of the threshold error
    max_error : float, largest threshold error
    fail : float, the per-pixel threshold used for the counts below
    pixels_over_fail, percent_over_fail : int, float, pixels whose threshold error > ``fail``
    pixels : int, all pixels
    flip_mean : float or None, mean FLIP (None when not computed)
    flip_mode : str or None
    negative_pixels : int, test pixels with a channel < :data:`NEGATIVE` where the reference's is not (no term
        of the model can be negative)
    nonfinite_pixels : int, test pixels with a NaN or inf channel
    reference_max, test_max : float, largest finite channel value of each image
    """

    rmse: float
    psnr: float
    max_abs: float
    mean_rel: float
    p99: float
    max_error: float
    fail: float
    pixels_over_fail: int
    percent_over_fail: float
    pixels: int
    flip_mean: float | None
    flip_mode: str | None
    negative_pixels: int
    nonfinite_pixels: int
    reference_max: float
    test_max: float

    def to_dict(self) -> dict:
        """Plain JSON-ready values; infinities become ``None`` (JSON has no inf)."""
        return {k: json_number(v) for k, v in asdict(self).items()}


def json_number(value):
    """``inf``/``nan`` floats to ``None`` so the result is strict JSON; everything else unchanged."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def image_metrics(test: np.ndarray, ref: np.ndarray, fail: float, *, with_flip: bool = True,
                  error: np.ndarray | None = None,
                  flip_fn: Callable | None = None) -> tuple[ImageMetrics, np.ndarray, np.ndarray | None]:
    """All metrics of one image pair.

    Parameters
    ----------
    test, ref : (H, W, 3) float32, linear
    fail : float
        Per-pixel threshold for ``pixels_over_fail``.
    with_flip : bool
        Compute FLIP (the slowest metric: about 0.1 s for 320×240).
    error : (H, W) float32, optional
        A precomputed :func:`threshold_error` of the pair.
    flip_fn : callable, optional
        In place of :func:`flip` (same arguments and results), e.g. a
        :class:`validation.comparison.flip_cache.FlipCache`'s ``flip``.

    Returns
    -------
    metrics : ImageMetrics
    error : (H, W) float32, the threshold-error map
    flip_map : (H, W) float32 or None
    """
    _check_pair(test, ref)
    err = threshold_error(test, ref) if error is None else error
    over = int((err > fail).sum())
    flip_map, flip_mean, mode = (None, None, None)
    if with_flip:
        flip_map, flip_mean, mode = (flip_fn or flip)(test, ref)
    d = differences(test, ref)  # one float64 difference serves every value metric
    metrics = ImageMetrics(
        rmse=d.rmse,
        psnr=d.psnr,
        max_abs=d.max_abs,
        mean_rel=d.mean_rel,
        p99=percentile_error(err, 99.0),
        max_error=float(err.max(initial=0.0)),
        fail=float(fail),
        pixels_over_fail=over,
        percent_over_fail=100.0 * over / max(1, err.size),
        pixels=int(err.size),
        flip_mean=flip_mean,
        flip_mode=mode,
        # Where the reference itself is negative the model says so (subpixel_weights = "exact": weights a
        # little outside [0, 1] at centres the snapped triangle covers and the exact one does not).
        negative_pixels=int(np.count_nonzero(channel_min(np.where(d.reference < NEGATIVE, 0.0, d.test)) < NEGATIVE)),
        nonfinite_pixels=int(np.count_nonzero(~channel_all(d.finite_test))),
        reference_max=float(d.reference.max(initial=0.0)),
        test_max=float(d.test.max(initial=0.0)),
    )
    return metrics, err, flip_map
