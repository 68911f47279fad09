"""The noise-aware cross-check of the ray tracer's diffuse term against Mitsuba 3.

Both engines render the diffuse term ``seeds`` times with independent seeds (the ray tracer
with stratified pixel samples, so both integrate the pixel's box footprint). For every pixel
and channel the difference of the two means has a standard error estimated from those
renders, and a z-test at significance ``ALPHA``, Šidák-corrected for the number of tests
(α_test = 1 − (1 − α)^(1/N)), accepts or rejects it — as Mitsuba's own render tests judge.
Because that standard error is itself estimated from a few renders, each statistic is
judged through its Student-t tail (Welch–Satterthwaite degrees of freedom) and reported as
the normal |z| of the same tail probability. The check passes when at least ``MIN_SHARE``
of the compared pixels accept (all three channels) and the mean relative error
Σ|Δ| / Σ|Mitsuba| stays within ``MAX_MEAN_RELATIVE_ERROR`` plus what noise alone adds to
it (√(2/π) × the noise level: the mean of |N(0, σ)| is √(2/π)·σ).

Mitsuba is physically based: a scene with other attenuation, shadowless lights, ambient or
specular terms is compared on its diffuse term, with inverse-square attenuation and shadows
forced on both sides — the result's notes say so. Pixels whose camera rays reach an area
light's rectangle are left out (Mitsuba has it as geometry, the project has none).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from statistics import NormalDist

import numpy as np

from shadecheck.scenes.conventions import CONVENTIONS
from shadecheck.scenes.model import AreaLight, DirectionalLight, Scene
from shadecheck.validation.engines import (CROSSCHECK_MAX_PIXELS, CROSSCHECK_RAYTRACE_SPP, CROSSCHECK_SEEDS,
                                           CROSSCHECK_SPP)

ALPHA = 0.01  # family-wise significance of the per-pixel z-tests
MIN_SHARE = 0.995  # share of compared pixels that must accept
MAX_MEAN_RELATIVE_ERROR = 0.01  # allowed beyond the noise's own share (see compare)
# A standard-error floor: float32 rounding makes noiseless pixels (a flat wall under a
# directional light) differ by ~1e-6 relative; differences below this are not bugs.
RELATIVE_SE_FLOOR = 1e-4
# The defaults live in the registry, where the command line reads them too.
DEFAULT_SPP, DEFAULT_SEEDS = CROSSCHECK_SPP, CROSSCHECK_SEEDS
DEFAULT_RAYTRACE_SPP, DEFAULT_MAX_PIXELS = CROSSCHECK_RAYTRACE_SPP, CROSSCHECK_MAX_PIXELS
QUADRATIC = (0.0, 0.0, 1.0)


@dataclass
class CrosscheckResult:
    """The verdict of one cross-check and the numbers behind it.

    ``share_accepted`` and ``mean_relative_error`` are over the compared pixels;
    ``noise_level`` is the estimated relative standard error of the difference of the two
    mean images (Σ se / Σ |Mitsuba|), ``mitsuba_noise`` that of Mitsuba's mean alone.
    ``z`` (H, W) is each pixel's largest channel |z| (not part of :meth:`to_dict`).
    """

    scene: str
    verdict: str  # "pass" | "fail"
    variant: str
    width: int
    height: int
    spp: int
    raytrace_spp: int
    seeds: int
    alpha: float
    z_critical: float
    min_share: float
    max_mean_relative_error: float
    mean_relative_error_bound: float  # max_mean_relative_error + √(2/π)·noise_level
    share_accepted: float
    mean_relative_error: float
    noise_level: float
    mitsuba_noise: float
    pixels_compared: int
    pixels_rejected: int
    pixels_excluded: int
    seconds: dict
    notes: list[str] = field(default_factory=list)
    analytic: dict | None = None
    z: np.ndarray | None = field(default=None, repr=False)

    @property
    def passed(self) -> bool:
        return self.verdict == "pass"

    def summary(self) -> str:
        """One line: the verdict's numbers (used by ``validate --crosscheck``)."""
        return (f"{100 * self.share_accepted:.2f} % of {self.pixels_compared} pixels accepted "
                f"(≥ {100 * self.min_share:g} %), mean relative error {100 * self.mean_relative_error:.3g} % "
                f"(≤ {100 * self.mean_relative_error_bound:.3g} %), noise {100 * self.noise_level:.3g} %, "
                f"{self.variant}, {self.seeds}×{self.spp} spp, {self.seconds['total']:.1f} s")

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("z")
        return d


def _lights(indices: list[int], total: int) -> str:
    """``lights[0]``, ``lights[2, 5]``, ``lights[0–39]`` or ``all 3 lights``, for notes."""
    if len(indices) == total and total > 1:
        return f"all {total} lights"
    if len(indices) > 2 and indices == list(range(indices[0], indices[-1] + 1)):
        return f"lights[{indices[0]}–{indices[-1]}]"
    return f"lights[{', '.join(map(str, indices))}]"


def physical_scene(scene: Scene) -> tuple[Scene, list[str]]:
    """The scene as Mitsuba can render it: inverse-square attenuation and shadows for every light.

    Returns
    -------
    (scene, notes) : the adjusted scene and what was forced
    """
    lights = []
    forced_att: dict[tuple, list[int]] = {}
    forced_shadow = []
    forced_distance = []
    forced_range = []
    for i, light in enumerate(scene.lights):
        if light.attenuation_distance != "light":
            # Viewer-distance attenuation is a heuristic, not light transport: compare physics.
            forced_distance.append(i)
            light = replace(light, attenuation_distance="light")
            if isinstance(light, DirectionalLight):
                light = replace(light, attenuation=(1.0, 0.0, 0.0))
        if not isinstance(light, DirectionalLight) and tuple(light.attenuation) != QUADRATIC:
            forced_att.setdefault(tuple(light.attenuation), []).append(i)
            light = replace(light, attenuation=QUADRATIC)
        if not light.shadows:
            forced_shadow.append(i)
            light = replace(light, shadows=True)
        if getattr(light, "range", None) is not None:
            forced_range.append(i)
            light = replace(light, range=None)
        lights.append(light)
    notes = [f"quadratic attenuation forced on both sides for {_lights(idx, len(lights))} (was {list(att)})"
             for att, idx in forced_att.items()]
    if forced_distance:
        notes.append(f"attenuation by the light distance forced on both sides for {_lights(forced_distance, len(lights))} "
                     "(the scene attenuates by the viewer distance, a heuristic Mitsuba does not model)")
    if forced_shadow:
        notes.append(f"shadows forced on both sides for {_lights(forced_shadow, len(lights))} "
                     "(Mitsuba always traces shadows)")
    used = {o.material for o in scene.objects}
    if any(max(scene.materials[m].ks) > 0 for m in used) or \
            (max(scene.ambient) > 0 and any(max(scene.materials[m].ka) > 0 for m in used)):
        notes.append("diffuse term only: the scene's ambient and specular terms are not compared")
    if any(scene.materials[m].specular_model != "phong" and max(scene.materials[m].ks) > 0 for m in used):
        notes.append("the Blinn-Phong highlights are specular: not part of the diffuse comparison")
    if scene.depth_cue is not None:
        notes.append(f"depth cue ({scene.depth_cue.mode}) forced off on both sides: the diffuse term is "
                     "compared before fog")
    if forced_range:
        notes.append(f"no range window on both sides for {_lights(forced_range, len(lights))} "
                     "(Mitsuba's point lights fall off without a cut-off)")
    # Mitsuba's diffuse BSDF is the textbook term, lit by radiometric intensities: the pipeline
    # conventions of the equation (kd/π, three.js's falloff …) are forced to their defaults.
    forced_conventions = {name: CONVENTIONS[name].default for name in ("diffuse", "falloff")
                          if getattr(scene.raster, name) != CONVENTIONS[name].default}
    for name, value in forced_conventions.items():
        notes.append(f"[raster] {name} = {getattr(scene.raster, name)} forced to {value} on both sides "
                     "(Mitsuba computes the textbook diffuse term)")
    areas = [l for l in lights if isinstance(l, AreaLight)]
    if areas:
        notes.append(f"the ray tracer's area-light estimator: {scene.render.area_estimator}")
    if areas and len(lights) > 1:
        notes.append("Mitsuba's area-light rectangles also occlude the other lights (the project's do not)")
    raster = replace(scene.raster, **forced_conventions)
    return replace(scene, lights=tuple(lights), depth_cue=None, raster=raster), notes


def reduced_resolution(scene: Scene, max_pixels: int) -> tuple[Scene, list[str]]:
    """Scale the image down, keeping its aspect ratio, to at most ``max_pixels`` pixels."""
    w, h = scene.camera.width, scene.camera.height
    if w * h <= max_pixels:
        return scene, []
    f = math.sqrt(max_pixels / (w * h))
    nw, nh = max(1, int(w * f)), max(1, int(h * f))
    return scene.with_overrides(width=nw, height=nh), [f"cross-checked at {nw}×{nh} (the scene is {w}×{h})"]


def _raytrace_stack(scene: Scene, spp: int, seeds: int, threads) -> tuple[np.ndarray, np.ndarray]:
    from shadecheck.raytrace import render

    images, alpha = [], None
    for k in range(seeds):
        r = render(scene.with_overrides(spp=spp, seed=scene.render.seed + k), threads=threads)
        images.append(r.image.diffuse)
        a = r.image.alpha > 0
        alpha = a if alpha is None else alpha | a
    return np.stack(images).astype(np.float64), alpha


def _mitsuba_stack(scene: Scene, spp: int, seeds: int) -> tuple[np.ndarray, np.ndarray, object]:
    from shadecheck.validation.groundtruth import mitsuba_engine

    loaded = mitsuba_engine.load(scene, spp)
    images, alpha = [], None
    for k in range(seeds):
        # The same seed numbers as the ray tracer's are fine: the two engines' streams are unrelated.
        img, a = mitsuba_engine.render_diffuse(loaded, seed=scene.render.seed + k)
        images.append(img)
        alpha = a > 0 if alpha is None else alpha | (a > 0)
    return np.stack(images).astype(np.float64), alpha, loaded


def analytic_check(scene: Scene, threads=None) -> dict:
    """The ray tracer at pixel centres against exact irradiance (:mod:`validation.groundtruth.analytic`).

    Area lights are compared unshadowed (their shadows are turned off on both sides).

    Returns
    -------
    dict
        ``relative_rms_error``, ``area_lights_unshadowed`` and the area-light ``samples``.
    """
    from shadecheck.raytrace import render

    from shadecheck.validation.groundtruth.analytic import analytic_diffuse, relative_rms_error

    lights = tuple(replace(l, shadows=False) if isinstance(l, AreaLight) else l for l in scene.lights)
    unshadowed = replace(scene, lights=lights)
    exact = analytic_diffuse(unshadowed)
    got = render(unshadowed.with_overrides(spp=1), threads=threads).image.diffuse
    areas = [l for l in lights if isinstance(l, AreaLight)]
    return {"relative_rms_error": relative_rms_error(got, exact),
            "area_lights_unshadowed": bool(areas),
            "samples": [l.samples for l in areas]}


def _equivalent_z(diff, v_rt, k_rt, v_mi, k_mi, floor) -> np.ndarray:
    """|z| of each difference, with the Student-t null distribution its estimated variance implies.

    The standard error comes from only a few renders, so diff/se follows Student's t with
    the Welch–Satterthwaite degrees of freedom, not the normal law: with normal quantiles,
    8 renders per engine rejected 0.7 % of a correct scene's pixels at the corrected α. The t
    statistic is therefore mapped through its own p-value to the normal quantile with the
    same tail probability, and that |z| is compared with the normal critical value. The
    ``floor`` variance is a known constant (infinitely many degrees of freedom).
    """
    from scipy import stats

    var = v_rt + v_mi + floor
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(var > 0, np.abs(diff) / np.sqrt(var), np.where(diff == 0, 0.0, np.inf))
        dof_den = v_rt**2 / max(k_rt - 1, 1) + v_mi**2 / max(k_mi - 1, 1)
        dof = np.where(dof_den > 0, var**2 / dof_den, np.inf)
    dof = np.clip(dof, min(k_rt, k_mi) - 1, None)  # Welch's ν is at least the smaller sample's
    p = np.where(np.isfinite(dof), 2 * stats.t.sf(t, np.where(np.isfinite(dof), dof, 1.0)), 2 * stats.norm.sf(t))
    return np.where(t == 0, 0.0, stats.norm.isf(p / 2))


def compare(rt: np.ndarray, mi: np.ndarray, compared: np.ndarray, *, alpha: float = ALPHA,
            min_share: float = MIN_SHARE, max_mre: float = MAX_MEAN_RELATIVE_ERROR) -> dict:
    """The noise-aware verdict on two stacks of independent renders.

    Parameters
    ----------
    rt, mi : (K, H, W, 3) float64
        K ≥ 2 independent renders of each engine.
    compared : (H, W) bool
        The pixels to judge.

    Returns
    -------
    dict
        ``passed``, ``z_critical``, ``share_accepted``, ``mean_relative_error``,
        ``mean_relative_error_bound``, ``noise_level``, ``mitsuba_noise``, ``pixels_compared``, ``pixels_rejected``, ``z`` (H, W).
    """
    k_rt, k_mi = rt.shape[0], mi.shape[0]
    mean_rt, mean_mi = rt.mean(axis=0), mi.mean(axis=0)
    # The two engines' renders are independent, so the variances of the means add.
    v_rt, v_mi = rt.var(axis=0, ddof=1) / k_rt, mi.var(axis=0, ddof=1) / k_mi
    var = v_rt + v_mi
    floor = (RELATIVE_SE_FLOOR * np.maximum(np.abs(mean_mi), np.abs(mean_rt))) ** 2
    diff = mean_rt - mean_mi
    z = _equivalent_z(diff, v_rt, k_rt, v_mi, k_mi, floor)
    n = int(compared.sum())
    tests = max(1, 3 * n)
    per_test = 1.0 - (1.0 - alpha) ** (1.0 / tests)  # Šidák
    z_crit = NormalDist().inv_cdf(1.0 - per_test / 2.0)
    accepted = (z <= z_crit).all(axis=-1) & compared
    total = float(np.abs(mean_mi[compared]).sum())
    share = float(accepted.sum() / n) if n else 1.0
    mre = float(np.abs(diff[compared]).sum() / total) if total > 0 else float(np.abs(diff[compared]).sum() > 0)
    noise = float(np.sqrt(var)[compared].sum() / total) if total > 0 else 0.0
    mre_bound = max_mre + math.sqrt(2 / math.pi) * noise  # |pure noise| averages √(2/π)·σ
    mi_noise = float((mi.std(axis=0, ddof=1) / math.sqrt(mi.shape[0]))[compared].sum() / total) if total > 0 else 0.0
    return {
        "passed": share >= min_share and mre <= mre_bound, "mean_relative_error_bound": mre_bound,
        "z_critical": z_crit, "share_accepted": share, "mean_relative_error": mre,
        "noise_level": noise, "mitsuba_noise": mi_noise,
        "pixels_compared": n, "pixels_rejected": n - int(accepted.sum()),
        "z": np.where(compared, z.max(axis=-1), 0.0),
    }


def crosscheck(scene: Scene, spp: int = DEFAULT_SPP, *, seeds: int = DEFAULT_SEEDS,
               raytrace_spp: int = DEFAULT_RAYTRACE_SPP, max_pixels: int = DEFAULT_MAX_PIXELS,
               mitsuba_scene: Scene | None = None, analytic: bool = True, threads=None) -> CrosscheckResult:
    """Cross-check the ray tracer's diffuse term of ``scene`` against Mitsuba.

    Parameters
    ----------
    scene : Scene
        Any scene; it is made physical first (:func:`physical_scene`) and scaled down to
        ``max_pixels`` (:func:`reduced_resolution`).
    spp : int
        Mitsuba samples per pixel in each of the ``seeds`` renders.
    seeds : int
        Independent renders per engine (≥ 2) from which the standard error is estimated.
    raytrace_spp : int
        Stratified primary rays per pixel of each ray-traced render (area lights keep
        their own ``samples``).
    mitsuba_scene : Scene, optional
        A different scene for the Mitsuba side only — how tests show that a wrong light,
        camera or factor makes the check fail. Default: ``scene``.
    analytic : bool
        Also compare the ray tracer with exact irradiance at pixel centres (reported, not
        part of the verdict).

    Raises
    ------
    shading.engine.EngineUnavailable
        Mitsuba cannot run here.
    """
    if seeds < 2:
        raise ValueError(f"expected seeds ≥ 2 to estimate the noise, got {seeds}")
    t0 = time.perf_counter()
    phys, notes = physical_scene(scene)
    phys, res_notes = reduced_resolution(phys, max_pixels)
    notes += res_notes
    other = phys
    if mitsuba_scene is not None:
        other, _ = physical_scene(mitsuba_scene)
        other = other.with_overrides(width=phys.camera.width, height=phys.camera.height)
    t1 = time.perf_counter()
    mi_stack, mi_alpha, loaded = _mitsuba_stack(other, spp, seeds)
    t2 = time.perf_counter()
    rt_stack, rt_alpha = _raytrace_stack(phys, raytrace_spp, seeds, threads)
    t3 = time.perf_counter()
    from shadecheck.validation.groundtruth.mitsuba_engine import backfacing_normal_pixels, emitter_pixels

    from shadecheck.scenes.geometry import build_geometry

    geometry = build_geometry(phys)
    covered = rt_alpha | mi_alpha
    emitter = emitter_pixels(phys, geometry) & covered
    backfacing = backfacing_normal_pixels(phys, geometry) & covered & ~emitter
    excluded = emitter | backfacing
    compared = covered & ~excluded
    if emitter.any():
        notes.append(f"left out {int(emitter.sum())} pixels whose camera rays can reach an area light's "
                     "rectangle (geometry in Mitsuba, none in the project)")
    if backfacing.any():
        notes.append(f"left out {int(backfacing.sum())} silhouette pixels where a smooth surface's normal "
                     "faces away from the camera (the two-sided conventions differ there)")
    stats = compare(rt_stack, mi_stack, compared)
    t4 = time.perf_counter()
    extra = None
    if analytic:
        extra = analytic_check(phys, threads)
        extra["seconds"] = time.perf_counter() - t4
    notes += [n for n in loaded.notes if not n.startswith("lights[")]  # light notes are covered above
    if stats["noise_level"] > MAX_MEAN_RELATIVE_ERROR / 2:
        notes.append(f"noise level {stats['noise_level']:.2%} hides small biases (the mean-relative-error "
                     "bound grows with it); raise --spp or --seeds")
    return CrosscheckResult(
        scene=scene.name, verdict="pass" if stats["passed"] else "fail", variant=loaded.variant,
        width=phys.camera.width, height=phys.camera.height, spp=loaded.spp, raytrace_spp=raytrace_spp,
        seeds=seeds, alpha=ALPHA, z_critical=stats["z_critical"], min_share=MIN_SHARE,
        max_mean_relative_error=MAX_MEAN_RELATIVE_ERROR,
        mean_relative_error_bound=stats["mean_relative_error_bound"], share_accepted=stats["share_accepted"],
        mean_relative_error=stats["mean_relative_error"], noise_level=stats["noise_level"],
        mitsuba_noise=stats["mitsuba_noise"], pixels_compared=stats["pixels_compared"],
        pixels_rejected=stats["pixels_rejected"], pixels_excluded=int(excluded.sum()),
        seconds={"prepare": t1 - t0, "mitsuba": t2 - t1, "mitsuba_load": loaded.load_seconds,
                 "raytrace": t3 - t2, "compare": t4 - t3, "total": time.perf_counter() - t0},
        notes=notes, analytic=extra, z=stats["z"],
    )
