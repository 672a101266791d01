"""Figures of the static calibration (`softarm calibrate`): held-out tip error vs payload per level."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from validation.plots import pyplot, save_figure
from validation.units import to_g, to_mm

if TYPE_CHECKING:
    from validation.studies.calibration.static import CalibrationResult


def plot_calibration(result: CalibrationResult, path: str | Path) -> Path:
    """PNG of the held-out tip error vs payload: PCC, physics fit and reduced model (mean, and max dashed)."""
    plt = pyplot()
    grams = [to_g(r["payload"]) for r in result.holdout]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, levels, title in (
        (axes[0], ("pcc", "physics", "reduced"), "all levels (log scale)"),
        (axes[1], ("physics", "reduced"), "calibrated levels"),
    ):
        for name, colour in (("pcc", "tab:red"), ("physics", "tab:blue"), ("reduced", "tab:green")):
            if name not in levels:
                continue
            ax.plot(grams, [to_mm(r[f"{name}_mae"]) for r in result.holdout], "o-", color=colour, label=f"{name} mean")
            ax.plot(grams, [to_mm(r[f"{name}_max"]) for r in result.holdout], "x--", color=colour, label=f"{name} max")
        ax.set_xlabel("payload [g]")
        ax.set_ylabel("tip error vs FE [mm]")
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_yscale("log")
    axes[1].axhline(1.0, color="k", lw=0.8, ls=":")
    fig.suptitle("reduced model vs FE on held-out samples")
    fig.tight_layout()
    return save_figure(fig, path, dpi=120)
