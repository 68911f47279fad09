"""``shadecheck bench`` rows for where users wait: the CLI's start-up, and how much of a validation
goes into comparing rather than rendering.

Each is a ratio within one run, like every other row (:mod:`.bench`).
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from shadecheck.validation.performance.bench_row import Row

# A scene the loader rejects at its first field: the exit every typo pays.
BAD_SCENE = '[camera]\nposition = [0, 0, 1]\nlook_at = [0, 0, 0]\nfov = -3\n'


def _process_seconds(argv: list[str], repeats: int) -> list[float]:
    """Median wall time of each command line, run in turns (A B C A B C …) after one untimed run each."""
    runs: list[list[float]] = [[] for _ in argv]
    for rep in range(repeats + 1):
        for cmd, out in zip(argv, runs):
            t0 = time.perf_counter()
            subprocess.run(cmd, capture_output=True, timeout=120)
            if rep:  # the first round only warms the page cache
                out.append(time.perf_counter() - t0)
    return [statistics.median(r) for r in runs]


def row_startup(quick: bool):
    """``shadecheck --help`` and a bad-input exit against a bare ``python -c "import numpy"``."""
    repeats = 3 if quick else 7
    with tempfile.TemporaryDirectory(prefix="shadecheck-bench-") as folder:
        bad = Path(folder) / "bad.toml"
        bad.write_text(BAD_SCENE)
        numpy, helped, refused = _process_seconds([
            [sys.executable, "-c", "import numpy"],
            [sys.executable, "-m", "shadecheck", "--help"],
            [sys.executable, "-m", "shadecheck", "render", str(bad), "-o", str(Path(folder) / "x.png")]], repeats)
    ratio = max(helped, refused) / numpy
    detail = (f"median of {repeats} runs each, in turns: python -c 'import numpy' {numpy:.3f} s, shadecheck --help "
              f"{helped:.3f} s ({helped / numpy:.2f}x), a bad scene file's exit {refused:.3f} s "
              f"({refused / numpy:.2f}x); only the named subcommand's module is imported")
    return Row("start-up: --help and a bad-input exit / python -c 'import numpy'", ratio, "x", "<= 3",
               ratio <= 3, detail, {"numpy_s": numpy, "help_s": helped, "bad_input_s": refused})


def comparing_share(results) -> tuple[float, dict]:
    """The share of the tasks' time spent comparing, and every step's seconds summed over the tasks."""
    steps: dict[str, float] = {}
    for r in results:
        for name, seconds in r.timings.items():
            steps[name] = steps.get(name, 0.0) + seconds
    total = steps.get("total", 0.0)
    return (steps.get("compare", 0.0) / total if total else float("nan")), steps


def row_validate_compare(quick: bool):
    """How much of validate's worker time is comparing: the built-in library, every available rasterizer
    and mode, in this process (so every second is a worker's), first with an empty store (references,
    approximations and their FLIPs computed) and then again with the store that run left (the next run)."""
    from shadecheck.scenes.loader import builtin_names
    from shadecheck.validation.engines import DEFAULT_ENGINES, engine_names
    from shadecheck.validation.suite.runner import SuiteOptions, make_tasks, run_suite

    engines = [e for e in DEFAULT_ENGINES if e in engine_names()]
    scenes = ["spheres", "lowpoly"] if quick else builtin_names()
    tasks = make_tasks(scenes, engines, overrides={"width": 64, "height": 48} if quick else None)
    with tempfile.TemporaryDirectory(prefix="shadecheck-bench-") as store:
        options = SuiteOptions(store=store)
        first = run_suite(tasks, options, show_progress=False)
        again = run_suite(tasks, options, show_progress=False)
    runs = {"empty store": comparing_share(first), "store filled": comparing_share(again)}
    unavailable = sum(r.status == "unavailable" for r in first)
    worst = max(share for share, _ in runs.values())
    parts = []
    for label, (share, steps) in runs.items():
        parts.append(f"{label}: comparing {steps.get('compare', 0):.2f} s of {steps.get('total', 0):.2f} s "
                     f"({100 * share:.0f} %; test renders {steps.get('test_render', 0):.2f} s, references "
                     f"{steps.get('references', 0):.2f} s)")
    detail = (f"{len(tasks)} comparisons ({', '.join(engines)} × flat, gouraud, phong on "
              f"{len(scenes)} scenes{', 64x48' if quick else ''}), --flip auto, in this process: " + "; ".join(parts)
              + (f"; {unavailable} unavailable" if unavailable else ""))
    return Row("validate: comparing's share of the worker time", 100 * worst, "%", "<= 50", worst <= 0.5, detail,
               {label: {"share": share, "seconds": steps} for label, (share, steps) in runs.items()})
