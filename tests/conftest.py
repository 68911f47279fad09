"""Shared test helpers: scenes from TOML text, and skips that SHADECHECK_REQUIRE_ALL=1 turns into failures."""

from __future__ import annotations

import os

import pytest

from shadecheck.scenes.loader import loads_scene

REQUIRE_ALL = os.environ.get("SHADECHECK_REQUIRE_ALL") == "1"


def skip_optional(reason: str) -> None:
    """Skip a test whose optional system part is missing — or fail it under SHADECHECK_REQUIRE_ALL=1."""
    if REQUIRE_ALL:
        pytest.fail(f"SHADECHECK_REQUIRE_ALL=1 but: {reason}")
    pytest.skip(reason)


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
