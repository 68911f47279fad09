"""How many threads numpy's BLAS may start: one.

OpenBLAS starts one thread per core and keeps them spinning for a while after every call. This
project's BLAS calls are (N, 3) × (3, 3) transforms that gain nothing from threads, while the
spinning thread took a whole core from the renderer and from FLIP (two validation workers on two
cores ran no faster than one). OpenBLAS reads the setting when numpy loads, so it is set before
that: by the CLI (``cli.main``) for its own process and by the process pool for the forkserver
its workers come from. An explicit setting by the user always wins. Kept apart from the
executors so that the CLI can import it without their start-up cost.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from typing import Mapping

BLAS_ENVIRONMENT = {"OPENBLAS_NUM_THREADS": "1"}


def single_threaded_blas() -> None:
    """Set :data:`BLAS_ENVIRONMENT` in ``os.environ`` where unset (before numpy loads, to take effect)."""
    for name, value in BLAS_ENVIRONMENT.items():
        os.environ.setdefault(name, value)


@contextmanager
def environment(values: Mapping[str, str]):
    """``os.environ`` with ``values`` added where unset, for the duration of the block."""
    added = [k for k in values if k not in os.environ]
    os.environ.update({k: values[k] for k in added})
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)
