"""Deterministic random numbers and stratified sample patterns.

Random numbers come from a counter-based integer hash of (seed, stream, index), so that a
sample's value depends only on which pixel, ray or light it belongs to — never on chunking
or thread count — and a GLSL shader can reproduce it with the same uint32 operations.
"""

from __future__ import annotations

import numpy as np

GOLDEN = 0.6180339887498949  # 1/φ: the Fibonacci lattice's second coordinate step

# Stream numbers keep the random sequences of different uses apart.
STREAM_PIXEL = 0
STREAM_AREA_LIGHT = 16  # + 2·light index (two dimensions each)


def hash_u32(x: np.ndarray) -> np.ndarray:
    """The 'lowbias32' integer hash (uint32 in, uint32 out), wrapping arithmetic."""
    x = np.asarray(x, dtype=np.uint32)
    with np.errstate(over="ignore"):  # wrapping multiplication is the point
        x = x ^ (x >> np.uint32(16))
        x = x * np.uint32(0x7FEB352D)
        x = x ^ (x >> np.uint32(15))
        x = x * np.uint32(0x846CA68B)
        return x ^ (x >> np.uint32(16))


def uniform(seed: int, stream: int, index: np.ndarray) -> np.ndarray:
    """Uniform float64 numbers in [0, 1) for each ``index`` (any integer array), 24 bits each."""
    key = hash_u32(np.uint32(seed & 0xFFFFFFFF) ^ hash_u32(np.uint32(stream)))
    h = hash_u32(np.asarray(index).astype(np.uint32) ^ key)
    return (h >> np.uint32(8)).astype(np.float64) * (1.0 / (1 << 24))


def lattice_2d(count: int) -> np.ndarray:
    """The Fibonacci lattice ``((k + 0.5)/count, frac(k/φ))``: (count, 2) float64 in [0, 1).

    Stratified in the first coordinate exactly and well spread in two dimensions for any
    count (unlike a jittered grid, which needs a square count).
    """
    k = np.arange(count, dtype=np.float64)
    return np.stack([(k + 0.5) / count, np.mod(k * GOLDEN, 1.0)], axis=-1)


def stratified_2d(count: int, seed: int, stream: int, ids: np.ndarray) -> np.ndarray:
    """``count`` stratified points per id: the lattice shifted by a random toroidal offset.

    The random shift (Cranley–Patterson rotation) makes each point uniformly distributed —
    so the estimators stay unbiased — while keeping the lattice's stratification.

    Parameters
    ----------
    ids : (M,) integer array
        One independent shift per id (a pixel sample or a vertex).

    Returns
    -------
    (M, count, 2) float64 in [0, 1)
    """
    shift = np.stack([uniform(seed, stream, ids), uniform(seed, stream + 1, ids)], axis=-1)
    return np.mod(lattice_2d(count)[None, :, :] + shift[:, None, :], 1.0)


def pixel_sample_offsets(pixels: np.ndarray, spp: int, seed: int) -> np.ndarray:
    """Sub-pixel offsets in [0, 1)² of each pixel's primary rays: (P, spp, 2) float64.

    One sample per pixel is exactly the pixel centre (0.5, 0.5); more are stratified jittered.
    """
    if spp == 1:
        return np.full((len(pixels), 1, 2), 0.5)
    return stratified_2d(spp, seed, STREAM_PIXEL, pixels)
