"""What tests in both tiers share: paths, skips that SHADECHECK_REQUIRE_ALL=1 turns into failures, the GL
probes, the command line run in this process, and scenes — the shared ones in ``tests/scenes/*.toml`` and
the one-triangle mesh whose every pixel the convention tests compute in closed form.

Import it as ``from tests.support import …`` from anywhere under ``tests/`` (unit or integration).
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import os
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent  # the checkout
DATA = TESTS / "data"  # mini.toml and other small inputs
SCENES = TESTS / "scenes"  # the scenes several test files share

REQUIRE_ALL = os.environ.get("SHADECHECK_REQUIRE_ALL") == "1"


def skip_optional(reason: str) -> None:
    """Skip a test whose optional system part is missing — or fail it under SHADECHECK_REQUIRE_ALL=1."""
    if REQUIRE_ALL:
        pytest.fail(f"SHADECHECK_REQUIRE_ALL=1 but: {reason}")
    pytest.skip(reason)


def need_gl() -> None:
    """Skip (or fail, under SHADECHECK_REQUIRE_ALL=1) unless a headless OpenGL core context works here."""
    from shadecheck.raster import gl_context

    ok, detail = gl_context.probe()
    if not ok:
        skip_optional(f"no headless OpenGL (EGL) context: {detail}")


def need_fixed_function():
    """The fixed-function engine's module, once its compatibility-profile context works (else skip)."""
    from shadecheck.raster import fixed_function

    ok, detail = fixed_function.probe()
    if not ok:
        skip_optional(f"no compatibility-profile OpenGL (EGL) context: {detail}")
    return fixed_function


def need_raster() -> None:
    """Skip unless the software rasterizer is installed (an install may leave it out)."""
    try:
        importlib.import_module("shadecheck.raster.software")
    except ModuleNotFoundError as exc:
        skip_optional(f"the software rasterizer is not installed: {exc}")


def cli(capsys, *args) -> tuple[int, str, str]:
    """``shadecheck ARGS`` in this process: (exit status, stdout, stderr)."""
    from shadecheck.validation.cli.main import main

    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def scene_text(name: str) -> str:
    """The TOML text of the shared scene ``tests/scenes/NAME.toml``."""
    return (SCENES / f"{name}.toml").read_text(encoding="utf-8")


def with_object_lines(text: str, line: str) -> str:
    """``text`` with ``line`` (e.g. ``normals = "flat"``) added to every ``[[objects]]`` table; "" leaves it as is."""
    if not line:
        return text
    out = []
    for row in text.splitlines(keepends=True):
        out.append(row)
        if row.startswith("[[objects]]"):
            out.append(line + "\n")
    return "".join(out)


# ---- the one triangle: three vertex normals, N·L ≈ 1, 0.43, 0.03 under the convention tests' light ----------

VERTICES = np.array([[-2.2, -1.4, -1.0], [2.0, -1.6, 1.6], [0.3, 1.7, -3.5]])
NORMALS = np.array([[0.3, 0.4, 0.87], [0.9, -0.3, 0.3], [-0.8, -0.3, 0.5]])
NORMALS = NORMALS / np.linalg.norm(NORMALS, axis=1, keepdims=True)

# The triangle as an ASCII PLY with its vertex normals (scenes load it as ``path = "tri.ply"``).
PLY = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n" \
      "property float nx\nproperty float ny\nproperty float nz\nelement face 1\n" \
      "property list uchar int vertex_indices\nend_header\n" + "".join(
          " ".join(f"{c:.9g}" for c in (*v, *n)) + "\n" for v, n in zip(VERTICES, NORMALS)) + "3 0 1 2\n"


def camera_frame(scene):
    """Eye (3,), forward, right and true up (3,) each, and tan(fov/2) of ``scene``'s camera, in float64."""
    cam = scene.camera
    eye = np.array(cam.position, float)
    f = np.array(cam.look_at, float) - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, cam.up)
    r /= np.linalg.norm(r)
    return eye, f, r, np.cross(r, f), math.tan(math.radians(cam.fov) / 2)


def weights(scene):
    """Perspective and screen weights (H, W, 3) of every pixel centre on :data:`VERTICES`, and a mask of
    centres at least 1.5 pixels inside the triangle."""
    cam = scene.camera
    eye, f, r, u, tan = camera_frame(scene)
    j, i = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
    x = (2 * j / cam.width - 1) * tan * cam.width / cam.height
    y = (1 - 2 * i / cam.height) * tan
    d = f + x[..., None] * r + y[..., None] * u
    a, b, c = VERTICES
    n = np.cross(b - a, c - a)
    t = ((a - eye) @ n) / (d @ n)
    p = eye + t[..., None] * d
    area = n @ n

    def bary(q):
        return np.stack([np.cross(c - b, q - b) @ n, np.cross(a - c, q - c) @ n, np.cross(b - a, q - a) @ n],
                        -1) / area

    perspective = bary(p)
    # Screen: the vertices projected with the same convention, 2-D barycentrics of the centre.
    rel = VERTICES - eye
    px = ((rel @ r) / (rel @ f) / (tan * cam.width / cam.height) + 1) * cam.width / 2
    py = (1 - (rel @ u) / (rel @ f) / tan) * cam.height / 2
    (x0, x1, x2), (y0, y1, y2) = px, py
    det = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    l1 = ((j - x0) * (y2 - y0) - (x2 - x0) * (i - y0)) / det
    l2 = ((x1 - x0) * (i - y0) - (j - x0) * (y1 - y0)) / det
    screen = np.stack([1 - l1 - l2, l1, l2], -1)
    # Distance in pixels to the nearest edge line, from the screen weights and the edge heights.
    heights = [abs(det) / math.hypot(px[(k + 2) % 3] - px[(k + 1) % 3], py[(k + 2) % 3] - py[(k + 1) % 3])
               for k in range(3)]
    inside = np.min(screen * np.array(heights), axis=-1) > 1.5
    assert inside.sum() > 300
    return perspective, screen, inside, p




# ---- renders that must be bit-identical (tiles, workers, thread counts) ----------------------------------

RENDER_LAYERS = ("beauty", "ambient", "diffuse", "specular", "alpha")
# Stats that are counts (identical by construction); timings and the thread count are not.
RENDER_COUNTS = ("primary_rays", "hits", "shadow_rays", "shadow_rays_per_light", "light_samples_per_hit",
                 "triangles", "chunks")


def assert_same_render(whole, tiled):
    for name in RENDER_LAYERS:
        a, b = whole.image.layer(name), tiled.image.layer(name)
        assert a.dtype == b.dtype == np.float32 and a.shape == b.shape
        # Bit-identical, not close: compare the raw bytes (NaN-safe, −0.0 vs 0.0 counts).
        assert a.tobytes() == b.tobytes(), name
    for key in RENDER_COUNTS:
        assert whole.stats[key] == tiled.stats[key], key
    assert whole.plan == tiled.plan and whole.settings == tiled.settings and whole.notes == tiled.notes
    assert (whole.scene, whole.scene_hash, whole.engine) == (tiled.scene, tiled.scene_hash, tiled.engine)


# ---- scene builders ---------------------------------------------------------------------------------

def with_profile(scene, profile: str):
    """The scene under ``[raster] profile`` (the model's field where it exists; set directly otherwise)."""
    try:
        return scene.with_overrides(raster={"profile": profile})
    except Exception:
        raster = dataclasses.replace(scene.raster)
        object.__setattr__(raster, "profile", profile)
        return dataclasses.replace(scene, raster=raster)


def with_range(scene, index: int, value: float):
    """The scene with point light ``index`` given a ``range`` (the model's field where it exists)."""
    light = dataclasses.replace(scene.lights[index])
    object.__setattr__(light, "range", value)
    lights = list(scene.lights)
    lights[index] = light
    return dataclasses.replace(scene, lights=tuple(lights))


# ---- the tiers ------------------------------------------------------------------------------------------

# What puts a test in tests/integration/ (registered in pyproject.toml); tests/unit/ holds none of them.
TIER_MARKERS = ("library", "browser", "mitsuba", "subprocess", "slow")


def tier_problems(items, tests: Path = TESTS) -> list[str]:
    """What is in the wrong tier among collected pytest ``items``: a test under ``tests/unit/`` that carries
    a tier marker, and a module under ``tests/integration/`` none of whose tests carries one (it belongs in
    the fast tier). Items outside ``tests`` (a pytester run's own) are ignored."""
    wrong, marked_modules, integration_modules = [], set(), set()
    for item in items:
        try:
            tier = Path(item.path).resolve().relative_to(tests).parts[0]
        except ValueError:
            continue
        marked = {m.name for m in item.iter_markers()} & set(TIER_MARKERS)
        if tier == "unit" and marked:
            wrong.append(f"{item.nodeid}: a unit test marked {', '.join(sorted(marked))}")
        elif tier == "integration":
            integration_modules.add(Path(item.path))
            if marked:
                marked_modules.add(Path(item.path))
    wrong += [f"{path.relative_to(tests.parent)}: no test marked {', '.join(TIER_MARKERS)}: it belongs in tests/unit/"
              for path in sorted(integration_modules - marked_modules)]
    return wrong
