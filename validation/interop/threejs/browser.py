"""One headless Chromium per process, driven by Playwright, that renders exports with the pinned three.js.

The browser starts on the first render and is reused by every later one, with one page that
loads three.js once (each render makes its own WebGL renderer and context and reads its export
from its own URL, so nothing carries over between scenes); it is closed when the process exits — by
``atexit`` and, in a multiprocessing worker (which skips ``atexit``), by a multiprocessing
finalizer — and Playwright's driver ends it too when its parent dies. Playwright's synchronous
API belongs to the thread that started it, so a dedicated thread owns it and renders arrive
through a queue from any thread. Each render has a hard timeout: past it the browser is closed
(the next render starts a new one) and the render fails with the reason.

Pages are served to the browser by Playwright's request interception (``page.route``) from
three folders under one 127.0.0.1 origin: ``/page/`` (this package's page), ``/three/`` (the
pinned ``node_modules/three``) and ``/export/`` (the render's export); nothing listens on a port
and the page can reach nothing else.
"""

from __future__ import annotations

import atexit
import base64
import json
import mimetypes
import os
import queue
import shutil
import subprocess
import threading
import time
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from pathlib import Path

from shadecheck.shading.engine import RenderFailed as EngineRenderFailed
from shadecheck.validation.interop.threejs.mapping import THREE_VERSION

PAGE_DIR = Path(__file__).resolve().parent
# The checkout's root (package.json, node_modules/): validation/interop/threejs → three levels up.
REPOSITORY = PAGE_DIR.parents[2]
ORIGIN = "http://127.0.0.1"
CHROMIUM_ARGS = ("--no-sandbox", "--headless=new", "--use-angle=swiftshader", "--enable-unsafe-swiftshader")
DEFAULT_TIMEOUT = 120.0  # seconds a render may take, page start included
START_TIMEOUT = 60.0  # seconds the browser may take to start


class BrowserUnavailable(RuntimeError):
    """Why the three.js engine cannot run here: one line naming what is missing."""


class RenderFailed(EngineRenderFailed):
    """The page could not render an export (its error, or the timeout)."""


def three_dir() -> Path:
    """Where the pinned three.js is: ``SHADECHECK_THREE_DIR``, else the checkout's ``node_modules/three``."""
    return Path(os.environ.get("SHADECHECK_THREE_DIR") or REPOSITORY / "node_modules" / "three")


def chromium_path() -> str | None:
    """Chromium's executable: ``SHADECHECK_CHROMIUM``, else ``chromium`` or ``chromium-browser`` on PATH."""
    named = os.environ.get("SHADECHECK_CHROMIUM")
    if named:
        return named if os.path.isfile(named) and os.access(named, os.X_OK) else None
    return shutil.which("chromium") or shutil.which("chromium-browser")


def missing() -> str | None:
    """What this machine lacks to run the engine (None: nothing), as one line."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the Python package playwright is not installed (pip install playwright)"
    chrome = chromium_path()
    if chrome is None:
        where = os.environ.get("SHADECHECK_CHROMIUM")
        return (f"SHADECHECK_CHROMIUM={where} is not an executable" if where else
                "no chromium on PATH (apt-get install chromium, or set SHADECHECK_CHROMIUM)")
    three = three_dir()
    try:
        version = json.loads((three / "package.json").read_text(encoding="utf-8")).get("version")
    except (OSError, ValueError):
        if (REPOSITORY / "package.json").is_file():
            return (f"three.js {THREE_VERSION} is not installed at {three} (run `npm ci` in {REPOSITORY}, which needs "
                    "apt-get install nodejs npm; or set SHADECHECK_THREE_DIR)")
        return (f"three.js {THREE_VERSION} is not installed at {three}: outside a checkout, `npm install "
                f"three@{THREE_VERSION}` somewhere and set SHADECHECK_THREE_DIR to its node_modules/three")
    if version != THREE_VERSION:
        return f"{three} holds three.js {version}, the engine is pinned to {THREE_VERSION} (run `npm ci`)"
    for part in ("build/three.module.js", "examples/jsm/materials/MeshGouraudMaterial.js",
                 "examples/jsm/loaders/PLYLoader.js"):
        if not (three / part).is_file():
            return f"{three} lacks {part} (run `npm ci` in {REPOSITORY})"
    return None


def node_version() -> str | None:
    """``node --version`` where node is installed (npm needs it to install three; rendering does not)."""
    node = shutil.which("node") or shutil.which("nodejs")
    if node is None:
        return None
    try:
        return subprocess.run([node, "--version"], capture_output=True, text=True, timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


CLOSE_WAIT = 2.0  # seconds the browser thread gets to close the browser at exit before it is killed


def _children() -> dict[int, list[int]]:
    """Parent pid → child pids of every process this user can see (from /proc; empty elsewhere)."""
    out: dict[int, list[int]] = {}
    for entry in os.listdir("/proc") if os.path.isdir("/proc") else ():
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as f:
                ppid = int(f.read().rsplit(b")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        out.setdefault(ppid, []).append(int(entry))
    return out


def kill_driver_tree() -> None:
    """SIGKILL Playwright's driver (this process's child running playwright) and everything under it, each
    browser by its process group (Playwright starts Chromium detached, in a group of its own)."""
    import signal

    children = _children()

    def cmdline(pid: int) -> bytes:
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                return f.read()
        except OSError:
            return b""

    drivers = [p for p in children.get(os.getpid(), []) if b"playwright" in cmdline(p)]
    own_group = os.getpgid(0)
    for driver in drivers:
        stack, tree = [driver], []
        while stack:
            pid = stack.pop()
            tree.append(pid)
            stack.extend(children.get(pid, []))
        for pid in reversed(tree):
            try:
                group = os.getpgid(pid)
                if group != own_group and group == pid:
                    os.killpg(group, signal.SIGKILL)
                else:
                    os.kill(pid, signal.SIGKILL)
            except OSError:  # gone already
                pass


class _Host:
    """The thread that owns Playwright and the browser (see the module docstring)."""

    def __init__(self):
        self._queue: queue.Queue = queue.Queue()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._pid = os.getpid()

    def submit(self, request: dict, export_dir: Path, timeout: float) -> dict:
        with self._lock:
            if self._thread is None or not self._thread.is_alive() or self._pid != os.getpid():
                self._pid = os.getpid()
                self._queue = queue.Queue()
                self._thread = threading.Thread(target=self._run, name="shadecheck-threejs", daemon=True)
                self._thread.start()
            future: Future = Future()
            self._queue.put((request, export_dir, timeout, future))
        # The page's own timeout fires first; this one guards against a stuck driver.
        limit = timeout + START_TIMEOUT + 30
        try:
            return future.result(timeout=limit)
        except FutureTimeout:
            raise RenderFailed(f"the browser did not answer within {limit:g} s") from None

    def close(self, wait: float = CLOSE_WAIT) -> None:
        """Ask the browser thread to close the browser and wait ``wait`` seconds at most; a thread still stuck
        then (a page that never answers) has its browser and driver killed, so Ctrl-C stops in seconds. Called
        from ``atexit`` and from the multiprocessing finalizer: the second call finds nothing left to wait for."""
        thread = self._thread
        if thread is not None and thread.is_alive() and self._pid == os.getpid():
            self._queue.put(None)
            thread.join(wait)
            if thread.is_alive():
                kill_driver_tree()
                thread.join(wait)
            self._thread = None

    def _run(self) -> None:
        from playwright.sync_api import Error as PlaywrightError
        from playwright.sync_api import sync_playwright

        playwright = session = None
        try:
            while True:
                item = self._queue.get()
                if item is None:
                    return
                request, export_dir, timeout, future = item
                try:
                    if session is None or not session.alive():
                        if session is not None:
                            session.close()
                        if playwright is None:
                            playwright = sync_playwright().start()
                        session = _Session(_launch(playwright))
                    future.set_result(session.render(request, export_dir, timeout))
                except BrowserUnavailable as exc:
                    future.set_exception(exc)
                except (RenderFailed, PlaywrightError) as exc:
                    # A timed-out or crashed page may leave a wedged browser: start the next render afresh.
                    if session is not None:
                        session.close()
                        session = None
                    future.set_exception(exc if isinstance(exc, RenderFailed) else
                                         RenderFailed(" ".join(str(exc).split())[:600]))
                except BaseException as exc:  # the caller must always get an answer
                    future.set_exception(exc)
        finally:
            if session is not None:
                session.close()
            if playwright is not None:
                try:
                    playwright.stop()
                except Exception:
                    pass


def _launch(playwright):
    from playwright.sync_api import Error as PlaywrightError

    reason = missing()
    if reason is not None:
        raise BrowserUnavailable(reason)
    try:
        return playwright.chromium.launch(executable_path=chromium_path(), args=list(CHROMIUM_ARGS),
                                          timeout=START_TIMEOUT * 1000)
    except PlaywrightError as exc:
        raise BrowserUnavailable(f"chromium ({chromium_path()}) did not start: "
                                 + " ".join(str(exc).split())[:400]) from None


class _Session:
    """The browser and its one page, loaded once (three.js's modules stay compiled between renders);
    each render gets its own WebGL renderer and its export its own URL prefix, so no cache or GL state
    carries over."""

    def __init__(self, browser):
        self.browser = browser
        self.page = None
        self.count = 0
        self.export_dir: Path | None = None
        self.console: list[str] = []

    def alive(self) -> bool:
        return self.browser.is_connected() and (self.page is None or not self.page.is_closed())

    def close(self) -> None:
        try:
            self.browser.close()
        except Exception:
            pass

    def _open(self, timeout: float) -> None:
        from playwright.sync_api import TimeoutError as PlaywrightTimeout

        errors: list[str] = []
        page = self.browser.new_page()
        page.on("console", lambda m: self.console.append(m.text) if m.type in ("error", "warning") else None)
        page.on("pageerror", lambda e: (self.console.append(str(e)), errors.append(str(e))))
        page.route("**/*", self._serve)
        page.set_default_timeout(timeout * 1000)
        page.goto(ORIGIN + "/", wait_until="load")
        deadline = time.monotonic() + timeout
        while True:  # in short waits: a page whose modules fail to load (a broken three.js) never gets ready
            try:
                page.wait_for_function("window.shadecheckReady === true",
                                       timeout=max(0.05, min(0.5, deadline - time.monotonic())) * 1000)
                break
            except PlaywrightTimeout:
                if errors:
                    raise RenderFailed(f"the three.js page failed to start (is {three_dir()} three.js "
                                       f"{THREE_VERSION}?): {' '.join(errors[0].split())[:300]}") from None
                if time.monotonic() >= deadline:
                    raise
        self.page = page

    def _serve(self, route) -> None:
        """``/page/``, ``/three/``, ``/export/N/`` from their folders; everything else is a 404."""
        url = route.request.url
        path = url[len(ORIGIN):].split("?", 1)[0].split("#", 1)[0] if url.startswith(ORIGIN + "/") else ""
        if path == "/":
            path = "/page/page.html"
        parts = [p for p in path.split("/") if p]
        roots = {"page": PAGE_DIR, "three": three_dir()}
        if len(parts) > 1 and parts[0] == "export" and parts[1] == str(self.count) and self.export_dir is not None:
            root, rest = self.export_dir, parts[2:]
        else:
            root, rest = (roots.get(parts[0]), parts[1:]) if parts else (None, [])
        file = root.joinpath(*rest) if root is not None and not any(p in ("..", ".") for p in rest) else None
        if file is None or not file.is_file():
            route.fulfill(status=404, body="not found")
            return
        kind = "text/javascript" if file.suffix == ".js" else mimetypes.guess_type(file.name)[0] or "application/octet-stream"
        route.fulfill(status=200, body=file.read_bytes(), headers={"Content-Type": kind, "Cache-Control": "no-store"})

    def render(self, request: dict, export_dir: Path, timeout: float) -> dict:
        from playwright.sync_api import TimeoutError as PlaywrightTimeout

        t0 = time.perf_counter()
        self.count += 1
        self.export_dir = export_dir
        self.console = []
        request = {**request, "export": f"/export/{self.count}/"}
        try:
            if self.page is None:
                self._open(timeout)
            t1 = time.perf_counter()
            self.page.evaluate("(r) => { window.shadecheckResult = null; "
                               "window.shadecheckRender(r).then((x) => { window.shadecheckResult = x; }); }", request)
            # Waiting in the driver, so the timeout holds even when the page's own thread is stuck.
            remaining = max(1.0, timeout - (time.perf_counter() - t0))
            self.page.wait_for_function("window.shadecheckResult !== null", timeout=remaining * 1000, polling=20)
            result = self.page.evaluate("window.shadecheckResult")
            t2 = time.perf_counter()
        except PlaywrightTimeout:
            raise RenderFailed(f"the three.js page did not finish within {timeout:g} s"
                               + (f"; console: {' | '.join(self.console)[:400]}" if self.console else "")) from None
        finally:
            self.export_dir = None
        if not result.get("ok"):
            raise RenderFailed(result.get("error", "unknown error") + (f"; console: {' | '.join(self.console)[:400]}"
                                                                      if self.console else ""))
        result["pixels"] = base64.b64decode(result["pixels"])
        result["console"] = list(self.console)
        result["seconds"] = {**result.get("seconds", {}), "page_start": t1 - t0, "page": t2 - t1}
        return result


_host = _Host()


def render(export_dir: Path, mode: str, *, mistake: str | None = None, timeout: float = DEFAULT_TIMEOUT) -> dict:
    """Render the export in ``export_dir`` in ``mode``; the page's answer with ``pixels`` as bytes
    (float32 RGBA, rows top first).

    Raises
    ------
    BrowserUnavailable
        Playwright, Chromium or the pinned three.js is missing, or Chromium does not start.
    RenderFailed
        The page failed (its error) or took longer than ``timeout`` seconds.
    """
    reason = missing()
    if reason is not None:
        raise BrowserUnavailable(reason)
    return _host.submit({"mode": mode, "mistake": mistake}, Path(export_dir), timeout)


def close() -> None:
    """Close this process's browser (it starts again on the next render)."""
    _host.close()


atexit.register(close)
try:  # multiprocessing workers leave through os._exit, past atexit: their finalizers still run
    from multiprocessing import util as _mp_util

    _mp_util.Finalize(None, close, exitpriority=10)
except Exception:  # pragma: no cover - multiprocessing is always there on CPython
    pass
