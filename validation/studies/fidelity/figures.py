"""Figures of the validation of the ladder (`softarm validate`): MAE vs payload, IK tracking, PCC vs FE backbones."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fidelity_levels import PCCModel
from fidelity_levels.fem import FEModel, FESettings
from softarm_fem import ArmSpec
from validation.paper import PAYLOADS_KG
from validation.plots import pyplot, save_figure, tracking_grid
from validation.studies.evaluation.registry import IK_OPEN_LOOP
from validation.studies.fidelity.run import PAPER_IK_MAE_MM, ValidationReport
from validation.units import to_g, to_mm


def plot_mae_vs_payload(report: ValidationReport, path: str | Path, metric: str = IK_OPEN_LOOP) -> Path:
    """MAE vs payload per trajectory and level, with the paper's IK values (like the paper's Fig. 4)."""
    plt = pyplot()
    trajs = sorted({r.trajectory for r in report.rows})
    fig, axes = plt.subplots(1, len(trajs), figsize=(5.2 * len(trajs), 4), constrained_layout=True, squeeze=False)
    for ax, traj in zip(axes[0], trajs, strict=True):
        for level in sorted({r.level for r in report.rows}):
            rows = sorted(
                (r for r in report.rows if (r.trajectory, r.level, r.metric) == (traj, level, metric)),
                key=lambda r: r.payload_g,
            )
            ax.errorbar(
                [r.payload_g for r in rows],
                [r.mae_mm for r in rows],
                fmt="o-",
                capsize=3,
                label=f"{level} (ours, on FE)",
            )
        paper = PAPER_IK_MAE_MM.get(traj)
        if paper and metric == IK_OPEN_LOOP:
            ax.plot(list(paper), list(paper.values()), "k--s", mfc="none", label="paper, IK")
        ax.set_title(f"{traj}: {metric.replace('_', ' ')}")
        ax.set_xlabel("payload [g]")
        ax.set_ylabel("MAE [mm]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return save_figure(fig, path)


def plot_tracking(report: ValidationReport, level: str, path: str | Path) -> Path:
    """Targets vs FE tips of a level's open-loop IK, xy and xz projections, one column per payload."""
    keys = sorted(k for k in report.points if k[0] == level)

    def draw(ax: Any, traj: str, m: float, a: int, b: int) -> None:
        d = report.points[(level, traj, m)]
        tgt, tip = to_mm(d["targets"]), to_mm(d["fe_tip"])
        ax.plot(tgt[:, a], tgt[:, b], "k.-", lw=0.8, ms=3, label="target")
        ax.plot(tip[:, a], tip[:, b], "C3.", ms=4, label=f"{level} IK on FE")

    fig, axes = tracking_grid(sorted({k[1] for k in keys}), sorted({k[2] for k in keys}), draw)
    axes[0, 0].legend(fontsize=7)
    return save_figure(fig, path)


def plot_backbones(
    spec: ArmSpec,
    path: str | Path,
    pressures: np.ndarray,
    payloads: Sequence[float] = PAYLOADS_KG,
    fe_settings: FESettings | None = None,
) -> Path:
    """PCC vs FE backbone shapes for a few pressure sets (panels) at several payloads (colours).

    Each panel shows the plane through the arm axis and the PCC tip: horizontal is the distance from the axis along
    the PCC tip's direction, vertical is z.
    """
    plt = pyplot()
    pcc = PCCModel(spec)
    fe = FEModel(spec, fe_settings)
    n = len(pressures)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 4.2), constrained_layout=True, squeeze=False)
    for ax, p in zip(axes[0], pressures, strict=True):
        pb = to_mm(pcc.backbone(p[None], np.zeros(1))[0])
        d = pb[-1, :2] / max(np.linalg.norm(pb[-1, :2]), 1e-9)  # in-plane direction of the PCC tip

        def radial(points: np.ndarray, d: np.ndarray = d) -> np.ndarray:
            return points[:, :2] @ d

        ax.plot(radial(pb), pb[:, 2], "k--", lw=1.5, label="PCC (any payload)")
        for c, m in enumerate(payloads):
            fb = to_mm(fe.backbone(p[None], np.array([m]))[0])
            ax.plot(radial(fb), fb[:, 2], f"C{c}-", lw=1.2, label=f"FE, {to_g(m):g} g")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(", ".join(f"{v / 1e3:.0f}" for v in p) + " kPa", fontsize=8)
        ax.set_xlabel("distance from the axis, towards the PCC tip [mm]")
        ax.set_ylabel("z [mm]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    return save_figure(fig, path)
