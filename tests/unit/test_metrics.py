"""Image metrics: hand-computed values, non-finite input, and FLIP wrapped so it cannot exit the process."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from shadecheck.validation.comparison import metrics


def flat(value, h=4, w=5):
    return np.full((h, w, 3), value, np.float32)


def test_threshold_error_is_absolute_below_one_and_relative_above():
    ref = flat(0.5)
    ref[0, 0] = (4.0, 4.0, 4.0)      # HDR pixel
    test = ref.copy()
    test[0, 0] = (5.0, 4.0, 4.0)     # off by 1 at 4: relative 0.25
    test[1, 1] = (0.5, 0.7, 0.5)     # off by 0.2 below 1: absolute 0.2 (largest channel counts)
    err = metrics.threshold_error(test, ref)
    assert err.shape == (4, 5) and err.dtype == np.float32
    assert err[0, 0] == pytest.approx(0.25)
    assert err[1, 1] == pytest.approx(0.2)
    assert np.count_nonzero(err) == 2


def test_nonfinite_test_pixels_have_infinite_error_and_never_pass():
    ref = flat(0.5)
    test = ref.copy()
    test[2, 3, 1] = np.nan
    test[0, 4, 0] = np.inf
    m, err, _ = metrics.image_metrics(test, ref, fail=0.01, with_flip=False)
    assert np.isinf(err[2, 3]) and np.isinf(err[0, 4])
    assert m.nonfinite_pixels == 2 and m.pixels_over_fail == 2
    assert math.isinf(m.max_error) and math.isinf(m.max_abs)
    # the other metrics count a non-finite channel as 0 (as it displays) instead of turning nan
    assert m.rmse == pytest.approx(math.sqrt(2 * 0.25 / 60), rel=1e-6)
    assert m.mean_rel == pytest.approx(2 * 0.5 / 0.51 / 60, rel=1e-6)
    assert json.loads(json.dumps(m.to_dict(), allow_nan=False))["max_error"] is None


def test_rmse_psnr_max_and_mean_relative_error():
    ref = flat(0.5)
    test = ref.copy()
    test[:2] += np.float32(0.1)      # 10 of 20 pixels, all channels, off by 0.1
    assert metrics.rmse(test, ref) == pytest.approx(math.sqrt(0.5 * 0.01), rel=1e-5)
    assert metrics.psnr(test, ref) == pytest.approx(20 * math.log10(1 / math.sqrt(0.005)), rel=1e-5)
    assert metrics.max_abs_error(test, ref) == pytest.approx(0.1, rel=1e-5)
    assert metrics.mean_relative_error(test, ref) == pytest.approx(0.5 * 0.1 / 0.51, rel=1e-5)
    assert metrics.psnr(ref, ref) == math.inf


def test_percentile_never_interpolates_past_a_pixel_value():
    err = np.zeros((10, 20), np.float32)
    err[0, :2] = (1.0, np.inf)
    assert metrics.percentile_error(err, 98.0) == 0.0
    assert metrics.percentile_error(err, 99.0) == 1.0   # "higher": a pixel's value, not 1 blended with inf
    assert metrics.percentile_error(err, 100.0) == math.inf


def test_image_metrics_counts_failing_and_negative_pixels():
    ref = flat(0.3, 10, 10)
    test = ref.copy()
    test[0, :7] += np.float32(0.05)  # 7 pixels over fail 0.01
    test[5, 5, 2] = -0.2             # negative: also over fail (0.5 off)
    m, err, flip_map = metrics.image_metrics(test, ref, fail=0.01)
    assert m.pixels_over_fail == 8 and m.percent_over_fail == pytest.approx(8.0)
    assert m.negative_pixels == 1 and m.nonfinite_pixels == 0
    assert m.max_error == pytest.approx(0.5)
    assert m.pixels == 100 and m.fail == 0.01
    assert flip_map.shape == (10, 10) and m.flip_mode == "LDR" and m.flip_mean > 0


def test_flip_is_zero_for_identical_images_and_grows_with_the_difference():
    rng = np.random.default_rng(1)
    ref = rng.random((24, 32, 3), dtype=np.float32) * 0.8
    zero_map, zero, mode = metrics.flip(ref, ref)
    assert zero == 0.0 and mode == "LDR" and not zero_map.any()
    _, small, _ = metrics.flip(ref + np.float32(0.02), ref)
    _, large, _ = metrics.flip(ref + np.float32(0.2), ref)
    assert 0 < small < large


def test_flip_uses_hdr_when_the_reference_exceeds_one():
    ref = flat(0.5, 16, 16)
    ref[4:8, 4:8] = 3.0
    _, mean, mode = metrics.flip(ref * np.float32(1.1), ref)
    assert mode == "HDR" and mean > 0


def test_flip_refusals_become_flip_errors_not_sys_exit(capsys):
    ref = flat(0.5, 8, 8)
    # flip_evaluator itself prints a message and calls sys.exit(1) for a non-positive ppd
    with pytest.raises(metrics.FlipError, match="pixels per degree must be positive"):
        metrics.flip(ref, ref, ppd=-1.0)
    with pytest.raises(metrics.FlipError, match="'LDR' or 'HDR'"):
        metrics.flip(ref, ref, mode="XDR")
    with pytest.raises(metrics.FlipError, match="at least 2×2"):
        metrics.flip(flat(0.5, 1, 8), flat(0.5, 1, 8))
    assert capsys.readouterr().out == ""  # its message did not leak onto stdout


def test_mismatched_shapes_are_rejected():
    with pytest.raises(ValueError, match="shapes differ"):
        metrics.threshold_error(flat(0.5, 4, 5), flat(0.5, 5, 4))
    with pytest.raises(ValueError, match="shapes differ"):
        metrics.flip(flat(0.5, 4, 5), flat(0.5, 5, 4))
