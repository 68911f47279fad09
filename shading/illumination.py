"""The Phong illumination equation — the one implementation every renderer calls.

    I = Ia·ka + Σ_p f_att(d_p)·I_p·( kd·max(0, N·L_p) + ks·max(0, R_p·V)^n ),  R = 2(N·L)N − L

The highlight is Phong's R·V or, per material, Blinn-Phong's N·H with H = normalize(L + V)
(what OpenGL's fixed-function pipeline and most real-time materials compute). The specular
term is zero wherever N·L ≤ 0, so a light behind the surface never leaks a highlight. d_p is
the distance to the light or, per light (the lecture's atmospheric heuristic), to the viewer;
depth cueing (:func:`depth_cue_factor`) blends the result toward a colour with the distance
from the eye. A light closer to a point than ``MIN_DISTANCE_FRACTION`` × the scene's extent (the
diagonal of its bounding box) is treated as being at that distance, so f_att stays finite for
a light on, or 1e-9 from, a surface: f_att ≤ 1/(c0 + c1·d_min + c2·d_min²). All functions take and return float32 arrays and broadcast over leading axes,
so they shade a whole batch of points against a whole batch of light samples at once.
``raster/shaders/phong_lighting.glsl`` mirrors these functions line for line.
"""

from __future__ import annotations

import numpy as np

# A light closer than this fraction of the scene's extent is treated as at this distance:
# it keeps 1/(c0 + c1·d + c2·d²) finite for a light on (or 1e-9 from) a surface.
MIN_DISTANCE_FRACTION = 1e-6
_TINY = np.finfo(np.float32).tiny


def attenuation_factor(distance: np.ndarray, coefficients: np.ndarray, min_distance: float) -> np.ndarray:
    """f_att(d) = 1 / (c0 + c1·d + c2·d²), with d clamped below at ``min_distance``.

    Parameters
    ----------
    distance : (...,) float32
        Distance to the light; ``inf`` for directional lights gives 1 when c = (1, 0, 0).
    coefficients : (..., 3) float32
        (c0, c1, c2), broadcast against ``distance``.
    min_distance : float
        The clamp (see ``MIN_DISTANCE_FRACTION``).
    """
    d = np.maximum(distance, np.float32(min_distance))
    c = np.asarray(coefficients, np.float32)
    # Horner form; c1·d and c2·d² are skipped when zero so that d = inf stays finite.
    with np.errstate(invalid="ignore", over="ignore"):  # 0·inf in the discarded branch; d² → inf gives f = 0
        denom = c[..., 0] + np.where(c[..., 1] > 0, c[..., 1] * d, 0) + np.where(c[..., 2] > 0, c[..., 2] * d * d, 0)
    # Tiny coefficients (c2 = 1e-40 at d = 1e-6) underflow the sum to a subnormal or 0, whose
    # reciprocal is inf: stop at the smallest normal float32, so f_att ≤ 8.5e37 stays finite.
    denom = np.maximum(denom, _TINY)
    return (np.float32(1.0) / denom).astype(np.float32)


def viewer_distance(points: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """|P − eye|: (M, 3) float64 points and the (3,) eye to (M,) float32 distances.

    The d of viewer-distance attenuation and of depth cueing; summed x² + y² + z² left to
    right in float64, as the light distances are.
    """
    p = np.asarray(points, np.float64)
    e = np.asarray(eye, np.float64)
    dx, dy, dz = p[:, 0] - e[0], p[:, 1] - e[1], p[:, 2] - e[2]
    return np.sqrt(dx * dx + dy * dy + dz * dz).astype(np.float32)


def ambient_term(ambient_intensity: np.ndarray, ka: np.ndarray) -> np.ndarray:
    """Ia·ka: (3,) and (M, 3) float32 to (M, 3) float32."""
    return (np.asarray(ambient_intensity, np.float32) * ka).astype(np.float32)


def n_dot_l(normal: np.ndarray, to_light: np.ndarray) -> np.ndarray:
    """N·L for unit vectors: (..., 3) to (...,) float32."""
    return np.einsum("...i,...i->...", normal, to_light).astype(np.float32)


def direct_terms(
    normal: np.ndarray,
    to_viewer: np.ndarray,
    to_light: np.ndarray,
    incident: np.ndarray,
    kd: np.ndarray,
    ks: np.ndarray,
    shininess: np.ndarray,
    specular: bool = True,
    blinn: bool | np.ndarray = False,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Diffuse and specular reflection of one light sample per (point, sample) pair.

    Parameters
    ----------
    normal, to_viewer : (M, 1, 3) float32
        Unit shading normal N (already facing the viewer) and unit direction V to the viewer.
    to_light : (M, K, 3) float32
        Unit direction L to each light sample.
    incident : (M, K, 3) float32
        f_att(d)·I·visibility of each sample.
    kd, ks : (M, 1, 3) float32
    shininess : (M, 1) float32
        The exponent n ≥ 0; n = 0 gives ks·I wherever N·L > 0.
    specular : bool
        False skips the specular term (the plan found every ks zero).
    blinn : bool or (M, 1) bool
        The highlight model: False Phong ks·max(0, R·V)^n everywhere, True Blinn-Phong
        ks·max(0, N·H)^n everywhere, an array per point (only the models used are computed).

    Returns
    -------
    diffuse : (M, K, 3) float32
    specular : (M, K, 3) float32, or None when ``specular`` is False
    """
    cos_theta = n_dot_l(normal, to_light)  # (M, K)
    lit = cos_theta > 0
    diffuse = incident * kd * np.maximum(cos_theta, 0)[..., None]
    if not specular:
        return diffuse.astype(np.float32), None
    any_blinn = bool(np.any(blinn))
    cosine = None
    if not np.all(blinn):
        cosine = reflection_cosine(normal, to_viewer, to_light, cos_theta)
    if any_blinn:
        half = half_vector_cosine(normal, to_viewer, to_light)
        cosine = half if cosine is None else np.where(blinn, half, cosine)
    lobe = np.power(cosine, shininess, dtype=np.float32)  # 0**0 = 1 by convention
    spec = np.where(lit[..., None], incident * ks * lobe[..., None], np.float32(0))
    return diffuse.astype(np.float32), spec.astype(np.float32)


def reflection_cosine(normal: np.ndarray, to_viewer: np.ndarray, to_light: np.ndarray,
                      cos_theta: np.ndarray) -> np.ndarray:
    """Phong's max(0, R·V) with R = 2(N·L)N − L: (M, K) float32 in [0, 1]."""
    reflected = 2 * cos_theta[..., None] * normal - to_light
    # Clipped to [0, 1]: rounding can push R·V a hair above 1, and x**1e7 would then overflow.
    return np.clip(np.einsum("...i,...i->...", reflected, to_viewer), 0, 1).astype(np.float32)


def half_vector_cosine(normal: np.ndarray, to_viewer: np.ndarray, to_light: np.ndarray) -> np.ndarray:
    """Blinn-Phong's max(0, N·H) with H = normalize(L + V): (M, K) float32 in [0, 1].

    Where L = −V exactly, H has no direction and N·H is taken as 0 (the light then lies
    behind the viewer's line of sight: no highlight).
    """
    half = to_light + to_viewer
    length = np.sqrt(np.einsum("...i,...i->...", half, half))
    dot = np.einsum("...i,...i->...", normal, half)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.where(length > 0, dot / length, np.float32(0))
    return np.clip(cos, 0, 1).astype(np.float32)


def depth_cue_factor(distance: np.ndarray, mode: str, near: float = 0.0, far: float = 1.0,
                     density: float = 1.0) -> np.ndarray:
    """The depth-cue weight f of the shaded colour: (M,) distances from the eye to (M,) float32 in [0, 1].

    ``linear`` f = clamp((far − d)/(far − near), 0, 1), ``exponential`` f = e^(−density·d),
    ``exponential2`` f = e^(−(density·d)²) — OpenGL's three fog modes.
    """
    d = np.asarray(distance, np.float32)
    if mode == "linear":
        f = (np.float32(far) - d) / np.float32(far - near)
    elif mode == "exponential":
        f = np.exp(-np.float32(density) * d)
    elif mode == "exponential2":
        f = np.exp(-np.square(np.float32(density) * d))
    else:
        raise ValueError(f"depth cue mode: expected 'linear', 'exponential' or 'exponential2', got {mode!r}")
    return np.clip(f, 0, 1).astype(np.float32)


def apply_depth_cue(ambient: np.ndarray, diffuse: np.ndarray, specular: np.ndarray, factor: np.ndarray,
                    color: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """f·(each term) and the fog term (1 − f)·color: (M, 3) float32 terms, (M,) f, (3,) color.

    beauty = f·(ambient + diffuse + specular) + (1 − f)·color stays the sum of the four layers.
    """
    f = factor[:, None]
    cue = (np.float32(1) - f) * np.asarray(color, np.float32)
    return ((ambient * f).astype(np.float32), (diffuse * f).astype(np.float32),
            (specular * f).astype(np.float32), cue.astype(np.float32))
