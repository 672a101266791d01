"""MAE against the target's speed: the moving task at a sweep of lap times, every controller, on the FE in time.

A controller that only follows the target (feedforward without lead, a loop on the error) loses precision in
proportion to the speed; one that anticipates (preview, MPC) keeps it until the arm's bandwidth. One row per lap time
and controller, at one trajectory, payload and control rate (the evaluation's first rate by default).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError
from validation.plots import pyplot, save_figure
from validation.studies.evaluation.in_time.controllers import TIME_CONTROLLERS
from validation.studies.evaluation.in_time.run import (
    FINE_POINTS,
    TimeEvaluationConfig,
    evaluate_in_time,
    plan_episodes,
)
from validation.trajectories import closed_polyline_length

if TYPE_CHECKING:
    from training.policy import TrainedPolicy

MAX_SWEEP_LAPS = 12  # [-] lap times in one sweep (each is a full moving-task run per controller)


@dataclass(frozen=True)
class SpeedRow:
    """One controller at one lap time."""

    trajectory: str
    payload_g: float  # [g]
    control_hz: float  # [Hz]
    lap_s: float  # [s]
    speed_mm_s: float  # [mm/s] the target's mean speed along the closed curve
    controller: str
    mae_mm: float  # [mm] mean true-tip error over the lap, FE in time (NaN: a solver failure)


def speed_sweep(
    spec: ArmSpec,
    policies: Mapping[str, TrainedPolicy],
    config: TimeEvaluationConfig,
    laps: tuple[float, ...],
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[SpeedRow]:
    """The moving task of `config`'s first trajectory at each lap time [s] of `laps`, at its budget payload and first
    control rate, on the FE in time, every controller of `config`.

    Raises:
        SoftarmInputError: no lap time, too many, or one not a finite number > 0 s.
    """
    if not 1 <= len(laps) <= MAX_SWEEP_LAPS or not all(0.0 < lap < float("inf") for lap in laps):
        raise SoftarmInputError(f"lap sweep {laps!r} s must be 1 to {MAX_SWEEP_LAPS} finite lap times > 0 s")
    traj = config.trajectories[0]
    hz = config.rates(spec)[0]
    length = closed_polyline_length(config.resolved[traj].resampled(FINE_POINTS).points)
    rows = []
    for i, lap in enumerate(laps):
        cfg = dataclasses.replace(
            config,
            trajectories=(traj,),
            payloads=(config.budget_payload,),
            tasks=("moving",),
            plants=("fem_time",),
            control_hz=(hz,),
            lap_times=((traj, float(lap)),),
            effects_budget=False,
            payload_unknown=False,
        )
        report = evaluate_in_time(spec, policies, cfg, scheduler, workers, episodes=plan_episodes(spec, policies, cfg))
        for r in report.rows:
            rows.append(SpeedRow(traj, r.payload_g, hz, float(lap), length / lap * 1e3, r.controller, r.mae_mm))
        if progress:
            progress(i + 1, len(laps))
    return rows


def plot_speed_sweep(rows: list[SpeedRow], path: str | Path) -> Path:
    """MAE [mm] against the target's speed [mm/s] of every controller (log MAE), one line each."""
    if not rows:
        raise ValueError("no speed-sweep rows to plot")
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for i, c in enumerate(n for n in TIME_CONTROLLERS if any(r.controller == n for r in rows)):
        mine = sorted((r for r in rows if r.controller == c), key=lambda r: r.speed_mm_s)
        ax.plot([r.speed_mm_s for r in mine], [r.mae_mm for r in mine], "o-", color=f"C{i}", label=c)
    r0 = rows[0]
    ax.set_yscale("log")
    ax.set_xlabel("target speed [mm/s]")
    ax.set_ylabel("MAE over the lap, FE in time [mm]")
    ax.set_title(f"{r0.trajectory}, {r0.payload_g:g} g, control at {r0.control_hz:g} Hz", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


__all__ = ["MAX_SWEEP_LAPS", "SpeedRow", "plot_speed_sweep", "speed_sweep"]
