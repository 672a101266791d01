"""Figures of the static evaluation (`softarm evaluate`): targets vs final tips of every controller (Figs. 6-7)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from validation.plots import save_figure, tracking_grid
from validation.units import to_mm

if TYPE_CHECKING:
    from validation.studies.evaluation.static.run import EvaluationReport


def plot_policy_tracking(report: EvaluationReport, trajectory: str, path: str | Path) -> Path:
    """Targets vs final tips of every controller on every plant (xy and xz), one column per payload (Figs. 6-7)."""
    from validation.trajectories import trajectory as points_of

    keys = [k for k in report.tips if k[2] == trajectory]
    controllers = list(dict.fromkeys(k[0] for k in keys))
    tgt = to_mm(points_of(trajectory))

    def draw(ax: Any, plant: str, m: float, a: int, b: int) -> None:
        ax.plot(tgt[:, a], tgt[:, b], "k-", lw=1.0, label="target")
        for c, controller in enumerate(controllers):
            tip = to_mm(report.tips[(controller, plant, trajectory, m)])
            ax.plot(tip[:, a], tip[:, b], ".", color=f"C{c}", ms=3, label=controller)

    plants = list(dict.fromkeys(k[1] for k in keys))
    fig, axes = tracking_grid(plants, sorted({k[3] for k in keys}), draw, width=3.4)
    axes[0, 0].legend(fontsize=6)
    fig.suptitle(f"{trajectory}: final tips after one episode per point")
    return save_figure(fig, path)
