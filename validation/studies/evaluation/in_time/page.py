"""The findings of the control study in time, written from an `softarm evaluate --time --json` file: a summary
table, every target said as met or missed with its number, and the full tables; spliced between marker comments into
docs/control_in_time.md (everything) and the README (the summary and the verdicts).

`softarm results --control JSON --control-page MD [--readme README]` writes them; tests/test_docs.py checks that the
committed page and README are what the committed JSON gives.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import write_atomic
from validation.studies.evaluation.in_time.figures import time_markdown
from validation.studies.evaluation.in_time.results import TimeReport
from validation.studies.evaluation.registry import CONTROLLER_NAMES, CONTROLLERS, FF_INTEGRAL, MPC

PAGE_BEGIN = "<!-- BEGIN control-in-time: written by `softarm results --control` from the JSON it names -->"
PAGE_END = "<!-- END control-in-time -->"

TARGETS: tuple[tuple[str, str, float], ...] = ((FF_INTEGRAL, "circle", 3.0), (FF_INTEGRAL, "viviani", 1.5))
TARGETS += ((MPC, "circle", 1.5), (MPC, "viviani", 1.5))
"""(controller, trajectory, MAE target [mm]) on the moving targets, FE in time, at the arm's rate, every payload."""
FIXED_TARGET = 0.1  # [mm] fixed targets, error over the last second, every payload, every model-based controller
UNKNOWN_RATIO = 1.5  # [-] MAE with the payload not told / MAE told


def _rows(data: dict[str, Any]) -> list[dict[str, Any]]:
    return [r for r in data["rows"] if r.get("payload_told", True) and r["effects"] in ("all", "none")]


def _span(values: Iterable[float | None]) -> str:
    v = [float("nan") if x is None else float(x) for x in values]
    if not v:
        return "—"
    if any(not math.isfinite(x) for x in v):
        return "failed"
    lo, hi = min(v), max(v)
    fmt = (lambda x: f"{x:.2f}") if hi < 10 else (lambda x: f"{x:.1f}")
    return fmt(lo) if fmt(lo) == fmt(hi) else f"{fmt(lo)}–{fmt(hi)}"


def summary_table(data: dict[str, Any], every_rate: bool = True) -> list[str]:
    """Markdown lines: per controller, the MAE range over the payloads on the FE in time (moving targets, each
    trajectory, at each rate or only the fastest) and the fixed targets' error over the last second (static FE and FE
    in time)."""
    rows = _rows(data)
    rates = sorted({r["control_hz"] for r in rows}, reverse=True)[: None if every_rate else 1]
    trajs = list(dict.fromkeys(r["trajectory"] for r in rows))
    cols = [(t, hz) for hz in rates for t in trajs]
    head = ["controller", *(f"moving {t}, {hz:g} Hz" for t, hz in cols), "fixed, static FE", "fixed, FE in time"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for c in (n for n in CONTROLLER_NAMES if any(r["controller"] == n for r in rows)):
        mine = [r for r in rows if r["controller"] == c]
        cells = [
            _span(r["mae_mm"] for r in mine if (r["task"], r["plant"], r["trajectory"], r["control_hz"])
                  == ("moving", "fem_time", t, hz))
            for t, hz in cols
        ]  # fmt: skip
        top = rates[0]
        for plant in ("fem_static", "fem_time"):
            cells.append(_span(r["mae_mm"] for r in mine if (r["task"], r["plant"], r["control_hz"])
                               == ("points", plant, top)))  # fmt: skip
        out.append(f"| {c} | " + " | ".join(cells) + " |")
    out.append("")
    out.append(
        f"MAE [mm], range over {', '.join(f'{g:g}' for g in sorted({r['payload_g'] for r in rows}))} g. *moving*: "
        "the circle in 10 s, the Viviani curve in 20 s, mean true-tip error over the lap; *fixed*: error over the last "
        f"second of each target's time budget, at {rates[0]:g} Hz."
    )
    return out


def verdicts(data: dict[str, Any]) -> list[str]:
    """One bullet per target of the control study in time: met or MISSED, with the number."""
    return [line for line, _ in _judged(data)]


def _judged(data: dict[str, Any]) -> list[tuple[str, bool | None]]:
    """(bullet, met: True / False, None where nothing is judged) per target of the control study in time."""
    rows = _rows(data)
    if not rows:
        return [("- no rows: nothing to judge", None)]
    top = max(r["control_hz"] for r in rows)
    out: list[tuple[str, bool | None]] = []
    for c, traj, limit in TARGETS:
        mine = [r["mae_mm"] for r in rows if (r["task"], r["plant"], r["trajectory"], r["controller"], r["control_hz"])
                == ("moving", "fem_time", traj, c, top)]  # fmt: skip
        out.append(_verdict(f"{c}, moving {traj}, FE in time, {top:g} Hz, every payload", limit, mine))
    model_based = [c for c in CONTROLLER_NAMES if not CONTROLLERS[c].learned and CONTROLLERS[c].needs]
    for plant in ("fem_time", "fem_static"):
        for c in model_based:
            mine = [r["mae_mm"] for r in rows if (r["task"], r["plant"], r["controller"], r["control_hz"])
                    == ("points", plant, c, top)]  # fmt: skip
            if mine:
                where = "FE in time" if plant == "fem_time" else "static FE"
                out.append(_verdict(f"{c}, fixed targets, {where}, every payload", FIXED_TARGET, mine))
    told = {
        (r["task"], r["trajectory"], r["payload_g"], r["controller"], r["plant"], r["control_hz"]): r["mae_mm"]
        for r in rows
    }
    for c in (FF_INTEGRAL, MPC):
        ratios = []
        for r in data["rows"]:
            if r.get("payload_told", True) or r["controller"] != c or r["plant"] != "fem_time" or r["task"] != "moving":
                continue
            known = told.get((r["task"], r["trajectory"], r["payload_g"], c, r["plant"], r["control_hz"]))
            if known and r["mae_mm"] is not None:
                ratios.append(r["mae_mm"] / known)
        if ratios:
            worst = max(ratios)
            met = worst <= UNKNOWN_RATIO
            line = f"- {c}, payload not told, moving targets, FE in time: ≤ {UNKNOWN_RATIO:g}× its MAE told: "
            out.append((line + f"{'met' if met else 'MISSED'} (worst ratio {worst:.2f})", met))
    stats = data.get("controller_stats", {}).get(MPC)
    if stats:
        line = f"- MPC steps that fell back to the feedforward: {stats.get('fallbacks', 0):.0f} of "
        out.append((line + f"{stats.get('decisions', 0):.0f} decisions", None))
    return out


def _verdict(what: str, limit: float, values: list[float | None]) -> tuple[str, bool | None]:
    """The bullet of one MAE target `limit` [mm] over `values` [mm] (None: a failed episode), and whether it is met."""
    what = f"{what}: ≤ {limit:g} mm"
    if not values:
        return f"- {what}: not run", None
    v = [float("nan") if x is None else float(x) for x in values]
    if any(not math.isfinite(x) for x in v):
        return f"- {what}: MISSED (a solver failure)", False
    met = max(v) <= limit
    return f"- {what}: {'met' if met else 'MISSED'} (worst {max(v):.2f} mm)", met


def page_block(data: dict[str, Any], source: str, full: bool) -> str:
    """The block between the markers: with `full`, the summary table at every rate, the verdicts and every table;
    without (the README), the summary table at the arm's rate and the verdicts counted."""
    lines = [PAGE_BEGIN, "", f"From `{source}` (`softarm evaluate --time`).", "", *summary_table(data, full), ""]
    judged = _judged(data)
    if not full:
        met, missed = sum(m is True for _, m in judged), sum(m is False for _, m in judged)
        lines += [f"Targets: {met} met, {missed} missed, each with its number in the study's page.", ""]
        lines.append(PAGE_END)
        return "\n".join(lines)
    lines += ["Targets:", "", *(line for line, _ in judged), ""]
    lines += ["### Every table", "", time_markdown(TimeReport.from_dict(data)).rstrip(), ""]
    sweep = data.get("speed_sweep") or []
    if sweep:
        lines += ["MAE against the target's speed (FE in time) [mm]:", ""]
        lines += ["| controller | " + " | ".join(f"{r['speed_mm_s']:.0f} mm/s" for r in sweep
                  if r["controller"] == sweep[0]["controller"]) + " |"]  # fmt: skip
        speeds = [r["speed_mm_s"] for r in sweep if r["controller"] == sweep[0]["controller"]]
        lines += ["|---|" + "---|" * len(speeds)]
        for c in dict.fromkeys(r["controller"] for r in sweep):
            by = {r["speed_mm_s"]: r["mae_mm"] for r in sweep if r["controller"] == c}
            lines += [f"| {c} | " + " | ".join(_span([by.get(s)]) for s in speeds) + " |"]
        lines += [""]
    lines.append(PAGE_END)
    return "\n".join(lines)


def splice(text: str, block: str, path: Path) -> str:
    """`text` with the block between the markers replaced by `block`.

    Raises:
        SoftarmInputError: the markers are missing.
    """
    begin, end = text.find(PAGE_BEGIN), text.find(PAGE_END)
    if begin < 0 or end < begin:
        raise SoftarmInputError(f"{path}: has no control-in-time markers ({PAGE_BEGIN!r} then {PAGE_END!r})")
    return text[:begin] + block + text[end + len(PAGE_END) :]


def load(path: str | Path) -> dict[str, Any]:
    """The evaluation's JSON.

    Raises:
        SoftarmInputError: missing, not JSON, or without rows.
    """
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except FileNotFoundError as exc:
        raise SoftarmInputError(f"{p}: no such file (write it with softarm evaluate --time --json)") from exc
    except json.JSONDecodeError as exc:
        raise SoftarmInputError(f"{p}: not JSON ({exc})") from exc
    if not isinstance(data, dict) or "rows" not in data:
        raise SoftarmInputError(f"{p}: not the JSON of softarm evaluate --time (no 'rows')")
    return data


def spliced(json_path: str | Path, path: str | Path, full: bool, data: dict[str, Any] | None = None) -> str:
    """The text of `path` with its block as the JSON gives it (the full block for the page, the short one for the
    README); the JSON named relative to `path`'s folder."""
    source, target = Path(json_path), Path(path)
    try:
        rel: Path | str = source.resolve().relative_to(target.resolve().parent)
    except ValueError:
        rel = source
    block = page_block(load(source) if data is None else data, str(rel), full)
    return splice(target.read_text(), block, target)


def write_pages(json_path: str | Path, page: str | Path, readme: str | Path | None = None) -> list[Path]:
    """Splice the full block into `page` and the short one into `readme`; returns the files written."""
    data = load(json_path)
    out = []
    for path, full in ((Path(page), True), *(((Path(readme), False),) if readme is not None else ())):
        new = spliced(json_path, path, full, data)
        if new != path.read_text():
            write_atomic(path, new)
        out.append(path)
    return out


__all__ = [
    "PAGE_BEGIN",
    "PAGE_END",
    "TARGETS",
    "load",
    "page_block",
    "splice",
    "spliced",
    "summary_table",
    "verdicts",
    "write_pages",
]
