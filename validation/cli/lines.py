"""How one comparison reads on the console: ``validate``'s and ``compare``'s shared lines."""

from __future__ import annotations

import sys


def result_line(r) -> str:
    """``STATUS  scene  engine  mode  message`` of a :class:`TaskResult`."""
    t = r.task
    head = f"{r.status.upper():<11} {r.scene_name or t.scene:<10} {t.engine:<8} {t.shading or '-':<8}"
    return f"{head} {r.message}"


def print_matches(comparison) -> None:
    """The model references a failing image matches (stdout), and what the search cost (stderr)."""
    for m in comparison.matches or ():
        verdict = "passes" if m["passed"] else "fails"
        print(f"  {m['name']}: max error {m['max_error']:.3g}, {m['percent_over_fail']:.3g} % over fail, {verdict}"
              f" — {m['explanation']}")
    if comparison.identification:
        i = comparison.identification
        if i.get("ambiguity"):
            print(f"  undetermined: {i['ambiguity']}")
        stopped = f"; {i['stopped']}" if i.get("stopped") else ""
        print(f"  identify: {i['judged']} of at most {i['bound']} candidates judged "
              f"({i['identical_references']} identical to another, {i['references_rendered']} rendered, "
              f"{i['references_reused']} from the store, {i.get('greedy_steps', 0)} greedy steps) in "
              f"{i['seconds']:.2f} s{stopped}", file=sys.stderr)


def print_fingerprint(comparison, images, scene, kept: list[str] = ()) -> None:
    """The best passing candidate's fingerprint — every convention that differs — and the command that judges
    the images as they are (stdout; ``kept``: the options given that it keeps, such as ``--width 64``); nothing
    when no candidate passes."""
    import shlex

    best = next((m for m in comparison.matches or () if m["passed"] and m.get("fingerprint")), None)
    if best is None:
        return
    fp = best["fingerprint"]
    differs = ", ".join(f"{k} = {v['value']} (stated {v['stated']})" for k, v in fp["differs"].items())
    print(f"  fingerprint: {differs}; closest profile {fp['profile']}"
          + (f" with {', '.join(f'{k} = {v}' for k, v in fp['overrides'].items())}" if fp["overrides"] else ""))
    if best.get("encoding") and "--encoding" in kept:  # the fingerprint's encoding replaces the one given
        at = list(kept).index("--encoding")
        kept = list(kept[:at]) + list(kept[at + 2:])
    command = ["shadecheck", "compare", *map(str, images), str(scene), *kept]
    print(f"  judge it with: {shlex.join(command)} {fp['options']}")
