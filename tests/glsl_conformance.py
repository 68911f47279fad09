"""The conformance table: each GLSL function that mirrors a numpy one, its numpy twin, hard inputs
and the ulp bound it must keep (``tests/test_glsl_conformance.py`` runs it; ``python -m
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
from typing import Callable

import numpy as np

from shadecheck.scenes.model import AreaLight, DirectionalLight, PointLight
from shadecheck.shading import illumination as il
from shadecheck.shading import lights, sampling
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


def np_direct_terms(n, v, l, incident, kd, ks, shininess, specular, blinn):
    c = lambda x: np.asarray(x, F32)[None, None]
    diffuse, spec = il.direct_terms(c(n), c(v), c(l), c(incident), c(kd), c(ks), np.array([[shininess]], F32),
                                    specular, np.array([[blinn]]))
    return diffuse[0, 0], (np.zeros(3, F32) if spec is None else spec[0, 0])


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
    Mirror("depth_cue_factor", np_depth_cue,
           [(d, 1, 4.0, 24.0, 1.0) for d in (0.0, 4.0, 10.0, 24.0, 1e30, INF)]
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
]

# Functions of the shader files that mirror no numpy function of shading/ (the completeness check
# requires every GLSL function to be in MIRRORS or here, with the reason).
NOT_MIRRORED = {
    "shade": "the loop over the lights of shading/shade.py; its pieces are rows above, the whole is "
             "checked pixel by pixel against the ray tracer in tests/test_raster_gl.py",
    "lobe_viewer": "raster/software.py Frame.lobe_viewer: a choice between two vectors",
    "vertex_beauty": "raster/software.py Frame.clamped: a sum and a clamp",
    "interpolation_weight": "GL's interpolators, no numpy twin",
    "screen_interpolated": "GL's interpolators, no numpy twin",
    "facing_sign": "raytrace/renderer.py surface_points' sign choice",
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
