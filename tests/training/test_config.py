"""The PPO/runner config adapter: rsl-rl-lib 5.5.x format, fresh copies, round trips, validation."""

from __future__ import annotations

import dataclasses

import pytest

from training.config import EnvConfig, TrainConfig, config_from_dict, to_rsl_rl_dict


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
    "change, match",
    [
        ({"prior": "pcc"}, "prior"),
        ({"action_scale": 0.0}, "kPa"),
        ({"payload_range": (0.2, 0.1)}, "payload_range"),
        ({"episode_length": 0}, "episode_length"),
    ],
)
def test_env_config_rejects_bad_values(change, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(EnvConfig(), **change).validate()


def test_held_out_payloads_must_lie_in_the_training_range():
    with pytest.raises(ValueError, match="held-out payload 300 g"):
        TrainConfig(env=EnvConfig(payload_range=(0.0, 0.2))).validate()
