"""Fixtures of both tiers (tests/unit and tests/integration): scenes from TOML text, and the one reference
store the library-wide runs share. Skips that SHADECHECK_REQUIRE_ALL=1 turns into failures live in
tests/support.py (``skip_optional``, ``need_gl``, …); they are importable from here too."""

from __future__ import annotations

import pytest

from shadecheck.scenes.loader import loads_scene
from tests.support import REQUIRE_ALL, skip_optional, tier_problems  # noqa: F401 (tests import them from here too)


@pytest.fixture
def scene_from_toml(tmp_path):
    """Build a Scene from TOML text; mesh paths resolve against ``tmp_path``."""

    def make(text: str, name: str = "test.toml"):
        return loads_scene(text, source=name, base=tmp_path)

    return make


@pytest.fixture
def scene_file(tmp_path):
    """Write TOML text to ``tmp_path/NAME`` and return the path."""

    def write(text: str, name: str = "scene.toml"):
        path = tmp_path / name
        path.write_text(text)
        return path

    return write


@pytest.fixture(scope="session")
def library_store(tmp_path_factory):
    """One reference store for every run over the whole built-in library (marker ``library``).

    The store keys each reference by scene, settings and conventions, so runs at the same size share
    what they can (the truth and the model references) and render only what they differ in.
    """
    return tmp_path_factory.mktemp("library-store")


def pytest_collection_modifyitems(config, items):
    """Keep the tiers honest (:func:`tests.support.tier_problems`): a collection that puts a test in the
    wrong tier stops with the list."""
    wrong = tier_problems(items)
    if wrong:
        raise pytest.UsageError("tests in the wrong tier:\n  " + "\n  ".join(wrong[:20]))
