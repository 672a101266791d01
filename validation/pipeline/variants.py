"""The pipeline's training variants: one `Variant` record each, and everything a variant decides about a run.

A variant is a level to train on and the way to train there: the static reduced model (the paper's: every seed,
Table 1 and the evaluation in time), PCC, the reduced model in time with the preview observation (RRL on the PCC IK
and RL from scratch), and that with domain randomisation, and RRL in time on the best model-based prior that trains
in batches (ff_integral: the reduced feedforward with preview plus the tuned integral), with and without
randomisation (the fidelity ladder's rows, one seed each). `VARIANTS` is the one list of them; `run_name`,
`train_config` and `training_level` are the one place that turns a variant into a policy directory, a `TrainConfig`
and a level.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeAlias

from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError
from validation.pipeline.context import PipelineConfig
from validation.studies.evaluation.policies import policy_name
from validation.studies.evaluation.registry import RL, RRL, RRL_FF_INTEGRAL
from validation.studies.training_in_time.ladder import LADDER_POLICIES

if TYPE_CHECKING:  # the levels and training (torch, rsl-rl) are imported only by the stages that need them
    from controllers.tuning import Tuning
    from fidelity_levels.protocol import TorchLevel
    from fidelity_levels.reduced_time import ReducedTimeModel
    from fidelity_levels.registry import LevelName
    from training.config import Observation, Prior, TrainConfig

    TrainingLevel: TypeAlias = TorchLevel | ReducedTimeModel
    """What a variant trains on: a static level that runs in torch (a `fidelity_levels.protocol.FidelityLevel`), or
    the level in time that `training.runner.train` trains on (the reduced model in time, a
    `fidelity_levels.protocol.TimePlant`)."""

EVAL_RATIO = 1.1
"""Geometric spacing of every run's held-out evaluations: a threshold crossing is resolved within 10 %."""


@dataclass(frozen=True)
class Variant:
    """One training variant of the pipeline (see the module docstring)."""

    name: str  # in stage keys, ladder_<name>.json and logs: "reduced", "pcc", "time", "time_rand"
    level: LevelName  # the level it trains on (the ladder's `train_level`): "reduced", "pcc" or "reduced_time"
    in_time: bool  # trains in time (the MDP in time, at the arm's control period), on the calibration in time
    randomised: bool  # trains with domain randomisation (in time only)
    infix: str  # of its policy directories' names: rrl<infix>-s0
    budgets: Callable[[PipelineConfig], tuple[int, int]]  # [env steps] (RRL, RL) budgets from the pipeline's sizes
    controllers: tuple[str, ...]  # the controllers of its ladder rows
    from_artifact: bool = True  # its level is loaded from a calibrated artifact (False: built from the arm alone)
    priors: tuple[Prior, ...] = ("ik", "none")  # the priors it trains (one run each); "none" is RL from scratch
    observation: Observation = "paper"  # what its policies observe (`training.config.Observation`)
    # the paper's variant: every seed; Table 1 and the evaluation in time use its policies, so that evaluation
    # already holds its ladder rows (and the model-based baselines' beside them)
    main: bool = False

    def budget(self, config: PipelineConfig, prior: Prior) -> int:
        """The env steps [-] of a run with `prior` (RRL on any prior, or "none": RL) at the pipeline's sizes."""
        rrl, rl = self.budgets(config)
        return rl if prior == "none" else rrl

    @property
    def model_based_prior(self) -> bool:
        """Its RRL is a residual on a model-based controller in time (it needs the tuning)."""
        return any(p in ("ff_reduced", "ff_integral") for p in self.priors)


REDUCED = Variant(
    "reduced",
    "reduced",
    in_time=False,
    randomised=False,
    infix="",
    budgets=lambda c: (c.rrl_steps, c.rl_steps),
    controllers=LADDER_POLICIES,  # its ladder rows also hold every model-based controller the evaluation ran
    main=True,
)
"""The paper's: the static reduced model, every seed; Table 1 and the evaluation in time use its policies."""
PCC = Variant(
    "pcc",
    "pcc",
    in_time=False,
    randomised=False,
    infix="-pcc",
    budgets=lambda c: (c.pcc_rrl_steps, c.pcc_rl_steps),
    controllers=(RRL, RL),
    from_artifact=False,
)
"""The PCC model (the ladder's lowest rung)."""
TIME = Variant(
    "time",
    "reduced_time",
    in_time=True,
    randomised=False,
    infix="-time",
    budgets=lambda c: (c.time_rrl_steps, c.time_rl_steps),
    controllers=(RRL, RL),
    observation="preview",
)
"""The reduced model in time, the preview observation (its runs also give the training efficiency in time)."""
TIME_RAND = Variant(
    "time_rand",
    "reduced_time",
    in_time=True,
    randomised=True,
    infix="-time-rand",
    budgets=lambda c: (c.time_rrl_steps, c.time_rl_steps),
    controllers=(RRL, RL),
    observation="preview",
)
"""The reduced model in time with domain randomisation."""
TIME_PRIOR = Variant(
    "time_prior",
    "reduced_time",
    in_time=True,
    randomised=False,
    infix="-time",
    budgets=lambda c: (c.time_rrl_steps, c.time_rl_steps),
    controllers=(RRL_FF_INTEGRAL,),
    priors=("ff_integral",),
    observation="preview",
)
"""RRL in time on the model-based prior ff_integral (RL from scratch is `TIME`'s: the same observation and budget)."""
TIME_PRIOR_RAND = Variant(
    "time_prior_rand",
    "reduced_time",
    in_time=True,
    randomised=True,
    infix="-time-rand",
    budgets=lambda c: (c.time_rrl_steps, c.time_rl_steps),
    controllers=(RRL_FF_INTEGRAL,),
    priors=("ff_integral",),
    observation="preview",
)
"""That with domain randomisation."""

VARIANTS: tuple[Variant, ...] = (REDUCED, PCC, TIME, TIME_RAND, TIME_PRIOR, TIME_PRIOR_RAND)
"""Every training variant, in the ladder's row order."""
VARIANT_NAMES: tuple[str, ...] = tuple(v.name for v in VARIANTS)
"""Their names."""
LADDER_VARIANTS: tuple[Variant, ...] = tuple(v for v in VARIANTS if not v.main)
"""The variants trained for the ladder only (one seed per prior)."""


def variant_named(name: str) -> Variant:
    """The variant called `name`.

    Raises:
        SoftarmInputError: no variant has that name (the message lists the valid ones).
    """
    for v in VARIANTS:
        if v.name == name:
            return v
    raise SoftarmInputError(f"unknown training variant {name!r}; valid variants: {', '.join(VARIANT_NAMES)}")


def run_name(prior: Prior, seed: int, variant: Variant = REDUCED) -> str:
    """The policy directory name of a run: rrl-s0 (static reduced), rrl-pcc-s0, rrl-time-s0, rrl-time-rand-s0,
    rrl_ff_integral-time-s0 (named by its controller, so every run of the ladder has its own directory)."""
    return f"{policy_name(prior)}{variant.infix}-s{seed}"


def train_config(
    config: PipelineConfig, spec: ArmSpec, prior: Prior, seed: int, variant: Variant, tuning: Tuning | None = None
) -> TrainConfig:
    """The `TrainConfig` of one run: defaults, with the pipeline's prior, seed, budget and environments; the held-out
    evaluations geometrically spaced (within 10 %), so that steps-to-threshold is resolved.

    Args:
        config: the pipeline's sizes (the budget, the checkpoints for the FE curve, training in time on moving
            targets).
        spec: the arm (its control period, for a variant in time).
        prior: "ik" (RRL), "ff_reduced" / "ff_integral" (RRL on a model-based prior, in time) or "none" (RL).
        seed: the run's seed.
        variant: what it trains on.
        tuning: `softarm tune`'s, for a model-based prior: its lead (and integral gain and filter length) at the
            arm's rate.

    Raises:
        SoftarmInputError: a model-based prior without a tuning.
    """
    from training.config import RandomisationConfig, RunnerConfig, TrainConfig
    from training.feedforward_prior import with_prior

    base = TrainConfig()
    env = base.env
    if variant.in_time:
        env = dataclasses.replace(
            env,
            control_period=float(spec.control.period),
            moving_target=config.time_moving_target,
            randomisation=RandomisationConfig() if variant.randomised else None,
            observation=variant.observation,
        )
    rate = None if tuning is None or not variant.in_time else tuning.at(1.0 / float(spec.control.period))
    env = with_prior(env, prior, rate)  # a model-based prior's lead and gains from the tuning
    if config.num_envs is not None:
        env = dataclasses.replace(env, num_envs=config.num_envs)
    steps = variant.budget(config, prior)
    cfg = dataclasses.replace(base, env=env, total_env_steps=steps, seed=seed, eval_ratio=EVAL_RATIO)
    if config.train_eval_targets is not None:
        cfg = dataclasses.replace(cfg, eval_targets_per_payload=config.train_eval_targets)
    # checkpoints spread over the run, for the FE learning curve
    interval = max(1, cfg.num_iterations // max(config.fe_checkpoints, 1))
    return dataclasses.replace(cfg, runner=dataclasses.replace(RunnerConfig(), save_interval=interval))


def training_level(variant: Variant, spec: ArmSpec, artifact: str, device: str) -> TrainingLevel:
    """The level a variant trains on: PCC, the static reduced model, or the reduced model in time.

    The one place that builds a variant's level (the training stage and the ladder's own-level MAE both call it),
    from the level registry (`fidelity_levels.registry.make_level`) by the level's name `variant.level`.

    Args:
        variant: the variant.
        spec: the arm.
        artifact: the calibrated artifact of its level (the static one, or the one in time; unused for PCC).
        device: the torch device of the level's parameters.
    """
    from fidelity_levels.protocol import TorchLevel
    from fidelity_levels.reduced_time import ReducedTimeModel
    from fidelity_levels.registry import make_level

    level: object = (
        make_level("pcc", spec)
        if variant.level == "pcc"
        else make_level(variant.level, spec, artifact, map_location=device)
    )
    if not isinstance(level, TorchLevel | ReducedTimeModel):
        raise TypeError(f"variant {variant.name!r} trains on {variant.level!r}, which is not a level torch trains on")
    return level


__all__ = [
    "EVAL_RATIO",
    "LADDER_VARIANTS",
    "PCC",
    "REDUCED",
    "TIME",
    "TIME_PRIOR",
    "TIME_PRIOR_RAND",
    "TIME_RAND",
    "VARIANTS",
    "VARIANT_NAMES",
    "Variant",
    "run_name",
    "train_config",
    "training_level",
    "variant_named",
]
