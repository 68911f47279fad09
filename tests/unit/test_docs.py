"""The documentation stays true to the code: docs/conventions.md is the registry as generated now,
every convention and profile is named there, the README stays short and keeps CI's test command, and
every link between the README and the docs this project writes lands on a file and a heading."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from shadecheck.scenes.conventions import CONVENTIONS, PROFILES
from shadecheck.validation import docs_conventions
from tests.support import ROOT

DOCS = ROOT / "docs"
# The pages written here (other docs/*.md come from other work and are checked by their own tests).
PAGES = ["guide.md", "reference.md", "design.md", "conventions.md"]


def test_the_conventions_page_is_current():
    """A convention or profile added or changed without regenerating the page fails here."""
    committed = (DOCS / "conventions.md").read_text(encoding="utf-8")
    fresh = docs_conventions.generate()
    assert committed == fresh, ("docs/conventions.md is stale: run "
                                "`python -m shadecheck.validation.docs_conventions > docs/conventions.md`")


def test_a_planted_convention_changes_the_page(monkeypatch):
    """The currency check can fail: one more convention makes a different page, naming it."""
    from shadecheck.scenes.conventions import Convention

    before = docs_conventions.generate()
    planted = Convention("planted_rule", ("off", "on"), "off", "a planted convention")
    monkeypatch.setitem(CONVENTIONS, planted.name, planted)
    after = docs_conventions.generate()
    assert after != before and "`planted_rule` | `--planted-rule` | `off`, `on`" in after


def test_the_page_names_every_convention_value_and_profile():
    text = (DOCS / "conventions.md").read_text(encoding="utf-8")
    for name, c in CONVENTIONS.items():
        row = next((line for line in text.splitlines() if line.startswith(f"| `{name}` | `{c.option}` |")), None)
        assert row is not None, name
        for value in c.choices:
            assert f"`{value}`" in row, (name, value)
    for name, p in PROFILES.items():
        assert f"### `{name}`" in text, name
        for key, value in p.conventions.items():
            assert f"| `{key}` | `{value}` |" in text, (name, key)


def test_the_readme_is_short_and_keeps_ci_s_test_command():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(readme.splitlines()) <= 300
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").strip().splitlines()[-1]
    assert ci == "SHADECHECK_REQUIRE_ALL=1 .venv/bin/python -m pytest -q"
    blocks = re.findall(r"```bash\n(.*?)\n```", readme, re.S)
    assert any(b.strip().endswith("&& " + ci) for b in blocks), "the README's test command is not .ci/run's"


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces as dashes."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower().replace("`", ""))
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    anchors, fence = set(), False
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            fence = not fence
        elif not fence and (m := re.match(r"#+ (.*)", line)):
            anchors.add(_slug(m.group(1)))
    return anchors


def _links(path: Path):
    text = re.sub(r"```.*?```", "", path.read_text(encoding="utf-8"), flags=re.S)
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if not re.match(r"[a-z]+:", target):
            yield target


@pytest.mark.parametrize("page", ["README.md"] + [f"docs/{p}" for p in PAGES])
def test_links_into_the_docs_land_on_a_heading(page):
    source = ROOT / page
    bad = []
    for target in _links(source):
        file, _, anchor = target.partition("#")
        dest = (source.parent / file).resolve() if file else source
        if dest.relative_to(ROOT).as_posix() not in ["README.md"] + [f"docs/{p}" for p in PAGES]:
            continue  # another work's page (docs/verdicts.md, …): not this test's business
        if not dest.is_file() or (anchor and anchor not in _anchors(dest)):
            bad.append(target)
    assert not bad, f"{page}: links to no file or heading: {bad}"


def test_a_planted_broken_anchor_is_found(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("# Title\n\nsee [here](#no-such-heading) and [there](#title)\n", encoding="utf-8")
    assert [t for t in _links(page) if t.partition("#")[2] not in _anchors(page)] == ["#no-such-heading"]
