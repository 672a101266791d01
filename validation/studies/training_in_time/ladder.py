"""The fidelity ladder of training: which model does a lab need to train on?

Rows: the level a policy was trained on (``pcc``, ``reduced`` static, ``reduced_time`` in time, with and without
domain randomisation); columns: the plant it is evaluated on (``fem_static``: the FE ground truth with every effect
in time off, one equilibrium per control period; ``fem_time``: the FE arm in time, with inertia, lag, creep and the
sensor); cells: the MAE on the paper's trajectories traversed as moving targets at the arm's control rate, at each
payload, for RRL and RL, beside the model-based baselines (IK feedforward, Jacobian closed loop) on the same plants.

The FE cells come from `validation.studies.evaluation.in_time.run` (its moving task); `training_level_mae` runs the same
moving targets on the policy's own training level, so that the sim-to-sim gap in time is
``gap = MAE on fem_time - MAE on the training level`` for every policy, trajectory and payload.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from fidelity_levels import PCCModel, TorchLevel
from softarm_fem import ArmSpec
from training.mdp import ReachMDP, TimeObservation, torch_plant
from validation.studies.evaluation.in_time.episodes import plant_effects
from validation.studies.evaluation.in_time.run import TimeEvaluationConfig, moving_targets
from validation.studies.evaluation.registry import IK_OPEN_LOOP, JACOBIAN_CLOSED_LOOP, MODEL_BASED, RL, RRL
from validation.units import to_g, to_mm

if TYPE_CHECKING:
    from fidelity_levels.reduced_time import ReducedTimeModel
    from training.feedforward_prior import ModelBasedPrior
    from training.policy import TrainedPolicy

TRAIN_LEVELS = ("pcc", "reduced", "reduced_time")
"""Training levels of the ladder (`train_level`)."""
EVAL_PLANTS = ("fem_static", "fem_time")
"""Evaluation plants of the ladder (`eval_plant`)."""
LADDER_POLICIES = (
    RRL,
    RL,
    JACOBIAN_CLOSED_LOOP,
    IK_OPEN_LOOP,
    *(c for c in MODEL_BASED if c not in (JACOBIAN_CLOSED_LOOP, IK_OPEN_LOOP)),
)
"""The controllers of the ladder (`policy`), in the ladder's own order: the learned ones first, then the model-based
ones (trained on nothing): the paper's two, then those built from the calibrated models, in registry order. A
ladder holds the cells of those its evaluation ran."""


@dataclass(frozen=True)
class LadderRow:
    """One cell of the ladder: a controller trained on one level, evaluated on one plant (moving target)."""

    train_level: str | None  # one of TRAIN_LEVELS; None for the baselines (nothing trained)
    randomised: bool  # trained with domain randomisation
    policy: str  # one of LADDER_POLICIES
    prior: str | None  # what a policy's action is added to: "pcc_ik", a model-based controller's name, or "none"
    # (RL); None for the model-based controllers themselves
    observation: str | None  # what a policy observes: "paper", "extended" or "preview"; None for the model-based
    eval_plant: str  # one of EVAL_PLANTS
    trajectory: str
    payload_g: float  # [g]
    mae_mm: float  # [mm] mean true-tip error over the lap


@dataclass(frozen=True)
class GapTimeRow:
    """The sim-to-sim gap in time of one policy: MAE on the FE in time minus MAE on its own training level."""

    policy: str
    train_level: str
    randomised: bool
    trajectory: str
    payload_g: float  # [g]
    train_mae_mm: float  # [mm] the same moving target on the training level
    fem_time_mae_mm: float  # [mm]
    gap_mm: float  # [mm] fem_time_mae_mm - train_mae_mm


def ladder_config(base: TimeEvaluationConfig, spec: ArmSpec, controllers: Iterable[str]) -> TimeEvaluationConfig:
    """The time evaluation a ladder row needs: the moving task at the arm's control rate on both plants, no
    effects budget, only `controllers`."""
    return dataclasses.replace(
        base,
        tasks=("moving",),
        plants=EVAL_PLANTS,
        control_hz=(1.0 / spec.control.period,),
        controllers=tuple(controllers),
        effects_budget=False,
    )


def ladder_rows(
    report: Mapping[str, Any],
    controllers: Iterable[str],
    train_level: str | None,
    randomised: bool,
    rate_hz: float,
    trained: Mapping[str, Mapping[str, str]] | None = None,
) -> list[LadderRow]:
    """The ladder cells of `controllers` in a time-evaluation report (its JSON): moving task, rate `rate_hz`, each
    plant with its own effects (every effect on for fem_time, none for fem_static); `trained`: each policy's prior
    and observation ({name: {"prior": .., "observation": ..}}; a policy missing there is recorded with None)."""
    trained = trained or {}
    wanted = set(controllers)
    out = []
    for r in report["rows"]:
        if r["task"] != "moving" or r["controller"] not in wanted or abs(r["control_hz"] - rate_hz) > 1e-9:
            continue
        if r["plant"] not in EVAL_PLANTS or r["effects"] != plant_effects(r["plant"]).label:
            continue
        level = None if r["controller"] in MODEL_BASED else train_level
        how = trained.get(r["controller"], {})
        out.append(
            LadderRow(level, randomised and level is not None, r["controller"], how.get("prior"),
                      how.get("observation"), r["plant"], r["trajectory"], float(r["payload_g"]), float(r["mae_mm"]))
        )  # fmt: skip
    return out


@torch.inference_mode()
def training_level_mae(
    policy: TrainedPolicy,
    level: TorchLevel | ReducedTimeModel,
    spec: ArmSpec,
    config: TimeEvaluationConfig,
    seed: int = 0,
) -> dict[tuple[str, float], float]:
    """MAE [mm] of `policy` on its own training level on the ladder's moving targets, per (trajectory, payload [g]).

    The loop is the FE evaluation's (`validation.studies.evaluation.in_time.episodes`): from rest at the PCC IK
    pressures of the first target (RL too), one decision per control period from the measured tip, the error of the
    true tip at each instant against that instant's target, averaged over the lap. A static level (``pcc``,
    ``reduced``) is at a new equilibrium after every period; a level in time (``reduced_time``) is stepped with its
    dynamics and sensor.

    Args:
        policy: the trained policy.
        level: the level it was trained on: a static torch level, or the reduced model in time (its static map
            builds the MDP; its true tip after a reset scores the start).
        spec: the arm.
        config: the ladder's time evaluation (`ladder_config`): its trajectories, payloads and lap times.
        seed: seed of the sensor noise of a level in time.
    """
    hz = 1.0 / spec.control.period
    static, stepped = (level, None) if isinstance(level, TorchLevel) else (level.static, level)
    mdp = policy.mdp(static, spec, control_period=spec.control.period)
    prior = None
    if stepped is not None and policy.config.env.residual_prior:  # the model-based prior the policy trained on
        from training.time_env import time_mdp

        prior = time_mdp(stepped, policy.config.env, spec, None, "cpu", mdp.dtype).feedforward
    pcc = PCCModel(spec)
    payloads = torch.as_tensor(config.payloads, dtype=mdp.dtype)
    b = len(config.payloads)
    out: dict[tuple[str, float], float] = {}
    for traj in config.trajectories:
        lap = config.lap_time(traj)
        n = max(1, round(lap * hz))
        targets_np = moving_targets(config.resolved[traj], np.arange(n + 1) / hz / lap)
        targets = torch.as_tensor(targets_np, dtype=mdp.dtype)
        # every controller starts at rest where it does in the FE evaluation: the first target's PCC IK pressures,
        # or (a residual on a model-based prior) that prior's inverse of it at the stated payload
        if prior is None:
            start = torch.as_tensor(pcc.inverse(targets_np[:1], np.zeros(1)).pressures, dtype=mdp.dtype).expand(b, 6)
        else:
            start = prior.inverse(targets[:1].expand(b, 3), payloads).to(mdp.dtype)
        errors = _track(policy, mdp, static, stepped, targets, payloads, start.contiguous(), seed, prior)
        for j, m in enumerate(config.payloads):
            out[(traj, float(to_g(m)))] = float(to_mm(errors[1:, j].mean()))
    return out


def _track(
    policy: TrainedPolicy,
    mdp: ReachMDP,
    static: TorchLevel,
    stepped: ReducedTimeModel | None,
    targets: torch.Tensor,
    payloads: torch.Tensor,
    start: torch.Tensor,
    seed: int,
    prior: ModelBasedPrior | None = None,
) -> torch.Tensor:
    """True-tip errors (N + 1, B) [m] of the moving targets (N + 1, 3) for a batch of payloads (B,): on `stepped`,
    a level in time, or (None) at `static`'s equilibrium after every period; `prior`: the model-based prior of a
    residual policy (a fresh copy of it runs these episodes)."""
    b = payloads.shape[0]
    p = start
    horizon = mdp.cfg.reference_horizon(prior.preview if prior else 0)
    prior = None if prior is None else prior.fresh()

    def preview(k: int) -> torch.Tensor:  # the reference at instants k .. k + horizon, its end held
        idx = torch.clamp(torch.arange(k, k + horizon + 1), max=targets.shape[0] - 1)
        return targets[idx].unsqueeze(0).expand(b, horizon + 1, 3)

    if stepped is not None:
        generator = torch.Generator().manual_seed(seed)
        measured = stepped.reset(p, payloads, generator=generator).to(mdp.dtype)
        tip = stepped.tip.to(mdp.dtype)
    else:
        plant = torch_plant(static)
        tip = plant(p, payloads).to(mdp.dtype)
        measured = tip
    timing = TimeObservation.start(measured)
    errors = [torch.linalg.vector_norm(tip - targets[0], dim=-1)]
    for k in range(targets.shape[0] - 1):
        tgt = targets[k].expand(b, 3)
        ahead = preview(k)
        base = p
        if prior is not None:
            decided = prior.start(ahead, payloads, measured) if k == 0 else prior.step(ahead, measured)
            base = decided.to(mdp.dtype)
        timing = dataclasses.replace(timing, preview=ahead, prior_command=base if prior is not None else None)
        obs = mdp.observe(measured, tgt, payloads, p, timing)
        p, applied, *_ = mdp.apply_action(base, policy(obs))
        if stepped is not None:
            new_measured, tip = stepped.step(p)
            new_measured, tip = new_measured.to(mdp.dtype), tip.to(mdp.dtype)
        else:
            tip = plant(p, payloads).to(mdp.dtype)
            new_measured = tip
        timing = TimeObservation.after(applied, new_measured, measured, k + 1, mdp.cfg.episode_length)
        measured = new_measured
        errors.append(torch.linalg.vector_norm(tip - targets[k + 1], dim=-1))
    return torch.stack(errors)


def gap_rows(
    ladder: Iterable[LadderRow], train_mae: Mapping[tuple[str, str, bool, str, float], float]
) -> list[GapTimeRow]:
    """The gap of every trained policy's fem_time cell against its training-level MAE.

    Args:
        ladder: the ladder's cells.
        train_mae: (policy, train_level, randomised, trajectory, payload [g]) -> MAE [mm] on the training level.
    """
    out = []
    for r in ladder:
        if r.eval_plant != "fem_time" or r.train_level is None:
            continue
        key = (r.policy, r.train_level, r.randomised, r.trajectory, r.payload_g)
        if key in train_mae:
            own = train_mae[key]
            out.append(GapTimeRow(r.policy, r.train_level, r.randomised, r.trajectory, r.payload_g, own, r.mae_mm,
                                  r.mae_mm - own))  # fmt: skip
    return out


__all__ = [
    "EVAL_PLANTS",
    "LADDER_POLICIES",
    "TRAIN_LEVELS",
    "GapTimeRow",
    "LadderRow",
    "gap_rows",
    "ladder_config",
    "ladder_rows",
    "training_level_mae",
]
