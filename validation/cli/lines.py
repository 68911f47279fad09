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
        print(f"  identify: {i['judged']} of at most {i['bound']} candidates judged "
              f"({i['identical_references']} identical to another, {i['references_rendered']} rendered, "
              f"{i['references_reused']} from the store) in {i['seconds']:.2f} s", file=sys.stderr)
