"""The tiers stay what they say: a unit test cannot start a process, and a collection with a test in the
wrong tier is refused (tests/conftest.py, :func:`tests.support.tier_problems`)."""

from __future__ import annotations

import multiprocessing
import subprocess
import sys
from types import SimpleNamespace

import pytest

from tests.support import TESTS, tier_problems


def test_a_unit_test_cannot_start_a_subprocess():
    with pytest.raises(AssertionError, match="move it to tests/integration/"):
        subprocess.run([sys.executable, "-c", "pass"])


def test_a_unit_test_cannot_start_a_worker_process():
    with pytest.raises(AssertionError, match="started a process"):
        multiprocessing.get_context("spawn").Process(target=print).start()


def _item(path, *markers):
    return SimpleNamespace(path=TESTS / path, nodeid=f"tests/{path}::t",
                           iter_markers=lambda: [SimpleNamespace(name=m) for m in markers])


def test_a_marked_unit_test_and_an_unmarked_integration_module_are_refused():
    items = [_item("unit/test_a.py"), _item("unit/test_b.py", "subprocess", "parametrize"),
             _item("integration/test_c.py", "browser"), _item("integration/test_c.py"),
             _item("integration/test_d.py", "parametrize"), _item("test_e.py", "mitsuba")]
    assert tier_problems(items) == [
        "tests/unit/test_b.py::t: a unit test marked subprocess",
        "tests/integration/test_d.py: no test marked library, browser, mitsuba, subprocess, slow: "
        "it belongs in tests/unit/"]



def test_finding_a_shared_library_is_let_through():
    """ctypes' library search runs ldconfig: loading libEGL must still work in the fast tier."""
    import ctypes.util

    assert ctypes.util.find_library("c") is not None
