"""``shadecheck doctor``: which optional parts work on this machine.

Each check is a function returning ``(ok, detail)``; optional modules add theirs to
``CHECKS``. A check never crashes the command: an exception becomes a failed line.
"""

from __future__ import annotations

import json
from typing import Callable

from shadecheck.validation.cli.commands import COMMANDS


def check_embree() -> tuple[bool, str]:
    import numpy as np
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene, np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32), np.array([[0, 1, 2]], np.int32))
    hit = scene.run(np.array([[0.2, 0.2, 1]], np.float32), np.array([[0, 0, -1]], np.float32))
    import embreex

    return bool(hit[0] == 0), f"embreex {getattr(embreex, '__version__', '?')}: a test ray hit its triangle"


def _optional(module: str, func: str) -> Callable[[], tuple[bool, str]]:
    def check():
        import importlib

        return getattr(importlib.import_module(module), func)()

    return check


CHECKS: dict[str, Callable[[], tuple[bool, str]]] = {
    "embree": check_embree,
    "opengl-egl": _optional("shadecheck.raster.gl_context", "probe"),
    "opengl-ff": _optional("shadecheck.raster.fixed_function", "probe"),
    "mitsuba": _optional("shadecheck.validation.groundtruth.mitsuba_variant", "probe"),
    "threejs": _optional("shadecheck.validation.interop.threejs.engine", "probe"),
}


def engine_checks() -> dict[str, dict]:
    """Every engine of the registry (built-in and ``shadecheck.engines`` plugins) and whether it imports."""
    from shadecheck.validation.engines import ORIGINS, EngineUnavailable, engine_names, resolve

    out = {}
    for name in engine_names():
        try:
            fn = resolve(name)
            ok, detail = True, f"{ORIGINS.get(name, '?')}: {getattr(fn, '__module__', '?')}.{getattr(fn, '__name__', '?')}"
        except EngineUnavailable as exc:
            ok, detail = False, f"{ORIGINS.get(name, '?')}: {exc}"
        out[name] = {"ok": ok, "detail": detail}
    return out


def run_checks() -> dict[str, dict]:
    out = {}
    for name, check in CHECKS.items():
        try:
            ok, detail = check()
        except Exception as exc:  # a probe's failure is information, not a crash
            ok, detail = False, f"{type(exc).__name__}: {exc}"
        out[name] = {"ok": bool(ok), "detail": detail}
    return out


def register(sub) -> None:
    p = sub.add_parser("doctor", help=COMMANDS["doctor"])
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    results = run_checks()
    engines = engine_checks()
    if args.json:
        print(json.dumps({**results, "engines": engines}, sort_keys=True))
    else:
        for name, r in results.items():
            print(f"{'ok  ' if r['ok'] else 'MISSING'} {name:<11} {r['detail']}")
        for name, r in engines.items():
            print(f"{'ok  ' if r['ok'] else 'MISSING'} engine {name:<10} {r['detail']}")
    return 0 if results["embree"]["ok"] else 1
