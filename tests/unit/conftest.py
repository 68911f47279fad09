"""The fast tier: no subprocess, no browser, no Mitsuba, no run over the whole library.

A unit test that starts a process (the CLI as a subprocess, a worker pool, Chromium through Playwright,
Mitsuba's variant probe) fails here, naming what it started: such a test belongs in tests/integration/.
One kind is let through: ctypes finding a shared library (``ctypes.util.find_library`` runs
``ldconfig -p``, as loading libEGL for the GL engine does once per process).
"""

from __future__ import annotations

import multiprocessing.process
import subprocess
import sys

import pytest


def _finding_a_library() -> bool:
    """Whether the caller is ctypes.util's library search (its ldconfig/gcc probes)."""
    frame = sys._getframe(2)
    while frame is not None:
        if frame.f_code.co_filename.replace("\\", "/").endswith("ctypes/util.py"):
            return True
        frame = frame.f_back
    return False


@pytest.fixture(autouse=True)
def no_processes(monkeypatch):
    popen_init = subprocess.Popen.__init__

    def popen(self, *args, **kwargs):
        if not _finding_a_library():
            raise AssertionError("a unit test started a subprocess: move it to tests/integration/ (marker subprocess)")
        popen_init(self, *args, **kwargs)

    def start(self):
        raise AssertionError("a unit test started a process: move it to tests/integration/ (marker subprocess)")

    monkeypatch.setattr(subprocess.Popen, "__init__", popen)
    monkeypatch.setattr(multiprocessing.process.BaseProcess, "start", start)
