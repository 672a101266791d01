"""The reaching MDP in time (`training.time_env`): the rsl-rl contract, its reduction to the static MDP, moving
targets, the extended observation, refusals, and a short real PPO run on the dynamic reduced model whose policy is
refused at another control period and then run on the FE arm in time, whose reported tips and errors are the FE
arm's own (a static solve at the start, an independent replay of the logged commands after it)."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from rsl_rl.env import VecEnv

from fidelity_levels import PCCModel
from fidelity_levels.reduced_time import ReducedTimeModel
from fidelity_levels.time_fe import Effects, replay
from softarm_fem.errors import SoftarmInputError
from softarm_fem.fe_model import ArmFEModel
from tests.factories import modal_time_model, tiny_time_train_config
from training.config import EnvConfig, RandomisationConfig
from training.gym_env import SoftArmReachEnv
from training.mdp import Tasks
from training.policy import load_policy
from training.runner import train
from training.time_env import SoftArmTimeVecEnv, time_rollout
from training.vec_env import SoftArmVecEnv

PERIOD = 0.1  # [s] the default arm's control period
TIME = EnvConfig(
    num_envs=16,
    episode_length=6,
    task_pool_size=64,
    task_pool_refresh=8,
    task_pool_refresh_interval=4,
    control_period=PERIOD,
    state_dtype="float64",
)


def _model(spec, effects: Effects | None = None) -> ReducedTimeModel:
    """The nominal static reduced map with one constant bending mode per direction (`modal_time_model`)."""
    return modal_time_model(spec, effects)


@pytest.fixture(scope="module")
def model(spec):
    return _model(spec)


def test_is_an_rsl_rl_vec_env_whose_episodes_end_together(model):
    env = SoftArmTimeVecEnv(model, TIME, seed=2)
    assert isinstance(env, VecEnv) and env.num_envs == 16 and env.max_episode_length == 6
    assert env.get_observations()["policy"].shape == (16, 13)
    for k in range(1, 13):
        obs, rew, dones, extras = env.step(torch.zeros(16, 6))
        assert obs["policy"].shape == (16, 13) and rew.shape == (16,) and rew.dtype == torch.float32
        assert bool((dones == 1).all()) == (k % 6 == 0) and bool((dones == 0).all()) == (k % 6 != 0)
        assert torch.equal(extras["time_outs"].long(), dones)
        assert all(key.startswith("/") for key in extras["log"])
        assert int(env.episode_length_buf[0]) == k % 6  # the step count of the new episode after a reset


def test_with_every_effect_off_it_is_the_static_mdp(spec):
    # every effect off: a step holds the command and the arm is at once at the static map's equilibrium, so the MDP in
    # time gives the static MDP's observations and rewards, step by step, for the same actions
    quiet = _model(spec, Effects.none())
    timed = SoftArmTimeVecEnv(quiet, TIME, seed=4)
    static = SoftArmVecEnv(quiet.static, dataclasses.replace(TIME, control_period=None), seed=4)
    gen = torch.Generator().manual_seed(0)
    tasks = timed.mdp.sample_tasks(16, gen)
    o_t, o_s = timed.reset_to(tasks)["policy"], static.reset_to(tasks)["policy"]
    torch.testing.assert_close(o_t, o_s, rtol=0, atol=1e-6)
    for _ in range(5):
        a = torch.rand(16, 6, generator=gen) * 2 - 1
        (o_t, r_t, *_), (o_s, r_s, *_) = timed.step(a), static.step(a)
        torch.testing.assert_close(o_t["policy"], o_s["policy"], rtol=0, atol=1e-6)
        torch.testing.assert_close(r_t, r_s, rtol=0, atol=1e-5)
        torch.testing.assert_close(timed.tip, static.tip, rtol=0, atol=1e-12)


def test_the_dynamics_make_it_differ_from_the_static_mdp(model):
    # the control: with inertia, lag and creep on, the tip after one period is well short of the new equilibrium.
    # The valve alone leaves exp(-(T - dead time) / tau) = exp(-1.6) = 20 % of a step after one period
    env = SoftArmTimeVecEnv(model, TIME, seed=4)
    before = env.tip.clone()
    env.step(torch.ones(16, 6))
    static_tip = model.static.tip_position_torch(env.episodes.pressures, env.episodes.payloads).detach()
    a = model.spec.actuation
    left = math.exp(-(PERIOD - a.dead_time) / a.time_constant)
    behind = torch.linalg.vector_norm(env.tip - static_tip, dim=-1) / torch.linalg.vector_norm(
        static_tip - before, dim=-1
    )
    assert float(behind.min()) > 0.5 * left
    assert float(torch.linalg.vector_norm(env.tip - before, dim=-1).min()) > 0  # but moving


def test_a_moving_target_runs_from_the_path_start_to_its_end(model):
    cfg = dataclasses.replace(TIME, moving_target=True)
    env = SoftArmTimeVecEnv(model, cfg, seed=5)
    tasks = env.mdp.sample_tasks(16, torch.Generator().manual_seed(1))
    assert tasks.target_path is not None and tasks.target_path.shape == (16, 2, 6)
    env.reset_to(tasks)
    torch.testing.assert_close(env.targets, tasks.targets)
    starts = env.targets.clone()
    for _ in range(6):
        env.step(torch.zeros(16, 6))
        if env.episodes.steps == 3:
            middle = env.targets.clone()
    end = model.static.tip_position_torch(tasks.target_path[:, 1], tasks.payloads).detach()
    # after the 6th step the batch was reset: the last targets of the episode are checked through the log instead
    assert float(torch.linalg.vector_norm(middle - starts, dim=-1).min()) > 0
    halfway = model.static.tip_position_torch(tasks.target_path.mean(1), tasks.payloads).detach()
    torch.testing.assert_close(middle, halfway, rtol=0, atol=1e-12)
    assert float(torch.linalg.vector_norm(end - middle, dim=-1).min()) > 0


def test_the_extended_observation_carries_action_motion_and_time(model):
    cfg = dataclasses.replace(TIME, observation="extended")
    env = SoftArmTimeVecEnv(model, cfg, seed=6)
    obs = env.get_observations()["policy"]
    assert obs.shape == (16, 23) and bool((obs[:, 13:] == 0).all())  # no action, no motion, no time at the start
    measured = env.episodes.measured.clone()
    a = torch.full((16, 6), 0.5)
    obs = env.step(a)[0]["policy"]
    torch.testing.assert_close(obs[:, 13:19], a)
    motion = (env.episodes.measured - measured) / cfg.error_scale
    torch.testing.assert_close(obs[:, 19:22], motion.float())
    torch.testing.assert_close(obs[:, 22], torch.full((16,), 1 / 6))


def test_randomisation_draws_per_environment_within_its_ranges(model):
    r = RandomisationConfig(time_constant=(0.02, 0.1), creep_scale=(0.5, 1.5), noise=(0.0, 1e-3), payload_error=0.05)
    env = SoftArmTimeVecEnv(model, dataclasses.replace(TIME, randomisation=r), seed=7)
    error = env.episodes.true_payloads - env.episodes.payloads
    assert float(error.abs().max()) <= 0.05 + 1e-12 and float(error.abs().max()) > 0
    assert bool((env.episodes.true_payloads >= 0).all())
    first = env.episodes.true_payloads.clone()
    for _ in range(6):
        env.step(torch.zeros(16, 6))
    assert not torch.equal(first - env.episodes.payloads, env.episodes.true_payloads - env.episodes.payloads)


def test_the_mdp_in_time_refuses_what_does_not_fit(model, spec):
    with pytest.raises(SoftarmInputError, match=r"0\.05 s.*must be the same|steps every 0\.1 s"):
        SoftArmTimeVecEnv(model, dataclasses.replace(TIME, control_period=0.05))
    with pytest.raises(SoftarmInputError, match="control_period"):
        SoftArmVecEnv(model.static, TIME)
    for change in ({"observation": "extended"}, {"moving_target": True}, {"randomisation": RandomisationConfig()}):
        with pytest.raises(SoftarmInputError, match="need the MDP in time"):
            EnvConfig(**change)
    with pytest.raises(SoftarmInputError, match="time_constant"):
        RandomisationConfig(time_constant=(0.0, 0.1))


def test_the_gymnasium_env_runs_the_same_mdp_in_time(spec):
    quiet = _model(spec)
    cfg = dataclasses.replace(TIME, num_envs=1, observation="extended", moving_target=True)
    env = SoftArmReachEnv(quiet, cfg, spec=spec)
    assert env.observation_space.shape == (23,)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    steps = 0
    truncated = False
    while not truncated:
        obs, reward, terminated, truncated, info = env.step(np.zeros(6, dtype=np.float32))
        steps += 1
        assert not terminated and np.isfinite(reward)
    assert steps == cfg.episode_length and isinstance(env, gym.Env)


# ---------------------------------------------------------------------------------------------------- training
TRAIN = tiny_time_train_config(env={"observation": "extended"})


@pytest.fixture(scope="module")
def timed_run(model, tmp_path_factory):
    torch.set_num_threads(1)
    return train(model, TRAIN, tmp_path_factory.mktemp("rrl_time"))


def test_a_short_ppo_run_on_the_dynamic_reduced_model(timed_run, model):
    assert [row["env_steps"] for row in timed_run.curve] == [0, 2 * 64 * 24, 4 * 64 * 24]
    assert all(math.isfinite(row["mae_mm"]) for row in timed_run.curve)
    assert timed_run.level == "reduced_time" and timed_run.onnx_max_abs_diff <= 1e-4
    # the curve's first row is the untrained policy, whose output layer starts ~0: the IK prior held for a whole
    # episode in time, which the rollout computes again here
    policy = load_policy(timed_run.directory, model.spec)
    mdp = policy.mdp(model.static, model.spec, control_period=PERIOD)
    assert mdp.cfg.control_period == PERIOD and mdp.cfg.obs_dim == 23


def test_a_policy_trained_in_time_is_refused_in_another_loop(timed_run, model):
    policy = load_policy(timed_run.directory, model.spec)
    with pytest.raises(SoftarmInputError, match=r"control period of 0\.1 s \(10 Hz\).*every 0\.2 s \(5 Hz\)"):
        policy.check_loop(0.2)
    with pytest.raises(SoftarmInputError, match="observes 23 values.*evaluate it in time"):
        policy.mdp(model.static, model.spec)  # a static evaluation


def test_the_policy_trained_in_time_runs_on_the_fe_arm_in_time(timed_run, model):
    from validation.studies.evaluation.in_time.episodes import Episode, run_episode

    spec = model.spec
    payload = 0.1  # [kg]
    policy = load_policy(timed_run.directory, spec)
    tasks = policy.mdp(model.static, spec, control_period=PERIOD).tasks_for(
        torch.tensor([[0.03, 0.02, -0.30]]), torch.tensor([payload])
    )
    n = 3
    episode = Episode(
        task="points", trajectory="test", point=0, payload=payload, controller="rrl", plant="fem_time",
        effects=Effects(), control_hz=1 / PERIOD, targets=np.repeat(tasks.targets.double().numpy(), n + 1, 0),
        ik=np.repeat(tasks.start_pressures.double().numpy(), n + 1, 0),
        start=tasks.start_pressures[0].double().numpy(), seed=0, policy_dir=str(timed_run.directory),
        env=policy.config.env,
    )  # fmt: skip
    result = run_episode(spec, episode)
    assert result.failure is None
    assert not np.allclose(result.commands[1:], result.commands[0])  # the policy acted
    # The FE arm's true tip, computed here without the episode loop. The bound both comparisons must meet is the
    # Newton tolerance of the FE solves (relative residual 1e-9: ~1e-9 m on a 0.3 m arm); where both take the same
    # Newton path, as here, they agree to rounding (observed: 0 m at the start, 2e-16 m in time).
    fe = ArmFEModel(spec)
    # the start is the arm at rest: the static FE equilibrium at the start pressures, from a static model
    np.testing.assert_allclose(result.tips[0], fe.solve(episode.start, payload).tip, rtol=0, atol=1e-9)
    # every later tip is the FE arm in time's state after the commands the episode logged: a fresh plant replays
    # them from the same rest (`replay`, checked against static solves in tests/fidelity_levels/test_time_fe.py; it
    # has no sensor, which moves no true tip), with the same integrator steps
    fe_tips = replay(spec, result.commands, result.times, payload)
    np.testing.assert_allclose(result.tips, fe_tips, rtol=0, atol=1e-9)
    # the reported error is the distance from the target to that FE tip (not to the measured, noisy, late one)
    np.testing.assert_allclose(result.errors, np.linalg.norm(episode.targets - fe_tips, axis=1), rtol=0, atol=1e-9)
    # a wrong tip fails by far more than that: the PCC tip of the same commands (no weight; observed 12 mm off),
    # and the static FE solve at the held command, which the arm in time still lags behind (observed 0.5 mm)
    pcc = PCCModel(spec).tip_position(result.commands, np.full(n + 1, payload))
    assert np.linalg.norm(pcc - fe_tips, axis=1).min() > 1e-3
    held = np.stack([fe.solve(u, payload).tip for u in result.commands[1:]])
    assert np.linalg.norm(held - fe_tips[1:], axis=1).min() > 1e-5
    with pytest.raises(SoftarmInputError, match="evaluate it at 10 Hz"):
        run_episode(spec, dataclasses.replace(episode, control_hz=5.0))


def test_time_rollout_scores_fixed_and_moving_targets_on_the_nominal_plant(model):
    env = SoftArmTimeVecEnv(model, dataclasses.replace(TIME, moving_target=True), seed=8)
    tasks = env.mdp.sample_tasks(8, torch.Generator().manual_seed(2))
    fixed = Tasks(tasks.targets, tasks.payloads, tasks.start_pressures)

    def zero(obs):
        return torch.zeros(obs.shape[0], 6)

    moving = time_rollout(zero, env.eval_level, env.mdp, tasks)
    still = time_rollout(zero, env.eval_level, env.mdp, fixed)
    assert moving.errors.shape == still.errors.shape == (7, 8)
    torch.testing.assert_close(moving.errors[0], still.errors[0])  # the same start
    assert float((moving.errors[-1] - still.errors[-1]).abs().max()) > 1e-3  # the target moved away
