"""`SoftArmReachEnv` passes gymnasium's checker, is registered, and runs the same MDP as the VecEnv."""

from __future__ import annotations

import dataclasses
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import training
from fidelity_levels import PCCModel
from training.config import EnvConfig
from training.gym_env import SoftArmReachEnv, make_level
from training.vec_env import SoftArmVecEnv

CFG = EnvConfig(episode_length=4)


@pytest.mark.parametrize("prior", ["ik", "none"])
def test_check_env_passes(spec, prior):
    env = SoftArmReachEnv(PCCModel(spec), dataclasses.replace(CFG, prior=prior))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test ...
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is.*")  # ... but
        check_env(env, skip_render_check=True)  # the unbounded normalised observation, which is by design


def test_check_env_passes_on_the_stand_in_plant(sag_level):
    check_env(SoftArmReachEnv(sag_level, CFG), skip_render_check=True)


def test_registered_by_string_entry_point():
    assert training.GYM_ENV_ID in gym.registry
    assert gym.registry[training.GYM_ENV_ID].entry_point == "training.gym_env:SoftArmReachEnv"
    env = gym.make(training.GYM_ENV_ID, cfg=CFG)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (13,) and obs.dtype == np.float32


def test_truncates_after_episode_length_and_never_terminates(spec):
    env = SoftArmReachEnv(PCCModel(spec), CFG)
    env.reset(seed=1)
    flags = [env.step(env.action_space.sample())[2:4] for _ in range(4)]
    assert flags == [(False, False)] * 3 + [(False, True)]


def test_same_seed_same_episode(sag_level):
    def run(seed):
        env = SoftArmReachEnv(sag_level, dataclasses.replace(CFG, prior="none"))
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        out = [obs]
        for _ in range(4):
            out.append(env.step(env.action_space.sample())[0])
        return np.stack(out)

    assert np.array_equal(run(5), run(5))
    assert not np.allclose(run(5), run(6))


def test_same_transition_and_reward_as_the_vec_env(sag_level):
    # the same arithmetic on both sides (the gymnasium env runs in float64), so the laws can be compared to 1e-6
    cfg = dataclasses.replace(CFG, prior="none", num_envs=1, task_pool_size=0, state_dtype="float64")
    vec = SoftArmVecEnv(sag_level, cfg, seed=0)
    gym_env = SoftArmReachEnv(sag_level, cfg)
    obs, _ = gym_env.reset(
        options={
            "target": vec.targets[0].numpy(),
            "payload": float(vec.payloads[0]),
            "start_pressures": vec.pressures[0].numpy(),
        }
    )
    np.testing.assert_allclose(obs, vec.get_observations()["policy"][0].numpy(), rtol=1e-6, atol=1e-6)
    a = np.array([0.3, -0.2, 1.0, 0.0, -1.0, 0.5], dtype=np.float32)
    obs_g, rew_g, *_ = gym_env.step(a)
    obs_v, rew_v, _, _ = vec.step(torch.as_tensor(a)[None])
    np.testing.assert_allclose(obs_g, obs_v["policy"][0].numpy(), rtol=1e-6, atol=1e-6)
    assert rew_g == pytest.approx(float(rew_v[0]), rel=1e-6)


def test_make_level_errors_are_clear(spec):
    with pytest.raises(ValueError, match="needs the calibrated model"):
        make_level("reduced", spec)
    with pytest.raises(ValueError, match="unknown fidelity level 'abc'"):
        make_level("abc", spec)


def test_check_env_passes_on_the_fe_ground_truth(spec):
    from fidelity_levels import FEModel

    check_env(SoftArmReachEnv(FEModel(spec), CFG), skip_render_check=True)
