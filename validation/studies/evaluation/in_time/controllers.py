"""The controllers of the evaluation in time: one decision per control period, from what the sensor reports.

Each controller maps (measured tip (3,) [m], current target (3,) [m], payload [kg], the pressures it commanded last
(6,) [Pa], the PCC IK pressures of the current target (6,) [Pa]) to the next command (6,) [Pa], which the plant
holds for one control period. None of them ever sees the true tip.

- `ik_open_loop`: the PCC IK pressures of the current target (feedforward; recomputed each period for a moving
  target, constant for a fixed one);
- `jacobian_closed_loop`: the damped-least-squares step of
  `validation.studies.evaluation.static.controllers.jacobian_rollout`, a = J^T (J J^T + lambda^2 I)^-1 (target -
  measured) with J the PCC Jacobian per unit action, through the MDP's action law (each chamber moves at most one action
  scale per period, clipped to the pressure bounds);
- `rrl` / `rl`: a trained policy on `ReachMDP.observe(measured, target, payload, commanded pressures)`, through
  the same action law and the same MDP (dtype, scales) as in training.

`time_controller` builds one in a worker process through `BUILDERS`, the one table from registry name to builder:
adding a controller in time is its entry in `validation.studies.evaluation.registry` and its builder in that table.
Policies are loaded from their directory once per process (`cached_policy`), so that a task carries only the
directory's path.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from fidelity_levels import PCCModel
from fidelity_levels.ik import level_tip_jacobian
from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError
from training.config import EnvConfig
from training.mdp import ReachMDP, TimeObservation
from validation.studies.evaluation.registry import (
    CONTROLLER_NAMES,
    IK_OPEN_LOOP,
    JACOBIAN_CLOSED_LOOP,
    MODEL_BASED,
    RL,
    RRL,
    check_controllers,
)
from validation.studies.evaluation.static.controllers import DEFAULT_DAMPING, dls_actions

if TYPE_CHECKING:
    from training.policy import TrainedPolicy

TimeController = Callable[[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray], np.ndarray]
"""``controller(measured (3,) [m], target (3,) [m], payload [kg], commanded (6,) [Pa], ik (6,) [Pa]) -> (6,) [Pa]``."""


@dataclass(frozen=True)
class ControllerInputs:
    """What a builder of a controller in time is given (`BUILDERS`)."""

    name: str  # the controller's registry name
    spec: ArmSpec  # the arm
    env: EnvConfig  # the MDP settings of the action law (a policy's own for a learned controller)
    policy_dir: str | None  # the policy directory of a learned controller, else None
    damping: float  # [m] lambda of the Jacobian loop's damped least squares
    control_period: float  # [s] the loop's control period


TimeControllerBuilder = Callable[[ControllerInputs], tuple[TimeController, torch.dtype]]
"""``builder(inputs) -> (a new controller, the dtype it holds its commanded pressures in)``."""

_POLICIES: dict[tuple[str, str], TrainedPolicy] = {}  # (resolved directory, arm hash) -> policy, per worker process
_PCC: dict[str, PCCModel] = {}  # arm hash -> PCC model, per worker process


def _stepped_plant(pressures: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
    """The forward map of a time-loop MDP: never called, since the loop steps the time plant itself."""
    raise RuntimeError("in the time loop the plant is stepped by the loop, not by the MDP")


class _SteppedPlant:
    """A level whose forward map is `_stepped_plant` (what `TrainedPolicy.mdp` wraps)."""

    def tip_position_torch(self, pressures: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
        return _stepped_plant(pressures, payload)


def cached_policy(directory: str | Path, spec: ArmSpec) -> TrainedPolicy:
    """The `training.policy.TrainedPolicy` in `directory`, loaded once per process (checked against `spec`)."""
    from training import load_policy

    key = (str(Path(directory).resolve()), spec.spec_hash)
    if key not in _POLICIES:
        _POLICIES[key] = load_policy(directory, spec)
    return _POLICIES[key]


def policy_mdp(policy: TrainedPolicy, spec: ArmSpec, control_period: float) -> ReachMDP:
    """The policy's training MDP (observation builder, action law, dtype), without a forward map, for a loop at
    `control_period` [s] (refused, with the reason, if it was trained for another: `TrainedPolicy.check_loop`)."""
    return policy.mdp(_SteppedPlant(), spec, control_period=control_period)


def baseline_mdp(spec: ArmSpec, env: EnvConfig) -> ReachMDP:
    """The MDP whose action law limits the Jacobian loop: the policies' `env`, in float64 (as the static study)."""
    return ReachMDP(spec, dataclasses.replace(env, prior="none"), _stepped_plant, dtype=torch.float64)


def _pcc(spec: ArmSpec) -> PCCModel:
    if spec.spec_hash not in _PCC:
        _PCC[spec.spec_hash] = PCCModel(spec)
    return _PCC[spec.spec_hash]


def time_controller(
    name: str,
    spec: ArmSpec,
    env: EnvConfig,
    policy_dir: str | None = None,
    damping: float = DEFAULT_DAMPING,
    control_period: float | None = None,
) -> tuple[TimeController, torch.dtype]:
    """A new controller `name` (one per episode: a policy with the extended observation remembers its last action
    and reading) and the dtype it holds its commanded pressures in, from its builder in `BUILDERS`.

    Args:
        name: one of `TIME_CONTROLLERS`.
        spec: the arm.
        env: the MDP settings of the action law (the policies' own for a learned controller).
        policy_dir: the policy directory (learned controllers only).
        damping: lambda [m] of the Jacobian loop's damped least squares.
        control_period: the loop's control period [s]; default the arm's.

    Raises:
        SoftarmInputError: an unknown controller, a learned controller without a directory, or a policy trained for
            another control period or observation (`TrainedPolicy.check_loop`).
    """
    check_controllers((name,), TIME_CONTROLLERS)
    period = float(spec.control.period) if control_period is None else float(control_period)
    return BUILDERS[name](ControllerInputs(name, spec, env, policy_dir, damping, period))


def _build_ik_open_loop(inputs: ControllerInputs) -> tuple[TimeController, torch.dtype]:
    return _ik_open_loop, torch.float64


def _build_jacobian_loop(inputs: ControllerInputs) -> tuple[TimeController, torch.dtype]:
    mdp = baseline_mdp(inputs.spec, inputs.env)
    return _jacobian_loop(_pcc(inputs.spec), mdp, inputs.damping), torch.float64


def _build_policy(inputs: ControllerInputs) -> tuple[TimeController, torch.dtype]:
    if inputs.policy_dir is None:
        raise SoftarmInputError(f"controller '{inputs.name}' needs a policy directory (softarm train)")
    policy = cached_policy(inputs.policy_dir, inputs.spec)
    mdp = policy_mdp(policy, inputs.spec, inputs.control_period)
    return _policy_controller(policy, mdp), mdp.dtype


def _ik_open_loop(
    measured: np.ndarray, target: np.ndarray, payload: float, commanded: np.ndarray, ik: np.ndarray
) -> np.ndarray:
    return np.array(ik, dtype=float)


def _jacobian_loop(model: PCCModel, mdp: ReachMDP, damping: float) -> TimeController:
    @torch.inference_mode()
    def decide(
        measured: np.ndarray, target: np.ndarray, payload: float, commanded: np.ndarray, ik: np.ndarray
    ) -> np.ndarray:
        p = torch.as_tensor(commanded, dtype=mdp.dtype).reshape(1, 6)
        m = torch.full((1,), payload, dtype=mdp.dtype)
        _, jac = level_tip_jacobian(model, p, m)
        e = torch.as_tensor(target - measured, dtype=mdp.dtype).reshape(1, 3)
        a = dls_actions(jac.to(mdp.dtype) * mdp.cfg.action_scale, e, damping)  # the static study's step law
        new, *_ = mdp.apply_action(p, a)
        return new[0].double().numpy()

    return decide


def _policy_controller(policy: TrainedPolicy, mdp: ReachMDP) -> TimeController:
    """The policy's decisions; for the extended observation it keeps the last applied action and reading, and the
    time in the episode saturates at the training episode's end (an evaluation may run longer)."""
    timing: TimeObservation | None = None
    last: torch.Tensor | None = None
    steps = 0

    @torch.inference_mode()
    def decide(
        measured: np.ndarray, target: np.ndarray, payload: float, commanded: np.ndarray, ik: np.ndarray
    ) -> np.ndarray:
        nonlocal timing, last, steps
        p = torch.as_tensor(commanded, dtype=mdp.dtype).reshape(1, 6)
        tip = torch.as_tensor(measured, dtype=mdp.dtype).reshape(1, 3)
        tgt = torch.as_tensor(target, dtype=mdp.dtype).reshape(1, 3)
        m = torch.full((1,), payload, dtype=mdp.dtype)
        if timing is None or last is None:
            timing = TimeObservation.start(tip)
        else:
            timing = TimeObservation.after(timing.previous_action, tip, last, steps, mdp.cfg.episode_length)
        new, applied, *_ = mdp.apply_action(p, policy(mdp.observe(tip, tgt, m, p, timing)))
        timing = TimeObservation(applied, timing.displacement, timing.elapsed)
        last, steps = tip, steps + 1
        return new[0].double().numpy()

    return decide


BUILDERS: dict[str, TimeControllerBuilder] = {
    IK_OPEN_LOOP: _build_ik_open_loop,
    JACOBIAN_CLOSED_LOOP: _build_jacobian_loop,
    RRL: _build_policy,
    RL: _build_policy,
}
"""The builder of each controller in time, by registry name: the one table `time_controller` dispatches through."""

TIME_CONTROLLERS: tuple[str, ...] = tuple(n for n in CONTROLLER_NAMES if n in BUILDERS)
"""Controllers of the evaluation in time, in registry order (its tables' order); the learned ones need a policy."""
BASELINES: tuple[str, ...] = tuple(n for n in MODEL_BASED if n in BUILDERS)
"""The controllers in time that need no trained policy, in registry order."""


__all__ = [
    "BASELINES",
    "BUILDERS",
    "TIME_CONTROLLERS",
    "ControllerInputs",
    "TimeController",
    "TimeControllerBuilder",
    "baseline_mdp",
    "cached_policy",
    "policy_mdp",
    "time_controller",
]
