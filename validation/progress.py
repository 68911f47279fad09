"""Progress bars on stderr (tqdm), so that ``--json`` output on stdout stays clean."""

from __future__ import annotations

import sys
from contextlib import contextmanager


@contextmanager
def progress_bar(total: int, description: str, enabled: bool = True):
    """Yield a callable ``advance(n)``; shows a bar on stderr when it is a terminal or forced."""
    from tqdm import tqdm

    bar = tqdm(total=total, desc=description, unit="px", unit_scale=True, leave=False,
               file=sys.stderr, disable=not enabled or not sys.stderr.isatty())
    try:
        yield bar.update
    finally:
        bar.close()
