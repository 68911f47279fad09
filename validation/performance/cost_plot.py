"""The log–log plot of error against time of a cost sweep, with its Pareto frontier."""

from __future__ import annotations

from pathlib import Path

from shadecheck.shading.image_io import atomic_write

from shadecheck.validation.performance.cost_result import EXACT_FLOOR, CostResult


def plot_cost(result: CostResult, path: Path) -> None:
    """Draw one curve per method, label each point with its setting, mark the Pareto frontier.

    Errors of exactly 0 are drawn at ``EXACT_FLOOR`` and labelled "exact" (a log axis has no 0).
    """
    import matplotlib

    matplotlib.use("Agg")  # no display: files only
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 6.5), dpi=110)
    slopes = result.slopes
    for method in result.methods():
        pts = result.of(method)  # in sweep order: samples ascending, or flat → Gouraud → Phong
        x = [m.seconds for m in pts]
        y = [max(m.error, EXACT_FLOOR) for m in pts]
        label = method + (f"  (slope {slopes[method]:+.2f})" if method in slopes else "")
        (line,) = ax.plot(x, y, marker="o", markersize=4, linewidth=1.4, label=label)
        for m, xi, yi in zip(pts, x, y):
            text = f"{m.setting}" + (" exact" if m.error == 0 else "")
            ax.annotate(text, (xi, yi), textcoords="offset points", xytext=(4, 3), fontsize=7,
                        color=line.get_color())
    frontier = result.pareto()
    if frontier:
        fx = [m.seconds for m in frontier]
        fy = [max(m.error, EXACT_FLOOR) for m in frontier]
        ax.step(fx, fy, where="post", color="black", linestyle="--", linewidth=0.9, alpha=0.7)
        ax.scatter(fx, fy, s=70, facecolors="none", edgecolors="black", linewidths=1.0, zorder=5,
                   label="Pareto frontier")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("time per render [s] (median of ≥ 3)")
    ax.set_ylabel("relative RMSE against the reference")
    refs = "; ".join(sorted({m.reference for m in result.measurements}))
    ax.set_title(f"cost of accuracy: {result.scene} at {result.width}×{result.height}"
                 + (" (quick)" if result.quick else ""), fontsize=11)
    fig.text(0.01, 0.005, f"references: {refs}", fontsize=7, ha="left", va="bottom", wrap=True)
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"))  # never a half-written plot
    plt.close(fig)
