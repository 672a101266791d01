"""report.md's fidelity ladder of training: which level to train on, judged on both FE plants, and the targets in time.

Reads only summary.json's ``ladder``, ``gap_time_mm``, ``efficiency_time`` and ``calibration_time`` (see
`validation.studies.training_in_time.ladder` and `validation.pipeline.in_time`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from validation import paper
from validation.studies.evaluation.registry import MODEL_BASED, RRL_FF_INTEGRAL

TARGET_TIME_MAE_MM = 2.0
"""[mm] RRL trained on the dynamic reduced model, on the FE in time, at every payload on both trajectories."""
TARGET_TIME_GAP_MM = 0.5
"""[mm] its sim-to-sim gap in time."""
TARGET_PIPELINE_MIN = 30.0
"""[min] the full pipeline on 2 cores."""
TARGET_PRIOR_MAE_MM = 1.5
"""[mm] RRL on the model-based prior, on the FE in time, at every payload on both trajectories."""
TARGET_PRIOR_GAIN = 0.25
"""[-] ... and at least this fraction below the best model-based controller of the same cell."""

_LEVEL_LABELS = {
    ("pcc", False): "PCC (static)",
    ("reduced", False): "reduced (static)",
    ("reduced_time", False): "reduced in time",
    ("reduced_time", True): "reduced in time, randomised",
    (None, False): "none (model-based on PCC)",
}


def _range(values: Iterable[float]) -> str:
    v = [x for x in values if x is not None]
    if not v:
        return "–"
    lo, hi = min(v), max(v)
    return f"{lo:.1f}" if abs(hi - lo) < 0.05 else f"{lo:.1f}–{hi:.1f}"


def ladder_section(summary: Any) -> list[str]:
    """The ladder table (MAE ranges over 0–300 g), the gap in time, and the targets in time, said plainly."""
    rows: list[dict[str, Any]] = summary.ladder
    lines = ["## The fidelity ladder of training (headline table)", ""]
    if not rows:
        return [*lines, "Not run (`PipelineConfig.ladder` off).", ""]
    trajectories = list(dict.fromkeys(r["trajectory"] for r in rows))
    gaps = summary.gap_time_mm
    lines += [
        "Which model does a lab need to train on? Each policy (rows: its training level) tracks the paper's "
        "trajectories as moving targets at the arm's control rate, deciding from the measured tip; cells: MAE "
        "[mm] over 0–300 g on the static FE (`fem_static`: a new equilibrium every period) and on the FE in time "
        "(`fem_time`: inertia, valve lag, creep, the sensor). `gap` = MAE on the FE in time − MAE on the "
        "policy's own training level, on the same targets.",
        "",
    ]
    header = ["trained on", "policy", "prior / observation"]
    header += [f"{t} {p}" for t in trajectories for p in ("fem_static", "fem_time")]
    header += ["gap in time [mm]"]
    body = []
    groups = dict.fromkeys((r["train_level"], r["randomised"], r["policy"]) for r in rows)
    for level, randomised, policy in groups:
        cells = []
        for t in trajectories:
            for p in ("fem_static", "fem_time"):
                cells.append(
                    _range(
                        r["mae_mm"]
                        for r in rows
                        if (r["train_level"], r["randomised"], r["policy"], r["trajectory"], r["eval_plant"])
                        == (level, randomised, policy, t, p)
                    )
                )
        gap = [
            g["gap_mm"] for g in gaps if (g["train_level"], g["randomised"], g["policy"]) == (level, randomised, policy)
        ]
        how = next(
            (f"{r['prior']} / {r['observation']}" for r in rows
             if (r["train_level"], r["randomised"], r["policy"]) == (level, randomised, policy) and r.get("prior")),
            "–",
        )  # fmt: skip
        body.append([_LEVEL_LABELS.get((level, randomised), str(level)), policy, how, *cells, _signed_range(gap)])
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return [*lines, "", *time_targets(summary), ""]


def _signed_range(values: list[float]) -> str:
    if not values:
        return "–"
    lo, hi = min(values), max(values)
    return f"{lo:+.1f}" if abs(hi - lo) < 0.05 else f"{lo:+.1f} to {hi:+.1f}"


def time_targets(summary: Any) -> list[str]:
    """The targets of training in time, each said plainly as met or missed."""
    rows = summary.ladder

    def mae(level: str | None, policy: str, plant: str) -> list[float]:
        return [
            r["mae_mm"]
            for r in rows
            if (r["train_level"], r["randomised"], r["policy"], r["eval_plant"]) == (level, False, policy, plant)
        ]

    rrl = mae("reduced_time", "rrl", "fem_time")
    jac = mae(None, "jacobian_closed_loop", "fem_time")
    out = []
    if rrl:
        worst = max(rrl)
        verdict = "met" if worst <= TARGET_TIME_MAE_MM else "MISSED"
        out.append(
            f"- RRL trained in time, on the FE in time ≤ {TARGET_TIME_MAE_MM:g} mm at every payload on both "
            f"trajectories: {verdict} (worst {worst:.2f} mm; paper, on its own model: 4.8–7.6 mm)."
        )
        if jac:
            better = _paired_better(rows)
            out.append(
                f"- ... and better than the Jacobian closed loop on the same plant and targets: "
                f"{'met' if better else 'MISSED'} (Jacobian loop {_range(jac)} mm)."
            )
    key = ("reduced_time", False, "rrl")
    gaps = [abs(g["gap_mm"]) for g in summary.gap_time_mm if (g["train_level"], g["randomised"], g["policy"]) == key]
    if gaps:
        verdict = "met" if max(gaps) <= TARGET_TIME_GAP_MM else "MISSED"
        out.append(f"- its sim-to-sim gap in time ≤ {TARGET_TIME_GAP_MM:g} mm: {verdict} (largest {max(gaps):.2f} mm).")
    out += _prior_targets(rows)
    eff = summary.efficiency_time
    if eff:
        out.append(_efficiency_line(eff))
    cal = summary.calibration_time
    if cal:
        worst_cal = max(cal["heldout_mae_mm"].values())
        out.append(
            f"- dynamic reduced model, held-out FE transient MAE ≤ {cal['target_mae_mm']:g} mm at every payload: "
            f"{'met' if cal['target_met'] else 'MISSED'} (worst {worst_cal:.2f} mm{_model_score(cal)})."
        )
    minutes = summary.wall_s / 60.0
    if not summary.config.get("quick") and not summary.reused_stages:
        verdict = "met" if minutes <= TARGET_PIPELINE_MIN else "MISSED"
        out.append(f"- full pipeline ≤ {TARGET_PIPELINE_MIN:g} min on 2 cores: {verdict} ({minutes:.1f} min).")
    return out


def _model_score(cal: dict[str, Any]) -> str:
    """The model score's kinds, max and first-mode errors, as a clause (empty without a score)."""
    score, targets = cal.get("score"), cal.get("targets")
    if not score or not targets:
        return ""
    by: dict[str, list[float]] = {}
    for r in score["heldout"]:
        by.setdefault(r["kind"], []).append(r["mae_mm"])
    kinds = ", ".join(f"{k} {sum(v) / len(v):.2f}" for k, v in by.items())
    return (
        f"; open loop by kind, mean: {kinds}; max {targets['heldout_max_mm']['value']:.1f} mm; first mode "
        f"{targets['first_mode_hz_error_pct']['value']:.1f} % in frequency, "
        f"{targets['first_mode_zeta_error_pct']['value']:.0f} % in damping off the FE's eigen-analysis"
    )


def residual_versus_best(
    rows: list[dict[str, Any]], key: tuple[str | None, bool, str]
) -> list[tuple[str, float, float, str]]:
    """Per (trajectory, payload) cell on the FE in time: (trajectory, the residual policy `key`'s MAE, the best
    model-based controller's MAE, its name), [mm]; the cells where both ran."""
    cells: dict[tuple[str, float], list[tuple[float, str]]] = {}
    for r in rows:
        if r["eval_plant"] == "fem_time" and r["policy"] in MODEL_BASED and r["mae_mm"] is not None:
            cells.setdefault((r["trajectory"], r["payload_g"]), []).append((r["mae_mm"], r["policy"]))
    out = []
    for r in rows:
        if (r["train_level"], r["randomised"], r["policy"], r["eval_plant"]) == (*key, "fem_time"):
            best = min(cells.get((r["trajectory"], r["payload_g"]), []), default=None)
            if best is not None and r["mae_mm"] is not None:
                out.append((r["trajectory"], r["mae_mm"], best[0], best[1]))
    return out


def _prior_targets(rows: list[dict[str, Any]]) -> list[str]:
    """RRL on the model-based prior: its MAE target, and its margin on the best model-based controller per cell."""
    pairs = residual_versus_best(rows, ("reduced_time", False, RRL_FF_INTEGRAL))
    if not pairs:
        return []
    worst = max(a for _, a, _, _ in pairs)
    margin = min(1.0 - a / b for _, a, b, _ in pairs)  # the smallest relative improvement over a cell's best
    return [
        f"- RRL in time on the model-based prior ff_integral, on the FE in time ≤ {TARGET_PRIOR_MAE_MM:g} mm at "
        f"every payload on both trajectories: {'met' if worst <= TARGET_PRIOR_MAE_MM else 'MISSED'} (worst "
        f"{worst:.2f} mm).",
        f"- ... and ≥ {100 * TARGET_PRIOR_GAIN:.0f} % below the best model-based controller of the same cell: "
        f"{'met' if margin >= TARGET_PRIOR_GAIN else 'MISSED'} (smallest margin {100 * margin:+.0f} %; negative: "
        "worse than that controller).",
    ]


def _paired_better(rows: list[dict[str, Any]]) -> bool:
    """RRL trained in time beats the Jacobian loop on the FE in time on every trajectory and payload."""
    jac = {
        (r["trajectory"], r["payload_g"]): r["mae_mm"]
        for r in rows
        if (r["policy"], r["eval_plant"]) == ("jacobian_closed_loop", "fem_time")
    }
    pairs = [
        (r["mae_mm"], jac[(r["trajectory"], r["payload_g"])])
        for r in rows
        if (r["train_level"], r["randomised"], r["policy"], r["eval_plant"])
        == ("reduced_time", False, "rrl", "fem_time")
        and (r["trajectory"], r["payload_g"]) in jac
    ]
    return bool(pairs) and all(a < b for a, b in pairs)


def _efficiency_line(eff: dict[str, Any]) -> str:
    """RRL vs RL env steps on the FE in time: the target at 5 mm, and the same comparison at 10 mm."""
    target = paper.STEPS_RATIO

    def steps(interval: list[int] | None, name: str) -> str:
        if interval is None:
            return f"{name} not within its {eff['budgets'][name]:,} steps"
        return f"{name} in {interval[0]:,}–{interval[1]:,} steps"

    def verdict(k: str) -> str:
        rrl, rl, ratio = eff.get(f"rrl_steps_to_{k}"), eff.get(f"rl_steps_to_{k}"), eff.get(f"ratio_interval_{k}")
        detail = f"({steps(rrl, 'rrl')}, {steps(rl, 'rl')})"
        if ratio is not None:
            word = "met" if ratio[1] <= target else "MISSED" if ratio[0] > target else "undecided"
            return f"{word}, ratio {ratio[0]:.3f}–{ratio[1]:.3f} {detail}"
        if rrl is not None and rl is None:
            bound = rrl[1] / eff["budgets"]["rl"]
            word = "met" if bound <= target else "not measurable"
            return f"{word}: ratio below {bound:.3f}, RL needs more than its budget {detail}"
        return f"not measurable {detail}"

    line = f"- RRL reaches 5 mm on the FE in time in ≤ {target:g} of RL's env steps: {verdict('5mm')}."
    if "rrl_steps_to_2mm" in eff:
        line += f" At 2 mm: {verdict('2mm')}."
    if "rrl_steps_to_10mm" in eff:
        line += f" At 10 mm: {verdict('10mm')}."
    for k in ("5mm", "2mm"):
        name = "rrl_ff_integral"
        if f"{name}_steps_to_{k}" in eff:
            ratio = eff.get(f"ratio_interval_{k}_{name}")
            interval = eff[f"{name}_steps_to_{k}"]
            reached = "not within its budget" if interval is None else f"in {interval[0]:,}–{interval[1]:,} steps"
            share = "" if ratio is None else f", ratio to RL {ratio[0]:.3f}–{ratio[1]:.3f}"
            line += f" RRL on ff_integral reaches {k[:-2]} mm {reached}{share}."
    return line


__all__ = [
    "TARGET_PIPELINE_MIN",
    "TARGET_PRIOR_GAIN",
    "TARGET_PRIOR_MAE_MM",
    "TARGET_TIME_GAP_MM",
    "TARGET_TIME_MAE_MM",
    "ladder_section",
    "residual_versus_best",
    "time_targets",
]
