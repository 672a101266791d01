"""The generated block of docs/modelling.md about the dynamic reduced model scored as a model, from the calibration's
JSON alone (`softarm calibrate --in-time --json`): held-out MAE and max per kind and rate, the horizon table, the
modes table, the error by cause and the targets.
"""

from __future__ import annotations

import math
from typing import Any

BEGIN = "<!-- BEGIN GENERATED: dynamic model score (docs/studies/dynamic_model.py --page, from its JSON) -->"
END = "<!-- END GENERATED: dynamic model score -->"
README_BEGIN = "<!-- BEGIN dynamic-model (docs/studies/dynamic_model.py) -->"
README_END = "<!-- END dynamic-model -->"
KIND_ORDER = ("step", "ramp", "chirp", "trajectory")
KIND_PLURAL = {
    "step": "steps",
    "ramp": "ramps",
    "chirp": "chirps",
    "trajectory": "trajectories",
}
TARGET_CALIBRATION_MIN = 10.0  # [min] `softarm calibrate --in-time` at its defaults on 2 cores


def _f(v: float | None, digits: int = 2) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def payload_means(rows: list[dict[str, Any]]) -> dict[float, float]:
    """Mean `mae_mm` of the held-out rows per `payload_g`."""
    by: dict[float, list[float]] = {}
    for r in rows:
        by.setdefault(r["payload_g"], []).append(r["mae_mm"])
    return {p: sum(v) / len(v) for p, v in by.items()}


def _per_kind(heldout: list[dict[str, Any]]) -> list[str]:
    payloads = sorted({r["payload_g"] for r in heldout})
    rates = sorted({r["control_hz"] for r in heldout}, reverse=True)
    head = "| kind | rate [Hz] | " + " | ".join(f"MAE {p:g} g" for p in payloads) + " | max [mm] |"
    lines = [head, "|---|---|" + "---|" * (len(payloads) + 1)]
    for kind in KIND_ORDER:
        for hz in rates:
            rows = [r for r in heldout if r["kind"] == kind and r["control_hz"] == hz]
            if not rows:
                continue
            means = payload_means(rows)
            cells = [_f(means[p]) if p in means else "-" for p in payloads]
            worst = max(r["max_mm"] for r in rows)
            names = sorted({r["trajectory_or_step"] for r in rows}) if kind == "trajectory" else []
            label = f"{kind} ({', '.join(names)})" if names else f"{kind} ({len(rows) // len(payloads)} per payload)"
            lines.append(f"| {label} | {hz:g} | " + " | ".join(cells) + f" | {_f(worst, 1)} |")
    return lines


def _modes(modes: list[dict[str, Any]]) -> list[str]:
    payloads = sorted({m["payload_g"] for m in modes})
    lines = [
        "| payload [g] | poses | FE first mode [Hz] | model [Hz] | worst frequency error | FE damping ratio | "
        "model | worst damping error |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p in payloads:
        rows = [m for m in modes if m["payload_g"] == p]
        n = len(rows)
        mean = {k: sum(m[k] for m in rows) / n for k in ("fe_hz", "model_hz", "fe_zeta", "model_zeta")}
        df = max(abs(m["model_hz"] / m["fe_hz"] - 1.0) for m in rows)
        dz = max(abs(m["model_zeta"] / m["fe_zeta"] - 1.0) for m in rows)
        lines.append(
            f"| {p:g} | {n} | {mean['fe_hz']:.3f} | {mean['model_hz']:.3f} | {100 * df:.1f} % | "
            f"{mean['fe_zeta']:.4f} | {mean['model_zeta']:.4f} | {100 * dz:.0f} % |"
        )
    return lines


def _causes(causes: list[dict[str, Any]]) -> list[str]:
    lines = ["| part | its own error | MAE with the FE's in its place [mm] |", "|---|---|---|"]
    for c in causes:
        err = "" if c["part_error"] is None else f"{c['part_error']:.3g} {c['unit']}"
        extra = []
        if "frequency_pct" in c:
            extra.append(f"frequency {c['frequency_pct']:.2f} %")
        if "relative_pct" in c:
            extra.append(f"MAE {c['relative_pct']:.2f} % of the travel")
        if "poses" in c:
            extra.append(f"{c['poses']} poses")
        if "outside_bounds_pct" in c:
            extra.append(f"{c['outside_bounds_pct']:.0f} % of the poses outside the bounds, left out")
        if extra:
            err = f"{err}; {'; '.join(extra)}" if err else "; ".join(extra)
        replaced = _f(c["mae_mm"])
        if c["mae_mm"] is not None and c.get("baseline_mm") is not None and "outside_bounds_pct" in c:
            replaced += f" (model on the same instants: {_f(c['baseline_mm'])})"
        lines.append(f"| {c['cause']} | {err} | {replaced} |")
    return lines


def page(doc: dict[str, Any]) -> list[str]:
    """The block (both markers included) from a calibration JSON holding `score` and `targets`."""
    score, targets = doc["score"], doc["targets"]
    horizon = " | ".join(f"{h['horizon_s']:g} s" for h in score["horizon"])
    lines = [
        BEGIN,
        "",
        f"`softarm calibrate --in-time` at its defaults on the default arm ({doc['fe_transients']} FE transients "
        f"for the fit and its own held-out score, {doc['eigen_poses']} eigen-analyses; the model score "
        f"{score['wall_s'] / 60:.1f} min of it), every transient open loop from rest, the model on the same commands "
        "at the same rate. Held-out tip MAE over time [mm] per payload, and the largest error at any instant:",
        "",
        *_per_kind(score["heldout"]),
        "",
        "MAE over the first H seconds from rest (the error a prediction over that horizon pays), every fit-rate "
        "held-out transient pooled:",
        "",
        "| horizon | " + horizon + " |",
        "|---|" + "---|" * len(score["horizon"]),
        "| MAE [mm] | " + " | ".join(_f(h["mae_mm"]) for h in score["horizon"]) + " |",
        "",
        "The first bending mode at Sobol workspace poses: the FE's eigen-analysis (undamped frequency; damping ratio "
        "from the damped eigen-analysis with the arm's Kelvin-Voigt damping) beside the model's law:",
        "",
        *_modes(score["modes"]),
        "",
        "The error by cause, on the held-out steps and ramps at the fit's rate: each part of the model against the "
        "FE's own value of it, and the held-out MAE once that part is the FE's:",
        "",
        *_causes(score["causes"]),
        "",
        "Targets:",
        "",
    ]
    names = {
        "heldout_mae_mm": "held-out MAE ≤ {t:g} mm at every payload (the worst payload, every kind and rate pooled)",
        "heldout_max_mm": "held-out max ≤ {t:g} mm",
        "first_mode_hz_error_pct": "first-mode frequency within {t:g} % of the FE's eigen-analysis at every pose",
        "first_mode_zeta_error_pct": "first-mode damping ratio within {t:g} % of the FE's damped eigen-analysis",
    }
    for key, text in names.items():
        t = targets[key]
        lines.append(f"- {text.format(t=t['target'])}: {'met' if t['met'] else 'MISSED'} ({t['value']:.3g})")
    lines.append(_calibration_time(doc))
    return [*lines, *_alternatives(doc), "", END]


def _swing_axes(doc: dict[str, Any]) -> str:
    return str(doc.get("swing_axes", "bending"))  # written before calibrations recorded them: the only axes then


def _summary(doc: dict[str, Any]) -> dict[str, float | None]:
    """The numbers one calibration is compared on: the targets' values, the steps and ramps at the fit's rate (the
    cause table's first row) and the swing axes' angle to the FE's eigenvectors."""
    causes = doc["score"]["causes"]
    axes = [c for c in causes if c["cause"].startswith("first pair's swing axes")]
    return {
        **{key: t["value"] for key, t in doc["targets"].items()},
        "steps_and_ramps_mm": causes[0]["mae_mm"],
        "axis_deg": axes[0]["part_error"] if axes else None,
    }


def _alternatives(doc: dict[str, Any]) -> list[str]:
    """The comparison with other calibrations of the same arm (`alternatives`: name -> a calibration JSON)."""
    others = doc.get("alternatives", {})
    if not others:
        return []
    lines = [
        "",
        "The same calibration with other model structures (`softarm calibrate --in-time` options), scored alike:",
        "",
        "| model | held-out MAE, worst payload [mm] | max [mm] | steps and ramps at the fit's rate [mm] | "
        "first-mode frequency error [%] | damping error [%] | swing axes vs the FE's eigenvectors [deg] |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, d in [(f"defaults (swing axes {_swing_axes(doc)})", doc), *others.items()]:
        v = _summary(d)
        cells = [
            v["heldout_mae_mm"],
            v["heldout_max_mm"],
            v["steps_and_ramps_mm"],
            v["first_mode_hz_error_pct"],
            v["first_mode_zeta_error_pct"],
            v["axis_deg"],
        ]
        lines.append(f"| {name} | " + " | ".join("-" if c is None else f"{c:.3g}" for c in cells) + " |")
    return lines


def _calibration_time(doc: dict[str, Any]) -> str:
    minutes = doc["wall_s"] / 60.0
    verdict = "met" if minutes <= TARGET_CALIBRATION_MIN else "MISSED"
    return (
        f"- `softarm calibrate --in-time` at its defaults ≤ {TARGET_CALIBRATION_MIN:g} min on 2 cores: {verdict} "
        f"({minutes:.1f} min, the fit {(doc['wall_s'] - doc['score']['wall_s']) / 60:.1f} min)"
    )


def readme(doc: dict[str, Any]) -> list[str]:
    """The README's line: the held-out MAE range per kind at the arm's rate, and the MAE target."""
    score = doc["score"]
    rate = max(r["control_hz"] for r in score["heldout"])
    parts = []
    for kind in KIND_ORDER[::-1]:
        means = payload_means([r for r in score["heldout"] if r["kind"] == kind and r["control_hz"] == rate])
        if means:
            parts.append(f"{KIND_PLURAL[kind]} {min(means.values()):.2f}-{max(means.values()):.2f}")
    t = doc["targets"]["heldout_mae_mm"]
    return [
        README_BEGIN,
        f"Dynamic reduced model, open loop on held-out FE transients ({rate:g} Hz, 0-300 g), MAE [mm]: "
        f"{', '.join(parts)} (≤ {t['target']:g} mm {'met' if t['met'] else 'MISSED'}, "
        "[why](docs/modelling.md#the-dynamic-reduced-model)).",
        README_END,
    ]


def splice(text: str, block: list[str], begin: str = BEGIN, end: str = END) -> str:
    """`text` with its generated block from `begin` to `end` replaced by `block` (which holds both markers).

    Raises:
        ValueError: `text` has no such block.
    """
    if begin not in text or end not in text:
        raise ValueError(f"no generated block ({begin} ... {end}) to replace")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return head + "\n".join(block) + tail


__all__ = ["BEGIN", "END", "README_BEGIN", "README_END", "page", "payload_means", "readme", "splice"]
