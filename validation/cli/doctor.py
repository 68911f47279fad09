"""``shadecheck doctor``: which optional parts work on this machine (:func:`shadecheck.doctor`)."""

from __future__ import annotations

import json

from shadecheck.validation.cli.commands import COMMANDS


def register(sub) -> None:
    p = sub.add_parser("doctor", help=COMMANDS["doctor"])
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    import shadecheck

    report = shadecheck.doctor()
    results, engines = report.checks, report.engines
    if args.json:
        print(json.dumps(report.to_dict(), sort_keys=True))
    else:
        for name, r in results.items():
            print(f"{'ok  ' if r['ok'] else 'MISSING'} {name:<11} {r['detail']}")
        for name, r in engines.items():
            print(f"{'ok  ' if r['ok'] else 'MISSING'} engine {name:<10} {r['detail']}")
    return 0 if report.ok else 1
