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

The last section holds the terms as real pipelines compute them (``[raster]`` conventions,
:mod:`scenes.conventions`): the highlight's N·L factor, (n + 2)/(8π) normalization and Fresnel
(:class:`HighlightForm`), kd/π reflectances, three.js's floored inverse-power falloff and range
window, smoothstep fog by view depth. Their defaults leave the textbook equation bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shadecheck.scenes.forms import ClampTerms, Fresnel, HighlightForm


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


@dataclass(frozen=True)
class Reflectance:
    """What the surface reflects at M points: the coefficients :func:`direct_terms` multiplies.

    Attributes
    ----------
    kd, ks : (M, 1, 3) float32
    shininess : (M, 1) float32
        The exponent n ≥ 0; n = 0 gives ks·I wherever N·L > 0.
    """

    kd: np.ndarray
    ks: np.ndarray
    shininess: np.ndarray


def direct_terms(
    normal: np.ndarray,
    to_viewer: np.ndarray,
    to_light: np.ndarray,
    incident: np.ndarray,
    surface: Reflectance,
    *,
    specular: bool = True,
    blinn: bool | np.ndarray = False,
    form: HighlightForm | None = None,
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
    surface : Reflectance
        kd, ks (M, 1, 3) and the exponent (M, 1) of each point.
    specular : bool
        False skips the specular term (the plan found every ks zero).
    blinn : bool or (M, 1) bool
        The highlight model: False Phong ks·max(0, R·V)^n everywhere, True Blinn-Phong
        ks·max(0, N·H)^n everywhere, an array per point (only the models used are computed).
    form : HighlightForm, optional
        The pipeline's weighting of the highlight (N·L factor, normalization, Fresnel in place of
        ks); None or plain: ks·lobe, the textbook term.

    Returns
    -------
    diffuse : (M, K, 3) float32
    specular : (M, K, 3) float32, or None when ``specular`` is False
    """
    kd, ks, shininess = surface.kd, surface.ks, surface.shininess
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
    if form is not None and not form.is_plain:
        lobe = highlight_weight(lobe, shininess, cos_theta, form)
        if form.fresnel is not Fresnel.NONE:
            ks = fresnel_reflectance(ks, view_half_cosine(to_viewer, to_light), form.fresnel)
    spec = incident * ks * lobe[..., None]
    if form is None or form.gated:  # specular_gate = "none" (Babylon.js): wherever the lobe is positive
        spec = np.where(lit[..., None], spec, np.float32(0))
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


# ---- the conventions of real pipelines (scenes/conventions.py): each term as they compute it ----------

RECIPROCAL_PI = np.float32(1.0 / np.pi)  # three.js's RECIPROCAL_PI, rounded once to float32
# three.js's floor of d^decay in getDistanceAttenuation: 1/max(d^k, 0.01) stays ≤ 100 at the light.
INVERSE_POWER_FLOOR = np.float32(0.01)


def diffuse_reflectance(kd: np.ndarray, over_pi: bool) -> np.ndarray:
    """The diffuse coefficient the equation multiplies by cos θ·I: kd, or kd/π (``diffuse = "kd-over-pi"``).

    kd/π is kd × RECIPROCAL_PI, three.js's BRDF_Lambert. (..., 3) float32 to (..., 3) float32.
    """
    kd = np.asarray(kd, np.float32)
    return (kd * RECIPROCAL_PI).astype(np.float32) if over_pi else kd


def ambient_reflectance(ka: np.ndarray, kd: np.ndarray, from_kd: bool) -> np.ndarray:
    """What Ia multiplies: ka, or kd/π (``ambient = "kd-over-pi"``, three.js's AmbientLight × BRDF_Lambert)."""
    return diffuse_reflectance(kd, True) if from_kd else np.asarray(ka, np.float32)


def specular_normalization(shininess: np.ndarray) -> np.ndarray:
    """Normalized Blinn-Phong's (n + 2)/(8π), as three.js computes it: 0.25 · (0.5·n + 1) · (1/π).

    (...,) float32 exponents to (...,) float32 factors (G_BlinnPhong_Implicit · D_BlinnPhong without the lobe).
    """
    n = np.asarray(shininess, np.float32)
    return (np.float32(0.25) * (RECIPROCAL_PI * (n * np.float32(0.5) + np.float32(1)))).astype(np.float32)


def view_half_cosine(to_viewer: np.ndarray, to_light: np.ndarray) -> np.ndarray:
    """Fresnel's v = max(0, V·H) with H = normalize(L + V): (..., 3) to (...,) float32 in [0, 1].

    Where L = −V exactly, H has no direction and v is taken as 0 (F = F90: no such light reaches V anyway).
    """
    half = to_light + to_viewer
    length = np.sqrt(np.einsum("...i,...i->...", half, half))
    dot = np.einsum("...i,...i->...", to_viewer, half)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.where(length > 0, dot / length, np.float32(0))
    return np.clip(cos, 0, 1).astype(np.float32)


def fresnel_reflectance(ks: np.ndarray, cos_vh: np.ndarray, form: Fresnel) -> np.ndarray:
    """Schlick's F(v) = F0·(1 − s) + F90·s with F0 = ks, F90 = 1 (three.js's F_Schlick order of operations).

    ``schlick``: s = (1 − v)^5; ``schlick-sg``: three.js's spherical-Gaussian
    s = exp2((−5.55473·v − 6.98316)·v).

    Parameters
    ----------
    ks : (..., 1, 3) or (..., 3) float32
    cos_vh : (..., K) float32, :func:`view_half_cosine`
    form : Fresnel, SCHLICK or SCHLICK_SG

    Returns
    -------
    (..., K, 3) float32
    """
    v = np.asarray(cos_vh, np.float32)
    if form is Fresnel.SCHLICK:
        one_minus = np.float32(1) - v
        s = (one_minus * one_minus) * (one_minus * one_minus) * one_minus
    elif form is Fresnel.SCHLICK_SG:
        s = np.exp2((np.float32(-5.55473) * v - np.float32(6.98316)) * v)
    else:
        raise ValueError(f"fresnel: expected Fresnel.SCHLICK or Fresnel.SCHLICK_SG, got {form!r}")
    s = s.astype(np.float32)[..., None]
    return (ks * (np.float32(1) - s) + s).astype(np.float32)


def highlight_weight(lobe: np.ndarray, shininess: np.ndarray, cos_theta: np.ndarray, form: HighlightForm) -> np.ndarray:
    """The lobe (M, K) float32 times the normalization and the N·L factor that ``form`` asks for."""
    if form.normalized:
        lobe = lobe * specular_normalization(shininess)
    if form.cosine:
        lobe = lobe * np.maximum(cos_theta, np.float32(0))
    return lobe.astype(np.float32)


def inverse_power_factor(distance: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    """three.js's getDistanceAttenuation without the window: 1/(c_k·max(d^k, 0.01)) (``falloff = "inverse-power"``).

    Parameters
    ----------
    distance : (...,) float32
        Distance to the light (or to the viewer); 0 is allowed (the floor keeps f ≤ 100/c_k),
        ``inf`` gives 0 for k > 0 and 1/c0 for k = 0.
    coefficients : (..., 3) float32
        (c0, c1, c2) with exactly one non-zero term c_k (the loader refuses others): the decay k is its index.
    """
    d = np.asarray(distance, np.float32)
    c = np.asarray(coefficients, np.float32)
    # d^k for k = 0, 1, 2 as products (pow(d, 2.0) is d·d in every IEEE library, so is this).
    power = np.where(c[..., 2] > 0, d * d, np.where(c[..., 1] > 0, d, np.float32(1)))
    ck = c[..., 0] + c[..., 1] + c[..., 2]  # the one non-zero term
    with np.errstate(over="ignore"):
        return (np.float32(1) / (ck * np.maximum(power, INVERSE_POWER_FLOOR))).astype(np.float32)


def clamped_color(ambient: np.ndarray, diffuse: np.ndarray, specular: np.ndarray, cue: np.ndarray | None,
                  terms: ClampTerms) -> np.ndarray:
    """The colour a pipeline clamps to [0, 1] (``clamp_terms``): (..., 3) float32 layers to (..., 3) float32.

    ``sum``: clamp(((ambient + diffuse) + specular) + cue), the layers' own order of addition;
    ``separate-specular`` (GL_SEPARATE_SPECULAR_COLOR): clamp((ambient + diffuse) + cue) + clamp(specular);
    ``ambient-diffuse`` (Babylon.js): clamp((ambient + diffuse) + cue) + specular. ``cue`` (the depth
    cue's term) is None without one.
    """
    if terms is ClampTerms.SUM:
        total = ambient + diffuse + specular
        if cue is not None:
            total = total + cue
        return np.clip(total, 0, 1).astype(np.float32)
    primary = ambient + diffuse
    if cue is not None:
        primary = primary + cue
    secondary = np.clip(specular, 0, 1) if terms is ClampTerms.SEPARATE_SPECULAR else specular
    return (np.clip(primary, 0, 1) + secondary).astype(np.float32)


def bounded_exponent(shininess: np.ndarray, floor: float, cap: float) -> np.ndarray:
    """The highlight's exponent clamped to [floor, cap] (``exponent_floor``, ``exponent_cap``): (...,) float32.

    Babylon.js's pow(·, max(1, n)) is floor 1; OpenGL's GL_SHININESS range [0, 128] is cap 128; a cap
    of 0 is none (no pipeline has it; the GLSL uniform's zero default then leaves n alone).
    """
    n = np.maximum(np.asarray(shininess, np.float32), np.float32(floor))
    return (np.minimum(n, np.float32(cap)) if cap > 0 else n).astype(np.float32)


def linear_range_factor(distance: np.ndarray, light_range: np.ndarray) -> np.ndarray:
    """Babylon.js's point-light falloff max(0, 1 − d/range), 1 where range is 0 (none) (``falloff = "linear-range"``).

    (...,) float32 distances to the light and ranges, broadcast; returns (...,) float32 in [0, 1].
    """
    d = np.asarray(distance, np.float32)
    r = np.asarray(light_range, np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.maximum(np.float32(1) - d / np.where(r > 0, r, np.float32(1)), np.float32(0))
    return np.where(r > 0, f, np.float32(1)).astype(np.float32)


def range_window(distance: np.ndarray, light_range: np.ndarray) -> np.ndarray:
    """three.js's (and glTF KHR_lights_punctual's) cut-off: saturate(1 − (d/range)^4)^2, 1 where range is 0 (none).

    (...,) float32 distances to the light and ranges, broadcast; returns (...,) float32 in [0, 1].
    """
    d = np.asarray(distance, np.float32)
    r = np.asarray(light_range, np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = d / np.where(r > 0, r, np.float32(1))
        x2 = x * x
        w = np.clip(np.float32(1) - x2 * x2, 0, 1)
    return np.where(r > 0, w * w, np.float32(1)).astype(np.float32)


def light_falloff(distance: np.ndarray, coefficients: np.ndarray, min_distance: float,
                  inverse_power: bool = False) -> np.ndarray:
    """The distance falloff of the ``falloff`` convention: :func:`attenuation_factor` or :func:`inverse_power_factor`.

    ``min_distance`` is the polynomial's clamp; the inverse power has three.js's own floor instead.
    """
    if inverse_power:
        return inverse_power_factor(distance, coefficients)
    return attenuation_factor(distance, coefficients, min_distance)


def smoothstep_curve(edge0: float, edge1: float, x: np.ndarray) -> np.ndarray:
    """GLSL's smoothstep (a GLSL built-in, hence the name): t = clamp((x − e0)/(e1 − e0), 0, 1), t²·(3 − 2t).

    (...,) float32 to (...,) float32.
    """
    t = np.clip((np.asarray(x, np.float32) - np.float32(edge0)) / np.float32(edge1 - edge0), 0, 1)
    return (t * t * (np.float32(3) - np.float32(2) * t)).astype(np.float32)


def smoothstep_depth_cue_factor(distance: np.ndarray, near: float, far: float) -> np.ndarray:
    """three.js's Fog as a depth-cue weight: f = 1 − smoothstep(near, far, d) (``depth_cue_curve = "smoothstep"``)."""
    return (np.float32(1) - smoothstep_curve(near, far, distance)).astype(np.float32)


def view_depth(points: np.ndarray, eye: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """−z_view = (P − eye)·forward: (M, 3) float64 points to (M,) float32 depths (``view-depth``).

    Summed x, y, z left to right in float64, as :func:`viewer_distance`.
    """
    p = np.asarray(points, np.float64)
    e = np.asarray(eye, np.float64)
    f = np.asarray(forward, np.float64)
    return ((p[:, 0] - e[0]) * f[0] + (p[:, 1] - e[1]) * f[1] + (p[:, 2] - e[2]) * f[2]).astype(np.float32)
