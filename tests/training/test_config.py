"""The PPO/runner config adapter: rsl-rl-lib 5.5.x format, fresh copies, round trips, validation."""

from __future__ import annotations

import dataclasses
import math
import typing

import pytest

from softarm_fem.errors import SoftarmInputError
from training.config import (
    DistributionConfig,
    EnvConfig,
    ModelConfig,
    PPOConfig,
    RandomisationConfig,
    RewardConfig,
    RunnerConfig,
    TrainConfig,
    config_from_dict,
    to_rsl_rl_dict,
)


def test_adapter_returns_a_fresh_deep_copy_each_time():
    cfg = TrainConfig()
    a = to_rsl_rl_dict(cfg)
    a["algorithm"].pop("class_name")
    a["actor"]["hidden_dims"].append(7)
    a["obs_groups"]["actor"].clear()
    b = to_rsl_rl_dict(cfg)
    assert b["algorithm"]["class_name"] == "PPO"
    assert b["actor"]["hidden_dims"] == list(cfg.actor.hidden_dims)
    assert b["obs_groups"] == {"actor": ["policy"], "critic": ["policy"]}


def test_adapter_uses_the_5_5_format():
    d = to_rsl_rl_dict(TrainConfig())
    assert {"num_steps_per_env", "save_interval", "obs_groups", "algorithm", "actor", "critic"} <= set(d)
    assert "policy" not in d and "empirical_normalization" not in d  # pre-5 keys that 5.5 fails on / ignores
    assert d["actor"]["class_name"] == "MLPModel" and d["critic"]["class_name"] == "MLPModel"
    assert d["actor"]["distribution_cfg"]["class_name"] == "GaussianDistribution"
    assert "distribution_cfg" not in d["critic"]


def test_adapter_kwargs_are_accepted_by_rsl_rl_classes():
    import inspect

    from rsl_rl.algorithms import PPO
    from rsl_rl.models import MLPModel
    from rsl_rl.modules.distribution import GaussianDistribution

    d = to_rsl_rl_dict(TrainConfig())
    ppo_params = inspect.signature(PPO.__init__).parameters
    assert all(k in ppo_params for k in d["algorithm"] if k != "class_name")
    mlp_params = inspect.signature(MLPModel.__init__).parameters
    assert all(k in mlp_params for k in d["actor"] if k != "class_name")
    dist_params = inspect.signature(GaussianDistribution.__init__).parameters
    assert all(k in dist_params for k in d["actor"]["distribution_cfg"] if k != "class_name")


def test_config_round_trip_through_dict():
    cfg = TrainConfig(env=EnvConfig(prior="none", payload_range=(0.1, 0.1), num_envs=8), eval_payloads=(0.1,))
    assert config_from_dict(cfg.to_dict()) == cfg


def test_iterations_cover_the_budget():
    cfg = TrainConfig(env=EnvConfig(num_envs=100), total_env_steps=2401)
    assert cfg.steps_per_iteration == 2400
    assert cfg.num_iterations == 2


@pytest.mark.parametrize(
    "config, change, message",
    [
        (EnvConfig, {"num_envs": 0}, "num_envs = 0 must be an integer >= 1"),
        (EnvConfig, {"num_envs": 8.0}, "num_envs = 8.0 must be an integer >= 1"),
        (EnvConfig, {"prior": "pcc"}, "prior = 'pcc' is not one of ('ik', 'none', 'ff_reduced', 'ff_integral')"),
        (EnvConfig, {"action_scale": 0.0}, "action_scale = 0.0 Pa must be a finite number > 0 Pa"),
        (EnvConfig, {"action_scale": math.nan}, "action_scale = nan Pa must be a finite number > 0 Pa"),
        (EnvConfig, {"payload_range": (0.2, 0.1)}, "payload_range[1] = 0.1 kg must be a finite number >= 0.2 kg"),
        (EnvConfig, {"episode_length": 0}, "episode_length = 0 steps must be an integer >= 1 steps"),
        (EnvConfig, {"task_pool_refresh": 9000}, "task_pool_refresh = 9000 must be within [0, task_pool_size = 4096]"),
        (EnvConfig, {"state_dtype": "float16"}, "state_dtype = 'float16' is not one of ('float32', 'float64')"),
        (RewardConfig, {"distance_scale": -0.01}, "distance_scale = -0.01 m must be a finite number > 0 m"),
        (RewardConfig, {"action_weight": math.inf}, "action_weight = inf must be a finite number >= 0"),
        (ModelConfig, {"activation": "ReLU6"}, "activation = 'ReLU6' is not one of"),
        (ModelConfig, {"hidden_dims": ()}, "hidden_dims = () must be a non-empty tuple"),
        (DistributionConfig, {"std_type": "exp"}, "std_type = 'exp' is not one of ('scalar', 'log')"),
        (PPOConfig, {"gamma": 1.5}, "gamma = 1.5 must be a finite number >= 0 and <= 1"),
        (PPOConfig, {"schedule": "cosine"}, "schedule = 'cosine' is not one of ('adaptive', 'fixed')"),
        (RunnerConfig, {"save_interval": 0}, "save_interval = 0 iterations must be an integer >= 1 iterations"),
        (TrainConfig, {"total_env_steps": 0}, "total_env_steps = 0 steps must be an integer >= 1 steps"),
        (TrainConfig, {"eval_interval": True}, "eval_interval = True iterations must be an integer >= 1 iterations"),
        (TrainConfig, {"eval_ratio": 1.0}, "eval_ratio = 1.0 must be a finite number > 1"),
        (EnvConfig, {"control_period": 0.0}, "control_period = 0.0 s must be a finite number > 0 s"),
        (EnvConfig, {"observation": "full"}, "observation = 'full' is not one of ('paper', 'extended', 'preview')"),
        (
            RandomisationConfig,
            {"noise": (1e-3, 0.0)},
            "randomisation.noise[1] = 0.0 m must be a finite number >= 0.001",
        ),
        (RandomisationConfig, {"payload_error": -0.1}, "randomisation.payload_error = -0.1 kg must be a finite"),
    ],
)
def test_configs_refuse_bad_values_when_built(config, change, message):
    # on construction, through dataclasses.replace too: no separate validation call to forget
    with pytest.raises(SoftarmInputError) as err:
        dataclasses.replace(config(), **change)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_every_literal_choice_is_checked():
    # each Literal field refuses a value outside its choices: a new Literal field without a check fails here
    for cls in (EnvConfig, ModelConfig, DistributionConfig, PPOConfig, RunnerConfig):
        for f in dataclasses.fields(cls):
            hint = typing.get_type_hints(cls)[f.name]
            if typing.get_origin(hint) is typing.Literal:
                with pytest.raises(SoftarmInputError, match=f.name):
                    dataclasses.replace(cls(), **{f.name: "no-such-choice"})


def test_config_from_dict_checks_the_values_it_reads():
    data = TrainConfig().to_dict()
    data["env"]["num_envs"] = -3
    with pytest.raises(SoftarmInputError, match="num_envs = -3"):
        config_from_dict(data)


def test_held_out_payloads_must_lie_in_the_training_range():
    with pytest.raises(SoftarmInputError, match=r"eval_payloads entry = 0.3 kg is outside .*\[0, 0.2\] kg"):
        TrainConfig(env=EnvConfig(payload_range=(0.0, 0.2)))
