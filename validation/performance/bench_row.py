"""What the rows of ``shadecheck bench`` share (:mod:`.bench`, :mod:`.bench_usage`, :mod:`.bench_threejs`):
the row record, the benchmark scene and the median timer."""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field
from typing import Callable

from shadecheck.scenes.loader import loads_scene
from shadecheck.scenes.model import Scene


@dataclass
class Row:
    """One line of the table: ``value`` in ``unit`` against its target.

    ``met`` is None when the row could not be measured (``detail`` says why).
    """

    name: str
    value: float | None
    unit: str
    target: str
    met: bool | None
    detail: str
    data: dict = field(default_factory=dict)


REPEATS = 3

# One point light with shadows over a floor and two finely tessellated spheres (2 × 81 920 + 2 triangles).
BENCH_SCENE = """
name = "bench"
[camera]
position = [0.0, 1.6, 4.6]
look_at = [0.0, 0.6, 0.0]
fov = 40.0
width = {width}
height = {height}
[ambient]
intensity = 0.05
[materials.m]
ka = 0.2
kd = [0.6, 0.55, 0.5]
ks = 0.3
n = 24.0
[[objects]]
shape = "plane"
size = [10.0, 10.0]
material = "m"
[[objects]]
shape = "sphere"
radius = 0.8
subdivisions = {subdivisions}
material = "m"
translate = [-0.9, 0.8, 0.0]
[[objects]]
shape = "sphere"
radius = 0.8
subdivisions = {subdivisions}
material = "m"
translate = [0.9, 0.8, 0.0]
[[lights]]
type = "point"
position = [3.0, 5.0, 4.0]
intensity = 1.0
shadows = true
"""


def bench_scene(width: int, height: int, subdivisions: int, spheres: int = 2) -> Scene:
    """The benchmark scene; ``spheres = 1`` keeps only the first sphere (for the triangle sweep)."""
    text = BENCH_SCENE.format(width=width, height=height, subdivisions=subdivisions)
    if spheres == 1:
        head, _, tail = text.rpartition("[[objects]]\nshape = \"sphere\"")
        text = head + tail[tail.index("[[lights]]"):]
    return loads_scene(text, source="bench.toml")


def median_time(fn: Callable[[], object], repeats: int = REPEATS, warm: bool = True) -> tuple[float, object]:
    """Median wall-clock seconds of ``repeats`` calls (after one untimed warm-up call) and the last result."""
    if warm:
        fn()
    runs, out = [], None
    for _ in range(max(REPEATS, repeats)):
        t0 = time.perf_counter()
        out = fn()
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs), out
