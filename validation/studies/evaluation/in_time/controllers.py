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
  the same action law and the same MDP (dtype, scales) as in training;
- `rrl_ff_reduced` / `rrl_ff_integral`: a trained residual on a model-based controller in time (ff_reduced, or
  ff_integral, at the lead and gains the policy was trained with): the command is the prior's plus the policy's
  action times the action scale.

`time_controller` builds one in a worker process through `BUILDERS`, the one table from registry name to builder:
adding a controller in time is its entry in `validation.studies.evaluation.registry` and its builder in that table.
Policies are loaded from their directory once per process (`cached_policy`), so that a task carries only the
directory's path.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from controllers import Controller, ControllerStart, Observation
from controllers.feedforward import Feedforward, FeedforwardConfig, default_lead
from controllers.integral import FeedforwardIntegral, IntegralConfig
from controllers.inverse import LevelInverse
from fidelity_levels import PCCModel
from fidelity_levels.ik import level_tip_jacobian
from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError
from training.config import EnvConfig
from training.mdp import ReachMDP, TimeObservation
from validation.studies.evaluation.in_time.model_based import (
    build_ff_integral,
    build_ff_pcc,
    build_ff_reduced,
    build_mpc,
)
from validation.studies.evaluation.in_time.models import ControllerModels, pcc_model, reduced_model
from validation.studies.evaluation.policies import policy_name
from validation.studies.evaluation.registry import (
    CONTROLLER_NAMES,
    FF_INTEGRAL,
    FF_PCC,
    FF_REDUCED,
    IK_OPEN_LOOP,
    JACOBIAN_CLOSED_LOOP,
    JACOBIAN_LOW_GAIN,
    MODEL_BASED,
    MPC,
    RL,
    RRL,
    RRL_FF_INTEGRAL,
    RRL_FF_REDUCED,
    check_controllers,
)
from validation.studies.evaluation.static.controllers import DEFAULT_DAMPING, dls_actions

if TYPE_CHECKING:
    from training.policy import TrainedPolicy


@dataclass(frozen=True)
class ControllerInputs:
    """What a builder of a controller in time is given (`BUILDERS`)."""

    name: str  # the controller's registry name
    spec: ArmSpec  # the arm
    env: EnvConfig  # the MDP settings of the action law (a policy's own for a learned controller)
    policy_dir: str | None  # the policy directory of a learned controller, else None
    damping: float  # [m] lambda of the Jacobian loop's damped least squares
    control_period: float  # [s] the loop's control period
    models: ControllerModels = field(default_factory=lambda: ControllerModels())  # calibrated models and tuning


TimeControllerBuilder = Callable[[ControllerInputs], tuple[Controller, torch.dtype]]
"""``builder(inputs) -> (a new controller, the dtype it holds its commanded pressures in)``."""

_POLICIES: dict[tuple[str, str], TrainedPolicy] = {}  # (resolved directory, arm hash) -> policy, per worker process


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


def time_controller(
    name: str,
    spec: ArmSpec,
    env: EnvConfig,
    policy_dir: str | None = None,
    damping: float = DEFAULT_DAMPING,
    control_period: float | None = None,
    models: ControllerModels | None = None,
) -> tuple[Controller, torch.dtype]:
    """A new controller `name` and the dtype it holds its commanded pressures in, from its builder in `BUILDERS`.

    Args:
        name: one of `TIME_CONTROLLERS`.
        spec: the arm.
        env: the MDP settings of the action law (the policies' own for a learned controller).
        policy_dir: the policy directory (learned controllers only).
        damping: lambda [m] of the Jacobian loop's damped least squares.
        control_period: the loop's control period [s]; default the arm's.
        models: the calibrated models and the tuning the model-based controllers are built from.

    Raises:
        SoftarmInputError: an unknown controller, a learned controller without a directory, a policy trained for
            another control period or observation (`TrainedPolicy.check_loop`), or a model-based controller
            without the models it needs.
    """
    check_controllers((name,), TIME_CONTROLLERS)
    period = float(spec.control.period) if control_period is None else float(control_period)
    inputs = ControllerInputs(name, spec, env, policy_dir, damping, period, models or ControllerModels())
    return BUILDERS[name](inputs)


class IKOpenLoop:
    """The PCC IK pressures of the current target (the paper's prior), open loop (`Controller`)."""

    preview = 0

    def __init__(self, name: str) -> None:
        self.name = name

    def reset(self, start: ControllerStart) -> None:
        pass

    def decide(self, observation: Observation) -> np.ndarray:
        return np.array(observation.prior, dtype=float)


class JacobianLoop:
    """Damped-least-squares steps on the measured error through the PCC Jacobian (`Controller`).

    a = gain J^T (J J^T + lambda^2 I)^-1 (target - measured), J the PCC Jacobian per unit action, through the MDP's
    action law (each chamber moves at most one action scale per period, clipped to the pressure bounds). gain = 1 is
    the static study's loop (it corrects the whole error every period); a lower gain is the loop tuned for the arm
    in time (`softarm tune`).
    """

    preview = 0

    def __init__(self, name: str, model: PCCModel, mdp: ReachMDP, damping: float, gain: float = 1.0) -> None:
        self.name = name
        self.model = model
        self.mdp = mdp
        self.damping = damping
        self.gain = gain

    def reset(self, start: ControllerStart) -> None:
        pass

    @torch.inference_mode()
    def decide(self, observation: Observation) -> np.ndarray:
        mdp = self.mdp
        payload = 0.0 if observation.payload is None else observation.payload
        p = torch.as_tensor(observation.commanded, dtype=mdp.dtype).reshape(1, 6)
        m = torch.full((1,), payload, dtype=mdp.dtype)
        _, jac = level_tip_jacobian(self.model, p, m)
        e = torch.as_tensor(observation.target - observation.measured, dtype=mdp.dtype).reshape(1, 3)
        a = dls_actions(jac.to(mdp.dtype) * mdp.cfg.action_scale, e, self.damping)  # the static study's step law
        if self.gain != 1.0:
            a = a * self.gain
        new, *_ = mdp.apply_action(p, a)
        return new[0].double().numpy()


class PolicyController:
    """A trained policy's decisions (`Controller`), through the action law and the observation of its training MDP.

    For the observations in time it keeps the last applied action and reading (the time in the episode saturates at
    the training episode's end: an evaluation may run longer); for the preview observation it reads the reference
    over the policy's preview. With a model-based prior it runs that prior controller itself (`residual_prior`: the
    evaluation's own ff_reduced or ff_integral at the policy's lead and gains) and adds the policy's action to its
    command as a residual (so a zero residual decides exactly as the prior).

    Args:
        name: the registry name.
        policy: the trained policy.
        mdp: its training MDP (`policy_mdp`).
        prior: the model-based prior controller of a residual policy (None for the PCC IK prior and for RL).
    """

    def __init__(self, name: str, policy: TrainedPolicy, mdp: ReachMDP, prior: Controller | None = None) -> None:
        self.name = name
        self.policy = policy
        self.mdp = mdp
        self.prior = prior
        self.preview = mdp.cfg.reference_horizon(prior.preview if prior else 0)
        self._timing: TimeObservation | None = None
        self._last: torch.Tensor | None = None
        self._steps = 0

    def reset(self, start: ControllerStart) -> None:
        self._timing, self._last, self._steps = None, None, 0
        if self.prior is not None:
            self.prior.reset(start)

    @torch.inference_mode()
    def decide(self, observation: Observation) -> np.ndarray:
        mdp = self.mdp
        payload = 0.0 if observation.payload is None else observation.payload
        p = torch.as_tensor(observation.commanded, dtype=mdp.dtype).reshape(1, 6)
        tip = torch.as_tensor(observation.measured, dtype=mdp.dtype).reshape(1, 3)
        tgt = torch.as_tensor(observation.target, dtype=mdp.dtype).reshape(1, 3)
        m = torch.full((1,), payload, dtype=mdp.dtype)
        if self._timing is None or self._last is None:
            timing = TimeObservation.start(tip)
        else:
            timing = TimeObservation.after(
                self._timing.previous_action, tip, self._last, self._steps, mdp.cfg.episode_length
            )
        base = p
        if self.prior is not None:
            base = torch.as_tensor(self.prior.decide(observation), dtype=torch.float64).reshape(1, 6)
        preview = torch.as_tensor(observation.preview, dtype=mdp.dtype)[None]
        timing = dataclasses.replace(timing, preview=preview, prior_command=base if self.prior is not None else None)
        action = self.policy(mdp.observe(tip, tgt, m, p, timing))
        new, applied, *_ = mdp.apply_action(base.to(mdp.dtype), action)
        self._timing = TimeObservation(applied, timing.displacement, timing.elapsed)
        self._last, self._steps = tip, self._steps + 1
        return new[0].double().numpy()


def _build_ik_open_loop(inputs: ControllerInputs) -> tuple[Controller, torch.dtype]:
    return IKOpenLoop(inputs.name), torch.float64


def _build_jacobian_loop(inputs: ControllerInputs) -> tuple[Controller, torch.dtype]:
    mdp = baseline_mdp(inputs.spec, inputs.env)
    return JacobianLoop(inputs.name, pcc_model(inputs.spec), mdp, inputs.damping), torch.float64


def _build_policy(inputs: ControllerInputs) -> tuple[Controller, torch.dtype]:
    if inputs.policy_dir is None:
        raise SoftarmInputError(f"controller '{inputs.name}' needs a policy directory (softarm train)")
    policy = cached_policy(inputs.policy_dir, inputs.spec)
    env = policy.config.env
    if policy_name(env.prior) != inputs.name:
        raise SoftarmInputError(
            f"policy {policy.directory} was trained on the prior {env.prior_label!r} (controller "
            f"'{policy_name(env.prior)}'); controller '{inputs.name}' would run it on another: evaluate it as "
            f"'{policy_name(env.prior)}'"
        )
    mdp = policy_mdp(policy, inputs.spec, inputs.control_period)
    return PolicyController(inputs.name, policy, mdp, residual_prior(inputs, env)), mdp.dtype


def residual_prior(inputs: ControllerInputs, env: EnvConfig) -> Controller | None:
    """The evaluation's own model-based controller under a residual policy trained with `env`: ff_reduced at the
    policy's lead, or ff_integral at its lead, gain and filter length (the ones it was trained on, whatever the
    evaluation's tuning says); None for the PCC IK prior and for RL."""
    if not env.residual_prior:
        return None
    model = reduced_model(inputs.models.need("reduced", inputs.name), inputs.spec)
    period = inputs.control_period
    lead = default_lead(inputs.spec, period) if env.prior_lead is None else env.prior_lead
    ff = Feedforward(FF_REDUCED, LevelInverse(model, continuation=True), inputs.spec, period, FeedforwardConfig(lead))
    if env.prior == "ff_reduced":
        return ff
    assert env.prior_gain is not None  # EnvConfig refuses ff_integral without it
    config = IntegralConfig(gain=env.prior_gain, filter_length=env.prior_filter_length)
    return FeedforwardIntegral(FF_INTEGRAL, ff, inputs.spec, config)


def _build_jacobian_low_gain(inputs: ControllerInputs) -> tuple[Controller, torch.dtype]:
    gain = inputs.models.tuned(inputs.name).at(1.0 / inputs.control_period).jacobian_gain
    mdp = baseline_mdp(inputs.spec, inputs.env)
    return JacobianLoop(inputs.name, pcc_model(inputs.spec), mdp, inputs.damping, gain), torch.float64


BUILDERS: dict[str, TimeControllerBuilder] = {
    IK_OPEN_LOOP: _build_ik_open_loop,
    FF_PCC: build_ff_pcc,
    FF_REDUCED: build_ff_reduced,
    FF_INTEGRAL: build_ff_integral,
    MPC: build_mpc,
    JACOBIAN_CLOSED_LOOP: _build_jacobian_loop,
    JACOBIAN_LOW_GAIN: _build_jacobian_low_gain,
    RRL: _build_policy,
    RRL_FF_REDUCED: _build_policy,
    RRL_FF_INTEGRAL: _build_policy,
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
    "IKOpenLoop",
    "JacobianLoop",
    "PolicyController",
    "TimeControllerBuilder",
    "baseline_mdp",
    "cached_policy",
    "pcc_model",
    "policy_mdp",
    "time_controller",
]
