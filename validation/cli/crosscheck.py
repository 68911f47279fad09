"""``shadecheck crosscheck``: the ray tracer's diffuse term against Mitsuba 3, with a noise-aware verdict."""

from __future__ import annotations

import json

from shadecheck.validation.cli.options import positive_int
from shadecheck.validation.cli.commands import COMMANDS


def register(sub) -> None:
    from shadecheck.validation.engines import (CROSSCHECK_MAX_PIXELS, CROSSCHECK_MAX_SEEDS, CROSSCHECK_MAX_SPP,
                                               CROSSCHECK_RAYTRACE_SPP, CROSSCHECK_SEEDS, CROSSCHECK_SPP, MAX_SPP)

    p = sub.add_parser(
        "crosscheck", help=COMMANDS["crosscheck"],
        description="Render SCENE's diffuse term with the ray tracer and with Mitsuba, several times with "
                    "independent seeds, and judge every pixel with a z-test against the estimated noise.")
    p.add_argument("scene", help="scene file or built-in scene name")
    p.add_argument("--spp", type=positive_int, default=CROSSCHECK_SPP,
                   help=f"Mitsuba samples per pixel in each render (default {CROSSCHECK_SPP}, "
                        f"at most {CROSSCHECK_MAX_SPP})")
    p.add_argument("--seeds", type=positive_int, default=CROSSCHECK_SEEDS,
                   help=f"independent renders per engine, 2 to {CROSSCHECK_MAX_SEEDS} (default {CROSSCHECK_SEEDS})")
    p.add_argument("--raytrace-spp", type=positive_int, default=CROSSCHECK_RAYTRACE_SPP,
                   help=f"ray tracer's stratified rays per pixel in each render (default {CROSSCHECK_RAYTRACE_SPP}, "
                        f"at most {MAX_SPP})")
    p.add_argument("--width", type=positive_int, help="image width (default: the scene's, reduced to "
                   f"{CROSSCHECK_MAX_PIXELS} pixels)")
    p.add_argument("--height", type=positive_int, help="image height")
    p.add_argument("--threads", type=positive_int, help="ray tracer worker threads (default: all cores)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=run)


def _percent(x: float) -> str:
    return f"{100 * x:.3g} %"


def format_result(r) -> list[str]:
    """The human-readable report of a :class:`validation.groundtruth.crosscheck.CrosscheckResult`."""
    lines = [
        f"crosscheck {r.scene}: {r.verdict.upper()}  (Mitsuba {r.variant}, {r.width}×{r.height}, "
        f"{r.seeds} renders × {r.spp} spp against the ray tracer's {r.seeds} × {r.raytrace_spp} spp)",
        f"  pixels accepted      {100 * r.share_accepted:>7.2f} %  (≥ {_percent(r.min_share)} needed; "
        f"{r.pixels_rejected} of {r.pixels_compared} rejected by |z| > {r.z_critical:.2f}, "
        f"α = {r.alpha} Šidák-corrected)",
        f"  mean relative error  {_percent(r.mean_relative_error):>9}  (≤ {_percent(r.mean_relative_error_bound)} needed: "
        f"{_percent(r.max_mean_relative_error)} + √(2/π) × noise level)",
        f"  noise level          {_percent(r.noise_level):>9}  (standard error of the difference; "
        f"Mitsuba alone {_percent(r.mitsuba_noise)})",
    ]
    if r.analytic is not None:
        a = r.analytic
        what = (f"area lights unshadowed, {', '.join(map(str, a['samples']))} samples"
                if a["area_lights_unshadowed"] else "exact")
        lines.append(f"  analytic             {_percent(a['relative_rms_error']):>9}  (relative RMS error of the "
                     f"ray tracer at pixel centres against closed-form irradiance; {what}; not part of the verdict)")
    s = r.seconds
    lines.append(f"  time                 mitsuba {s['mitsuba']:.2f} s, ray tracer {s['raytrace']:.2f} s, "
                 f"total {s['total']:.2f} s")
    lines += [f"note: {n}" for n in r.notes]
    return lines


def run(args) -> int:
    import shadecheck

    result = shadecheck.crosscheck(args.scene, spp=args.spp, seeds=args.seeds, raytrace_spp=args.raytrace_spp,
                                   width=args.width, height=args.height, threads=args.threads)
    if args.json:
        print(json.dumps(result.to_dict(), sort_keys=True))
    else:
        print("\n".join(format_result(result)))
    return 0 if result.passed else 1
