"""The quantization an 8- or 16-bit image cannot avoid, allowed and nothing more.

A correct renderer that writes its float result into ``bits``-bit codes (sRGB-encoded or linear,
clamped to [0, 1]) lands within half a code value of the reference encoded the same way. Such a
channel is not an error: it takes the reference's value (clamped, as the format clamps). Every
other channel keeps its decoded value and is judged against the clamped reference like any
image, so one code value off in a highlight is still caught.
"""

from __future__ import annotations

import numpy as np

from shadecheck.shading.image_io import srgb_encode

# Half a code value, plus what float rounding between implementations adds (far below a code).
HALF_CODE = 0.5 + 0.01


def quantized_pair(codes: np.ndarray, bits: int, encoding: str, test: np.ndarray,
                   reference: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """The test and reference beauty as the comparison should see them.

    Parameters
    ----------
    codes : (H, W, 3) integer codes of the test image
    bits : int, their depth (8 or 16)
    encoding : {"srgb", "linear"}
    test : (H, W, 3) float32, the decoded (linear) test values
    reference : (H, W, 3) float32, linear, possibly HDR

    Returns
    -------
    test, reference : (H, W, 3) float32 — the reference clamped to [0, 1]; the test equal to it in
        every channel within :data:`HALF_CODE` of the encoded reference
    within : int, the number of such pixels (all three channels within)
    """
    clamped = np.clip(np.nan_to_num(reference, nan=0.0), 0, 1).astype(np.float32)
    scale = float((1 << bits) - 1)
    encoded = (srgb_encode(clamped) if encoding == "srgb" else clamped) * scale
    inside = np.abs(codes.astype(np.float64) - encoded) <= HALF_CODE
    adjusted = np.where(inside, clamped, test).astype(np.float32)
    return adjusted, clamped, int(inside.all(axis=-1).sum())
