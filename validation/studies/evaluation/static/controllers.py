"""A model-based closed-loop baseline for the learned controllers: damped least squares on a model's Jacobian.

`jacobian_rollout` plays the same game as a policy, in the same loop (`training.evaluation.closed_loop_rollout`):
it measures the tip on the plant, and changes each chamber's pressure by at most the MDP's action scale per step
(the same action law, `training.mdp.ReachMDP.apply_action`), for the same number of steps, starting from the same
pressures. Only the decision differs: instead of a network, the step is a = J^T (J J^T + lambda^2 I)^-1 e with J
the model's Jacobian per unit action (PCC or reduced level).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from fidelity_levels import TorchLevel
from fidelity_levels.ik import level_tip_jacobian
from softarm_fem.errors import SoftarmInputError
from training.evaluation import RolloutResult, closed_loop_rollout
from training.mdp import ReachMDP, Tasks
from validation.studies.evaluation.registry import IK_OPEN_LOOP, JACOBIAN_CLOSED_LOOP

DEFAULT_DAMPING = 2e-3  # [m] lambda: a step per unit action moves the tip ~20 mm, so 2 mm damps only near-singular J


def dls_actions(jacobian: torch.Tensor, error: torch.Tensor, damping: float) -> torch.Tensor:
    """Damped least squares a = J^T (J J^T + lambda^2 I)^-1 e: actions (B, 6) from the Jacobian per unit action
    (B, 3, 6) [m], the tip error (B, 3) [m] and lambda [m]."""
    eye = torch.eye(3, dtype=jacobian.dtype, device=jacobian.device)
    jt = jacobian.transpose(1, 2)
    return (jt @ torch.linalg.solve(jacobian @ jt + damping**2 * eye, error[..., None]))[..., 0]


@torch.inference_mode()
def jacobian_rollout(
    model: TorchLevel, mdp: ReachMDP, tasks: Tasks, steps: int, damping: float = DEFAULT_DAMPING
) -> RolloutResult:
    """Closed-loop damped-least-squares control on `mdp.plant`, Jacobian from `model`.

    Args:
        model: the level whose Jacobian drives the steps (its payload input is the task's payload).
        mdp: the MDP whose plant is controlled and whose action law (scale, clipping) limits each step.
        tasks: targets (B, 3) [m], payloads (B,) [kg] and start pressures (B, 6) [Pa].
        steps: control steps.
        damping: lambda [m] of the damped least squares.
    """
    if not (isinstance(damping, (int, float)) and 0 < damping < math.inf):
        raise SoftarmInputError(f"damping = {damping!r} m must be a finite number > 0 m")

    def step(tip: torch.Tensor, targets: torch.Tensor, payloads: torch.Tensor, pressures: torch.Tensor) -> torch.Tensor:
        _, jac = level_tip_jacobian(model, pressures, payloads)
        return dls_actions(jac.to(mdp.dtype) * mdp.cfg.action_scale, targets - tip, damping)  # J per unit action

    return closed_loop_rollout(step, mdp, tasks, int(steps))


StaticRollout = Callable[[TorchLevel, ReachMDP, Tasks, int], RolloutResult]
"""``rollout(Jacobian model, MDP, tasks, episode length [-]) -> RolloutResult``: a model-based controller of the static
study, from the tasks' start pressures."""


def ik_open_loop_rollout(model: TorchLevel, mdp: ReachMDP, tasks: Tasks, steps: int) -> RolloutResult:
    """The start pressures applied once, no feedback: the tip measured at them (`steps` is unused)."""
    return jacobian_rollout(model, mdp, tasks, steps=0)


def jacobian_closed_loop_rollout(model: TorchLevel, mdp: ReachMDP, tasks: Tasks, steps: int) -> RolloutResult:
    """`steps` damped-least-squares steps on the measured tip with `model`'s Jacobian (`jacobian_rollout`)."""
    return jacobian_rollout(model, mdp, tasks, steps=steps)


STATIC_BASELINES: dict[str, StaticRollout] = {
    IK_OPEN_LOOP: ik_open_loop_rollout,
    JACOBIAN_CLOSED_LOOP: jacobian_closed_loop_rollout,
}
"""The model-based controllers of the static study, by registry name, in the order of its rows."""
