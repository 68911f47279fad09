"""The fast tier: no subprocess, no browser, no Mitsuba, no run over the whole library.

A unit test that starts a process (the CLI as a subprocess, a worker pool, Chromium through Playwright,
Mitsuba's variant probe) fails here, naming what it started: such a test belongs in tests/integration/.
"""

from __future__ import annotations

import multiprocessing.process
import subprocess

import pytest


@pytest.fixture(autouse=True)
def no_processes(monkeypatch):
    def refuse(what):
        def start(*args, **kwargs):
            raise AssertionError(f"a unit test started {what}: move it to tests/integration/ (marker subprocess)")
        return start

    monkeypatch.setattr(subprocess.Popen, "__init__", refuse("a subprocess"))
    monkeypatch.setattr(multiprocessing.process.BaseProcess, "start", refuse("a process"))
