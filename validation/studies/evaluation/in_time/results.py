"""The results of the evaluation in time: table rows, the effects budget, convergence curves and tip tracks.

`summarise` turns the episodes of `validation.studies.evaluation.in_time.run` into a `TimeReport`. A row is one
(task, trajectory, payload, controller, plant, control rate, effects); its numbers are NaN when one of its
episodes ended in a solver failure (listed in `failures`), never a mean over the episodes that happened to work.
"""

from __future__ import annotations

import dataclasses
import math
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fidelity_levels.time_fe import EFFECT_NAMES, Effects
from softarm_fem import ArmSpec
from validation.studies.evaluation.in_time.episodes import Episode, EpisodeResult
from validation.units import to_mm

ROW_KEYS = (
    "task",
    "trajectory",
    "payload_g",
    "controller",
    "plant",
    "control_hz",
    "mae_mm",
    "final_mm",
    "effects",
    "payload_told",
)
"""The keys of every row of the JSON."""


@dataclass(frozen=True)
class TimeRow:
    """One row of the table: a controller on a plant for one task, payload and rate."""

    task: str  # "points" or "moving"
    trajectory: str
    payload_g: float  # [g]
    controller: str
    plant: str  # "fem_static" or "fem_time"
    control_hz: float  # [Hz]
    mae_mm: float  # [mm] points: mean error over the last settle window; moving: mean error over the lap
    final_mm: float  # [mm] error at the end of the episode (points: mean over the points)
    effects: str  # `Effects.label` of the plant: "none" for fem_static, "all" (or the effects on) for fem_time
    payload_told: bool = True  # False: the controller was not told the payload (it estimated what it needed)


@dataclass(frozen=True)
class BudgetRow:
    """The share of one effect in the moving-target MAE of one controller."""

    trajectory: str
    payload_g: float  # [g]
    controller: str
    control_hz: float  # [Hz]
    effect: str  # one of EFFECT_NAMES, or "total" (every effect at once)
    mae_all_mm: float  # [mm] MAE with every effect on
    mae_without_mm: float  # [mm] MAE with `effect` off (for "total": every effect off, the static FE)
    budget_mm: float  # [mm] mae_all_mm - mae_without_mm: what the effect costs (negative: it helps)


@dataclass(frozen=True)
class ConvergenceCurve:
    """The points task's error after each control step, averaged over the points."""

    trajectory: str
    payload_g: float  # [g]
    controller: str
    plant: str
    control_hz: float  # [Hz]
    effects: str
    time_s: list[float]  # [s] control instants, 0 = the start
    error_mm: list[float]  # [mm] mean true-tip error at each instant


@dataclass
class TimeReport:
    """What `evaluate_in_time` returns."""

    spec_hash: str
    rows: list[TimeRow]
    budget: list[BudgetRow]
    convergence: list[ConvergenceCurve]
    failures: list[str]
    simulated_s: float  # [s] simulated time of all episodes
    episode_wall_s: dict[str, float]  # [s] wall time of the episodes per controller (summed over workers)
    episode_cpu_s: dict[str, float]  # [s] CPU time of the episodes per controller (summed over workers)
    tracks: dict[tuple[str, float, str, str, float, str], tuple[np.ndarray, np.ndarray, np.ndarray]] = field(
        default_factory=dict
    )
    """(trajectory, payload [g], controller, plant, rate [Hz], effects) -> (times (K,) [s], targets (K, 3) [m],
    true tips (K, 3) [m]) of the moving task, for the figures (not in the JSON)."""
    controller_stats: dict[str, dict[str, float]] = field(default_factory=dict)
    """controller -> what its episodes counted, summed (MPC: "decisions", "fallbacks" to the feedforward after a QP
    that was not solved) and "decide_ms_max", the slowest decision [ms]."""

    def to_dict(self) -> dict[str, Any]:
        """The rows, budget and curves as JSON values (NaN, from a failed episode, as null)."""
        return {
            "spec_hash": self.spec_hash,
            "rows": [_clean(dataclasses.asdict(r)) for r in self.rows],
            "effects_budget": [_clean(dataclasses.asdict(b)) for b in self.budget],
            "convergence": [_clean(dataclasses.asdict(c)) for c in self.convergence],
            "failures": list(self.failures),
            "simulated_s": self.simulated_s,
            "episode_wall_s": dict(self.episode_wall_s),
            "episode_cpu_s": dict(self.episode_cpu_s),
            "controller_stats": {c: dict(v) for c, v in self.controller_stats.items()},
        }

    @staticmethod
    def from_dict(data: dict[str, Any]) -> TimeReport:
        """The report `to_dict` wrote (without the tracks, which the JSON does not keep; null back to NaN)."""

        def nan(d: dict[str, Any]) -> dict[str, Any]:
            return {
                k: float("nan")
                if v is None
                else ([float("nan") if x is None else x for x in v] if isinstance(v, list) else v)
                for k, v in d.items()
            }

        return TimeReport(
            spec_hash=data["spec_hash"],
            rows=[TimeRow(**nan(r)) for r in data["rows"]],
            budget=[BudgetRow(**nan(b)) for b in data["effects_budget"]],
            convergence=[ConvergenceCurve(**nan(c)) for c in data["convergence"]],
            failures=list(data["failures"]),
            simulated_s=float(data["simulated_s"]),
            episode_wall_s=dict(data["episode_wall_s"]),
            episode_cpu_s=dict(data["episode_cpu_s"]),
            controller_stats={c: dict(v) for c, v in data.get("controller_stats", {}).items()},
        )

    def row(self, task: str, trajectory: str, payload_g: float, controller: str, plant: str, **kw: Any) -> TimeRow:
        """The one row matching these fields (and `control_hz=`, `effects=` if given)."""
        want = {"task": task, "trajectory": trajectory, "payload_g": payload_g, "controller": controller}
        want |= {"plant": plant, **kw}
        hits = [r for r in self.rows if all(getattr(r, k) == v for k, v in want.items())]
        if len(hits) != 1:
            raise KeyError(f"{len(hits)} rows match {want}")
        return hits[0]


def _clean(d: dict[str, Any]) -> dict[str, Any]:
    def conv(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, list):
            return [conv(x) for x in v]
        return v

    return {k: conv(v) for k, v in d.items()}


def summarise(spec: ArmSpec, episodes: list[Episode], results: list[EpisodeResult], settle_window: float) -> TimeReport:
    """The report of a set of finished episodes (in plan order; `results[i]` belongs to `episodes[i]`).

    Args:
        spec: the arm.
        episodes, results: the episodes and what each produced.
        settle_window: [s] the points task's mae_mm is the mean error over the last settle_window seconds.
    """
    groups: dict[tuple, list[tuple[Episode, EpisodeResult]]] = defaultdict(list)
    for ep, res in zip(episodes, results, strict=True):
        g = round(ep.payload * 1e3, 9)
        key = (ep.task, ep.trajectory, g, ep.controller, ep.plant, ep.control_hz, ep.effects.label, ep.payload_told)
        groups[key].append((ep, res))
    rows, curves = [], []
    tracks: dict[tuple[str, float, str, str, float, str], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for (task, traj, g, c, plant, hz, label, told), members in groups.items():
        failed = any(res.failure for _, res in members)
        errs = np.stack([res.errors for _, res in members])  # (points, N + 1)
        if task == "points":
            window = min(errs.shape[1] - 1, max(1, round(settle_window * hz)))
            mae, final = errs[:, -window:].mean(), errs[:, -1].mean()
            times = members[0][1].times
            if told:  # the curves and tracks are of the controllers told the payload
                curves.append(
                    ConvergenceCurve(traj, g, c, plant, hz, label, times.tolist(), to_mm(errs.mean(0)).tolist())
                )
        else:
            ep, res = members[0]
            mae, final = errs[0, 1:].mean(), errs[0, -1]
            if told:
                tracks[(traj, g, c, plant, hz, label)] = (res.times, ep.targets, res.tips)
        nan = float("nan")
        mae_mm, final_mm = (nan, nan) if failed else (float(to_mm(mae)), float(to_mm(final)))
        rows.append(TimeRow(task, traj, g, c, plant, hz, mae_mm, final_mm, label, told))
    wall: dict[str, float] = defaultdict(float)
    cpu: dict[str, float] = defaultdict(float)
    stats: dict[str, dict[str, float]] = defaultdict(dict)
    for ep, res in zip(episodes, results, strict=True):
        wall[ep.controller] += res.wall_s
        cpu[ep.controller] += res.cpu_s
        mine = stats[ep.controller]
        for k in ("decisions", "fallbacks"):
            if k in res.stats:
                mine[k] = mine.get(k, 0.0) + float(res.stats[k])
        if "decide_ms_max" in res.stats:
            mine["decide_ms_max"] = max(mine.get("decide_ms_max", 0.0), float(res.stats["decide_ms_max"]))
    return TimeReport(
        spec_hash=spec.spec_hash,
        rows=rows,
        budget=effects_budget(rows),
        convergence=curves,
        failures=[res.failure for res in results if res.failure],
        simulated_s=float(sum(ep.simulated_s for ep in episodes)),
        episode_wall_s=dict(wall),
        episode_cpu_s=dict(cpu),
        tracks=tracks,
        controller_stats={c: v for c, v in stats.items() if v},
    )


def effects_budget(rows: list[TimeRow]) -> list[BudgetRow]:
    """Per moving target, payload, rate and controller that was also run with effects off: each effect's budget."""
    told = [r for r in rows if r.payload_told]
    by_key = {(r.task, r.trajectory, r.payload_g, r.controller, r.control_hz, r.plant, r.effects): r for r in told}
    out = []
    for r in told:
        if (r.task, r.plant, r.effects) != ("moving", "fem_time", "all"):
            continue
        key = (r.trajectory, r.payload_g, r.controller, r.control_hz)
        without = {e: by_key.get(("moving", *key, "fem_time", Effects().without(e).label)) for e in EFFECT_NAMES}
        if not all(w is not None for w in without.values()):
            continue
        for e, w in without.items():
            assert w is not None  # checked above
            out.append(BudgetRow(*key, e, r.mae_mm, w.mae_mm, r.mae_mm - w.mae_mm))
        static = by_key.get(("moving", *key, "fem_static", "none"))
        if static is not None:
            out.append(BudgetRow(*key, "total", r.mae_mm, static.mae_mm, r.mae_mm - static.mae_mm))
    return out


__all__ = ["ROW_KEYS", "BudgetRow", "ConvergenceCurve", "TimeReport", "TimeRow", "effects_budget", "summarise"]
