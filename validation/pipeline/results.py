"""Typed results of the pipeline's own stages (training runs, FE checkpoint curves, efficiency) and its summary.

The study stages return their own typed reports (`VerificationReport`, `CalibrationSummary`, `ValidationReport`,
`EvaluationReport`); the types here cover what only the pipeline produces. Each has `to_json` (the exact document
the pipeline writes, so a previous run's files still resume) and `from_json` (what a resumed run reads back).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from training.efficiency import (
    crossing_intervals,
    first_crossings,
    ratio_interval,
    steps_ratio_rrl_over_rl,
    threshold_key,
)
from validation.paper import EFFICIENCY_THRESHOLDS_MM, TARGET_MAE_MM
from validation.studies.evaluation.static.run import GapRow, TrackingRow
from validation.studies.fidelity.run import BudgetRow, ErrorRow


@dataclass(frozen=True)
class TrainRun:
    """One training run of the pipeline (policies/<name>/pipeline_stage.json): `softarm train --json`'s record,
    where the run lives, and its learning curve on the reduced model."""

    prior: str  # "ik" (RRL) or "none" (RL)
    level: str  # the level it was trained on
    seed: int
    env_steps: int  # [-] env steps trained, summed over environments
    wall_s: float  # [s]
    final_mae_mm: float  # [mm] held-out MAE on the training level at the end
    steps_to_mm: dict[str, int | None]  # threshold [mm] (as "%g") -> first env steps at or below it
    checkpoint: str
    onnx: str
    directory: str
    curve: list[dict[str, float]]  # learning curve rows: iteration, env_steps, wall_s, mae_mm, ...
    stage_key: str

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @staticmethod
    def from_json(data: dict[str, Any]) -> TrainRun:
        return TrainRun(**{f.name: data[f.name] for f in dataclasses.fields(TrainRun)})

    def crossings(self) -> dict[str, int | None]:
        """Env steps of the first learning-curve row at or below each efficiency threshold (None: never reached)."""
        return _as_steps(first_crossings(self.curve, EFFICIENCY_THRESHOLDS_MM))

    def crossing_intervals(self) -> dict[str, list[int] | None]:
        """[last evaluated env steps above, first at or below] each efficiency threshold (None: never reached)."""
        found = crossing_intervals(self.curve, EFFICIENCY_THRESHOLDS_MM)
        return {k: None if v is None else [int(x) for x in v] for k, v in found.items()}


@dataclass(frozen=True)
class CheckpointMAE:
    """Held-out MAE of one saved checkpoint on the FE model."""

    iteration: int
    env_steps: int  # [-]
    mae_mm: float  # [mm]


@dataclass(frozen=True)
class FECurve:
    """policies/<name>/fe_curve.json: a run's checkpoints evaluated on the FE model."""

    curve: list[CheckpointMAE]
    stage_key: str

    def to_json(self) -> dict[str, Any]:
        return {"curve": [dataclasses.asdict(c) for c in self.curve], "stage_key": self.stage_key}

    @staticmethod
    def from_json(data: dict[str, Any]) -> FECurve:
        return FECurve([CheckpointMAE(**c) for c in data["curve"]], data["stage_key"])

    def crossings(self) -> dict[str, int | None]:
        """Env steps of the first checkpoint whose FE MAE is at or below each efficiency threshold."""
        return _as_steps(first_crossings([dataclasses.asdict(c) for c in self.curve], EFFICIENCY_THRESHOLDS_MM))


def _as_steps(crossings: dict[str, Any]) -> dict[str, int | None]:
    return {k: None if v is None else int(v) for k, v in crossings.items()}


@dataclass(frozen=True)
class SeedEfficiency:
    """Training effort of one run, on the reduced model (its learning curve) and on FE (its checkpoints)."""

    seed: int
    final_mae_mm: float  # [mm] on the reduced model
    env_steps: int  # [-]
    wall_s: float  # [s]
    steps_to_mm_reduced: dict[str, int | None]  # threshold [mm] -> env steps
    steps_to_mm_fem: dict[str, int | None]
    final_fem_mae_mm: float | None  # [mm] last checkpoint on FE
    # threshold [mm] -> [lo, hi] env steps on the reduced model: the crossing lies between these evaluations
    steps_to_mm_interval_reduced: dict[str, list[int] | None] = field(default_factory=dict)

    @staticmethod
    def of(run: TrainRun, fe: FECurve) -> SeedEfficiency:
        return SeedEfficiency(
            seed=run.seed,
            final_mae_mm=run.final_mae_mm,
            env_steps=run.env_steps,
            wall_s=run.wall_s,
            steps_to_mm_reduced=run.crossings(),
            steps_to_mm_fem=fe.crossings(),
            final_fem_mae_mm=fe.curve[-1].mae_mm if fe.curve else None,
            steps_to_mm_interval_reduced=run.crossing_intervals(),
        )


@dataclass(frozen=True)
class MethodEfficiency:
    """Every seed of one method (RRL or RL) and the mean env steps to each threshold (None unless all got there)."""

    seeds: list[SeedEfficiency]
    mean_steps: dict[tuple[float, str], float | None] = field(default_factory=dict)  # (threshold, plant) -> steps

    @staticmethod
    def of(seeds: list[SeedEfficiency]) -> MethodEfficiency:
        means: dict[tuple[float, str], float | None] = {}
        for plant in ("reduced", "fem"):
            for t in EFFICIENCY_THRESHOLDS_MM:
                vals = [getattr(s, f"steps_to_mm_{plant}")[threshold_key(t)] for s in seeds]
                means[(t, plant)] = float(np.mean(vals)) if vals and all(v is not None for v in vals) else None
        return MethodEfficiency(seeds, means)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"seeds": [dataclasses.asdict(s) for s in self.seeds]}
        for (t, plant), v in self.mean_steps.items():
            out[f"mean_steps_to_{t:g}mm_{plant}"] = v
        return out

    @staticmethod
    def from_json(data: dict[str, Any]) -> MethodEfficiency:
        means = {}
        for plant in ("reduced", "fem"):
            for t in EFFICIENCY_THRESHOLDS_MM:
                means[(t, plant)] = data.get(f"mean_steps_to_{t:g}mm_{plant}")
        return MethodEfficiency([SeedEfficiency(**s) for s in data["seeds"]], means)


STEPS_RATIO_NOTE = (
    "steps_ratio_5mm = RRL / RL mean env steps to a held-out MAE of 5 mm on the reduced model; null where either "
    "never reached 5 mm within its budget (then RL needs more than its whole budget); steps_ratio_5mm_interval = the "
    "range of that ratio the evaluations' spacing allows (each crossing lies between two evaluations)"
)


@dataclass(frozen=True)
class EfficiencySummary:
    """Training efficiency of RRL against RL (the paper's Fig. 8): env steps to 10 mm and 5 mm, and their ratio."""

    rrl: MethodEfficiency
    rl: MethodEfficiency
    steps_ratio_5mm: float | None  # [-] RRL / RL mean env steps to 5 mm on the reduced model
    note: str = STEPS_RATIO_NOTE
    steps_ratio_5mm_interval: list[float] | None = None  # [-] [lowest, highest] ratio the crossing intervals allow

    @staticmethod
    def of(runs: dict[str, list[TrainRun]], fe_curves: dict[str, list[FECurve]]) -> EfficiencySummary:
        """From the runs per prior ("ik", "none") and their FE checkpoint curves (same order)."""
        methods = {
            prior: MethodEfficiency.of(
                [SeedEfficiency.of(r, fe) for r, fe in zip(runs[prior], fe_curves[prior], strict=True)]
            )
            for prior in ("ik", "none")
        }
        key = threshold_key(TARGET_MAE_MM)
        ratio = steps_ratio_rrl_over_rl(
            [s.steps_to_mm_reduced[key] for s in methods["ik"].seeds],
            [s.steps_to_mm_reduced[key] for s in methods["none"].seeds],
        )
        interval = ratio_interval(
            [s.steps_to_mm_interval_reduced.get(key) for s in methods["ik"].seeds],
            [s.steps_to_mm_interval_reduced.get(key) for s in methods["none"].seeds],
        )
        return EfficiencySummary(methods["ik"], methods["none"], ratio, steps_ratio_5mm_interval=interval)

    def method(self, name: str) -> MethodEfficiency:
        """The efficiency of "rrl" or "rl"."""
        return {"rrl": self.rrl, "rl": self.rl}[name]

    def to_json(self) -> dict[str, Any]:
        return {
            "rrl": self.rrl.to_json(),
            "rl": self.rl.to_json(),
            "steps_ratio_5mm": self.steps_ratio_5mm,
            "steps_ratio_5mm_interval": self.steps_ratio_5mm_interval,
            "note": self.note,
        }

    @staticmethod
    def from_json(data: dict[str, Any]) -> EfficiencySummary:
        return EfficiencySummary(
            MethodEfficiency.from_json(data["rrl"]),
            MethodEfficiency.from_json(data["rl"]),
            data.get("steps_ratio_5mm"),
            data.get("note", STEPS_RATIO_NOTE),
            data.get("steps_ratio_5mm_interval"),
        )


@dataclass(frozen=True)
class PipelineSummary:
    """summary.json: the numbers of every stage that the report and a reader need, and what produced them."""

    table1: list[TrackingRow]
    gap: list[GapRow]
    efficiency: EfficiencySummary
    verify_passed: bool
    calibration_holdout_mae_mm: float  # [mm] reduced model, pooled over the payloads
    validation: list[ErrorRow]
    budget: list[BudgetRow]
    spec_hash: str
    config: dict[str, Any]  # the PipelineConfig, as a dict
    reused_stages: list[str]
    wall_s: float  # [s]
    versions: dict[str, str | None]  # package -> installed version, None where not installed
    time_evaluation: dict[str, Any] = field(default_factory=dict)  # `TimeReport.to_dict()` of the evaluation in time
    calibration_time: dict[str, Any] = field(default_factory=dict)  # calibration_time.json of the dynamic model
    ladder: list[dict[str, Any]] = field(
        default_factory=list
    )  # `validation.studies.training_in_time.ladder.LadderRow`s
    gap_time_mm: list[dict[str, Any]] = field(
        default_factory=list
    )  # `validation.studies.training_in_time.ladder.GapTimeRow`s
    efficiency_time: dict[str, Any] = field(default_factory=dict)  # RRL vs RL steps to 5 mm on the FE in time
    identification: dict[str, Any] = field(default_factory=dict)  # the arm identified from --data ({}: none)

    def to_json(self) -> dict[str, Any]:
        return {
            "table1": [dataclasses.asdict(r) for r in self.table1],
            "gap_mm": [dataclasses.asdict(g) for g in self.gap],
            "efficiency": self.efficiency.to_json(),
            "verify_passed": self.verify_passed,
            "calibration_holdout_mae_mm": self.calibration_holdout_mae_mm,
            "validation": [dataclasses.asdict(r) for r in self.validation],
            "budget": [dataclasses.asdict(b) for b in self.budget],
            "spec_hash": self.spec_hash,
            "config": self.config,
            "reused_stages": self.reused_stages,
            "wall_s": self.wall_s,
            "versions": self.versions,
            "time_evaluation": self.time_evaluation,
            "calibration_time": self.calibration_time,
            "ladder": self.ladder,
            "gap_time_mm": self.gap_time_mm,
            "efficiency_time": self.efficiency_time,
            "identification": self.identification,
        }

    @staticmethod
    def from_json(data: dict[str, Any]) -> PipelineSummary:
        return PipelineSummary(
            table1=[TrackingRow(**r) for r in data["table1"]],
            gap=[GapRow(**g) for g in data["gap_mm"]],
            efficiency=EfficiencySummary.from_json(data["efficiency"]),
            verify_passed=data["verify_passed"],
            calibration_holdout_mae_mm=data["calibration_holdout_mae_mm"],
            validation=[ErrorRow(**r) for r in data["validation"]],
            budget=[BudgetRow(**b) for b in data["budget"]],
            spec_hash=data["spec_hash"],
            config=data["config"],
            reused_stages=data["reused_stages"],
            wall_s=data["wall_s"],
            versions=data["versions"],
            time_evaluation=data.get("time_evaluation", {}),
            calibration_time=data.get("calibration_time", {}),
            ladder=[_ladder_row(r) for r in data.get("ladder", [])],
            gap_time_mm=data.get("gap_time_mm", []),
            efficiency_time=data.get("efficiency_time", {}),
            identification=data.get("identification", {}),
        )


_BEFORE_PRIORS = {"rrl": "pcc_ik", "rl": "none"}
"""The prior of each learned ladder row of a summary written before rows recorded it (all observed the paper's 13)."""


def _ladder_row(row: dict[str, Any]) -> dict[str, Any]:
    """A ladder row with its `prior` and `observation`: as recorded, or for a summary written before they were, what
    they were then (RRL on the PCC IK and RL from scratch, the paper's observation; None for the model-based)."""
    if "prior" in row and "observation" in row:
        return row
    learned = row.get("train_level") is not None
    return {
        **row,
        "prior": _BEFORE_PRIORS.get(row["policy"]) if learned else None,
        "observation": "paper" if learned else None,
    }


__all__ = [
    "CheckpointMAE",
    "EfficiencySummary",
    "FECurve",
    "MethodEfficiency",
    "PipelineSummary",
    "SeedEfficiency",
    "TrainRun",
]
