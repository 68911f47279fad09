"""``validate --turntable N``: the transformation dependence of the shading modes.

The lecture: Gouraud and Phong shading are view- and transformation-dependent, with small
artifacts during animation. Frame k of N turns every object by 360°·k/N about the vertical
through its own centre (camera and lights fixed) and runs the same comparisons. Per frame and
(engine, mode) this records the implementation error (against the model-matched reference: a
correct rasterizer stays at rounding level in every frame) and the approximation error (against
the truth), and their frame-to-frame change: the RMSE between consecutive frames' error images
(test − reference). A mode whose approximation depends on how the triangles lie — screen-space
interpolation above all — shows it there as "swimming", where perspective-correct Phong shows
none.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from shadecheck.validation.suite.runner import Task, TaskResult


def frame_angles(frames: int) -> list[float]:
    """The turn of each frame in degrees: 0, 360/N, …"""
    return [360.0 * k / frames for k in range(frames)]


def turntable_tasks(tasks: list[Task], frames: int) -> list[Task]:
    """Frames 1 … N − 1 of every task (frame 0 is the task itself)."""
    out = []
    for angle in frame_angles(frames)[1:]:
        for t in tasks:
            over = tuple(sorted(dict(t.overrides, turntable=angle).items()))
            out.append(Task(t.scene, t.engine, t.shading, over))
    return out


def frame_of(task: Task) -> float:
    return float(dict(task.overrides).get("turntable", 0.0))


@dataclass
class TurntableSeries:
    """One (scene, engine, mode) over the frames.

    Attributes
    ----------
    angles : degrees of each frame
    status : each frame's status (pass, fail, …)
    implementation, approximation : RMSE of each frame against the model-matched reference and the truth
    implementation_change, approximation_change : RMSE between frame k's and frame k − 1's error images
        (k ≥ 1), wrapping round from the last frame to the first
    """

    scene: str
    engine: str
    shading: str | None
    angles: list[float]
    status: list[str]
    implementation: list[float | None]
    approximation: list[float | None]
    implementation_change: list[float | None] = field(default_factory=list)
    approximation_change: list[float | None] = field(default_factory=list)

    @property
    def label(self) -> str:
        return f"{self.scene} {self.engine} {self.shading or ''}".strip()

    @property
    def swimming(self) -> float | None:
        """The mean frame-to-frame change of the approximation error (None when unmeasured)."""
        values = [v for v in self.approximation_change if v is not None]
        return float(np.mean(values)) if values else None

    def to_dict(self) -> dict:
        data = asdict(self)
        data["swimming"] = self.swimming
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in data.items()}


@dataclass
class FrameErrors:
    """What a turntable needs of one frame's result: its status and the two error images (beauty,
    test − reference, (H, W, 3) float32; None where that comparison did not run)."""

    task: Task
    scene_name: str
    status: str
    implementation: np.ndarray | None
    approximation: np.ndarray | None


def frame_errors(result: TaskResult) -> FrameErrors:
    """The error images of one frame, so the frame's full images need not be kept."""
    def error(reference):
        if result.test_image is None or reference is None:
            return None
        return (result.test_image.beauty - reference.beauty).astype(np.float32)

    return FrameErrors(result.task, result.scene_name or result.task.scene, result.status,
                       error(result.reference_image), error(result.truth_image))


def _rmse(x: np.ndarray | None) -> float | None:
    return None if x is None else float(np.sqrt(np.mean(np.square(x, dtype=np.float64))))


def summarize(frames: list[FrameErrors]) -> list[TurntableSeries]:
    """Group the frames into one series per (scene, engine, shading, other overrides), in angle order."""
    groups: dict[tuple, dict[float, FrameErrors]] = {}
    for f in frames:
        key = (f.task.scene, f.task.engine, f.task.shading,
               tuple(kv for kv in f.task.overrides if kv[0] != "turntable"))
        groups.setdefault(key, {})[frame_of(f.task)] = f
    series = []
    for (scene, engine, shading, _), by_angle in groups.items():
        angles = sorted(by_angle)
        ordered = [by_angle[a] for a in angles]

        def change(images):
            if len(images) < 2:
                return [None] * len(images)
            return [None if a is None or b is None else _rmse(a - b) for a, b in zip(images, images[-1:] + images[:-1])]

        impl = [f.implementation for f in ordered]
        approx = [f.approximation for f in ordered]
        series.append(TurntableSeries(ordered[0].scene_name, engine, shading, angles, [f.status for f in ordered],
                                      [_rmse(e) for e in impl], [_rmse(e) for e in approx],
                                      change(impl), change(approx)))
    return series


def plot_turntable(series: list[TurntableSeries], path) -> None:
    """Two panels against the turn angle: the implementation error and the approximation error, each
    with its frame-to-frame change dashed; one colour per (scene, engine, mode)."""
    import matplotlib

    matplotlib.use("Agg")  # no display: files only
    import matplotlib.pyplot as plt

    from shadecheck.shading.image_io import atomic_write

    fig, axes = plt.subplots(1, 2, figsize=(12, 5), dpi=100, sharex=True)
    floor = 1e-9  # a log axis has no 0: exact frames are drawn here
    for s in series:
        color = None
        for ax, values, changes in ((axes[0], s.implementation, s.implementation_change),
                                    (axes[1], s.approximation, s.approximation_change)):
            y = [max(v, floor) if v is not None else np.nan for v in values]
            (line,) = ax.plot(s.angles, y, marker="o", markersize=3, linewidth=1.2, label=s.label, color=color)
            color = line.get_color()
            dy = [max(v, floor) if v is not None else np.nan for v in changes]
            ax.plot(s.angles, dy, linestyle="--", linewidth=0.9, color=color, alpha=0.8)
    axes[0].set_title("implementation error (vs what the mode should compute)", fontsize=10)
    axes[1].set_title("approximation error (vs the truth); dashed: change from the previous frame", fontsize=10)
    for ax in axes:
        ax.set_yscale("log")
        ax.set_xlabel("turn of every object about the vertical through its centre [°]")
        ax.grid(True, which="both", alpha=0.25)
    axes[0].set_ylabel("RMSE of the beauty (dashed: change from the previous frame)")
    axes[1].legend(fontsize=7, loc="best")
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"))
    plt.close(fig)
