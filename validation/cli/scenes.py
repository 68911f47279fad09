"""``shadecheck scenes``: list the built-in scenes with a one-line description each."""

from __future__ import annotations

from shadecheck.validation.cli.commands import COMMANDS


def register(sub) -> None:
    p = sub.add_parser("scenes", help=COMMANDS["scenes"])
    p.add_argument("--hard", action="store_true", help="include the hard-case library (hard/*)")
    p.set_defaults(func=run)


def run(args) -> int:
    import shadecheck

    scenes = shadecheck.list_scenes(hard=args.hard)
    width = max((len(s["name"]) for s in scenes), default=0)
    for s in scenes:
        print(f"{s['name']:<{width}}  {s['description']}")
    return 0
