"""The Babylon.js engine's page in the shared headless Chromium (:mod:`shadecheck.validation.interop.chromium`).

Served from ``/page/`` (this package's page) and ``/babylon/`` (the pinned ``node_modules/babylonjs``);
the page loads babylon.js once per process (4–10 s on SwiftShader) and renders each export on its own
Babylon engine and WebGL context. It shares the one browser with the three.js engine.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from shadecheck.validation.interop import chromium
from shadecheck.validation.interop.babylon.mapping import BABYLON_VERSION
from shadecheck.validation.interop.chromium import DEFAULT_TIMEOUT, BrowserUnavailable, RenderFailed  # noqa: F401

PAGE_DIR = Path(__file__).resolve().parent
# The checkout's root (package.json, node_modules/): validation/interop/babylon → three levels up.
REPOSITORY = PAGE_DIR.parents[2]


def babylon_dir() -> Path:
    """Where the pinned Babylon.js is: ``SHADECHECK_BABYLON_DIR``, else the checkout's ``node_modules/babylonjs``."""
    return Path(os.environ.get("SHADECHECK_BABYLON_DIR") or REPOSITORY / "node_modules" / "babylonjs")


def missing_babylon() -> str | None:
    """What this machine lacks of the pinned Babylon.js (None: nothing), as one line."""
    folder = babylon_dir()
    try:
        version = json.loads((folder / "package.json").read_text(encoding="utf-8")).get("version")
    except (OSError, ValueError):
        if (REPOSITORY / "package.json").is_file():
            return (f"Babylon.js {BABYLON_VERSION} is not installed at {folder} (run `npm ci` in {REPOSITORY}, which "
                    "needs apt-get install nodejs npm; or set SHADECHECK_BABYLON_DIR)")
        return (f"Babylon.js {BABYLON_VERSION} is not installed at {folder}: outside a checkout, `npm install "
                f"babylonjs@{BABYLON_VERSION}` somewhere and set SHADECHECK_BABYLON_DIR to its node_modules/babylonjs")
    if version != BABYLON_VERSION:
        return f"{folder} holds Babylon.js {version}, the engine is pinned to {BABYLON_VERSION} (run `npm ci`)"
    if not (folder / "babylon.js").is_file():
        return f"{folder} lacks babylon.js (run `npm ci` in {REPOSITORY})"
    return None


def missing() -> str | None:
    """What this machine lacks to run the engine (None: nothing), as one line."""
    return chromium.missing_browser() or missing_babylon()


SITE = chromium.Site("Babylon.js", (("page", lambda: PAGE_DIR), ("babylon", babylon_dir)), missing_babylon)


def render(export_dir: Path, mode: str, *, mistake: str | None = None, timeout: float = DEFAULT_TIMEOUT) -> dict:
    """Render the export in ``export_dir`` in ``mode``; the page's answer with ``pixels`` as bytes
    (float32 RGBA, rows top first).

    Raises
    ------
    BrowserUnavailable
        Playwright, Chromium or the pinned Babylon.js is missing, or Chromium does not start.
    RenderFailed
        The page failed (its error) or took longer than ``timeout`` seconds.
    """
    return chromium.render(SITE, {"mode": mode, "mistake": mistake}, Path(export_dir), timeout)


def close() -> None:
    """Close this process's browser (shared by the browser engines; it starts again on the next render)."""
    chromium.close()
