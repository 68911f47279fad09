"""numpy's OpenBLAS runs single-threaded in shadecheck's own processes (validation.parallel.blas says why)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from shadecheck.validation.parallel.blas import BLAS_ENVIRONMENT, environment

pytestmark = pytest.mark.subprocess

PROBE = """
import os, sys
from shadecheck.validation.cli import main as cli
cli.main(["scenes"])
import numpy
print("OPENBLAS_NUM_THREADS=" + str(os.environ.get("OPENBLAS_NUM_THREADS")), file=sys.stderr)
"""


def _blas_env_of_cli(extra: dict) -> str:
    env = {k: v for k, v in os.environ.items() if k not in BLAS_ENVIRONMENT} | extra
    r = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stderr.strip().splitlines()[-1]


def test_the_cli_sets_single_threaded_blas_before_numpy_loads_and_a_users_setting_wins():
    assert _blas_env_of_cli({}) == "OPENBLAS_NUM_THREADS=1"
    assert _blas_env_of_cli({"OPENBLAS_NUM_THREADS": "4"}) == "OPENBLAS_NUM_THREADS=4"


def _worker_env():
    return os.environ.get("OPENBLAS_NUM_THREADS")


def test_local_workers_run_blas_single_threaded():
    from shadecheck.validation.parallel.executors import Job, LocalExecutor

    with LocalExecutor(1, threads=1) as executor:
        (outcome,) = list(executor.run([Job("env", _worker_env, ())]))
    assert outcome.ok
    assert outcome.value == os.environ.get("OPENBLAS_NUM_THREADS", "1")


def test_environment_adds_only_what_is_unset_and_restores():
    os.environ.pop("SHADECHECK_TEST_VAR", None)
    os.environ["SHADECHECK_TEST_KEPT"] = "mine"
    try:
        with environment({"SHADECHECK_TEST_VAR": "1", "SHADECHECK_TEST_KEPT": "theirs"}):
            assert os.environ["SHADECHECK_TEST_VAR"] == "1" and os.environ["SHADECHECK_TEST_KEPT"] == "mine"
        assert "SHADECHECK_TEST_VAR" not in os.environ and os.environ["SHADECHECK_TEST_KEPT"] == "mine"
    finally:
        os.environ.pop("SHADECHECK_TEST_KEPT", None)
