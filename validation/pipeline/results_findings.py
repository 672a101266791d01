"""What docs/results.md says about its tables: every statement computed from the pipeline's summary.

Each function returns Markdown bullets whose numbers and whose verdicts (better, worse, within, above) come from the
summary, so a run that finds something else says something else; the explanations that hold no number are printed
only where the numbers show what they explain. The headline table (`glance_table`) is the one the README carries.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from validation.pipeline.report_ladder import TARGET_TIME_MAE_MM, residual_versus_best
from validation.pipeline.report_tables import markdown_table, paper_values, tracking_rows, value_range
from validation.pipeline.results import PipelineSummary
from validation.studies.evaluation.registry import (
    FF_INTEGRAL,
    IK_OPEN_LOOP,
    JACOBIAN_CLOSED_LOOP,
    MPC,
    RL,
    RRL,
    RRL_FF_INTEGRAL,
)
from validation.studies.verification.model_form import ModelFormRow

LadderKey = tuple[str | None, bool, str]
"""A ladder group: (training level or None for a model-based controller, randomised, policy or controller)."""

GLANCE_ROWS: tuple[tuple[str, str | None, LadderKey], ...] = (
    ("PCC IK, open loop", IK_OPEN_LOOP, (None, False, IK_OPEN_LOOP)),
    ("Jacobian closed loop", JACOBIAN_CLOSED_LOOP, (None, False, JACOBIAN_CLOSED_LOOP)),
    ("RL, trained on the reduced model", RL, ("reduced", False, RL)),
    ("RRL, trained on the reduced model", RRL, ("reduced", False, RRL)),
    ("RRL, trained in time", None, ("reduced_time", False, RRL)),
    ("RRL, trained in time, randomised", None, ("reduced_time", True, RRL)),
    ("ff_integral (model-based, tuned on the reduced model)", None, (None, False, FF_INTEGRAL)),
    ("MPC (model-based, on the dynamic reduced model)", None, (None, False, MPC)),
    ("RRL on ff_integral, trained in time", None, ("reduced_time", False, RRL_FF_INTEGRAL)),
    ("RRL on ff_integral, trained in time, randomised", None, ("reduced_time", True, RRL_FF_INTEGRAL)),
)
"""The headline table's rows: label, Table 1 controller (None: not in Table 1) and ladder group."""

LABELS = {IK_OPEN_LOOP: "the PCC IK open loop", JACOBIAN_CLOSED_LOOP: "the Jacobian loop", RRL: "RRL", RL: "RL"}
"""How a sentence names each controller."""


def _first_upper(text: str) -> str:
    return text[:1].upper() + text[1:]


def _ladder_mae(rows: list[dict[str, Any]], key: LadderKey, plant: str, trajectory: str | None = None) -> list[float]:
    """[mm] the ladder's MAEs of one group on one FE plant (one trajectory, or both), payloads in order."""
    return [
        r["mae_mm"]
        for r in rows
        if (r["train_level"], r["randomised"], r["policy"], r["eval_plant"]) == (*key, plant)
        and trajectory in (None, r["trajectory"])
        and r["mae_mm"] is not None
    ]


def _cells(values: Sequence[float]) -> str:
    return value_range(values, 1, "")


def trajectories_of(summary: PipelineSummary) -> list[str]:
    """The trajectories of Table 1, else of the ladder, in the order the summary lists them."""
    names = [r.trajectory for r in summary.table1] or [r["trajectory"] for r in summary.ladder]
    return list(dict.fromkeys(names))


def glance_table(summary: PipelineSummary) -> list[str]:
    """The headline table: each controller's MAE range over the payloads on the paper's Table 1 task on the FE, the
    paper's, and on moving targets on the FE in time (the ladder); "—" where the summary has no such run."""
    trajectories = trajectories_of(summary)
    header = ["controller"]
    header += [f"Table 1 task, FE: {t}" for t in trajectories]
    header += [f"paper: {t}" for t in trajectories]
    header += [f"moving, FE in time: {t}" for t in trajectories]
    body = []
    for label, controller, key in GLANCE_ROWS:
        static = [
            _cells([r.mae_mm for r in tracking_rows(summary, controller, "fem") if r.trajectory == t])
            if controller
            else "—"
            for t in trajectories
        ]
        published = [_cells(paper_values(controller, t)) if controller else "—" for t in trajectories]
        in_time = [_cells(_ladder_mae(summary.ladder, key, "fem_time", t)) for t in trajectories]
        if controller or any(c != "—" for c in in_time):  # a row the summary has no run of is left out
            body.append([label, *static, *published, *in_time])
    payloads = sorted({r.payload_g for r in summary.table1} | {r["payload_g"] for r in summary.ladder})
    return [
        *markdown_table(header, body),
        "",
        f"MAE [mm] over {value_range(payloads, 0, ' g')}. *Table 1 task*: the paper's trajectory points, a static FE "
        "solve per step; *paper*: its Table 1; *moving, FE in time*: moving targets at the control rate on the FE with "
        "inertia, valve lag, creep and the sensor.",
    ]


# ----------------------------------------------------------------------------------------------- static FE
def _relation(ours: Sequence[float], theirs: Sequence[float]) -> str:
    if max(ours) < min(theirs):
        return "below the paper's whole range"
    if min(ours) > max(theirs):
        return "above the paper's whole range"
    return "overlapping the paper's range"


def static_findings(summary: PipelineSummary) -> list[str]:
    """Table 1 on the FE beside the paper, the payload trend, which curve is harder, the Jacobian baseline."""
    out = []
    for c in (IK_OPEN_LOOP, RL, RRL):
        ours = [r.mae_mm for r in tracking_rows(summary, c, "fem")]
        theirs = paper_values(c)
        if ours and theirs:
            out.append(
                f"- {_first_upper(LABELS[c])} on the FE: {value_range(ours, 2)} over both trajectories and every "
                f"payload, {_relation(ours, theirs)} ({value_range(theirs)})."
            )
    ik = {t: tracking_rows(summary, IK_OPEN_LOOP, "fem") for t in trajectories_of(summary)}
    ik = {t: sorted((r for r in rows if r.trajectory == t), key=lambda r: r.payload_g) for t, rows in ik.items()}
    if all(len(rows) > 1 for rows in ik.values()) and ik:
        grows = all(all(b.mae_mm > a.mae_mm for a, b in zip(rows, rows[1:], strict=False)) for rows in ik.values())
        out.append(
            "- The PCC IK's open-loop error grows with every added payload on both trajectories, as in the paper: "
            "PCC has no gravity, and the FE arm sags further under each load."
            if grows
            else "- The PCC IK's open-loop error does not grow with every added payload on both trajectories."
        )
        mean = {t: float(np.mean([r.mae_mm for r in rows])) for t, rows in ik.items()}
        published = {t: float(np.mean(paper_values(IK_OPEN_LOOP, t) or [np.nan])) for t in ik}
        if len(mean) == 2 and all(np.isfinite(v) for v in published.values()):
            ours_harder, theirs_harder = max(mean, key=mean.__getitem__), max(published, key=published.__getitem__)
            agree = "as in the paper's table" if ours_harder == theirs_harder else "the paper's table has the other"
            out.append(
                f"- For the IK the {ours_harder} is the harder curve (mean {mean[ours_harder]:.1f} mm against "
                f"{min(mean.values()):.1f} mm), {agree} ({theirs_harder}: {published[theirs_harder]:.1f} mm mean). "
                "The paper's text puts its Viviani points closer to the axis, where gravity's moment is smaller."
            )
    jac = [r.mae_mm for r in tracking_rows(summary, JACOBIAN_CLOSED_LOOP, "fem")]
    learned = [r.mae_mm for c in (RRL, RL) for r in tracking_rows(summary, c, "fem")]
    if jac and learned:
        better = max(jac) < min(learned)
        out.append(
            f"- The closed-loop Jacobian baseline, which the paper does not have, reaches {value_range(jac, 2)}: "
            + (
                "better than both policies everywhere. With the tip measured every step, its damped least-squares "
                "steps converge on the static plant; the learned policies need no Jacobian and no model at run time."
                if better
                else f"not better than both policies everywhere (the policies' best: {min(learned):.2f} mm)."
            )
        )
    return out


def gap_findings(summary: PipelineSummary, model_form: Sequence[ModelFormRow] | None) -> list[str]:
    """The largest sim-to-sim gap against the smallest model-form spread of the ground truth."""
    gaps = [abs(g.gap_mm) for g in summary.gap]
    if not gaps:
        return []
    line = f"- The largest |gap| of any policy, trajectory and payload is {max(gaps):.3f} mm"
    spread = [r.mean_mm for r in model_form or [] if np.isfinite(r.mean_mm)]
    if not spread:
        return [line + "."]
    below = max(gaps) < min(spread)
    return [
        line
        + f"; the smallest model-form spread is {min(spread):.2f} mm ("
        + next(r.choice for r in model_form or [] if r.mean_mm == min(spread))
        + "). "
        + (
            "The reduced model is that close to this FE model; the gap says nothing about a real arm, whose "
            "distance from any of these models is larger."
            if below
            else "The gap is not below the ground truth's own uncertainty."
        )
    ]


# ------------------------------------------------------------------------------------------------- in time
def _moving(summary: PipelineSummary, controller: str, plant: str, rate: float) -> list[float]:
    effects = "none" if plant == "fem_static" else "all"
    return [
        r["mae_mm"]
        for r in summary.time_evaluation.get("rows", [])
        if (r["task"], r["controller"], r["plant"], r["control_hz"], r["effects"])
        == ("moving", controller, plant, rate, effects)
        and r["mae_mm"] is not None
    ]


def time_findings(summary: PipelineSummary) -> list[str]:
    """Moving targets static vs in time at each control rate, and the effects budget's largest share."""
    rows = summary.time_evaluation.get("rows", [])
    rates = list(dict.fromkeys(r["control_hz"] for r in rows if r["task"] == "moving"))
    if not rates:
        return []
    out = []
    lost = []
    for c in dict.fromkeys(r["controller"] for r in rows):
        static, in_time = _moving(summary, c, "fem_static", rates[0]), _moving(summary, c, "fem_time", rates[0])
        if not static or not in_time:
            continue
        change = float(np.mean(in_time) - np.mean(static))
        if c != IK_OPEN_LOOP and change > 0:
            lost.append(c)
        slower = [f"{r:g} Hz {value_range(_moving(summary, c, 'fem_time', r))}" for r in rates[1:]]
        out.append(
            f"- {_first_upper(LABELS.get(c, c))}, moving targets at {rates[0]:g} Hz: {value_range(static)} on the "
            f"static FE, {value_range(in_time)} on the FE in time ({change:+.1f} mm on average)"
            + (f"; in time at {', '.join(slower)}" if slower else "")
            + "."
        )
    budget = [b for b in summary.time_evaluation.get("effects_budget", []) if b["effect"] != "total"]
    for c in dict.fromkeys(b["controller"] for b in budget):
        mine = [b for b in budget if b["controller"] == c]
        top = max(mine, key=lambda b: b["budget_mm"])
        lowering = [f"{b['effect']} {b['budget_mm']:+.1f}" for b in mine if round(b["budget_mm"], 1) < 0]
        out.append(
            f"- Effects budget of {LABELS.get(c, c)} ({top['trajectory']}, {top['payload_g']:g} g, "
            f"{top['control_hz']:g} Hz; {top['mae_all_mm']:.1f} mm with every effect on): the largest share is "
            f"{top['effect']} ({top['budget_mm']:+.1f} mm)"
            + (f"; lowering it: {', '.join(lowering)} mm" if lowering else "")
            + "."
        )
    inertia_first = [
        c
        for c in lost
        if (mine := [b for b in budget if b["controller"] == c])
        and max(mine, key=lambda b: b["budget_mm"])["effect"] == "inertia"
    ]
    if inertia_first:
        out.append(
            "- Where the arm's inertia takes the largest share ("
            + ", ".join(LABELS.get(c, c) for c in inertia_first)
            + "), the loop corrects the whole measured error every period while the lightly damped arm is still "
            "moving from the last correction: it over-corrects and keeps the arm swinging. A step law tuned on the "
            "static plant has to be checked on the plant in time ([evaluation_in_time.md](evaluation_in_time.md))."
        )
    return out


# -------------------------------------------------------------------------------------------------- ladder
def ladder_findings(summary: PipelineSummary) -> list[str]:
    """RRL trained in time against RRL trained statically, the model-based loops, its gap and randomisation."""
    rows = summary.ladder
    timed = _ladder_mae(rows, ("reduced_time", False, RRL), "fem_time")
    if not timed:
        return []
    static = _ladder_mae(rows, ("reduced", False, RRL), "fem_time")
    out = [
        f"- RRL trained on the reduced model in time tracks within {value_range(timed)} on the FE in time"
        + (f", where the same method trained statically reaches {value_range(static)}" if static else "")
        + "."
    ]
    ik = _ladder_mae(rows, (None, False, IK_OPEN_LOOP), "fem_time")
    groups = [k for k in dict.fromkeys((r["train_level"], r["randomised"], r["policy"]) for r in rows)]
    if ik:
        beat = [k for k in groups if k[2] != IK_OPEN_LOOP and _beats(rows, k, (None, False, IK_OPEN_LOOP))]
        names = [f"{k[2]} ({k[0] or 'model-based'}{', randomised' if k[1] else ''})" for k in beat]
        out.append(
            f"- Closed loops that beat the IK feedforward ({value_range(ik)}) on the FE in time at every "
            "trajectory and payload: " + (", ".join(names) if names else "none") + "."
        )
    worst = {k: max(v) for k in groups if k[0] is None and (v := _ladder_mae(rows, k, "fem_time"))}
    if worst:  # the model-based controllers ranked by their worst case over trajectories and payloads
        best = min(worst, key=lambda k: worst[k])
        verdict = "below" if worst[best] < max(timed) else "not below"
        out.append(
            f"- The best model-based controller on the FE in time, by its worst case, is {LABELS.get(best[2], best[2])}"
            f" ({value_range(_ladder_mae(rows, best, 'fem_time'))}): {verdict} the worst case of RRL trained in time "
            f"({max(timed):.1f} mm)."
        )
    key = ("reduced_time", False, RRL)
    gaps = [g["gap_mm"] for g in summary.gap_time_mm if (g["train_level"], g["randomised"], g["policy"]) == key]
    transients = list(summary.calibration_time.get("heldout_mae_mm", {}).values())
    if gaps and transients:
        corrected = max(abs(g) for g in gaps) < min(transients)
        out.append(
            f"- Its gap in time is {min(gaps):+.2f} to {max(gaps):+.2f} mm, while the dynamic reduced model predicts "
            f"held-out open-loop FE transients to {value_range(transients)}"
            + (": in closed loop, the feedback corrects what the model gets wrong." if corrected else ".")
        )
    randomised = _ladder_mae(rows, ("reduced_time", True, RRL), "fem_time")
    if randomised:
        change = "lowers" if max(randomised) < max(timed) else "does not lower"
        out.append(
            f"- Domain randomisation {change} RRL's worst case on the FE in time ({max(timed):.1f} mm without, "
            f"{max(randomised):.1f} mm with)."
        )
    out += _prior_findings(rows)
    paper_obs = any(r.get("observation") == "paper" for r in rows if (r["train_level"], r["policy"]) == key[::2])
    if max(timed) > TARGET_TIME_MAE_MM and paper_obs:
        out.append(
            "- The paper's observation says where the target is, not where it is going: on a moving target a "
            "policy can only follow it."
        )
    return out


def _prior_findings(rows: list[dict[str, Any]]) -> list[str]:
    """RRL on the model-based prior against that prior and against the best model-based controller per cell."""
    key = ("reduced_time", False, RRL_FF_INTEGRAL)
    mine = _ladder_mae(rows, key, "fem_time")
    pairs = residual_versus_best(rows, key)
    if not mine or not pairs:
        return []
    prior = _ladder_mae(rows, (None, False, FF_INTEGRAL), "fem_time")
    change = [100.0 * (a / b - 1.0) for _, a, b, _ in pairs]
    best = sorted({name for *_, name in pairs})
    out = [
        f"- RRL trained in time on the ff_integral prior tracks within {value_range(mine)} on the FE in time"
        + (f" (its prior alone: {value_range(prior)})" if prior else "")
        + f"; against the best model-based controller of each cell ({', '.join(best)}) it is "
        f"{min(change):+.0f} % to {max(change):+.0f} %."
    ]
    return out


def _beats(rows: list[dict[str, Any]], key: LadderKey, other: LadderKey) -> bool:
    """`key` has a lower MAE than `other` on the FE in time at every trajectory and payload both have."""

    def mae(k: LadderKey) -> dict[tuple[str, float], float]:
        return {
            (r["trajectory"], r["payload_g"]): r["mae_mm"]
            for r in rows
            if (r["train_level"], r["randomised"], r["policy"], r["eval_plant"]) == (*k, "fem_time")
            and r["mae_mm"] is not None
        }

    mine, theirs = mae(key), mae(other)
    pairs = [(mine[p], theirs[p]) for p in mine if p in theirs]
    return bool(pairs) and all(a < b for a, b in pairs)


def calibration_time_table(cal: dict[str, Any]) -> list[str]:
    """The dynamic reduced model on held-out FE transients, per payload, beside its quasi-static error."""
    if not cal:
        return ["Not run."]
    held, quasi = cal["heldout_mae_mm"], cal.get("quasi_static_mae_mm", {})
    rows = [[g, f"{held[g]:.2f}", f"{quasi[g]:.2f}" if g in quasi else "—"] for g in held]
    return [
        f"Fitted to {cal['fe_transients']} FE transients of {cal['transient_duration_s']:g} s, scored on "
        f"{cal['heldout_transients_per_payload']} held-out transient(s) per payload; target ≤ "
        f"{cal['target_mae_mm']:g} mm: {'met' if cal['target_met'] else 'MISSED'}.",
        "",
        *markdown_table(
            ["payload [g]", "held-out transient MAE [mm]", "quasi-static model (static map, no inertia) [mm]"], rows
        ),
    ]


__all__ = [
    "GLANCE_ROWS",
    "LABELS",
    "calibration_time_table",
    "gap_findings",
    "glance_table",
    "ladder_findings",
    "static_findings",
    "time_findings",
    "trajectories_of",
]
