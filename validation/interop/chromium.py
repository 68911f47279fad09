"""One headless Chromium per process, driven by Playwright, shared by the browser engines (three.js, Babylon.js).

The browser starts on the first render and is reused by every later one. Each engine is a :class:`Site`
— its page and the folders it is served from — and gets one page of its own in that browser, which
loads its library once (each render makes its own WebGL context and reads its export from its own URL,
so nothing carries over between scenes). The browser is closed when the process exits — by ``atexit``
and, in a multiprocessing worker (which skips ``atexit``), by a multiprocessing finalizer — and
Playwright's driver ends it too when its parent dies. Playwright's synchronous API belongs to the
thread that started it, so a dedicated thread owns it and renders arrive through a queue from any
thread. Each render has a hard timeout: past it the browser is closed (the next render starts a new
one) and the render fails with the reason.

Pages are served to the browser by Playwright's request interception (``page.route``) from a site's
folders under one 127.0.0.1 origin: ``/page/`` (the engine's page), one folder per library
(``/three/``, ``/babylon/``) and ``/export/N/`` (the render's export); nothing listens on a port and
the page can reach nothing else.
"""

from __future__ import annotations

import atexit
import base64
import mimetypes
import os
import queue
import shutil
import subprocess
import threading
import time
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from shadecheck.shading.engine import RenderFailed as EngineRenderFailed

ORIGIN = "http://127.0.0.1"
CHROMIUM_ARGS = ("--no-sandbox", "--headless=new", "--use-angle=swiftshader", "--enable-unsafe-swiftshader")
DEFAULT_TIMEOUT = 120.0  # seconds a render may take, page start included
START_TIMEOUT = 60.0  # seconds the browser may take to start


class BrowserUnavailable(RuntimeError):
    """Why a browser engine cannot run here: one line naming what is missing."""


class RenderFailed(EngineRenderFailed):
    """The page could not render an export (its error, or the timeout)."""


@dataclass(frozen=True)
class Site:
    """One engine's page: ``name`` (its label in messages), ``roots`` (URL folder → a function giving the
    local folder, read at every request so environment overrides apply), ``missing`` (what this
    machine lacks for it beyond the browser, as one line, or None), ``page`` (the file in ``/page/``
    that ``/`` serves) and ``library`` (the library the page loads, in words, for a page that fails to start)."""

    name: str
    roots: tuple[tuple[str, Callable[[], Path]], ...]
    missing: Callable[[], str | None]
    page: str = "page.html"
    library: Callable[[], str] | None = None  # the library it loads, in words ("FOLDER three.js 0.171.0")


def chromium_path() -> str | None:
    """Chromium's executable: ``SHADECHECK_CHROMIUM``, else ``chromium`` or ``chromium-browser`` on PATH."""
    named = os.environ.get("SHADECHECK_CHROMIUM")
    if named:
        return named if os.path.isfile(named) and os.access(named, os.X_OK) else None
    return shutil.which("chromium") or shutil.which("chromium-browser")


def missing_browser() -> str | None:
    """What this machine lacks to drive a browser (None: nothing), as one line."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the Python package playwright is not installed (pip install playwright)"
    if chromium_path() is None:
        where = os.environ.get("SHADECHECK_CHROMIUM")
        return (f"SHADECHECK_CHROMIUM={where} is not an executable" if where else
                "no chromium on PATH (apt-get install chromium, or set SHADECHECK_CHROMIUM)")
    return None


def node_version() -> str | None:
    """``node --version`` where node is installed (npm needs it to install the libraries; rendering does not)."""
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

    def submit(self, site: Site, request: dict, export_dir: Path, timeout: float) -> dict:
        with self._lock:
            if self._thread is None or not self._thread.is_alive() or self._pid != os.getpid():
                self._pid = os.getpid()
                self._queue = queue.Queue()
                self._thread = threading.Thread(target=self._run, name="shadecheck-chromium", daemon=True)
                self._thread.start()
            future: Future = Future()
            self._queue.put((site, request, export_dir, timeout, future))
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

        playwright = browser = None
        pages: dict[str, _Page] = {}
        try:
            while True:
                item = self._queue.get()
                if item is None:
                    return
                site, request, export_dir, timeout, future = item
                try:
                    if browser is None or not browser.is_connected():
                        _close(browser)
                        pages = {}
                        if playwright is None:
                            playwright = sync_playwright().start()
                        browser = _launch(playwright, site)
                    page = pages.get(site.name)
                    if page is None or not page.alive():
                        page = pages[site.name] = _Page(browser, site)
                    future.set_result(page.render(request, export_dir, timeout))
                except BrowserUnavailable as exc:
                    future.set_exception(exc)
                except (RenderFailed, PlaywrightError) as exc:
                    # A timed-out or crashed page may leave a wedged browser: start the next render afresh.
                    _close(browser)
                    browser, pages = None, {}
                    future.set_exception(exc if isinstance(exc, RenderFailed) else
                                         RenderFailed(" ".join(str(exc).split())[:600]))
                except BaseException as exc:  # the caller must always get an answer
                    future.set_exception(exc)
        finally:
            _close(browser)
            if playwright is not None:
                try:
                    playwright.stop()
                except Exception:
                    pass


def _close(browser) -> None:
    if browser is not None:
        try:
            browser.close()
        except Exception:
            pass


def _launch(playwright, site: Site):
    from playwright.sync_api import Error as PlaywrightError

    reason = missing_browser() or site.missing()
    if reason is not None:
        raise BrowserUnavailable(reason)
    try:
        return playwright.chromium.launch(executable_path=chromium_path(), args=list(CHROMIUM_ARGS),
                                          timeout=START_TIMEOUT * 1000)
    except PlaywrightError as exc:
        raise BrowserUnavailable(f"chromium ({chromium_path()}) did not start: "
                                 + " ".join(str(exc).split())[:400]) from None


class _Page:
    """A site's one page, loaded once (its library's modules stay compiled between renders); each
    render gets its own WebGL context and its export its own URL prefix, so no cache or GL state
    carries over."""

    def __init__(self, browser, site: Site):
        self.browser, self.site = browser, site
        self.page = None
        self.count = 0
        self.export_dir: Path | None = None
        self.console: list[str] = []

    def alive(self) -> bool:
        return self.browser.is_connected() and (self.page is None or not self.page.is_closed())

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
        while True:  # in short waits: a page whose modules fail to load (a broken library) never gets ready
            try:
                page.wait_for_function("window.shadecheckReady === true",
                                       timeout=max(0.05, min(0.5, deadline - time.monotonic())) * 1000)
                break
            except PlaywrightTimeout:
                if errors:
                    where = f" (is {self.site.library()}?)" if self.site.library is not None else ""
                    raise RenderFailed(f"the {self.site.name} page failed to start{where}: "
                                       f"{' '.join(errors[0].split())[:300]}") from None
                if time.monotonic() >= deadline:
                    raise
        self.page = page

    def _serve(self, route) -> None:
        """``/page/``, the site's library folders, ``/export/N/`` from their folders; everything else is a 404."""
        url = route.request.url
        path = url[len(ORIGIN):].split("?", 1)[0].split("#", 1)[0] if url.startswith(ORIGIN + "/") else ""
        if path == "/":
            path = "/page/" + self.site.page
        parts = [p for p in path.split("/") if p]
        if len(parts) > 1 and parts[0] == "export" and parts[1] == str(self.count) and self.export_dir is not None:
            root, rest = self.export_dir, parts[2:]
        else:
            folder = dict(self.site.roots).get(parts[0]) if parts else None
            root, rest = (folder() if folder is not None else None), parts[1:]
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
            raise RenderFailed(f"the {self.site.name} page did not finish within {timeout:g} s"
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


def render(site: Site, request: dict, export_dir: Path, timeout: float = DEFAULT_TIMEOUT) -> dict:
    """Render the export in ``export_dir`` on ``site``'s page; the page's answer with ``pixels`` as bytes.

    Raises
    ------
    BrowserUnavailable
        Playwright, Chromium or the site's library is missing, or Chromium does not start.
    RenderFailed
        The page failed (its error) or took longer than ``timeout`` seconds.
    """
    reason = missing_browser() or site.missing()
    if reason is not None:
        raise BrowserUnavailable(reason)
    return _host.submit(site, request, Path(export_dir), timeout)


def close() -> None:
    """Close this process's browser (it starts again on the next render)."""
    _host.close()


atexit.register(close)
try:  # multiprocessing workers leave through os._exit, past atexit: their finalizers still run
    from multiprocessing import util as _mp_util

    _mp_util.Finalize(None, close, exitpriority=10)
except Exception:  # pragma: no cover - multiprocessing is always there on CPython
    pass
