"""Training configurations small enough for a test to train a real rsl-rl policy in seconds on one CPU core, and the
small dynamic model they train on in time.

Every test that trains builds its configuration here, as `TrainConfig`'s defaults changed by `dataclasses.replace`,
so a change to a default reaches every tiny run at once. Import with ``from tests.factories import ...``: pytest's
``--import-mode=importlib`` (pyproject.toml) imports ``tests`` as a namespace package, whatever the working folder.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from training.config import ModelConfig, PPOConfig, TrainConfig

TINY_ENVS = 64  # [-] environments of a tiny run
TINY_ITERATIONS = 2  # [-] PPO iterations of a tiny static run
TINY_TIME_ITERATIONS = 4  # [-] PPO iterations of a tiny run in time
TINY_CONTROL_PERIOD = 0.1  # [s] the default arm's control period (10 Hz)


def tiny_train_config(*, env: Mapping[str, Any] | None = None, **overrides: Any) -> TrainConfig:
    """`TrainConfig()` at test size: 64 environments, two PPO iterations, 4 held-out targets per payload, seed 0.

    Args:
        env: fields of its `EnvConfig` to change, e.g. ``{"prior": "none"}`` (applied after the tiny sizes).
        **overrides: fields of the `TrainConfig` to change (applied after the tiny sizes; not ``env``).

    Returns:
        The configuration; `TrainConfig` checks it as it is built.
    """
    base = TrainConfig()
    tiny = {
        "total_env_steps": TINY_ITERATIONS * base.runner.num_steps_per_env * TINY_ENVS,
        "eval_targets_per_payload": 4,
        "seed": 0,
    }
    changes = {**tiny, **overrides}
    changes["env"] = replace(base.env, **{"num_envs": TINY_ENVS, **(env or {})})
    return replace(base, **changes)


def tiny_time_train_config(*, env: Mapping[str, Any] | None = None, **overrides: Any) -> TrainConfig:
    """`tiny_train_config` in time: the 10 Hz loop, 12-step episodes, a 256-task pool refreshed by 32 every 4 steps,
    32x32 networks, 4 mini-batches, four PPO iterations evaluated every second one.

    Args:
        env: fields of its `EnvConfig` to change, e.g. ``{"observation": "extended"}``.
        **overrides: fields of the `TrainConfig` to change.
    """
    steps = TrainConfig().runner.num_steps_per_env
    in_time = {
        "episode_length": 12,
        "task_pool_size": 256,
        "task_pool_refresh": 32,
        "task_pool_refresh_interval": 4,
        "control_period": TINY_CONTROL_PERIOD,
    }
    sizes = {
        "actor": ModelConfig(hidden_dims=(32, 32)),
        "critic": ModelConfig(hidden_dims=(32, 32)),
        "ppo": PPOConfig(num_mini_batches=4),
        "total_env_steps": TINY_TIME_ITERATIONS * steps * TINY_ENVS,
        "eval_interval": 2,
    }
    return tiny_train_config(env={**in_time, **(env or {})}, **{**sizes, **overrides})


def modal_time_model(spec: Any, effects: Any = None) -> Any:
    """The nominal static reduced map (no FE fit) with one constant bending mode per swing direction (1.2 / 1.4 Hz,
    damping ratios 0.013 / 0.011): a `fidelity_levels.reduced_time.ReducedTimeModel` without any FE solve."""
    import math

    import torch

    from fidelity_levels.reduced import ReducedModel
    from fidelity_levels.reduced_time import ModalLaw, ReducedTimeConfig, ReducedTimeModel

    law = ModalLaw(float(spec.pressure_bounds[1].max()), 1)
    with torch.no_grad():
        law.eig[:, 0] = torch.tensor([math.log(1.2), math.log(1.4)], dtype=torch.float64)
        law.damping[:, 0] = torch.log(torch.tensor([0.013, 0.011], dtype=torch.float64))
    config = ReducedTimeConfig() if effects is None else ReducedTimeConfig(effects=effects)
    return ReducedTimeModel(ReducedModel(spec), law, config)


__all__ = ["modal_time_model", "tiny_time_train_config", "tiny_train_config"]
