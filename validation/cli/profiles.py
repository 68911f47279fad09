"""``shadecheck profiles``: the named bundles of pipeline conventions, with the source of each rule."""

from __future__ import annotations

import json

from shadecheck.validation.cli.commands import COMMANDS


def register(sub) -> None:
    p = sub.add_parser(
        "profiles", help=COMMANDS["profiles"],
        description="List each profile (what one real pipeline computes: give it as [raster] profile = NAME or "
                    "--profile NAME) with its description, the conventions where it differs from the textbook "
                    "and the document each rule comes from.")
    p.add_argument("name", nargs="?", metavar="NAME", help="one profile (default: all of them)")
    p.add_argument("--all", action="store_true", dest="all_conventions",
                   help="list every convention, also those at the textbook's value")
    p.add_argument("--json", action="store_true", help="print the profiles as one JSON object")
    p.set_defaults(func=run)


def run(args) -> int:
    from shadecheck.scenes.conventions import PROFILES, unknown_profile
    from shadecheck.scenes.profiles import format_profiles, profile_table
    from shadecheck.validation.cli.options import UsageError

    if args.name is not None and args.name not in PROFILES:
        raise UsageError(f"profiles: {unknown_profile(args.name)}")
    table = profile_table(args.name, all_conventions=args.all_conventions)
    print(json.dumps(table, sort_keys=False) if args.json else format_profiles(table))
    return 0
