"""Sim-to-sim evaluation: every controller on every plant, on the paper's trajectories (its Table 1 and Figs. 6-7).

Controllers, all starting from the pressures their method prescribes and limited by the same action law:
- `ik_open_loop`: the PCC IK pressures, applied once (no feedback);
- `jacobian_closed_loop`: from the PCC IK pressures, `steps` damped-least-squares steps on the measured tip with a
  model's Jacobian (PCC or reduced), each chamber moving at most one action scale per step;
- `rrl` / `rl`: trained policies, each point reset as in training (IK prior or the seeded random guess), then one
  episode of the policy's length.
Plants: `reduced` (the level the policies were trained on) and `fem` (the ground truth). The sim-to-sim gap of a
policy is its MAE on `fem` minus its MAE on `reduced`: positive means precision lost in the move to the ground truth.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from fidelity_levels import FidelityLevel, PCCModel, TorchLevel
from fidelity_levels.fem import FESettings, TaskwiseFE
from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError
from training.config import EnvConfig
from training.evaluation import RolloutResult
from training.mdp import ReachMDP, Tasks, torch_plant
from validation.paper import PAYLOADS_KG, TABLE1_MM, TRAJECTORY_POINTS
from validation.studies.evaluation.registry import IK_OPEN_LOOP, JACOBIAN_CLOSED_LOOP, LEARNED, RL, RRL
from validation.studies.evaluation.static.controllers import STATIC_BASELINES
from validation.trajectories import MAX_POINTS, ResolvedTrajectory, resolve_trajectories
from validation.units import to_g, to_mm

if TYPE_CHECKING:
    from training.policy import TrainedPolicy

TABLE1_CONTROLLERS = (IK_OPEN_LOOP, JACOBIAN_CLOSED_LOOP, RL, RRL)
"""The controllers of the static study in the order of its Table 1 columns (the paper's: RL before RRL)."""
PLANTS = ("reduced", "fem")

PAPER_TABLE1_MM = TABLE1_MM
"""The paper's Table 1 [mm] (trajectory, controller) -> payload [g] -> MAE (`validation.paper.TABLE1_MM`)."""


@dataclass(frozen=True)
class EvaluationConfig:
    """What `evaluate_controllers` runs."""

    trajectories: tuple[str, ...] = ("circle", "viviani")
    payloads: tuple[float, ...] = PAYLOADS_KG  # [kg]
    plants: tuple[str, ...] = PLANTS
    points: int = TRAJECTORY_POINTS  # [-] points per built-in trajectory (a target file's rows are used as they are)
    jacobian_model: str = "pcc"  # level whose Jacobian the closed-loop baseline uses: "pcc" or "reduced"
    seed: int = 12345  # [-] seed of the RL policy's random start guesses (fixed: evaluations are repeatable)
    fe_settings: FESettings = field(default_factory=FESettings)

    def __post_init__(self) -> None:
        for p in self.plants:
            if p not in PLANTS:
                raise SoftarmInputError(f"unknown plant '{p}'; valid plants: {', '.join(PLANTS)}")
        if not 1 <= self.points <= MAX_POINTS:
            raise SoftarmInputError(f"points {self.points} must be an integer in [1, {MAX_POINTS}]")
        _ = self.resolved  # every trajectory checked (each target file read) on construction, and kept
        if self.jacobian_model not in ("pcc", "reduced"):
            raise SoftarmInputError(f"jacobian_model '{self.jacobian_model}' is not one of: pcc, reduced")
        for m in self.payloads:
            if not (np.isfinite(m) and 0.0 <= m <= self.fe_settings.max_payload):
                raise SoftarmInputError(
                    f"payload {to_g(m):g} g is outside [0, {to_g(self.fe_settings.max_payload):g}] g"
                )

    @cached_property
    def resolved(self) -> dict[str, ResolvedTrajectory]:
        """Each trajectory resolved once, at `points` points (a target file read once): name -> record."""
        return resolve_trajectories(self.trajectories, self.points)


@dataclass(frozen=True)
class TrackingRow:
    trajectory: str
    payload_g: float
    controller: str
    plant: str
    mae_mm: float
    max_mm: float
    start_mae_mm: float  # [mm] error at the episode's start (the prior or the random guess)
    pressure_clipped_fraction: float  # [-] chamber-steps that hit a pressure bound


@dataclass(frozen=True)
class GapRow:
    policy: str
    trajectory: str
    payload_g: float
    gap_mm: float  # [mm] MAE on fem - MAE on reduced


@dataclass
class EvaluationReport:
    spec_hash: str
    rows: list[TrackingRow]
    gap: list[GapRow]
    tips: dict[tuple[str, str, str, float], np.ndarray] = field(default_factory=dict)
    """(controller, plant, trajectory, payload [kg]) -> final tips (n, 3) [m], for the tracking figures."""

    def to_dict(self) -> dict[str, Any]:
        return {
            "spec_hash": self.spec_hash,
            "table1": [dataclasses.asdict(r) for r in self.rows],
            "gap_mm": [dataclasses.asdict(g) for g in self.gap],
        }

    @staticmethod
    def from_dict(data: dict[str, Any]) -> EvaluationReport:
        """The report back from `to_dict` (without the per-point tips, which the JSON does not keep)."""
        return EvaluationReport(
            spec_hash=data["spec_hash"],
            rows=[TrackingRow(**r) for r in data["table1"]],
            gap=[GapRow(**g) for g in data["gap_mm"]],
        )

    def mae(self, controller: str, plant: str, trajectory: str, payload_g: float) -> float:
        for r in self.rows:
            if (r.controller, r.plant, r.trajectory) == (controller, plant, trajectory) and r.payload_g == payload_g:
                return r.mae_mm
        raise KeyError((controller, plant, trajectory, payload_g))


def _row(traj: str, m: float, controller: str, plant: str, res: RolloutResult) -> TrackingRow:
    final = to_mm(res.final_errors.cpu().numpy())
    return TrackingRow(
        trajectory=traj,
        payload_g=float(to_g(m)),
        controller=controller,
        plant=plant,
        mae_mm=float(final.mean()),
        max_mm=float(final.max()),
        start_mae_mm=float(to_mm(res.errors[0].mean().item())),
        pressure_clipped_fraction=float(res.pressure_clipped_fraction),
    )


def evaluate_controllers(
    spec: ArmSpec,
    policies: Mapping[str, TrainedPolicy],
    reduced: TorchLevel | None,
    config: EvaluationConfig = EvaluationConfig(),
    progress: Callable[[str], None] | None = None,
) -> EvaluationReport:
    """Tracking MAE of every controller on every plant, and each policy's sim-to-sim gap.

    Args:
        spec: the arm.
        policies: learned controller name (`RRL`, `RL`) -> its policy (either may be missing); they must share one MDP
            (action scale, episode length), which also governs the baseline controllers.
        reduced: the calibrated reduced level (needed for the `reduced` plant and a reduced Jacobian).
        config: trajectories, payloads, plants and settings.
        progress: called with a short message before each block.
    """
    env = shared_env(policies)
    if ("reduced" in config.plants or config.jacobian_model == "reduced") and reduced is None:
        raise SoftarmInputError("the 'reduced' plant and Jacobian need a calibrated reduced model (softarm calibrate)")
    pcc = PCCModel(spec)
    jac_model: TorchLevel = pcc
    if config.jacobian_model == "reduced":
        assert reduced is not None  # checked above
        jac_model = reduced
    plants: dict[str, FidelityLevel] = {}
    for name in config.plants:
        if name == "reduced":
            assert reduced is not None  # checked above
            plants[name] = reduced
        else:
            plants[name] = TaskwiseFE(spec, config.fe_settings)
    rows: list[TrackingRow] = []
    tips: dict[tuple[str, str, str, float], np.ndarray] = {}
    for traj in config.trajectories:
        targets = torch.tensor(config.resolved[traj].points, dtype=torch.float64)  # a copy: the record is shared
        ik = pcc.inverse(targets.numpy(), np.zeros(len(targets)))
        if not ik.success.all():
            raise SoftarmInputError(
                f"{(~ik.success).sum()} points of '{traj}' are outside the PCC workspace of this arm"
            )
        ik_p = torch.as_tensor(ik.pressures)
        for m in config.payloads:
            payloads = torch.full((len(targets),), m, dtype=torch.float64)
            for plant_name, plant in plants.items():
                if progress:
                    progress(f"{traj}, {to_g(m):g} g, on {plant_name}")
                results = _rollouts(spec, env, plant, jac_model, policies, targets, payloads, ik_p, config.seed)
                for controller, res in results.items():
                    rows.append(_row(traj, m, controller, plant_name, res))
                    tips[(controller, plant_name, traj, m)] = res.tip.cpu().numpy()
    gap = _gaps(rows, policies, config) if set(PLANTS) <= set(config.plants) else []
    return EvaluationReport(spec_hash=spec.spec_hash, rows=rows, gap=gap, tips=tips)


def shared_env(policies: Mapping[str, TrainedPolicy]) -> EnvConfig:
    """The environment settings every policy was trained with (they must agree on the action law); the defaults
    without policies.

    Raises:
        SoftarmInputError: a name that is not a learned controller, or policies trained with another action scale
            or episode length.
    """
    unknown = set(policies) - set(LEARNED)
    if unknown:
        raise SoftarmInputError(f"unknown policy name(s) {sorted(unknown)}; valid: {', '.join(LEARNED)}")
    env_cfgs = {name: pol.config.env for name, pol in policies.items()}
    env = next(iter(env_cfgs.values()), EnvConfig())
    for name, cfg in env_cfgs.items():
        if (cfg.action_scale, cfg.episode_length) != (env.action_scale, env.episode_length):
            raise SoftarmInputError(f"policy '{name}' was trained with another action scale or episode length")
    return env


def _rollouts(
    spec: ArmSpec,
    env: EnvConfig,
    plant: FidelityLevel,
    jac_model: TorchLevel,
    policies: Mapping[str, TrainedPolicy],
    targets: torch.Tensor,
    payloads: torch.Tensor,
    ik_p: torch.Tensor,
    seed: int,
) -> dict[str, RolloutResult]:
    """Every controller on one plant, one trajectory (targets (n, 3) [m]) and one payload (payloads (n,) [kg])."""
    # the baselines in float64 (their starts are given below)
    base = ReachMDP(spec, dataclasses.replace(env, prior="none"), torch_plant(plant), dtype=torch.float64)
    ik_tasks = Tasks(targets, payloads, ik_p.clone())
    results = {
        name: rollout(jac_model, base, ik_tasks, env.episode_length) for name, rollout in STATIC_BASELINES.items()
    }
    for name, pol in policies.items():
        mdp = pol.mdp(plant, spec)
        gen = torch.Generator().manual_seed(seed)
        start = ik_p.clone() if pol.prior == "ik" else mdp.start_pressures(targets, payloads, gen)
        results[name] = pol.rollout(mdp, Tasks(targets, payloads, start))
    return results


def _gaps(rows: list[TrackingRow], policies: Mapping[str, TrainedPolicy], config: EvaluationConfig) -> list[GapRow]:
    """Each policy's MAE on fem minus its MAE on reduced, per trajectory and payload."""
    gap = []
    for name in policies:
        for traj in config.trajectories:
            for m in config.payloads:
                g = to_g(m)
                report_rows = {
                    r.plant: r.mae_mm
                    for r in rows
                    if (r.controller, r.trajectory, r.payload_g) == (name, traj, float(g))
                }
                gap.append(GapRow(name, traj, float(g), report_rows["fem"] - report_rows["reduced"]))
    return gap
