"""The tables and sections of the pipeline's pages, shared by report.md (`validation.pipeline.report`) and
docs/results.md (`validation.pipeline.results_page`).

Each section is a function of the pipeline's typed results that returns Markdown lines; neither page types a number
of its own. The verification report and the calibration summary are arguments where a section needs them (the
pipeline has them in memory; a page written later reads them back from verify.json and calibration.json).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from validation import paper
from validation.pipeline.results import EfficiencySummary, PipelineSummary
from validation.studies.calibration.static import CalibrationSummary
from validation.studies.evaluation.static.run import TrackingRow
from validation.studies.verification.model_form import ModelFormRow
from validation.studies.verification.report import VerificationReport


def fmt(v: float | None, digits: int = 1) -> str:
    """`v` with `digits` decimals ("—" for None or a non-finite value)."""
    return "—" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def value_range(values: Iterable[float | None], digits: int = 1, unit: str = " mm") -> str:
    """ "a–b mm" over the finite values ("a mm" where both ends print alike; "—" if none)."""
    vals = [v for v in values if v is not None and np.isfinite(v)]
    if not vals:
        return "—"
    lo, hi = min(vals), max(vals)
    return (
        f"{lo:.{digits}f}{unit}"
        if f"{lo:.{digits}f}" == f"{hi:.{digits}f}"
        else f"{lo:.{digits}f}–{hi:.{digits}f}{unit}"
    )


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    """A Markdown table: the header row, the rule, one line per row."""
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header), *("| " + " | ".join(r) + " |" for r in rows)]


def tracking_rows(summary: PipelineSummary, controller: str, plant: str) -> list[TrackingRow]:
    """The Table 1 rows of one controller on one plant ("reduced" or "fem")."""
    return [r for r in summary.table1 if (r.controller, r.plant) == (controller, plant)]


def paper_values(controller: str, trajectory: str | None = None) -> list[float]:
    """The paper's Table 1 MAEs [mm] of `controller` (all payloads; on one trajectory, or on both)."""
    return [
        v
        for (t, c), rows in paper.TABLE1_MM.items()
        if c == controller and trajectory in (None, t)
        for v in rows.values()
    ]


# --------------------------------------------------------------------------------------------- identification
def identification_section(ident: dict[str, Any]) -> list[str]:
    """The arm identified from `--data` (`pipeline_identify.identify_stage`'s summary; nothing for {}): where from,
    the parameters, the residuals."""
    if not ident:
        return []
    lines = [
        "## The arm, identified from measurements",
        "",
        f"Every stage below runs on `{ident['arm_file']}` (arm `{ident['identified_spec_hash']}`), the FE model "
        f"fitted to `{ident['data']}` from the start arm `{ident['start_spec_hash']}`: {ident['summary']}."
        + ("" if ident.get("converged", True) else " **The fit stopped before converging.**"),
        "",
        "| parameter | unit | start | identified | std error |",
        "|---|---|---:|---:|---:|",
    ]
    for p in ident["parameters"]:
        se = "left at start" if p["std_error"] is None else f"{p['std_error']:.3g}"
        lines.append(f"| {p['name']} | {p['unit']} | {p['start']:.6g} | {p['value']:.6g} | {se} |")
    lines.append("")
    for u in ident.get("unidentifiable", []):
        lines.append(f"- left at its start value: `{u['name']}`: {u['reason']}")
    return [*lines, ""] if ident.get("unidentifiable") else lines


# ------------------------------------------------------------------------------------------------------ in time
def time_section(summary: PipelineSummary) -> list[str]:
    """The evaluation in time: its tables (`validation.studies.evaluation.in_time.figures.time_markdown`)."""
    from validation.studies.evaluation.in_time.figures import time_markdown
    from validation.studies.evaluation.in_time.results import TimeReport

    lines = ["## 3. Controllers in time: the static FE vs the FE with inertia, lag, creep and the sensor", ""]
    if not summary.time_evaluation:
        return [*lines, "Not run.", ""]
    report = TimeReport.from_dict(summary.time_evaluation)
    lines += [
        "Each controller decides once per control period from the measured tip; `fem_static` is today's static "
        "ground truth (a static FE solve per step), `fem_time` the FE model in time with every effect on. "
        "Figures: `figures/time_tracking.png`, `figures/time_convergence.png`.",
        "",
        time_markdown(report),
    ]
    if report.failures:
        lines += [f"Episodes that did not finish: {len(report.failures)} ({'; '.join(report.failures[:3])}).", ""]
    return lines


# --------------------------------------------------------------------------------------------------- headline
def headline_section(summary: PipelineSummary, verify: VerificationReport, cal: CalibrationSummary) -> list[str]:
    """The abstract: what was measured, the key numbers beside the paper's, and each target's verdict."""
    return ["## Headline", "", abstract(summary, verify, cal), "", *target_lines(summary), ""]


def abstract(summary: PipelineSummary, verify: VerificationReport, cal: CalibrationSummary) -> str:
    """One paragraph: verification, the reduced model, Table 1 on FE beside the paper, the gap, the efficiency."""
    rrl_fe = [r.mae_mm for r in tracking_rows(summary, "rrl", "fem")]
    rl_fe = [r.mae_mm for r in tracking_rows(summary, "rl", "fem")]
    ik_fe = [r.mae_mm for r in tracking_rows(summary, "ik_open_loop", "fem")]
    gaps = [abs(g.gap_mm) for g in summary.gap]
    spread = [r.mean_mm for r in verify.model_form]
    n_pass = sum(c.passed for c in verify.cases)
    ratio = summary.efficiency.steps_ratio_5mm
    return (
        f"The FE ground truth passes {n_pass} of {len(verify.cases)} verification cases. On it, the calibrated "
        f"reduced model predicts held-out tips to {cal.reduced_holdout_mae_mm:.3f} mm (PCC: "
        f"{cal.pcc_holdout_mae_mm:.1f} mm). Tracking the paper's circle and Viviani curve at "
        f"{value_range(list(paper.PAYLOADS_G), 0, ' g')}, the RRL policy trained on the reduced model reaches "
        f"{value_range(rrl_fe, 2)} on FE (paper: {value_range(paper_values('rrl'))}), RL {value_range(rl_fe, 2)} "
        f"(paper: {value_range(paper_values('rl'))}), and the PCC IK open loop {value_range(ik_fe)} (paper: "
        f"{value_range(paper_values('ik_open_loop'))}). The sim-to-sim gap is at most "
        f"{fmt(max(gaps) if gaps else None, 3)} mm, against a model-form spread of the ground truth itself of "
        f"{value_range(spread, 2)}. RRL needs {fmt(ratio, 3)} of RL's env steps to reach "
        f"{paper.TARGET_MAE_MM:g} mm on the reduced model (paper: {paper.STEPS_RATIO:g})."
    ) + time_headline(summary)


def time_headline(summary: PipelineSummary) -> str:
    """One sentence on the moving targets in time: each controller's MAE range, static FE vs FE in time, at the
    first control rate (the arm's own)."""
    rows = summary.time_evaluation.get("rows", []) if summary.time_evaluation else []
    moving = [r for r in rows if r["task"] == "moving" and r["effects"] in ("none", "all")]
    if not moving:
        return ""
    rate = moving[0]["control_hz"]
    parts = []
    for c in dict.fromkeys(r["controller"] for r in moving):
        mae = {
            p: [r["mae_mm"] for r in moving if (r["controller"], r["plant"], r["control_hz"]) == (c, p, rate)]
            for p in ("fem_static", "fem_time")
        }
        if all(mae.values()) and not any(v is None for vs in mae.values() for v in vs):
            parts.append(f"{c} {value_range(mae['fem_static'], 1)} static, {value_range(mae['fem_time'], 1)} in time")
    return (
        f" On moving targets at {rate:g} Hz, deciding from the measured tip (section 3): " + "; ".join(parts) + "."
        if parts
        else ""
    )


def target_lines(summary: PipelineSummary) -> list[str]:
    """Each static target, said plainly as met or missed."""
    worst = max((r.mae_mm for r in tracking_rows(summary, "rrl", "fem")), default=float("nan"))
    gaps = [abs(g.gap_mm) for g in summary.gap if g.policy == "rrl"]
    ratio = summary.efficiency.steps_ratio_5mm
    target, gap_target = paper.TARGET_MAE_MM, paper.TARGET_GAP_MM
    return [
        f"- RRL MAE on FE ≤ {target:g} mm at every payload on both trajectories: "
        f"{'met' if worst <= target else 'MISSED'} (worst {worst:.2f} mm).",
        f"- sim-to-sim gap ≤ {gap_target:g} mm: {'met' if gaps and max(gaps) <= gap_target else 'MISSED'} "
        f"(largest |gap| {max(gaps) if gaps else float('nan'):.2f} mm).",
        f"- RRL reaches {target:g} mm in ≤ {paper.TARGET_STEPS_RATIO:g} of RL's env steps: "
        + (
            "met"
            if ratio is not None and ratio <= paper.TARGET_STEPS_RATIO
            else "MISSED"
            if ratio is not None
            else f"not measurable (one of them did not reach {target:g} mm within its budget)"
        )
        + (f" (ratio {ratio:.3f})." if ratio is not None else "."),
        f"- FE verification: {'passed' if summary.verify_passed else 'FAILED'}.",
    ]


# ------------------------------------------------------------------------------------------ ladder, Table 1
def ladder_and_table1_section(summary: PipelineSummary, cal: CalibrationSummary | None) -> list[str]:
    """The fidelity ladder (each level against FE), then Table 1 beside the paper's; the held-out column is "—"
    without the calibration summary."""
    lines = [
        "## 1. The fidelity ladder and Table 1",
        "",
        "Each cheaper level against the FE ground truth: its tip for the same pressures (held-out random poses and "
        "the trajectories' PCC IK poses), and its own IK applied open loop on FE.",
        "",
    ]
    rows = []
    for level in dict.fromkeys(r.level for r in summary.validation):
        forward = [r.mae_mm for r in summary.validation if (r.level, r.metric) == (level, "forward")]
        ik = [r.mae_mm for r in summary.validation if (r.level, r.metric) == (level, "ik_open_loop")]
        held_out = None if cal is None else cal.pcc_holdout_mae_mm if level == "pcc" else cal.reduced_holdout_mae_mm
        rows.append(
            [level, "—" if held_out is None else f"{held_out:.3f}", value_range(forward, 2, ""), value_range(ik, 2, "")]
        )
    header = ["level", "held-out MAE [mm]", "forward MAE on trajectories [mm]", "open-loop IK MAE on FE [mm]"]
    lines += markdown_table(header, rows)
    lines += ["", "**Table 1**: tracking MAE [mm] on the reduced model and on the FE ground truth.", ""]
    lines += table1_tables(summary.table1)
    return lines + ["![fig6](figures/fig6_tracking_viviani.png)", "", "![fig7](figures/fig7_tracking_circle.png)", ""]


def table1_tables(rows: list[TrackingRow]) -> list[str]:
    """Table 1, one table per trajectory: payload rows, a column per controller and plant, then the paper's."""
    plants = list(dict.fromkeys(r.plant for r in rows))
    controllers = list(dict.fromkeys(r.controller for r in rows))
    mae = {(r.trajectory, r.payload_g, r.controller, r.plant): r.mae_mm for r in rows}
    lines: list[str] = []
    for traj in dict.fromkeys(r.trajectory for r in rows):
        header = ["payload [g]"] + [f"{c} on {p}" for c in controllers for p in plants]
        header += ["paper RL", "paper RRL", "paper IK"]
        body = []
        for g in sorted({r.payload_g for r in rows if r.trajectory == traj}):
            cells = [f"{mae[(traj, g, c, p)]:.2f}" for c in controllers for p in plants]
            published = paper.TABLE1_MM
            cells += [fmt(published.get((traj, c), {}).get(int(round(g)))) for c in ("rl", "rrl", "ik_open_loop")]
            body.append([f"{g:g}", *cells])
        lines += [f"**{traj}**", "", *markdown_table(header, body), ""]
    return lines


# ------------------------------------------------------------------------------------------------------ gap
def gap_section(summary: PipelineSummary, model_form: Sequence[ModelFormRow]) -> list[str]:
    """The sim-to-sim gap beside the ground truth's model-form uncertainty (`VerificationReport.model_form`)."""
    lines = ["## 2. Sim-to-sim gap (MAE on FE − MAE on reduced) beside the ground truth's uncertainty", ""]
    rows = [[g.policy, g.trajectory, f"{g.payload_g:g}", f"{g.gap_mm:+.2f}"] for g in summary.gap]
    lines += markdown_table(["policy", "trajectory", "payload [g]", "gap [mm]"], rows)
    if model_form:
        lines += [
            "",
            "For scale, the ground truth's own model-form uncertainty: how far the FE tip moves when one modelling "
            "choice a researcher could defend is changed (mean / max over random poses). A gap far below this says "
            "the reduced model is faithful to this FE model; it says nothing about a real arm, whose distance from "
            "any of these models is larger.",
            "",
        ]
        rows = [[r.choice, f"{r.payload_g:g}", fmt(r.mean_mm, 2), fmt(r.max_mm, 2), r.reason] for r in model_form]
        lines += markdown_table(["choice", "payload [g]", "mean [mm]", "max [mm]", "why the default"], rows)
    return lines + ["", "![gap](figures/sim_to_sim_gap.png)", ""]


# ----------------------------------------------------------------------------------------------- efficiency
def efficiency_section(eff: EfficiencySummary) -> list[str]:
    """Every training run's effort (paper Fig. 8) and RRL / RL env steps to the target."""
    lines = ["## 4. Training efficiency (paper Fig. 8)", ""]
    header = [
        "method",
        "seed",
        "final MAE on reduced [mm]",
        "final MAE on FE [mm]",
        "steps to 10 mm (reduced)",
        "steps to 5 mm (reduced)",
        "steps to 5 mm (FE checkpoints)",
        "wall [s]",
    ]
    rows = []
    for name in ("rrl", "rl"):
        for s in eff.method(name).seeds:
            rows.append(
                [
                    name.upper(),
                    str(s.seed),
                    f"{s.final_mae_mm:.2f}",
                    fmt(s.final_fem_mae_mm, 2),
                    f"{s.steps_to_mm_reduced['10'] or 'not reached'}",
                    steps_interval(s.steps_to_mm_interval_reduced.get("5"), s.steps_to_mm_reduced["5"]),
                    f"{s.steps_to_mm_fem['5'] or 'not reached'}",
                    f"{s.wall_s:.0f}",
                ]
            )
    lines += markdown_table(header, rows)
    lines += [
        "",
        f"RRL / RL env steps to 5 mm on the reduced model: {fmt(eff.steps_ratio_5mm, 3)}"
        + (
            f" (between {eff.steps_ratio_5mm_interval[0]:.3f} and {eff.steps_ratio_5mm_interval[1]:.3f}: each "
            "crossing lies between two held-out evaluations, a factor of at most 1.1 apart)"
            if eff.steps_ratio_5mm_interval
            else ""
        )
        + f" (paper: {paper.RRL_ITERATIONS:,} / {paper.RL_ITERATIONS:,} = {paper.STEPS_RATIO:g}).",
        "",
        "![fig8](figures/fig8_learning_curves.png)",
        "",
    ]
    return lines


def steps_interval(interval: list[int] | None, point: int | None) -> str:
    """'lo–hi' env steps of a crossing (or the point alone for an older record; 'not reached')."""
    if point is None:
        return "not reached"
    if not interval or interval[0] == interval[1]:
        return f"{point}"
    return f"{interval[0]:,}–{interval[1]:,}"


# ---------------------------------------------------------------------------------------------- PCC prior
def pcc_section(summary: PipelineSummary) -> list[str]:
    """The validation rows (paper Fig. 4) and the PCC error budget."""
    lines = ["## 5. How far is the PCC prior from the ground truth? (paper Fig. 4)", ""]
    rows = [
        [r.level, r.metric, r.trajectory, f"{r.payload_g:g}", f"{r.mae_mm:.2f}", f"{r.max_mm:.2f}"]
        for r in summary.validation
    ]
    lines += markdown_table(["level", "metric", "trajectory", "payload [g]", "MAE [mm]", "max [mm]"], rows)
    lines += ["", "Error budget of the PCC open-loop IK on the FE model (MAE [mm] with only these effects on):", ""]
    budget = summary.budget
    effects = list(dict.fromkeys(b.effects for b in budget))
    mae = {(b.trajectory, b.payload_g, b.effects): b.mae_mm for b in budget}
    rows = []
    for traj in dict.fromkeys(b.trajectory for b in budget):
        for g in sorted({b.payload_g for b in budget if b.trajectory == traj}):
            rows.append([traj, f"{g:g}", *(f"{mae[(traj, g, e)]:.2f}" for e in effects)])
    lines += markdown_table(["trajectory", "payload [g]", *effects], rows)
    return lines + ["", "![fig4](figures/fig4_ik_mae_vs_payload.png)", ""]


# -------------------------------------------------------------------------------------------- calibration
def calibration_section(cal: CalibrationSummary) -> list[str]:
    """The reduced model's held-out errors against FE, pooled and per payload, beside PCC's."""
    lines = [
        "## 6. The calibrated reduced model",
        "",
        f"Held-out MAE against FE: {cal.reduced_holdout_mae_mm:.3f} mm (PCC: {cal.pcc_holdout_mae_mm:.1f} mm; "
        f"physics part alone: {cal.physics_holdout_mae_mm:.2f} mm); {cal.failed_samples} failed FE samples.",
        "",
    ]
    rows = [[f"{h.payload_g:g}", f"{h.mae_mm:.3f}", f"{h.max_mm:.3f}", f"{h.pcc_mae_mm:.1f}"] for h in cal.holdout]
    lines += markdown_table(["payload [g]", "reduced MAE [mm]", "reduced max [mm]", "PCC MAE [mm]"], rows)
    return lines + [""]


# ------------------------------------------------------------------------------------------- verification
def verification_summary_section(verify: VerificationReport) -> list[str]:
    """One paragraph: the verdict, the failed cases by name, the mesh study; the table is in the appendix."""
    n_pass = sum(c.passed for c in verify.cases)
    failed = [c.name for c in verify.cases if not c.passed]
    verdict = "All cases passed" if verify.passed else "SOME CASES FAILED"
    line = f"**{verdict}** ({n_pass} of {len(verify.cases)}{'' if not failed else ': failed ' + ', '.join(failed)})."
    lines = ["## 7. Verification of the FE ground truth", "", line + " The full table is in Appendix A."]
    mc = verify.mesh_convergence
    if mc is not None:
        lines += [
            "",
            f"Mesh convergence on the arm (gravity + 300 g): observed order {fmt(mc.observed_order, 2)}, "
            f"GCI {fmt(mc.gci_percent, 3)} % at the default mesh. ![mesh](figures/mesh_convergence.png)",
        ]
    return lines + [""]


def verification_appendix(verify: VerificationReport) -> list[str]:
    """Appendix A: every verification case with its reference, error, tolerance and verdict."""
    rows = []
    for c in verify.cases:
        rows.append(
            [
                c.name,
                c.quantity,
                "—" if c.reference is None else f"{c.reference:.6g}",
                f"{c.computed:.6g}",
                "—" if c.abs_error is None or not np.isfinite(c.abs_error) else f"{c.abs_error:.3g}",
                "—" if c.tolerance is None else f"{c.tolerance:.3g}",
                "yes" if c.passed else "**no**",
            ]
        )
    header = ["case", "quantity", "reference", "computed", "abs error", "tolerance", "pass"]
    return ["## Appendix A. Verification cases", "", *markdown_table(header, rows)]


__all__ = [
    "abstract",
    "calibration_section",
    "efficiency_section",
    "fmt",
    "gap_section",
    "headline_section",
    "identification_section",
    "ladder_and_table1_section",
    "markdown_table",
    "paper_values",
    "pcc_section",
    "steps_interval",
    "table1_tables",
    "target_lines",
    "time_headline",
    "time_section",
    "tracking_rows",
    "value_range",
    "verification_appendix",
    "verification_summary_section",
]
