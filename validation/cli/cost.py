"""``shadecheck cost``: what each extra digit of accuracy costs in time, as a table, JSON and a plot."""

from __future__ import annotations

import json

from shadecheck.validation.cli.commands import COMMANDS


def register(sub) -> None:
    from shadecheck.validation.cli.options import add_convention_options
    from shadecheck.validation.engines import COST_KNOBS as KNOBS

    p = sub.add_parser("cost", help=COMMANDS["cost"],
                       description="Sweep knobs of SCENE (a .toml path or a built-in scene name); for each "
                                   "setting print the median time of >= 3 renders and the relative RMSE "
                                   "against a converged reference, fit convergence slopes, and plot "
                                   "error against time with the Pareto frontier.")
    p.add_argument("scene", help="scene file or built-in scene name")
    p.add_argument("--knob", action="append", choices=KNOBS, metavar="NAME",
                   help=f"knob to sweep, repeatable: {', '.join(KNOBS)} (default: all that apply)")
    p.add_argument("--out", default=None, help="folder for cost.json and cost.png (default: cost-SCENE)")
    p.add_argument("--quick", action="store_true", help="a short sweep on a tiny image")
    p.add_argument("--json", action="store_true", help="print the JSON table instead of the text table")
    add_convention_options(p)  # the rasterizers' sweeps render under them, the references follow the equation
    p.set_defaults(func=run)


def format_table(result) -> str:
    """The sweep as aligned text: one line per setting, then slopes, frontier and references."""
    rows = [("method", "setting", "seconds", "rel. RMSE", "reference")]
    for m in result.measurements:
        rows.append((m.method, str(m.setting), f"{m.seconds:.4f}",
                     "0 (exact)" if m.error == 0 else f"{m.error:.3e}", m.reference))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [f"cost of accuracy: {result.scene} at {result.width}x{result.height}"
             + (" (quick)" if result.quick else "")]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    slopes = result.slopes
    if slopes:
        lines.append("convergence slopes d log(error) / d log(samples) (-0.5: independent sampling):")
        lines += [f"  {k}: {v:+.2f}" for k, v in slopes.items()]
    lines.append("Pareto frontier: " + ", ".join(f"{m.method} {m.setting}" for m in result.pareto()))
    below = result.analytic_below_sampled()
    if below is not None:
        lines.append(f"analytic estimator below the sampled one at equal time: {'yes' if below else 'NO'}")
    for name, ref in result.references.items():
        lines.append(f"reference {name}: {ref['description']} ({ref['seconds']:.2f} s)")
    lines += [f"note: {n}" for n in result.notes]
    if result.plot_path:
        lines.append(f"plot: {result.plot_path}  table: {result.json_path}")
    return "\n".join(lines)


def run(args) -> int:
    import shadecheck
    from shadecheck.validation.cli.options import convention_overrides

    raster = convention_overrides(args)
    result = shadecheck.cost(args.scene, args.knob, quick=args.quick, out=args.out,
                             **({"raster": raster} if raster else {}))
    if args.json:
        print(json.dumps(result.to_dict(), sort_keys=True))
    else:
        print(format_table(result))
    return 0
