"""`SoftArmVecEnv` follows rsl-rl-lib 5.5.x's `VecEnv` contract and runs the documented MDP."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from fidelity_levels import PCCModel
from training.config import EnvConfig
from training.vec_env import SoftArmVecEnv

SMALL = EnvConfig(num_envs=32, episode_length=5, task_pool_size=64, task_pool_refresh=16, task_pool_refresh_interval=3)


@pytest.fixture(scope="module")
def pcc(spec):
    return PCCModel(spec)


@pytest.fixture(scope="module")
def env(pcc):
    return SoftArmVecEnv(pcc, SMALL, seed=3)


def test_is_an_rsl_rl_vec_env_with_its_attributes(env):
    assert isinstance(env, VecEnv)
    assert env.num_envs == 32 and env.num_actions == 6 and env.max_episode_length == 5
    assert env.episode_length_buf.shape == (32,) and env.episode_length_buf.dtype == torch.long
    assert env.cfg is SMALL and torch.device(env.device) == torch.device("cpu")


def test_observation_and_step_shapes_and_dtypes(env):
    obs = env.get_observations()
    assert isinstance(obs, TensorDict) and list(obs.keys()) == ["policy"]
    assert obs["policy"].shape == (32, 13) and obs["policy"].dtype == torch.float32
    obs, rew, dones, extras = env.step(torch.zeros(32, 6))
    assert obs["policy"].shape == (32, 13) and obs["policy"].dtype == torch.float32
    assert rew.shape == (32,) and rew.dtype == torch.float32
    assert dones.shape == (32,)
    assert extras["time_outs"].shape == (32,) and extras["time_outs"].dtype == torch.bool
    assert extras["log"] and all(k.startswith("/") for k in extras["log"])


def test_get_observations_never_resets(env):
    env.step(torch.zeros(32, 6))
    buf = env.episode_length_buf.clone()
    targets = env.targets.clone()
    a, b = env.get_observations(), env.get_observations()
    assert torch.equal(a["policy"], b["policy"])
    assert torch.equal(env.episode_length_buf, buf) and torch.equal(env.targets, targets)


def test_timeouts_follow_episode_length_buf_and_reset_the_episode(pcc):
    env = SoftArmVecEnv(pcc, SMALL, seed=4)
    env.episode_length_buf[:] = torch.arange(32) % 5  # what OnPolicyRunner.learn(init_at_random_ep_len=True) does
    expected = env.episode_length_buf + 1 >= 5
    old_targets = env.targets.clone()
    _, _, dones, extras = env.step(torch.zeros(32, 6))
    assert torch.equal(extras["time_outs"], expected)
    assert torch.equal(dones.bool(), expected)  # only time limits end episodes
    assert torch.all(env.episode_length_buf[expected] == 0)
    assert torch.all(env.episode_length_buf[~expected] > 0)
    assert not torch.equal(env.targets[expected], old_targets[expected])
    assert torch.equal(env.targets[~expected], old_targets[~expected])
    assert extras["log"]["/episode/final_error_mm"].shape == (int(expected.sum()),)


@pytest.mark.parametrize("prior", ["ik", "none"])
def test_same_seed_same_rollout_and_different_seed_differs(pcc, prior):
    cfg = dataclasses.replace(SMALL, prior=prior)

    def run(seed):
        env = SoftArmVecEnv(pcc, cfg, seed=seed)
        g = torch.Generator().manual_seed(0)
        out = []
        for _ in range(7):  # crosses episode ends and two pool refreshes
            obs, rew, _, _ = env.step(torch.rand(32, 6, generator=g) * 2 - 1)
            out.append(torch.cat([obs["policy"], rew[:, None]], dim=1))
        return torch.stack(out)

    assert torch.equal(run(7), run(7))
    assert not torch.allclose(run(7), run(8))


def test_rrl_episodes_start_at_the_ik_solution(pcc):
    # On the PCC plant its own IK is exact: every episode starts at its target.
    env = SoftArmVecEnv(pcc, SMALL, seed=0)
    assert float(env.error.max()) < 1e-5  # [m]
    cfg = dataclasses.replace(SMALL, prior="none")
    env_rl = SoftArmVecEnv(pcc, cfg, seed=0)
    assert float(env_rl.error.mean()) > 0.02  # random guesses are centimetres away


def test_targets_are_plant_tips_of_in_bound_pressures(sag_level, spec):
    env = SoftArmVecEnv(sag_level, dataclasses.replace(SMALL, prior="none"), seed=1)
    pool = env.pool.tasks
    lo, hi = (torch.as_tensor(b, dtype=torch.float64) for b in spec.pressure_bounds)
    assert torch.all(pool.start_pressures >= lo) and torch.all(pool.start_pressures <= hi)
    assert torch.all((pool.payloads >= 0.0) & (pool.payloads <= 0.3))
    assert pool.targets.std(dim=0).min() > 0.01  # spread over the workspace [m]
    assert float(env.error.mean()) > 0.02  # random starts are centimetres away from their targets [m]


def test_actions_change_pressures_by_the_scale_and_clipping_is_counted(pcc, spec):
    env = SoftArmVecEnv(pcc, dataclasses.replace(SMALL, prior="none"), seed=2)
    p0 = env.pressures.clone()
    a = torch.full((32, 6), 0.5)
    a[:, 0] = 3.0  # leaves [-1, 1]: clipped to 1
    _, _, _, extras = env.step(a)
    upper = torch.as_tensor(spec.pressure_bounds[1], dtype=env.pressures.dtype)
    expected = torch.minimum(p0 + torch.tensor([10e3] + [5e3] * 5, dtype=env.pressures.dtype), upper)
    assert torch.allclose(env.pressures, expected)
    assert float(extras["log"]["/clip/action_fraction"]) == pytest.approx(1 / 6)
    assert env.clipping_fractions()["action"] == pytest.approx(1 / 6)
    saturated = torch.full((32, 6), 1.0)
    for _ in range(25):  # 25 x 10 kPa exceeds the 200 kPa range: every chamber ends on its bound
        env.step(saturated)
    assert torch.all(env.pressures[env.episode_length_buf > 0] <= upper)
    assert env.clipping_fractions()["pressure"] > 0.1


def test_rejects_wrong_action_shape(env):
    with pytest.raises(ValueError, match=r"\(32, 6\)"):
        env.step(torch.zeros(31, 6))
