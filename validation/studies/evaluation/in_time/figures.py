"""Tables and figures of the evaluation in time (`validation.studies.evaluation.in_time.run`).

The tables are plain data (title, column names, rows of strings), rendered by the CLI (rich) or as Markdown; the
figures are PNGs (matplotlib, imported lazily through `validation.plots`).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fidelity_levels.time_fe import EFFECT_NAMES
from validation.plots import pyplot, save_figure
from validation.studies.evaluation.in_time.controllers import TIME_CONTROLLERS
from validation.studies.evaluation.in_time.results import ConvergenceCurve, TimeReport, TimeRow
from validation.units import to_mm

MAIN_EFFECTS = {"fem_static": "none", "fem_time": "all"}
"""The effects of the two plants in the main tables (the budget's other runs have tables of their own)."""


@dataclass(frozen=True)
class TableData:
    """A table as strings: its title, column names and rows."""

    title: str
    columns: list[str]
    rows: list[list[str]]

    def markdown(self) -> str:
        """The table in GitHub Markdown, its title as a bold line above it."""
        lines = [f"**{self.title}**", "", "| " + " | ".join(self.columns) + " |"]
        lines.append("|" + "---|" * len(self.columns))
        lines += ["| " + " | ".join(r) + " |" for r in self.rows]
        return "\n".join(lines)


def _main_rows(report: TimeReport, task: str) -> list[TimeRow]:
    return [r for r in report.rows if r.task == task and MAIN_EFFECTS.get(r.plant) == r.effects and r.payload_told]


def _mm(v: float) -> str:
    """[mm] to one decimal, to two below 10 mm (the model-based controllers' sub-millimetre errors)."""
    return "failed" if not np.isfinite(v) else (f"{v:.2f}" if abs(v) < 10.0 else f"{v:.1f}")


def time_tables(report: TimeReport) -> list[TableData]:
    """The points and the moving-target table (MAE and final error per controller, plant and rate), and the
    effects budget."""
    out = []
    titles = {
        "points": "fixed targets: error over the last second / at the end [mm], mean over the points, on the FE "
        "arm static and in time",
        "moving": "moving targets: MAE over the lap / error at its end [mm], on the FE arm static and in time",
    }
    for task, title in titles.items():
        rows = _main_rows(report, task)
        if not rows:
            continue
        cols = list(dict.fromkeys((r.plant, r.control_hz) for r in rows))
        cells = {(r.trajectory, r.payload_g, r.controller, r.plant, r.control_hz): r for r in rows}
        keys = list(dict.fromkeys((r.trajectory, r.payload_g) for r in rows))
        controllers = [c for c in TIME_CONTROLLERS if any(r.controller == c for r in rows)]
        body = []
        for traj, g in keys:
            for c in controllers:
                line = [traj, f"{g:g}", c]
                for plant, hz in cols:
                    r = cells.get((traj, g, c, plant, hz))
                    line.append("" if r is None else f"{_mm(r.mae_mm)} / {_mm(r.final_mm)}")
                body.append(line)
        header = ["trajectory", "payload [g]", "controller", *(f"{p.removeprefix('fem_')} {hz:g} Hz" for p, hz in cols)]
        out.append(TableData(title, header, body))
    if report.budget:
        b0 = report.budget[0]
        effects = [*EFFECT_NAMES, "total"]
        by = {(b.trajectory, b.controller, b.effect): b for b in report.budget}
        body = []
        for traj, c in dict.fromkeys((b.trajectory, b.controller) for b in report.budget):
            all_on = next(b.mae_all_mm for b in report.budget if (b.trajectory, b.controller) == (traj, c))
            line = [traj, c, _mm(all_on)]
            line += [("" if (traj, c, e) not in by else f"{by[(traj, c, e)].budget_mm:+.1f}") for e in effects]
            body.append(line)
        title = (
            f"effects budget, moving targets, {b0.payload_g:g} g, {b0.control_hz:g} Hz: "
            "MAE with all effects on minus MAE with one off [mm] (total: all on minus all off)"
        )
        out.append(TableData(title, ["trajectory", "controller", "MAE all on [mm]", *effects], body))
    untold = [r for r in report.rows if not r.payload_told]
    if untold:
        told = {
            (r.task, r.trajectory, r.payload_g, r.controller, r.plant, r.control_hz, r.effects): r
            for r in report.rows
            if r.payload_told
        }
        body = []
        for r in untold:
            ref = told.get((r.task, r.trajectory, r.payload_g, r.controller, r.plant, r.control_hz, r.effects))
            ratio = "" if ref is None or not ref.mae_mm > 0 else f"{r.mae_mm / ref.mae_mm:.2f}"
            known = "" if ref is None else _mm(ref.mae_mm)
            body.append(
                [r.task, r.trajectory, f"{r.payload_g:g}", r.controller, f"{r.plant.removeprefix('fem_')} "
                 f"{r.control_hz:g} Hz", known, _mm(r.mae_mm), ratio]
            )  # fmt: skip
        title = "payload not told to the controller: MAE told / not told [mm] and their ratio"
        header = ["task", "trajectory", "payload [g]", "controller", "plant", "told", "not told", "ratio"]
        out.append(TableData(title, header, body))
    if report.controller_stats:
        body = [
            [c, f"{v.get('decisions', 0):.0f}", f"{v.get('fallbacks', 0):.0f}", f"{v.get('decide_ms_max', 0.0):.0f}"]
            for c, v in report.controller_stats.items()
        ]
        title = "controller statistics over every episode (MPC: QP steps that fell back to the feedforward)"
        out.append(TableData(title, ["controller", "decisions", "fallbacks", "slowest decision [ms]"], body))
    return out


def time_markdown(report: TimeReport) -> str:
    """Every table of `time_tables` in Markdown, separated by blank lines."""
    return "\n\n".join(t.markdown() for t in time_tables(report)) + "\n"


def plot_time_tracking(
    report: TimeReport,
    path: str | Path,
    trajectory: str | None = None,
    payload_g: float | None = None,
    control_hz: float | None = None,
) -> Path:
    """Tip x, y, z vs time of every controller on a moving target, one column per plant, the target dashed.

    Args:
        report: the evaluation (its moving-task tracks).
        path: the PNG to write.
        trajectory, payload_g, control_hz: which run; default the first trajectory, the 200 g payload (else the
            first) and the first (the arm's own) control rate.
    """
    keys = [k for k in report.tracks if MAIN_EFFECTS.get(k[3]) == k[5]]
    if not keys:
        raise ValueError("the report has no moving-target runs to plot (run the 'moving' task)")
    trajectory = trajectory or keys[0][0]
    payloads = list(dict.fromkeys(k[1] for k in keys if k[0] == trajectory))
    payload_g = payload_g if payload_g is not None else (200.0 if 200.0 in payloads else payloads[0])
    control_hz = control_hz if control_hz is not None else keys[0][4]
    keys = [k for k in keys if (k[0], k[1], k[4]) == (trajectory, payload_g, control_hz)]
    plants = list(dict.fromkeys(k[3] for k in keys))
    controllers = [c for c in TIME_CONTROLLERS if any(k[2] == c for k in keys)]
    plt = pyplot()
    fig, axes = plt.subplots(3, len(plants), figsize=(5.5 * len(plants), 7), sharex=True, squeeze=False)
    for j, plant in enumerate(plants):
        for c_i, c in enumerate(controllers):
            key = (trajectory, payload_g, c, plant, control_hz, MAIN_EFFECTS[plant])
            if key not in report.tracks:
                continue
            times, targets, tips = report.tracks[key]
            for a in range(3):
                if c_i == 0:
                    axes[a, j].plot(times, to_mm(targets[:, a]), "k--", lw=1.2, label="target")
                axes[a, j].plot(times, to_mm(tips[:, a]), color=f"C{c_i}", lw=1.0, label=c)
        axes[0, j].set_title(f"{plant}")
        for a, name in enumerate("xyz"):
            axes[a, j].set_ylabel(f"tip {name} [mm]")
            axes[a, j].grid(alpha=0.3)
        axes[2, j].set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{trajectory}, {payload_g:g} g, control at {control_hz:g} Hz: true tip vs time")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_time_convergence(report: TimeReport, path: str | Path) -> Path:
    """Fixed targets: true-tip error vs time of every controller (mean over points, trajectories and payloads), one
    panel per plant, one line style per control rate."""
    curves: dict[tuple[str, str, float], list[ConvergenceCurve]] = defaultdict(list)
    for c in report.convergence:
        if MAIN_EFFECTS.get(c.plant) == c.effects:
            curves[(c.plant, c.controller, c.control_hz)].append(c)
    if not curves:
        raise ValueError("the report has no fixed-target runs to plot (run the 'points' task)")
    plants = list(dict.fromkeys(k[0] for k in curves))
    rates = list(dict.fromkeys(k[2] for k in curves))
    styles = ["-", "--", ":", "-."]
    plt = pyplot()
    fig, axes = plt.subplots(1, len(plants), figsize=(5.5 * len(plants), 4), sharey=True, squeeze=False)
    for j, plant in enumerate(plants):
        ax = axes[0, j]
        for c_i, controller in enumerate(TIME_CONTROLLERS):
            for r_i, hz in enumerate(rates):
                group = curves.get((plant, controller, hz))
                if not group:
                    continue
                err = np.mean([g.error_mm for g in group], axis=0)
                ax.plot(group[0].time_s, err, styles[r_i % 4], color=f"C{c_i}", label=f"{controller}, {hz:g} Hz")
        ax.set_title(plant)
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("true-tip error [mm] (mean over points)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("fixed targets: error after each control step")
    fig.tight_layout()
    return save_figure(fig, path)


__all__ = ["MAIN_EFFECTS", "TableData", "plot_time_convergence", "plot_time_tracking", "time_markdown", "time_tables"]
