"""The pipeline's Markdown report and its summary figures (learning curves, sim-to-sim gap).

report.md reads like a paper: a headline (the key numbers and the verdict on each target), then the fidelity
ladder and Table 1, the sim-to-sim gap beside the ground truth's own uncertainty, training efficiency, the PCC
error budget and the reduced model's calibration; the verification of the ground truth is summarised in one line
up front and tabulated in full in the appendix. The tables and sections are `validation.pipeline.report_tables`,
which docs/results.md shares.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from softarm_fem.provenance import write_atomic
from validation import paper
from validation.pipeline.report_ladder import ladder_section
from validation.pipeline.report_tables import (
    calibration_section,
    efficiency_section,
    gap_section,
    headline_section,
    identification_section,
    ladder_and_table1_section,
    pcc_section,
    time_section,
    verification_appendix,
    verification_summary_section,
)
from validation.pipeline.results import FECurve, PipelineSummary, TrainRun
from validation.plots import pyplot, save_figure
from validation.studies.calibration.static import CalibrationSummary
from validation.studies.evaluation.static.run import GapRow
from validation.studies.verification.report import VerificationReport


def plot_efficiency(runs: dict[str, list[TrainRun]], fe_curves: dict[str, list[FECurve]], path: Path) -> Path:
    """Held-out MAE vs env steps, RRL vs RL, mean and spread over seeds; reduced (lines) and FE checkpoints (dots)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.2), constrained_layout=True)
    for prior, name, colour in (("ik", "RRL", "C0"), ("none", "RL", "C3")):
        curves = [r.curve for r in runs[prior] if r.curve]
        if curves:
            n = min(len(c) for c in curves)
            steps = np.array([row["env_steps"] for row in curves[0][:n]])
            mae = np.array([[row["mae_mm"] for row in c[:n]] for c in curves])
            ax.plot(steps, mae.mean(0), "-", color=colour, label=f"{name} on reduced (mean of {len(curves)} seeds)")
            if len(curves) > 1:
                ax.fill_between(steps, mae.min(0), mae.max(0), color=colour, alpha=0.2)
        for k, fe in enumerate(fe_curves[prior]):
            if fe.curve:
                ax.plot(
                    [c.env_steps for c in fe.curve],
                    [c.mae_mm for c in fe.curve],
                    "o",
                    color=colour,
                    mfc="none",
                    label=f"{name} checkpoints on FE" if k == 0 else None,
                )
    for t in paper.EFFICIENCY_THRESHOLDS_MM:
        ax.axhline(t, color="0.5", lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_xlim(left=0)
    ax.set_xlabel("env steps (summed over environments)")
    ax.set_ylabel("held-out MAE [mm]")
    ax.set_title("training efficiency (like the paper's Fig. 8)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def plot_gap(gap: list[GapRow], path: Path) -> Path:
    """Sim-to-sim gap (MAE on FE - MAE on reduced) per policy, trajectory and payload."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 3.8), constrained_layout=True)
    groups = sorted({(g.policy, g.trajectory) for g in gap})
    width = 0.8 / max(len(groups), 1)
    payloads = sorted({g.payload_g for g in gap})
    for k, (policy, traj) in enumerate(groups):
        vals = [
            next(g.gap_mm for g in gap if (g.policy, g.trajectory, g.payload_g) == (policy, traj, m)) for m in payloads
        ]
        ax.bar(np.arange(len(payloads)) + k * width, vals, width, label=f"{policy.upper()}, {traj}")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(np.arange(len(payloads)) + 0.4 - width / 2, [f"{m:g} g" for m in payloads])
    ax.set_ylabel("MAE on FE - MAE on reduced [mm]")
    ax.set_title("sim-to-sim gap of the trained policies")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    return save_figure(fig, path)


def write_report(path: Path, summary: PipelineSummary, verify: VerificationReport, cal: CalibrationSummary) -> Path:
    """report.md (see the module docstring for its order)."""
    lines = [
        "# softarm pipeline report",
        "",
        f"Arm `{summary.spec_hash}`; softarm {summary.versions.get('softarm')}, exudyn "
        f"{summary.versions.get('exudyn')}, rsl-rl-lib {summary.versions.get('rsl-rl-lib')}. "
        f"Wall time {summary.wall_s / 60:.1f} min"
        + (f" (reused: {', '.join(summary.reused_stages)})" if summary.reused_stages else "")
        + ".",
        "",
    ]
    lines += identification_section(summary.identification)
    lines += headline_section(summary, verify, cal)
    lines += ladder_section(summary)
    lines += ladder_and_table1_section(summary, cal)
    lines += gap_section(summary, verify.model_form)
    lines += time_section(summary)
    lines += efficiency_section(summary.efficiency)
    lines += pcc_section(summary)
    lines += calibration_section(cal)
    lines += verification_summary_section(verify)
    lines += verification_appendix(verify)
    return write_atomic(path, "\n".join(lines) + "\n")


__all__ = ["identification_section", "plot_efficiency", "plot_gap", "write_report"]
