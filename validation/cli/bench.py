"""``shadecheck bench``: the performance table, every row a ratio against a baseline measured in the same run."""

from __future__ import annotations

import json

from shadecheck.validation.cli.commands import COMMANDS


def register(sub) -> None:
    from shadecheck.validation.cli.options import positive_int

    p = sub.add_parser("bench", help=COMMANDS["bench"],
                       description="Measure the ray tracer against raw embreex, thread scaling, time per ray "
                                   "against triangle count and resolution, the software rasterizer against "
                                   "GL, peak memory, the project against Mitsuba at equal error, the suite on "
                                   "two workers, the CLI's start-up and validate's share spent comparing.")
    p.add_argument("--quick", action="store_true", help="reduced sizes: seconds instead of minutes")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--threads", type=positive_int, default=None, help="threads for the timed renders (default: 2 or fewer cores)")
    p.set_defaults(func=run)


def run(args) -> int:
    import shadecheck

    run = shadecheck.bench(quick=args.quick, threads=args.threads, progress=True)
    print(json.dumps(run.to_dict(), sort_keys=True) if args.json else run.table())
    return 0
