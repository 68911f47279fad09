"""``shadecheck scenes``: list the built-in scenes with a one-line description each."""

from __future__ import annotations

from shadecheck.scenes.loader import builtin_names, load_scene
from shadecheck.validation.cli.commands import COMMANDS


def register(sub) -> None:
    p = sub.add_parser("scenes", help=COMMANDS["scenes"])
    p.add_argument("--hard", action="store_true", help="include the hard-case library (hard/*)")
    p.set_defaults(func=run)


def run(args) -> int:
    names = builtin_names(include_hard=args.hard)
    width = max(map(len, names), default=0)
    for name in names:
        scene = load_scene(name)
        print(f"{name:<{width}}  {scene.description}")
    return 0
