"""The record of a cost sweep (``shadecheck cost``): each setting's time and error, and what follows
from them (convergence slopes, the Pareto frontier). Shared by the sweep (``cost.py``) and its plot
(``cost_plot.py``), below both.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

MIN_REPEATS = 3  # renders per setting; the median time is kept
EXACT_FLOOR = 1e-7  # where an error is exactly 0 the log-log plot shows it here, marked "exact"


@dataclass
class Measurement:
    """One setting of one method: its median time and its error.

    Attributes
    ----------
    knob, method : str
    setting : int or str, the knob's value
    samples : int or None, samples per pixel this setting spends (for convergence slopes)
    seconds : float, the median of ``runs``
    runs : list of float, wall-clock seconds of each render
    error : float, relative RMSE against ``reference``
    reference : str, the name of the reference (a key of :attr:`CostResult.references`)
    layer : str, the compared image layer
    """

    knob: str
    method: str
    setting: int | str
    samples: int | None
    seconds: float
    runs: list
    error: float
    reference: str
    layer: str


@dataclass
class CostResult:
    """A whole sweep: measurements, references, convergence slopes, the Pareto frontier."""

    scene: str
    width: int
    height: int
    quick: bool
    knobs: list
    measurements: list = field(default_factory=list)
    references: dict = field(default_factory=dict)  # name → {"description", "seconds"}
    notes: list = field(default_factory=list)
    plot_path: str | None = None
    json_path: str | None = None

    @property
    def slopes(self) -> dict:
        """Fitted d log(error) / d log(samples) of every sampled method (≥ 2 points with error > 0)."""
        out = {}
        for method in self.methods():
            pts = [(m.samples, m.error) for m in self.of(method) if m.samples and m.error > 0]
            if len(pts) >= 2 and len({s for s, _ in pts}) >= 2:
                x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
                out[method] = float(np.polyfit(x, y, 1)[0])
        return out

    def methods(self) -> list[str]:
        seen = []
        for m in self.measurements:
            if m.method not in seen:
                seen.append(m.method)
        return seen

    def of(self, method: str) -> list[Measurement]:
        return [m for m in self.measurements if m.method == method]

    def pareto(self) -> list[Measurement]:
        """The settings no other setting beats in both time and error, fastest first."""
        frontier, best = [], math.inf
        for m in sorted(self.measurements, key=lambda m: (m.seconds, m.error)):
            if m.error < best:
                frontier.append(m)
                best = m.error
        return frontier

    def analytic_below_sampled(self) -> bool | None:
        """Whether every analytic-estimator point has lower error than the sampled curve at its time.

        The sampled curve is interpolated in log–log space; points outside its time range
        are compared with its nearest end. None when either curve is missing.
        """
        a, s = self.of("raytrace analytic"), self.of("raytrace sampled")
        if not a or not s:
            return None
        s = sorted(s, key=lambda m: m.seconds)
        lt = np.log([m.seconds for m in s])
        le = np.log([max(m.error, EXACT_FLOOR) for m in s])
        return all(math.log(max(m.error, EXACT_FLOOR)) < np.interp(math.log(m.seconds), lt, le) for m in a)

    def to_dict(self) -> dict:
        return {
            "scene": self.scene, "width": self.width, "height": self.height, "quick": self.quick,
            "knobs": list(self.knobs), "error_metric": "relative RMSE: sqrt(mean((x - ref)^2)) / mean(ref)",
            "time_metric": f"median wall-clock seconds of >= {MIN_REPEATS} renders",
            "measurements": [asdict(m) for m in self.measurements],
            "references": self.references,
            "slopes": self.slopes,
            "pareto": [{"method": m.method, "setting": m.setting} for m in self.pareto()],
            "analytic_below_sampled": self.analytic_below_sampled(),
            "notes": list(self.notes), "plot": self.plot_path,
        }
