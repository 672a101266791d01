"""What every stage of the pipeline shares: its sizes (`PipelineConfig`) and the context a stage runs in.

A stage is a function of a `PipelineContext` (the output folder, the arm, the sizes, the log and the list of reused
stages) and of the results of the stages before it; it reads nothing else of the pipeline.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from softarm_fem import ArmSpec
from validation.paper import TRAJECTORY_POINTS

if TYPE_CHECKING:  # training (torch, rsl-rl) is imported only by the stages that train
    from training.config import Prior

PRIORS: tuple[Prior, ...] = ("ik", "none")
"""Training priors of the two methods: the IK prior (RRL) and the seeded random guess (RL)."""


@dataclass(frozen=True)
class PipelineConfig:
    """Sizes of every stage. `PipelineConfig.quick_config()` is the few-minute variant the end-to-end test runs."""

    quick: bool = False  # the subset of verification, fewer samples/steps/seeds
    seeds: tuple[int, ...] = (0, 1, 2)  # [-] training seeds per prior (efficiency statistics over these)
    # budgets [env steps, summed over environments]: the same networks and hyperparameters, but RL from scratch
    # needs ~5x the steps of RRL to reach 5 mm, and the ratio is only measurable if both get there
    rrl_steps: int = 400_000
    rl_steps: int = 800_000
    calibration_samples: int = 2048  # [-] Sobol FE samples for the reduced model
    holdout_pressure_sets: int = 96  # [-] held-out pressure sets of the calibration (each at 4 payloads)
    anchor_every: int = 1  # [-] calibration anchors at every k-th trajectory point
    reduced_steps: int = 6000  # [-] Adam steps of the reduced model's residual MLP
    fe_checkpoints: int = 4  # [-] checkpoints per run evaluated on FE for the efficiency curves
    fe_eval_targets_per_payload: int = 4  # [-] held-out FE targets per payload per checkpoint (16 episodes)
    points: int = TRAJECTORY_POINTS  # [-] points per trajectory (paper: 50)
    device: str = "cpu"  # torch device for training
    num_envs: int | None = None  # [-] parallel environments of every training (None: the training config's 512)
    train_eval_targets: int | None = None  # [-] held-out targets per payload of each training's own evaluations
    # the evaluation in time (validation.studies.evaluation.in_time.run; None: `softarm evaluate --time`'s defaults)
    time_points: int | None = None  # [-] fixed targets per trajectory, each for `time_budget` seconds
    time_budget: float | None = None  # [s]
    time_payloads: tuple[float, ...] | None = None  # [kg] None: 0/100/200/300 g
    time_laps: tuple[tuple[str, float], ...] | None = None  # [s] lap time per trajectory; None: circle 10, Viviani 20
    time_rates: tuple[float, ...] | None = None  # [Hz] None: the arm's control rate (and half of it: `time_half_rate`)
    time_half_rate: bool = True  # with time_rates None: evaluate and tune at half the arm's control rate too
    time_effects_budget: bool = True  # also the moving targets with each effect off (the error budget)
    # the dynamic reduced model (softarm calibrate --dynamics; None: its defaults)
    time_transients: int | None = None  # [-] training FE transients
    time_holdout_per_payload: int | None = None  # [-] held-out FE transients per payload
    time_eigen_poses: int | None = None  # [-] FE eigen-analyses
    time_fit_iterations: int | None = None  # [-] L-BFGS iterations
    time_model_score: bool = True  # score the model in time on held-out FE chirps, trajectories, both rates, modes
    # the fidelity ladder: one seed per prior on each further level (budgets in env steps)
    ladder: bool = True  # train on pcc and in time (with and without randomisation), evaluate on both FE plants
    pcc_rrl_steps: int = 200_000
    pcc_rl_steps: int = 400_000
    time_rrl_steps: int = 1_000_000
    time_rl_steps: int = 1_000_000
    time_moving_target: bool = True  # train in time on moving targets (the ladder tracks moving targets)
    time_fe_targets_per_payload: int = 2  # [-] held-out targets per payload of each checkpoint on the FE in time
    # the model-based controllers in time (with the ladder: they plan on its calibration in time), tuned by
    # `softarm tune` at `tune_points` points of each trajectory at each of `tune_payloads` (None: its defaults)
    time_model_based: bool = True
    tune_points: int | None = None  # [-]
    tune_payloads: tuple[float, ...] | None = None  # [kg]

    @staticmethod
    def quick_config() -> PipelineConfig:
        """A few minutes on 2 cores: every stage runs for real, on small samples, one seed."""
        return PipelineConfig(
            quick=True,
            seeds=(0,),
            rrl_steps=60_000,
            rl_steps=60_000,
            calibration_samples=256,
            holdout_pressure_sets=16,
            anchor_every=5,
            reduced_steps=1500,
            fe_checkpoints=2,
            fe_eval_targets_per_payload=2,
            points=8,
            time_points=1,
            time_budget=2.0,
            time_payloads=(0.0, 0.3),
            time_laps=(("circle", 4.0), ("viviani", 4.0)),
            time_half_rate=False,  # the arm's own rate: the other rate and the effects budget are the full run's
            time_effects_budget=False,
            time_transients=4,
            time_holdout_per_payload=1,
            time_eigen_poses=16,
            time_fit_iterations=5,
            pcc_rrl_steps=20_000,
            pcc_rl_steps=20_000,
            time_rrl_steps=30_000,
            time_rl_steps=30_000,
            time_fe_targets_per_payload=1,
            train_eval_targets=16,
            tune_points=1,
            tune_payloads=(0.0, 0.3),
        )


@dataclass(frozen=True)
class PipelineContext:
    """What a stage may read and where it writes: everything of the pipeline that is not another stage's result.

    The context itself is frozen; `reused` is the one list the stages append to (the names of the stages that
    loaded a previous run's document instead of recomputing, in the order they ran).
    """

    out: Path  # the output folder: every stage's documents, datasets, policies and figures
    spec: ArmSpec  # the arm every stage runs on
    config: PipelineConfig  # the sizes of every stage
    log: Callable[[str], None] = print  # one line of progress
    reused: list[str] = field(default_factory=list)  # the stages reused so far, in order

    @property
    def figures(self) -> Path:
        """The folder of the figures (out/figures)."""
        return self.out / "figures"

    def reuse(self, stage: str) -> None:
        """Record that `stage` loaded its document from a previous run."""
        self.reused.append(stage)

    def detail(self, line: str) -> None:
        """One indented line of progress inside a stage."""
        self.log(f"  {line}")


__all__ = ["PRIORS", "PipelineConfig", "PipelineContext"]
