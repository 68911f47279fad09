"""Property-based tests of the one illumination equation (shading/illumination.py).

For random unit vectors, coefficients and intensities (hypothesis), every term is finite,
non-negative, bounded by its coefficient times the light intensity, the diffuse term equals
kd·I·cos θ, and the specular term vanishes wherever N·L ≤ 0. Edge values (N·L = 0 exactly,
n = 0, R = V, distance 0) are drawn on purpose.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from shadecheck.shading.illumination import (
    ambient_term,
    apply_depth_cue,
    attenuation_factor,
    depth_cue_factor,
    Reflectance,
    direct_terms,
    n_dot_l,
)

pytestmark = pytest.mark.slow  # hypothesis sweeps: hundreds of examples per property

F32 = np.float32


def f32(x: float) -> float:
    """The float32 value nearest x (hypothesis wants float32-exact bounds)."""
    return float(np.float32(x))

EPS = float(np.finfo(np.float32).eps)
TINY = float(np.finfo(np.float32).smallest_subnormal)  # rounding of subnormal products is absolute

coefficient = st.floats(0.0, 100.0, width=32)
intensity = st.one_of(st.floats(0.0, f32(1e30), width=32), st.sampled_from([0.0, 1.0, f32(1e-30)]))
exponent = st.one_of(st.sampled_from([0.0, f32(1e-6), 1.0, 1e4, 1e7]), st.floats(0.0, f32(1e7), width=32))
component = st.floats(-1.0, 1.0, width=32)


def unit_vectors(count: int):
    """``count`` random unit float32 vectors (rejecting near-zero raw vectors)."""
    return (arrays(np.float32, (count, 3), elements=component)
            .filter(lambda v: (np.linalg.norm(v, axis=1) > 0.1).all())
            .map(lambda v: (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)))


@st.composite
def shading_batches(draw):
    m = draw(st.integers(1, 6))
    k = draw(st.integers(1, 4))
    normal = draw(unit_vectors(m))[:, None, :]
    view = draw(unit_vectors(m))[:, None, :]
    to_light = draw(unit_vectors(m * k)).reshape(m, k, 3)
    # Push some lights exactly onto the horizon and some onto the mirror direction.
    mode = draw(st.sampled_from(["random", "horizon", "mirror"]))
    if mode == "horizon":
        tangent = np.cross(normal, to_light)
        tangent = np.cross(tangent, normal)
        ok = np.linalg.norm(tangent, axis=-1) > 1e-3
        to_light = np.where(ok[..., None], tangent / np.maximum(np.linalg.norm(tangent, axis=-1,
                                                                             keepdims=True), 1e-30), to_light)
    elif mode == "mirror":
        cos = np.sum(normal * view, axis=-1, keepdims=True)
        mirrored = 2 * cos * normal - view  # L such that R = V
        to_light = np.broadcast_to(mirrored, to_light.shape)
    incident = draw(arrays(np.float32, (m, k, 3), elements=intensity))
    kd = draw(arrays(np.float32, (m, 1, 3), elements=coefficient))
    ks = draw(arrays(np.float32, (m, 1, 3), elements=coefficient))
    n = draw(arrays(np.float32, (m, 1), elements=exponent))
    return (normal.astype(F32), view.astype(F32), np.ascontiguousarray(to_light, F32), incident, kd, ks, n)


@settings(max_examples=300, deadline=None)
@given(shading_batches())
def test_every_term_is_finite_nonnegative_and_bounded(batch):
    normal, view, to_light, incident, kd, ks, n = batch
    diffuse, specular = direct_terms(normal, view, to_light, incident, Reflectance(kd, ks, n))
    assert diffuse.dtype == np.float32 and specular.dtype == np.float32
    assert diffuse.shape == specular.shape == incident.shape
    for term in (diffuse, specular):
        assert np.isfinite(term).all() and (term >= 0).all()
    # Bounded by the coefficient times the intensity: cos θ ≤ 1 up to the float32 rounding of
    # the unit vectors themselves (a few ulps each), the lobe ≤ 1 exactly (R·V is clipped).
    assert (diffuse <= (kd * incident).astype(np.float64) * (1 + 8 * EPS)).all()
    assert (specular <= (incident * ks)).all()


@settings(max_examples=300, deadline=None)
@given(shading_batches())
def test_diffuse_is_kd_I_cos_theta_and_specular_needs_a_lit_side(batch):
    normal, view, to_light, incident, kd, ks, n = batch
    diffuse, specular = direct_terms(normal, view, to_light, incident, Reflectance(kd, ks, n))
    cos = np.sum(normal.astype(np.float64) * to_light, axis=-1)
    expected = kd.astype(np.float64) * incident * np.maximum(cos, 0)[..., None]
    # float32 N·L is off by a few ulps of 1 (absolute), the products by a few ulps (relative).
    allowed = 4 * EPS * expected + 4 * EPS * (kd.astype(np.float64) * incident) + 2 * TINY
    assert (np.abs(diffuse - expected) <= allowed).all()
    dark = n_dot_l(normal, to_light) <= 0
    assert (specular[dark] == 0).all() and (diffuse[dark] == 0).all()


@settings(max_examples=200, deadline=None)
@given(shading_batches())
def test_specular_at_the_mirror_direction_is_ks_I_and_zero_exponent_is_ks_I(batch):
    normal, view, to_light, incident, kd, ks, n = batch
    lit = (n_dot_l(normal, to_light) > 0)[..., None]
    # n = 0: (R·V)^0 = 1 wherever N·L > 0, whatever R·V (even R·V < 0, clipped to 0, 0^0 = 1).
    _, flat = direct_terms(normal, view, to_light, incident, Reflectance(kd, ks, np.zeros_like(n)))
    np.testing.assert_array_equal(flat, np.where(lit, incident * ks, 0))
    # R = V exactly (computed in float64 and rounded): the lobe is 1 up to rounding of R·V.
    cos_v = np.sum(normal.astype(np.float64) * view, axis=-1, keepdims=True)
    mirror = (2 * cos_v * normal - view).astype(F32)
    ok = (np.sum(normal * mirror, axis=-1) > 0.1)[..., None]  # well above the horizon
    small_n = np.minimum(n, 100.0).astype(F32)
    _, peak = direct_terms(normal, view, np.broadcast_to(mirror, to_light.shape).copy(), incident, Reflectance(kd, ks, small_n))
    full = (incident * ks).astype(np.float64)
    assert (np.abs(peak - full)[np.broadcast_to(ok, full.shape)] <= (full * 1e-3)[np.broadcast_to(ok, full.shape)]).all()


@settings(max_examples=200, deadline=None)
@given(arrays(np.float32, 3, elements=st.floats(0, f32(1e6), width=32)),
       arrays(np.float32, (5, 3), elements=coefficient))
def test_ambient_is_Ia_ka(ambient, ka):
    term = ambient_term(ambient, ka)
    assert term.dtype == np.float32 and np.isfinite(term).all() and (term >= 0).all()
    np.testing.assert_array_equal(term, ambient * ka)


distance = st.one_of(st.floats(0.0, f32(1e15), width=32), st.sampled_from([0.0, f32(1e-9), f32(1e-6), np.inf]))
attenuation = st.tuples(st.floats(0, 10, width=32), st.floats(0, 10, width=32),
                        st.floats(0, 10, width=32)).filter(lambda c: max(c) > 0)


@settings(max_examples=300, deadline=None)
@given(arrays(np.float32, 8, elements=distance), attenuation, st.sampled_from([1e-9, 1e-6, 2.8e-6, 1e-3]))
@example(np.array([0, 1e-9, 1e-6, 1, 10, 1e6, 1e15, np.inf], np.float32), (0.0, 0.0, 1.0), 1e-6)
def test_attenuation_is_finite_positive_clamped_and_non_increasing(d, coeffs, d_min):
    c = np.array(coeffs, np.float32)
    finite_d = np.isfinite(d)
    if c[1] > 0 or c[2] > 0:
        d = np.where(finite_d, d, np.float32(1e15))  # inf distance only for c = (c0, 0, 0), as directional lights
    f = attenuation_factor(d, c, d_min)
    assert f.dtype == np.float32 and np.isfinite(f).all() and (f >= 0).all()
    # Never more than at the clamp distance: the documented cap for a light on a surface.
    cap = 1.0 / (c[0] + c[1] * np.float64(np.float32(d_min)) + c[2] * np.float64(np.float32(d_min)) ** 2)
    assert (f <= cap * (1 + 4 * EPS)).all()
    order = np.argsort(d, kind="stable")
    assert (np.diff(f[order].astype(np.float64)) <= 4 * EPS * f[order][1:]).all()
    # Below the clamp every distance gives the same value.
    below = d <= np.float32(d_min)
    if below.sum() > 1:
        assert np.unique(f[below]).size == 1


@settings(max_examples=300, deadline=None)
@given(shading_batches(), st.booleans())
def test_the_blinn_lobe_is_finite_and_within_zero_and_ks_I(batch, mixed):
    normal, view, to_light, incident, kd, ks, n = batch
    blinn = (np.arange(len(n)) % 2 == 0)[:, None] if mixed else True
    diffuse, specular = direct_terms(normal, view, to_light, incident, Reflectance(kd, ks, n), blinn=blinn)
    phong_diffuse, phong_specular = direct_terms(normal, view, to_light, incident, Reflectance(kd, ks, n))
    assert np.isfinite(specular).all() and (specular >= 0).all()
    assert (specular <= incident * ks).all()
    np.testing.assert_array_equal(diffuse, phong_diffuse)  # the model changes the highlight only
    dark = n_dot_l(normal, to_light) <= 0
    assert (specular[dark] == 0).all()
    if mixed:  # the Phong points are exactly what the Phong model gives
        np.testing.assert_array_equal(specular[1::2], phong_specular[1::2])
    # n = 0: ks·I wherever N·L > 0, as for Phong.
    _, flat = direct_terms(normal, view, to_light, incident, Reflectance(kd, ks, np.zeros_like(n)), blinn=True)
    np.testing.assert_array_equal(flat, np.where((~dark)[..., None], incident * ks, 0))


@settings(max_examples=200, deadline=None)
@given(shading_batches())
def test_the_blinn_lobe_peaks_where_h_is_the_normal(batch):
    normal, view, to_light, incident, kd, ks, n = batch
    # L = 2(N·V)N − V (the mirror of V) makes L + V parallel to N: N·H = 1 up to rounding.
    cos_v = np.sum(normal.astype(np.float64) * view, axis=-1, keepdims=True)
    mirror = (2 * cos_v * normal - view).astype(F32)
    ok = ((np.sum(normal * mirror, axis=-1) > 0.1) & (cos_v[..., 0] > 0.1))[..., None]
    _, peak = direct_terms(normal, view, np.broadcast_to(mirror, to_light.shape).copy(), incident, Reflectance(kd, ks, np.minimum(n, 100.0).astype(F32)), blinn=True)
    full = (incident * ks).astype(np.float64)
    where = np.broadcast_to(ok, full.shape)
    assert (np.abs(peak - full)[where] <= (full * 1e-3)[where]).all()


@settings(max_examples=300, deadline=None)
@given(arrays(np.float32, 6, elements=st.floats(0, f32(1e6), width=32)),
       st.sampled_from(["linear", "exponential", "exponential2"]),
       st.floats(0, 100, width=32), st.floats(f32(1e-3), 100, width=32), st.floats(0, 10, width=32),
       arrays(np.float32, (6, 3), elements=st.floats(0, f32(1e6), width=32)),
       arrays(np.float32, 3, elements=st.floats(0, 10, width=32)))
def test_depth_cue_is_a_convex_blend(d, mode, near, span, density, terms, colour):
    f = depth_cue_factor(d, mode, near, near + span, density)
    assert f.dtype == np.float32 and np.isfinite(f).all() and ((0 <= f) & (f <= 1)).all()
    order = np.argsort(d, kind="stable")
    assert (np.diff(f[order]) <= 0).all()  # farther is never less fogged
    a, dif, s, cue = apply_depth_cue(terms / 3, terms / 3, terms / 3, f, colour)
    shaded = (terms / 3).astype(np.float64) * 3
    blend = a.astype(np.float64) + dif + s + cue
    lo, hi = np.minimum(shaded, colour), np.maximum(shaded, colour)
    slack = 8 * EPS * np.maximum(np.abs(shaded), colour) + 2 * TINY
    assert ((blend >= lo - slack) & (blend <= hi + slack)).all()
    assert (cue >= 0).all() and (cue <= colour * (1 + EPS)).all()
