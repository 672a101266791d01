"""The reaching reward (paper section 4.1: "actions that bring the endpoint closer to the target receive higher
rewards"), a pure function of tensors shared by every environment in `training`."""

from __future__ import annotations

import torch

from training.config import RewardConfig

REWARD_TERMS = ("distance", "precision", "progress", "action")
"""Names of the terms returned by `reaching_reward`, in order."""


def reaching_reward(
    tip: torch.Tensor,
    target: torch.Tensor,
    prev_error: torch.Tensor,
    actions: torch.Tensor,
    cfg: RewardConfig,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Per-step reward for moving the tip to the target.

    With the tip error ``d = |target - tip|`` after the step and ``d_prev`` before it::

        r = -d / s_d  +  w_p exp(-d / s_p)  +  w_g (d_prev - d) / s_d  -  w_a mean(a^2)

    The linear term gives a gradient at every distance (a policy starting 0.3 m away still sees it), the
    exponential bonus sharpens it in the last millimetres, the optional progress term rewards each step's
    improvement, and the optional action term penalises large corrections. Every term grows (or stays
    constant) as the tip approaches the target.

    Args:
        tip: Tip position after the step [m]. Shape: (batch, 3).
        target: Target position [m]. Shape: (batch, 3).
        prev_error: Tip error before the step [m]. Shape: (batch,).
        actions: Normalised actions as applied, in [-1, 1]. Shape: (batch, 6).
        cfg: Weights and scales.

    Returns:
        The total reward, shape (batch,), and the weighted terms by name (`REWARD_TERMS`), each shape (batch,);
        the total is their sum.
    """
    error = torch.linalg.vector_norm(target - tip, dim=-1)
    terms = {
        "distance": -error / cfg.distance_scale,
        "precision": cfg.precision_weight * torch.exp(-error / cfg.precision_scale),
        "progress": cfg.progress_weight * (prev_error - error) / cfg.distance_scale,
        "action": -cfg.action_weight * actions.square().mean(dim=-1),
    }
    total = terms["distance"] + terms["precision"] + terms["progress"] + terms["action"]
    return total, terms
