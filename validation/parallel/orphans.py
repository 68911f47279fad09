"""Local worker processes die with the process that started them.

``kill -9`` of ``validate`` alone (what the OOM killer does) must not leave its forkserver, its
workers and the resource tracker running for good. Two guards, because either alone has a gap:

- every worker asks the kernel for SIGKILL when its parent (the forkserver) goes
  (``prctl(PR_SET_PDEATHSIG)``, Linux; nothing elsewhere), which works even while it holds the GIL;
- a daemon thread in the forkserver and in every worker polls ``os.getppid()`` and exits the
  process when its parent changed (the parent died and it was re-parented), portable.

The forkserver finds out that it is one through :data:`PARENT_ENV`, set to the starting process's
pid while it starts; importing this module (it is in the forkserver's preload list) then starts
its watch. The resource tracker ends by itself once every process holding its pipe is gone.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

PARENT_ENV = "SHADECHECK_POOL_PARENT"
POLL_SECONDS = 0.5
PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGKILL) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent exits (Linux); True when set."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def watch_parent(parent: int | None = None, interval: float = POLL_SECONDS) -> threading.Thread:
    """A daemon thread that ends this process at once (``os._exit``) when its parent is no longer
    ``parent`` (default: the current one)."""
    parent = os.getppid() if parent is None else parent

    def watch() -> None:
        while True:
            time.sleep(interval)
            if os.getppid() != parent:
                os._exit(1)

    thread = threading.Thread(target=watch, name="shadecheck-parent-watch", daemon=True)
    thread.start()
    return thread


def guard_worker() -> None:
    """Called first thing in each local worker."""
    parent = os.getppid()
    die_with_parent()
    if os.getppid() != parent:  # the parent went before the request took effect
        os._exit(1)
    watch_parent(parent)


def _guard_forkserver() -> None:
    pid = os.environ.get(PARENT_ENV)
    if pid and pid.isdigit() and int(pid) == os.getppid() and int(pid) != os.getpid():
        watch_parent(int(pid))


_guard_forkserver()
