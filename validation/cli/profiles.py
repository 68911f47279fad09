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
    p.add_argument("name", nargs="?", metavar="NAME",
                   help="one profile, or a saved profile file FILE.toml (default: all of them)")
    p.add_argument("--all", action="store_true", dest="all_conventions",
                   help="list every convention, also those at the textbook's value")
    p.add_argument("--json", action="store_true", help="print the profiles as one JSON object")
    p.set_defaults(func=run)


def run(args) -> int:
    import shadecheck
    from shadecheck.validation.cli.options import UsageError

    try:
        table = shadecheck.profiles(args.name, all_conventions=args.all_conventions)
    except shadecheck.InvalidArgument as exc:
        raise UsageError(f"profiles: {exc.message}") from None
    print(json.dumps(table, sort_keys=False) if args.json else format_profiles(table))
    return 0


def format_profiles(table: dict[str, dict]) -> str:
    """The table of :func:`profile_table` as text: per profile a heading, then one line per convention
    (its value, the textbook's where it differs, its source)."""
    from shadecheck.scenes.conventions import SHADING_MODES

    blocks = []
    for p in table.values():
        lines = [f"{p['name']}: {p['description']}"]
        if p.get("modes") and len(p["modes"]) < len(SHADING_MODES):  # a pipeline without every mode says which
            lines.append(f"  modes: {', '.join(p['modes'])}")
        if p.get("file"):
            lines.append(f"  saved profile {p['file']}, on the {p['base']} profile")
            lines += [f"  evidence: {e.get('image', '?')} on {e.get('scene', '?')} ({e.get('shading', '?')}), "
                      f"max error {e.get('max_error', float('nan')):.3g}" for e in p.get("evidence", ())]
        if not p["conventions"]:
            lines.append("  every convention at its textbook value")
        rows = [(key, _shown(c["value"]), f"(textbook {_shown(c['textbook'])})" if c["differs"] else "(as the textbook)",
                 (c["source"] or "no source given") if c["differs"] else "")
                for key, c in p["conventions"].items()]
        widths = [max((len(r[i]) for r in rows), default=0) for i in range(3)]
        lines += ["  " + "  ".join(col.ljust(w) for col, w in zip(r, widths + [0])).rstrip() for r in rows]
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


def _shown(value) -> str:
    """A convention's value as a scene file would spell it (an unset integer: ``unset``)."""
    return "unset" if value is None else str(value)
