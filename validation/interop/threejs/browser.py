"""The three.js engine's page in the shared headless Chromium (:mod:`shadecheck.validation.interop.chromium`).

Served from ``/page/`` (the page's folder: this package's page, or another a caller names, e.g. the
tests' literal page) and ``/three/`` (the pinned ``node_modules/three``); each page loads three.js once
per process and renders each export on its own WebGL renderer and context.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from shadecheck.validation.interop import chromium
from shadecheck.validation.interop.chromium import (  # noqa: F401  (the engine's names for them)
    DEFAULT_TIMEOUT, BrowserUnavailable, RenderFailed, chromium_path, node_version)
from shadecheck.validation.interop.threejs.mapping import THREE_VERSION

PAGE_DIR = Path(__file__).resolve().parent
PAGE = PAGE_DIR / "page.html"  # the engine's page (render.js)
# The checkout's root (package.json, node_modules/): validation/interop/threejs → three levels up.
REPOSITORY = PAGE_DIR.parents[2]


def three_dir() -> Path:
    """Where the pinned three.js is: ``SHADECHECK_THREE_DIR``, else the checkout's ``node_modules/three``."""
    return Path(os.environ.get("SHADECHECK_THREE_DIR") or REPOSITORY / "node_modules" / "three")


def missing_three() -> str | None:
    """What this machine lacks of the pinned three.js (None: nothing), as one line."""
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


def missing() -> str | None:
    """What this machine lacks to run the engine (None: nothing), as one line."""
    return chromium.missing_browser() or missing_three()


def _library() -> str:
    return f"{three_dir()} three.js {THREE_VERSION}"


SITE = chromium.Site("three.js", (("page", lambda: PAGE_DIR), ("three", three_dir)), missing_three,
                     library=_library)


def site_of(page: Path) -> chromium.Site:
    """The site of another page that renders with the pinned three.js (its folder served as ``/page/``)."""
    page = Path(page).resolve()
    if page == PAGE:
        return SITE
    return chromium.Site(f"three.js page {page}", (("page", lambda: page.parent), ("three", three_dir)),
                         missing_three, page=page.name, library=_library)


def render(export_dir: Path, mode: str, *, mistake: str | None = None, timeout: float = DEFAULT_TIMEOUT,
           page: Path | None = None, inspect: bool = False) -> dict:
    """Render the export in ``export_dir`` in ``mode``; the page's answer with ``pixels`` as bytes
    (float32 RGBA, rows top first).

    ``page`` renders with another page (it must answer the host's protocol: ``window.shadecheckReady``
    once loaded, ``window.shadecheckRender(request)`` → ``{ok, pixels, …}``); ``inspect`` asks the
    engine's page for every property it set that differs from three.js's defaults (``differences``).

    Raises
    ------
    BrowserUnavailable
        Playwright, Chromium or the pinned three.js is missing, or Chromium does not start.
    RenderFailed
        The page failed (its error) or took longer than ``timeout`` seconds.
    """
    site = SITE if page is None else site_of(page)
    return chromium.render(site, {"mode": mode, "mistake": mistake, "inspect": inspect}, Path(export_dir), timeout)


def close() -> None:
    """Close this process's browser (shared by the browser engines; it starts again on the next render)."""
    chromium.close()
