"""The conformance table: each GLSL function that mirrors a numpy one, its numpy twin, hard inputs
and the ulp bound it must keep (``tests/unit/test_glsl_conformance.py`` runs it; ``python -m
tests.glsl_conformance`` prints the measured ulp per function).

A row of :data:`MIRRORS` is ``Mirror(glsl name, numpy callable, input rows, ulp bound, why, …)``:
the numpy callable takes one row's arguments in GLSL parameter order and returns the GLSL
function's results in its order (return value, then out/inout parameters). Adding a mirrored
function is one more ``Mirror(...)`` line.

Ulp bounds follow the GLSL 4.50 precision rules (§4.7.1): + − × correctly rounded but free to
fuse into fma, x/y within 2.5 ulp, sqrt and length inherited from inversesqrt (2 ulp), exp/exp2
within 3 + 2|x| ulp, pow inherited from exp2(y·log2 x) with log2's absolute error 2^−21 near 1 —
so pow is nowhere near correctly rounded, while numpy's float32 ops are, and NumPy's pow is
libm's. A result that cancels (a dot product of unit vectors near 0) is judged in ulps of the
terms' size (``scale``), not of the tiny result, as dEQP judges dot().
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Callable
from unittest import mock

import numpy as np

from shadecheck.raster import software
from shadecheck.scenes.model import AreaLight, DirectionalLight, PointLight
from shadecheck.shading import illumination as il
from shadecheck.shading import lights, sampling
from shadecheck.shading.shade import Shader
from tests.glsl_harness import ulp_distance

F32 = np.float32
INF = float("inf")
TINY = float(np.finfo(np.float32).tiny)
MIN_D = 1e-6  # u_min_distance of a scene of extent 1


@dataclass(frozen=True)
class Mirror:
    """One GLSL function, its numpy twin and how close they must be.

    Attributes
    ----------
    glsl : str, the GLSL function name in phong_lighting.glsl
    numpy : callable(*row) -> tuple of results, in the GLSL function's result order
    rows : list of tuples, the in/inout arguments of each case, in GLSL order
    ulp : float, or callable(row) -> float: the bound (0 = bit-exact)
    why : str, where the bound comes from
    scale : callable(row) -> float or tuple (one per result), optional: results are judged in ulps of
        max(|result|, scale), the size of the terms a cancelling sum was made of
    uniforms : dict, the ``u_*`` uniforms the function reads
    """

    glsl: str
    numpy: Callable
    rows: list
    ulp: float | Callable
    why: str
    scale: Callable | None = None
    uniforms: dict = field(default_factory=dict)


def v3(*x):
    return np.array(x, np.float32)


def unit(*x):
    v = np.array(x, np.float64)
    return (v / np.linalg.norm(v)).astype(np.float32)


# ---- hard inputs shared by the rows ---------------------------------------------------------
POLES = [v3(0, 0, 1), v3(0, 0, -1), v3(0, 1, 0), v3(-1, 0, 0)]
GENERIC = [unit(0.3, 0.5, 0.8), unit(-0.2, 0.9, 0.1), unit(1e-7, 1.0, -1e-7), unit(0.6, 0.0, 0.8)]
UNITS = POLES + GENERIC
N0 = v3(0, 0, 1)
GRAZING = [unit(1, 0, 0), unit(1, 0, 1e-7), unit(1, 0, -1e-7), unit(1, 1, 1e-6)]  # N·L = 0, ±tiny for N0
# (N, V, L): poles, L = V = N, L = −V, N·L ≤ 0, grazing, the mirror direction
GEOMETRY = ([(N0, N0, N0), (N0, v3(0, 0, -1), N0), (N0, unit(0.6, 0, 0.8), unit(-0.6, 0, 0.8)),
             (N0, unit(0.3, 0.4, 0.5), -unit(0.3, 0.4, 0.5)), (N0, N0, v3(0, 0, -1))]
            + [(N0, N0, g) for g in GRAZING] + [(N0, unit(-1, 0, 1e-7), g) for g in GRAZING]
            + [(n, v, l) for n in GENERIC for v in UNITS[::3] for l in GENERIC])
EXPONENTS = [0.0, 1.0, 32.0, 1e7]
DISTANCES = [0.0, TINY, 1e-9, MIN_D, 0.5, 1.0, 3.0, 1e19, 1e20, 1e30, 3e38, INF]
COEFFICIENTS = [v3(1, 0, 0), v3(0, 0, 1), v3(0, 0, 1e-40), v3(0, 1e-40, 0), v3(1e-40, 0, 0), v3(0, 0, 0),
                v3(1, 0.5, 0.25), v3(0, 1, 0), v3(1e-30, 0, 1e-30), v3(0.5, 3e38, 3e38)]
SEEDS = [0, 1, 7, 0xFFFFFFFF]
UINTS = [0, 1, 2, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFE, 0xFFFFFFFF, 0xDEADBEEF]


# ---- numpy twins in GLSL's argument order ---------------------------------------------------
def np_attenuation(d, c, min_d):
    return (il.attenuation_factor(np.array([d], F32), np.asarray(c, F32)[None], min_d)[0],)


def np_viewer_distance(p, e):
    return (il.viewer_distance(np.asarray(p, F32).astype(np.float64)[None], np.asarray(e, F32).astype(np.float64))[0],)


def np_direct_terms(n, v, l, incident, kd, ks, shininess, specular, blinn, form=None):
    c = lambda x: np.asarray(x, F32)[None, None]
    diffuse, spec = il.direct_terms(c(n), c(v), c(l), c(incident), il.Reflectance(c(kd), c(ks), np.array([[shininess]], F32)),
                                    specular=specular, blinn=np.array([[blinn]]), form=form)
    return diffuse[0, 0], (np.zeros(3, F32) if spec is None else spec[0, 0])


CLAMP_TERMS = {0: il.ClampTerms.SUM, 1: il.ClampTerms.SEPARATE_SPECULAR, 2: il.ClampTerms.AMBIENT_DIFFUSE}


def np_direct_terms_ungated(*row):
    """specular_gate = "none" (Babylon.js): the highlight wherever its lobe is positive, N·L or not."""
    return np_direct_terms(*row, form=il.HighlightForm(gated=False))


def np_depth_cue(d, mode, near, far, density):
    name = {1: "linear", 2: "exponential", 3: "exponential2"}[mode]
    return (il.depth_cue_factor(np.array([d], F32), name, near, far, density)[0],)


def np_apply_depth_cue(a, d, s, f, color):
    row = lambda x: np.asarray(x, F32)[None]
    return tuple(t[0] for t in il.apply_depth_cue(row(a), row(d), row(s), np.array([f], F32), color))


def np_unit_vector(v):
    u, d = lights._unit(np.asarray(v, F32).astype(np.float64))
    return u.astype(F32), F32(d)


def np_point_light(light, point, eye_distance):
    (position, intensity, attenuation) = light
    sampler = lights.PointLights([(0, PointLight(tuple(position[:3]), tuple(intensity[:3]), tuple(attenuation[:3]),
                                                attenuation_distance="viewer" if attenuation[3] else "light"))],
                                 MIN_D)
    s = sampler.sample(np.asarray(point, F32)[None], np.zeros(1, int), np.array([eye_distance], F32))
    return s.to_light[0, 0], s.intensity[0, 0]


def np_directional(light, eye_distance):
    (to_light, intensity, attenuation) = light
    sampler = lights.DirectionalLights([(0, DirectionalLight(tuple(-np.asarray(to_light[:3], F32)), tuple(intensity[:3]),
                                                             attenuation=tuple(attenuation[:3]),
                                                             attenuation_distance="viewer" if attenuation[3] else "light"))],
                                       MIN_D)
    s = sampler.sample(np.zeros((1, 3), F32), np.zeros(1, int), np.array([eye_distance], F32))
    return s.to_light[0, 0], s.intensity[0, 0]


def area_light(corner, e1, e2, radiance, samples, attenuation=(0, 0, 1), viewer=False, index=0):
    """An AreaLight struct's fields, packed as raster/gl.py pack_lights packs the light."""
    model = AreaLight(corner, e1, e2, radiance, samples, attenuation,
                      attenuation_distance="viewer" if viewer else "light")
    sampler = lights.AreaLightSampler(index, model, seed=0, min_distance=MIN_D)
    pad = lambda x, w=0.0: (*np.asarray(x, F32), w)
    return (pad(sampler.corner), pad(sampler.edge1), pad(sampler.edge2),
            pad(sampler.normal, sampler.area / samples), pad(sampler.radiance), pad(sampler.coefficients, viewer),
            (samples, sampling.STREAM_AREA_LIGHT + 2 * index, 0, 0))


AREA_LIGHTS = [area_light((-0.5, 3.0, -0.5), (1, 0, 0), (0, 0, 1), (4, 4, 4), 16),
               area_light((-0.5, 3.0, -0.5), (1, 0, 0), (0, 0, 1), (4, 4, 4), 16, index=3),
               area_light((2.0, 0.0, -1.0), (0, 2, 0), (0, 0, 2), (1, 2, 3), 5, (1, 0, 0), viewer=True),
               area_light((-1e3, 10, -1e3), (2e3, 0, 0), (0, 0, 2e3), (1, 1, 1), 1, (0, 0, 1e-40))]


def np_area_light(seed, fixed):
    def twin(light, k, point, ids, eye_distance):
        corner, e1, e2, _, radiance, att, (samples, stream, _, _) = light
        model = AreaLight(tuple(map(float, corner[:3])), tuple(map(float, e1[:3])), tuple(map(float, e2[:3])),
                          tuple(map(float, radiance[:3])), samples, tuple(map(float, att[:3])),
                          attenuation_distance="viewer" if att[3] else "light")
        sampler = lights.AreaLightSampler((stream - sampling.STREAM_AREA_LIGHT) // 2, model, seed, MIN_D, fixed=fixed)
        s = sampler.sample(np.asarray(point, F32)[None], np.array([ids]), np.array([eye_distance], F32))
        return s.to_light[0, k], s.intensity[0, k]
    return twin


def area_rows():
    points = [v3(0, 0, 0), v3(0.25, 2.5, 0.25), v3(0.0, 3.0 - 1e-4, 0.0), v3(5, 1, 5), v3(-3, 0.5, 2)]
    return [(packed, k, p, i, F32(2.5)) for packed in AREA_LIGHTS for k in (0, 3, packed[6][0] - 1)
            if k < packed[6][0] for p in points for i in (0, 1, 0xFFFFFFFF)]


# ---- the conventions of real pipelines (HighlightForm, falloff, range, fog curve, view depth) ----
def np_fresnel(ks, v, form):
    return (il.fresnel_reflectance(np.asarray(ks, F32), np.array([v], F32), {1: il.Fresnel.SCHLICK, 2: il.Fresnel.SCHLICK_SG}[form])[0],)


def fresnel_ulp(row):
    """schlick: the same correctly rounded products, and ks·(1 − s) + s may fuse (1 ulp); schlick-sg:
    exp2 within 3 + 2|x| ulp, the argument's roundings (an fma) shift x by 2 ulp of x, ≈ 1.4|x| ulp of s,
    and the result ks + s·(1 − ks) ≥ s carries s's relative error."""
    _, v, form = row
    x = abs((-5.55473 * v - 6.98316) * v)
    return 1.0 if form == 1 else 4.0 + 4.0 * x


def np_highlight_weight(lobe, n, cos_theta, cosine, normalized):
    form = il.HighlightForm(cosine=bool(cosine), normalized=bool(normalized))
    a = lambda x: np.array([x], F32)
    return (il.highlight_weight(a(lobe), a(n), a(cos_theta), form)[0],)


def np_range_window(d, r):
    return (il.range_window(np.array([d], F32), np.array([r], F32))[0],)


def np_light_falloff(d, c, min_d, inverse_power):
    return (il.light_falloff(np.array([d], F32), np.asarray(c, F32)[None], min_d, bool(inverse_power))[0],)


def np_view_depth(p, e, f):
    as64 = lambda x: np.asarray(x, F32).astype(np.float64)
    return (il.view_depth(as64(p)[None], as64(e), as64(f))[0],)


def view_depth_scale(row):
    """The sum's terms' size: float64 products that fuse (fma) round differently by 2^−53 of them."""
    p, e, f = (np.asarray(x, np.float64) for x in row)
    return float(F32(np.max(np.abs((p - e) * f)) * 2.0 ** -29))


CUE_MODES = {1: "linear", 2: "exponential", 3: "exponential2"}


def cue_shader(u):
    """A Shader with only what Shader.depth_cue_weight reads, from the uniforms the GLSL reads."""
    cue = SimpleNamespace(mode=CUE_MODES[u["u_depth_cue_mode"]], near=float(u["u_depth_cue_near"]),
                          far=float(u["u_depth_cue_far"]), density=float(F32(u["u_depth_cue_density"])))
    return SimpleNamespace(depth_cue=cue, cue_smoothstep=u["u_depth_cue_smoothstep"],
                           cue_view_depth=u["u_depth_cue_view_depth"], eye=np.asarray(u["u_camera"], F32).astype(np.float64),
                           forward=np.asarray(u["u_forward"], F32).astype(np.float64))


def np_depth_cue_weight(u):
    def twin(position, eye_distance):
        shader = cue_shader(u)
        p = np.asarray(position, F32).astype(np.float64)[None]
        return (Shader.depth_cue_weight(shader, p, np.array([eye_distance], F32))[0],)
    return twin


def np_fragment_depth_cue(u):
    """raster/software.py fragment_depth_cue itself, at a pixel whose point is ``position``."""
    def twin(position, ambient, diffuse, specular, beauty):
        frame = SimpleNamespace(shader=cue_shader(u))
        frame.shader.depth_cue.color = np.asarray(u["u_depth_cue_color"], F32)
        frame.shader.depth_cue_weight = lambda p: Shader.depth_cue_weight(frame.shader, p)
        terms = tuple(np.asarray(t, F32)[None] for t in (ambient, diffuse, specular, np.zeros(3), beauty))
        p = np.asarray(position, F32).astype(np.float64)[None]
        with mock.patch.object(software, "pixel_positions", lambda *a: p):
            a, d, s, cue, b = software.fragment_depth_cue(frame, None, None, None, terms)
        return a[0], d[0], s[0], b[0], cue[0]
    return twin


def cue_uniforms(mode=1, smoothstep=False, view_depth=False, near=4.0, far=24.0, density=0.05,
                 camera=(0.0, 1.5, 6.0), forward=tuple(map(float, unit(0.0, -0.25, -1.0)))):
    return {"u_depth_cue_mode": mode, "u_depth_cue_smoothstep": smoothstep, "u_depth_cue_view_depth": view_depth,
            "u_depth_cue_near": near, "u_depth_cue_far": far, "u_depth_cue_density": density,
            "u_camera": camera, "u_forward": forward, "u_depth_cue_color": (0.6, 0.65, 0.7)}


# near and far as the loader gives them (float64, far > near) but a float32 apart or closer: numpy rounds
# far − near once, so the span stays non-zero (and 4/3 of an ulp stays 4/3, not 2 ulps); d at and next to them.
CLOSE_EDGES = [(1.0, 1.0 + 1.5 * 2.0 ** -23), (3.0, 3.0000000001), (0.1, 0.3)]
CLOSE_DISTANCES = [F32(x) for x in (0.0, 0.1, 0.2, 0.3, 1.0, 1.0 + 2.0 ** -23, 1.0 + 2.0 ** -22, 3.0, 3.0000002, 5.0)]


# The cue's settings: linear (exact edges), smoothstep on linear, exponential2, each by eye distance
# and by view depth; then the edges a float32 apart and a near far beyond the points.
CUE_SETTINGS = [cue_uniforms(1), cue_uniforms(1, smoothstep=True), cue_uniforms(3, density=0.07),
                cue_uniforms(1, view_depth=True), cue_uniforms(1, smoothstep=True, view_depth=True),
                cue_uniforms(2, view_depth=True, density=0.3),
                cue_uniforms(1, smoothstep=True, near=1.0, far=float(np.nextafter(F32(1), F32(2)))),
                cue_uniforms(1, smoothstep=True, near=0.1, far=1e30),
                # a plane facing the camera 3 away: view depth exactly 3 = near, far 1e-10 beyond it
                cue_uniforms(1, view_depth=True, near=3.0, far=3.0000000001, camera=(0.0, 0.0, 3.0), forward=(0.0, 0.0, -1.0)),
                cue_uniforms(1, smoothstep=True, view_depth=True, near=3.0, far=3.0000000001, camera=(0.0, 0.0, 3.0),
                             forward=(0.0, 0.0, -1.0))]
CUE_POINTS = [v3(0, 1.5, 6), v3(0, 0, 0), v3(0, 1.5, 7), v3(3, -2, -20), v3(1e-30, 1.5, 2), v3(0, 1.5, -1e30),
              v3(0, 1.5, 2), v3(0, 1.5, 5), v3(0.5, -1, 0), v3(0, 0, 2.9999998)]


def cue_ulp(u, extra=0.0):
    """The weight's bound under the settings ``u``: smoothstep's (in ulps of 1, where 1 − s cancels),
    or depth_cue_factor's at the row's distance; ``extra`` for what the caller adds (an fma)."""
    def bound(row):
        if u["u_depth_cue_smoothstep"]:
            return SMOOTHSTEP_ULP + extra
        d = np_view_depth(row[0], u["u_camera"], u["u_forward"])[0] if u["u_depth_cue_view_depth"] else row[-1]
        if not u["u_depth_cue_view_depth"] and len(row) > 2:  # fragment_depth_cue: its own eye distance
            d = np_viewer_distance(row[0], u["u_camera"])[0]
        return depth_cue_ulp((float(d), u["u_depth_cue_mode"], 0, 0, u["u_depth_cue_density"])) + extra
    return bound


# smoothstep: t within 2.5 ulp (the division), t²(3 − 2t) at most doubles t's relative error, 3
# more roundings; judged in ulps of 1 (1 − s cancels where s → 1, and t → 0 is an absolute error).
SMOOTHSTEP_ULP = 8.0


def cue_rows(u):
    return [(p, np_viewer_distance(p, u["u_camera"])[0]) for p in CUE_POINTS]


def fragment_rows(u):
    terms = [(v3(0.1, 0, 3e38), v3(1, 2, 3), v3(0, 1e-40, 1), v3(1.2, 2, 3e38)),
             (v3(0.02, 0.02, 0.02), v3(0.5, 0.25, 0.125), v3(0.9, 0.9, 0.9), v3(1, 1, 1))]
    return [(p, *t) for p in CUE_POINTS for t in terms]


def fragment_scale(u):
    """The fog term (1 − f)·colour in ulps of the colour (1 − f cancels where f → 1); under smoothstep,
    whose weight is judged in ulps of 1, each cued term in ulps of the un-cued one as well."""
    def scale(row):
        color = np.asarray(u["u_depth_cue_color"], F32)
        if not u["u_depth_cue_smoothstep"]:
            return (0.0, 0.0, 0.0, 0.0, color)
        _, a, d, s, b = row
        return (np.abs(a), np.abs(d), np.abs(s), np.maximum(np.abs(b), color), color)
    return scale


def dot_scale(row):
    return 1.0  # unit-vector dot products: judged in ulps of 1, the size of their terms


def pow_ulp(base_ulp):
    """direct_terms' bound: ``base_ulp`` plus the GLSL allowance of pow(R·V, n) and of the cosine's
    own rounding amplified n times: pow ≈ exp2(n·log2 x) with log2's absolute error 2^−21
    (≈ 2.77·n ulp of the result), and an ulp of R·V (2^−24 relative) becomes n ulps of x^n."""
    def bound(row):
        n = float(row[6]) if row[7] else 0.0
        return base_ulp + (6.0 * n if n > 0 else 0.0)
    return bound


def depth_cue_ulp(row):
    d, mode, _, _, density = row
    x = density * d if mode == 2 else (density * d) ** 2
    return 3.0 if mode == 1 else 3.0 + 2.0 * min(abs(x), 1e9)


MIRRORS = [
    Mirror("hash_u32", lambda x: (sampling.hash_u32(np.uint32(x)),), [(x,) for x in UINTS], 0,
           "uint32 arithmetic wraps the same everywhere: bit-exact"),
    Mirror("uniform01", lambda s, st, i: (sampling.uniform(s, st, np.array([i]))[0],),
           [(s, st, i) for s in SEEDS for st in (0, 16, 17, 0xFFFFFFFF) for i in UINTS], 0,
           "24 hash bits times 2^-24 in float64: exact"),
    Mirror("lattice_2d", lambda k, n: (sampling.lattice_2d(n)[k],),
           [(k, n) for n in (1, 2, 16, 1000, 4096) for k in sorted({0, 1 % n, n // 2, n - 1})], 0,
           "float64 like numpy (the wrap of the shifted lattice must decide alike): one correctly rounded op each"),
    Mirror("stratified_2d", lambda k, n, s, st, i: (sampling.stratified_2d(n, s, st, np.array([i]))[0, k].astype(F32),),
           [(k, n, s, 16, i) for n in (1, 16, 1000) for k in (0, n - 1) for s in SEEDS for i in (0, 5, 0xFFFFFFFF)], 0,
           "float64 sum and wrap, then one rounding to float32: exact"),
    Mirror("attenuation_factor", np_attenuation,
           [(d, c, m) for d in DISTANCES for c in COEFFICIENTS for m in (0.0, MIN_D)], 3,
           "c0 + c1·d + c2·d² may fuse into fma (≤ 1 ulp each); 1/x within 2.5 ulp in GLSL"),
    Mirror("viewer_distance", np_viewer_distance,
           [(p, e) for p in (v3(0, 0, 0), v3(1, 2, 3), v3(1e-30, 0, 0), v3(3e38, 3e38, 0), v3(-1e19, 1e19, 1e19))
            for e in (v3(0, 0, 0), v3(0, 1.5, 6), v3(1, 2, 3))], 1,
           "float64 as numpy, the only rounding the final float(); double sqrt may be 1 ulp off in float64"),
    Mirror("ambient_term", lambda a, ka: (il.ambient_term(np.asarray(a, F32), np.asarray(ka, F32)),),
           [(a, ka) for a in (v3(0, 0, 0), v3(0.05, 1, 3e38), v3(1e-40, 1, 1)) for ka in (v3(0.2, 0.8, 1e-30), v3(1, 0, 2))],
           0, "one correctly rounded product"),
    Mirror("n_dot_l", lambda n, l: (il.n_dot_l(np.asarray(n, F32), np.asarray(l, F32)),),
           [(n, l) for n in UNITS for l in UNITS + GRAZING], 2,
           "a 3-term sum that may fuse (fma) and cancel: 2 ulp of the terms' size", scale=dot_scale),
    Mirror("reflection_cosine",
           lambda n, v, l, c: (il.reflection_cosine(np.asarray(n, F32)[None], np.asarray(v, F32)[None],
                                                    np.asarray(l, F32)[None], np.array([c], F32))[0],),
           [(n, v, l, F32(np.dot(n, l))) for n, v, l in GEOMETRY], 4,
           "R = 2(N·L)N − L then R·V, each may fuse: 4 ulp of 1", scale=dot_scale),
    Mirror("half_vector_cosine",
           lambda n, v, l: (il.half_vector_cosine(np.asarray(n, F32), np.asarray(v, F32), np.asarray(l, F32)),),
           [(n, v, l) for n, v, l in GEOMETRY], 8,
           "length (inversesqrt, 2 ulp), a fused dot and a 2.5-ulp division: 8 ulp of 1", scale=dot_scale),
    Mirror("direct_terms", np_direct_terms,
           [(n, v, l, v3(1, 0.5, 3e38), v3(0.8, 0.1, 1e-30), v3(0.5, 1, 0), F32(e), spec, blinn)
            for n, v, l in GEOMETRY[:14] for e in EXPONENTS for spec in (True, False) for blinn in (False, True)],
           pow_ulp(16), "N·L and the highlight cosine as above, in ulps of I·kd and I·ks; the lobe is GLSL pow "
           "(see pow_ulp)", scale=lambda row: (np.abs(np.float64(1) * row[3] * row[4]), np.abs(np.float64(1) * row[3] * row[5]))),
    Mirror("direct_terms", np_direct_terms_ungated,
           [(n, v, l, v3(1, 0.5, 3e38), v3(0.8, 0.1, 1e-30), v3(0.5, 1, 0), F32(e), True, blinn)
            for n, v, l in GEOMETRY[:14] for e in EXPONENTS for blinn in (False, True)],
           pow_ulp(16), "as above, ungated (specular_gate = \"none\"): lights behind N keep their highlight",
           scale=lambda row: (np.abs(np.float64(1) * row[3] * row[4]), np.abs(np.float64(1) * row[3] * row[5])),
           uniforms={"u_specular_ungated": True}),
    Mirror("depth_cue_factor", np_depth_cue,
           [(d, 1, 4.0, 24.0, 1.0) for d in (0.0, 4.0, 10.0, 24.0, 1e30, INF)]
           + [(d, 1, near, far, 1.0) for near, far in CLOSE_EDGES for d in CLOSE_DISTANCES]
           + [(d, m, 0.0, 1.0, rho) for m in (2, 3) for d in (0.0, 0.5, 10.0, 1e30, INF) for rho in (0.0, 0.05, 1.0)
              if not (rho == 0.0 and d == INF)], depth_cue_ulp,
           "linear: a 2.5-ulp division of a difference, 3 ulp; exponential: exp(x) within 3 + 2|x| ulp"),
    Mirror("apply_depth_cue", np_apply_depth_cue,
           [(v3(0.1, 0, 3e38), v3(1, 2, 3), v3(0, 1e-40, 1), F32(f), v3(0.6, 0.65, 0.7)) for f in (0.0, 0.3, 1.0)], 0,
           "products and 1 − f, each one correctly rounded op"),
    Mirror("unit_vector", np_unit_vector,
           [(v,) for v in UNITS + [v3(0, 0, 0), v3(3, 4, 0), v3(1e-30, 0, 0), v3(1e19, 1e19, 1e19), v3(1e-20, 2e-20, 0),
                             v3(2e19, 0, 0), v3(3e38, 3e38, 3e38), v3(-3e-39, 0, 1e-45)]],
           4, "float32 length (2 ulp) and division (2.5 ulp) against numpy's float64 then rounded"),
    Mirror("point_light_sample", np_point_light,
           [((pos, (1, 2, 3, 0), att), p, F32(ed)) for pos in ((0, 0, 0, 0), (2, 4, 3, 0), (1e-6, 0, 0, 0), (1e19, 0, 0, 0))
            for att in ((1, 0, 0, 0), (0, 0, 1, 0), (0, 0, 1e-40, 0), (0, 0, 1, 1), (1, 0.5, 0.25, 0))
            for p in (v3(0, 0, 0), v3(1, 1, 1)) for ed in (0.0, 2.5)], 8,
           "unit_vector, then attenuation_factor: 4 + 3 ulp", uniforms={"u_min_distance": MIN_D}),
    Mirror("directional_sample", np_directional,
           [((tuple(l) + (0,), (1, 2, 3, 0), att), F32(ed)) for l in UNITS[:5]
            for att in ((1, 0, 0, 0), (0, 0, 1, 1), (0, 0, 1e-40, 1)) for ed in (0.0, 2.5, INF)], 3,
           "attenuation_factor (3 ulp) times the intensity", uniforms={"u_min_distance": MIN_D}),
    Mirror("area_light_sample", np_area_light(seed=7, fixed=False), area_rows(), 64,
           "the sample point is float32 in GLSL, float64 in numpy: its rounding (2^-24 of the light's "
           "coordinates) divided by the distance to it; then cos_light, weight and f_att",
           uniforms={"u_min_distance": MIN_D, "u_seed": 7, "u_fixed_area_samples": False}),
    Mirror("area_light_sample", np_area_light(seed=0, fixed=True), area_rows()[::4], 64,
           "as above, the fixed lattice of area_sampling = \"fixed\"",
           uniforms={"u_min_distance": MIN_D, "u_seed": 0, "u_fixed_area_samples": True}),
    # ---- the conventions of real pipelines ----
    Mirror("diffuse_reflectance", lambda kd, over: (il.diffuse_reflectance(np.asarray(kd, F32), bool(over)),),
           [(kd, over) for kd in (v3(0, 0, 0), v3(0.5, 1, 3e38), v3(1e-40, 1e-38, 1)) for over in (False, True)], 0,
           "kd, or one correctly rounded product by the same float32 1/π"),
    Mirror("ambient_reflectance", lambda ka, kd, fk: (il.ambient_reflectance(np.asarray(ka, F32), np.asarray(kd, F32), bool(fk)),),
           [(ka, kd, fk) for ka in (v3(0.2, 0, 1e-40),) for kd in (v3(0, 0, 0), v3(0.5, 1, 3e38), v3(1e-40, 1e-38, 1))
            for fk in (False, True)], 0, "ka, or diffuse_reflectance's one product"),
    Mirror("specular_normalization", lambda n: (il.specular_normalization(np.array([n], F32))[0],),
           [(F32(n),) for n in (0.0, 1e-40, 1e-7, 0.5, 1.0, 2.0, 32.0, 1e7, 16777215.0, 1e30, 3e38, INF)], 1,
           "0.25·(1/π·(0.5n + 1)): 0.5n and ×0.25 exact, two correctly rounded ops; 1 ulp for an fma of 0.5n + 1"),
    Mirror("view_half_cosine",
           lambda v, l: (il.view_half_cosine(np.asarray(v, F32), np.asarray(l, F32)),),
           [(v, l) for _, v, l in GEOMETRY], 8,
           "half_vector_cosine with N = V: length (2 ulp), a fused dot and a 2.5-ulp division: 8 ulp of 1",
           scale=dot_scale),
    Mirror("fresnel_reflectance", np_fresnel,
           [(ks, F32(v), form) for ks in (v3(0, 0.04, 1), v3(0.5, 1e-30, 0.999))
            for v in (0.0, 1e-40, 2.0 ** -24, 1e-7, 0.01, 0.5, 0.9, 1 - 2.0 ** -24, 1.0) for form in (1, 2)],
           fresnel_ulp, "schlick: the same products, ks·(1 − s) + s may fuse; schlick-sg: GLSL exp2 (see fresnel_ulp)"),
    Mirror("highlight_weight", np_highlight_weight,
           [(F32(lobe), F32(n), F32(c), cos, norm) for lobe in (0.0, 1e-40, 0.3, 1.0) for n in (0.0, 1.0, 1e7)
            for c in (-0.5, 0.0, 1e-30, 0.7, 1.0) for cos in (False, True) for norm in (False, True)], 1,
           "products in numpy's order (each correctly rounded) and specular_normalization's 1 ulp"),
    Mirror("inverse_power_factor", lambda d, c: (il.inverse_power_factor(np.array([d], F32), np.asarray(c, F32)[None])[0],),
           [(F32(d), c) for d in DISTANCES + [0.01, 0.00999, 0.0100001, 0.1, 0.0999999, 0.1000001]
            for c in (v3(1, 0, 0), v3(0, 1, 0), v3(0, 0, 1), v3(0, 0, 2.5), v3(0, 0.5, 0), v3(0, 0, 1e-40),
                      v3(0, 0, 1e-30), v3(0, 3e38, 0))], 3,
           "d·d and c_k·max(d^k, 0.01) correctly rounded (one non-zero c: the sum is exact), the 2.5-ulp division"),
    Mirror("range_window", np_range_window,
           [(F32(d * r if rel else d), F32(r)) for r in (0.0, -1.0, 1e-40, TINY, 1e-9, 1.0, 10.0, 1e30, 3e38)
            for d, rel in ((0.0, False), (TINY, False), (1e-9, False), (0.5, True), (0.9, True), (0.999999, True),
                           (1.0, True), (1.000001, True), (2.0, True), (1e30, False), (INF, False))], 6,
           "x = d/range within 2.5 ulp, x⁴ and 1 − x⁴ (an fma) then squared: in ulps of 1, the size of what cancels",
           scale=lambda row: 1.0),
    Mirror("linear_range_factor", lambda d, r: (il.linear_range_factor(np.array([d], F32), np.array([r], F32))[0],),
           [(F32(d * r if rel else d), F32(r)) for r in (0.0, -1.0, 1e-40, TINY, 1e-9, 1.0, 10.0, 1e30, 3e38)
            for d, rel in ((0.0, False), (TINY, False), (1e-9, False), (0.5, True), (0.9, True), (0.999999, True),
                           (1.0, True), (1.000001, True), (2.0, True), (1e30, False), (INF, False))], 3,
           "d/range within 2.5 ulp, then 1 − x: in ulps of 1, the size of what cancels", scale=lambda row: 1.0),
    Mirror("bounded_exponent", lambda n, lo, hi: (il.bounded_exponent(np.array([n], F32), lo, hi)[0],),
           [(F32(n), F32(lo), F32(hi)) for n in (0.0, 1e-40, 0.3, 1.0, 5.0, 128.0, 128.00002, 1e7, 3e38, INF)
            for lo in (0.0, 1.0) for hi in (0.0, 128.0)], 0, "max and min: exact"),
    Mirror("clamped_color",
           lambda a, d, s, cue, t: (il.clamped_color(np.asarray(a, F32), np.asarray(d, F32), np.asarray(s, F32),
                                                     np.asarray(cue, F32), CLAMP_TERMS[t]),),
           [(a, d, s, cue, t) for a, d, s in ((v3(0.1, 0.6, 0), v3(0.5, 0.6, 1e-40), v3(0.2, 0.9, 3e38)),
                                              (v3(0, 0, 0), v3(1, 0, 2), v3(-0.5, 0, 1e30)))
            for cue in (v3(0, 0, 0), v3(0.3, 0.1, 0.9)) for t in (0, 1, 2)], 0,
           "sums in numpy's order and clamps: each one correctly rounded op"),
    Mirror("light_falloff", np_light_falloff,
           [(F32(d), c, m, ip) for d in (0.0, 1e-9, 0.005, 0.5, 3.0, 1e20, INF)
            for c in (v3(1, 0, 0), v3(0, 1, 0), v3(0, 0, 1), v3(0, 0, 1e-40)) for m in (0.0, MIN_D) for ip in (False, True)],
           3, "attenuation_factor's or inverse_power_factor's 3 ulp"),
    Mirror("smoothstep_curve", lambda e0, e1, x: (il.smoothstep_curve(e0, e1, np.array([x], F32))[0],),
           [(F32(e0), F32(e1), F32(x)) for e0, e1 in ((0.0, 1.0), (4.0, 24.0), (0.1, 1e30), (1e-30, 2e-30),
                                                     (1.0, float(np.nextafter(F32(1), F32(2)))))
            for x in (0.0, -1.0, 1e-30, 0.5, 1.0, 4.0, 14.0, 24.0, 1e30, INF, -INF) if x != e0]
           + [(e0, e1, x) for e0, e1 in CLOSE_EDGES for x in CLOSE_DISTANCES],
           SMOOTHSTEP_ULP, "t = clamp((x − e0)/(e1 − e0)) within 2.5 ulp, t²(3 − 2t): in ulps of 1 (see SMOOTHSTEP_ULP)",
           scale=lambda row: 1.0),
    Mirror("smoothstep_depth_cue_factor", lambda d, n, f: (il.smoothstep_depth_cue_factor(np.array([d], F32), n, f)[0],),
           [(F32(d), F32(n), F32(f)) for n, f in ((4.0, 24.0), (0.0, 1.0), (0.1, 1e30), (1.0, float(np.nextafter(F32(1), F32(2)))))
            for d in (0.0, 1e-9, 0.5, 3.0, 4.0, 4.000001, 14.0, 23.99999, 24.0, 1e30, INF) if d != n]
           + [(d, n, f) for n, f in CLOSE_EDGES for d in CLOSE_DISTANCES],
           SMOOTHSTEP_ULP, "1 − smoothstep: smoothstep's bound, in ulps of 1", scale=lambda row: 1.0),
    Mirror("view_depth", np_view_depth,
           [(p, e, f) for p in (v3(0, 0, 0), v3(1, 2, 3), v3(0, 1.5, 7), v3(1e-30, 0, 0), v3(3e38, 3e38, 0),
                                v3(-1e19, 1e19, 1e19))
            for e in (v3(0, 0, 0), v3(0, 1.5, 6)) for f in (v3(0, 0, -1), unit(0, -0.25, -1), unit(1, 1, 1))], 1,
           "float64 as numpy (behind the camera: negative), rounded once; a float64 fma is 2^−53 of the terms",
           scale=view_depth_scale),
    *[Mirror("depth_cue_weight", np_depth_cue_weight(u), cue_rows(u), cue_ulp(u),
             "view_depth or the given eye distance, then smoothstep_depth_cue_factor or depth_cue_factor",
             scale=(lambda row: 1.0) if u["u_depth_cue_smoothstep"] else None, uniforms=u) for u in CUE_SETTINGS],
    *[Mirror("fragment_depth_cue", np_fragment_depth_cue(u), fragment_rows(u), cue_ulp(u, extra=1.0),
             "depth_cue_weight's bound in each cued term; beauty·f + cue may fuse (1 ulp)",
             scale=fragment_scale(u), uniforms=u) for u in CUE_SETTINGS],
]

# Functions of the shader files that mirror no numpy function of shading/ (the completeness check
# requires every GLSL function to be in MIRRORS or here, with the reason).
NOT_MIRRORED = {
    "shade": "the loop over the lights of shading/shade.py; its pieces are rows above, the whole is "
             "checked pixel by pixel against the ray tracer in tests/unit/test_raster_gl.py",
    "lobe_viewer": "raster/software.py Frame.lobe_viewer: a choice between two vectors",
    "vertex_beauty": "raster/software.py Frame.clamped: a sum and a clamp",
    "interpolation_weight": "GL's interpolators, no numpy twin",
    "screen_interpolated": "GL's interpolators, no numpy twin",
    "facing_sign": "raytrace/renderer.py surface_points' sign choice (u_lit_front_only: always +1, as "
                   "raster/software.py two_sided(both=False))",
    "write_layers": "aov_outputs.glsl: writes the draw buffers",
    "write_terms": "aov_outputs.glsl: writes the draw buffers",
    "main": "each shading mode's entry point",
}


def flush(x):
    """Subnormal float32 values to zero (what a GPU may do to any of them)."""
    a = np.array(x)
    if a.dtype == np.float32:
        a[np.abs(a) < np.finfo(np.float32).tiny] = 0
    return a if np.ndim(x) or isinstance(x, np.ndarray) else type(x)(a)


def flush_row(row):
    """The row with every subnormal float argument (struct fields included) flushed to zero."""
    def one(v):
        if isinstance(v, tuple):
            return tuple(one(x) for x in v)
        if isinstance(v, np.ndarray) and v.dtype.kind == "f":
            return np.where(np.abs(v) < TINY, 0, v).astype(v.dtype)
        if isinstance(v, (float, np.floating)):
            return type(v)(0) if abs(v) < TINY else v
        return v
    return tuple(one(v) for v in row)


def _ulps(mirror: Mirror, row, k: int, g: np.ndarray, w) -> np.ndarray:
    w = flush(np.asarray(w).astype(g.dtype).reshape(g.shape))
    if g.dtype.kind != "f":
        return np.where(g == w, 0.0, np.inf)
    ulps = ulp_distance(g, w)
    if mirror.scale is not None:
        scale = mirror.scale(row)
        scale = np.asarray(scale[k] if isinstance(scale, tuple) else scale, g.dtype)
        spacing = np.spacing(np.maximum(np.abs(w), scale))
        finite = np.isfinite(g) & np.isfinite(w)
        with np.errstate(invalid="ignore", over="ignore"):
            ulps = np.where(finite, np.minimum(ulps, np.abs(g.astype(np.float64) - w) / spacing), ulps)
    return ulps


def measure(mirror: Mirror, sources: dict[str, str] | None = None) -> tuple[float, list[str]]:
    """Run one mirror on the GPU: (its largest ulp difference, a line per row outside the bound)."""
    from tests.glsl_harness import evaluate

    got = evaluate(mirror.glsl, mirror.rows, mirror.uniforms, sources)
    worst, failures = 0.0, []
    for r, row in enumerate(mirror.rows):
        # GLSL may flush any subnormal input or result to zero (GLSL 4.50 §4.7.1): the numpy value
        # of the row and of the row with its subnormal floats flushed are both conforming.
        wants = [mirror.numpy(*row), mirror.numpy(*flush_row(row))]
        bound = mirror.ulp(row) if callable(mirror.ulp) else mirror.ulp
        for k, g in enumerate(got):
            g = flush(g[r])
            ulps = np.minimum(*(_ulps(mirror, row, k, g, want[k]) for want in wants))
            worst = max(worst, float(ulps.max()))
            w = np.asarray(wants[0][k])
            if ulps.max() > bound:
                failures.append(f"{mirror.glsl} result {k} row {r} {row!r}: GLSL {g.tolist()} numpy {w.tolist()} "
                                f"({ulps.max():.3g} ulp > {bound:.3g})")
    return worst, failures


if __name__ == "__main__":
    for m in MIRRORS:
        worst, failures = measure(m)
        bound = "per row" if callable(m.ulp) else f"{m.ulp:g}"
        print(f"{m.glsl:20s} rows {len(m.rows):4d}  max {worst:10.4g} ulp  bound {bound:>8s}  fails {len(failures)}")
        for f in failures[:3]:
            print("   ", f[:300])
