"""Residual RL in time on a model-based prior (`training.feedforward_prior`, prior ``ff_reduced``) and the preview
observation: the batched prior decides as the evaluation's feedforward, a zero residual is the prior (in training and
in the evaluation's loop), the observation carries the reference ahead, a short real PPO run trains with them, and
its policy is refused by a loop that would give it another prior."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
import torch

from controllers import ControllerStart, Observation, preview_window
from controllers.feedforward import Feedforward, default_lead
from controllers.integral import FeedforwardIntegral, IntegralConfig
from controllers.inverse import LevelInverse
from controllers.tuning import RateTuning
from fidelity_levels.ik import CENTRAL_MAX_POINTS
from softarm_fem.errors import SoftarmInputError
from tests.factories import modal_time_model, tiny_time_train_config
from training.config import EnvConfig
from training.feedforward_prior import FeedforwardPrior, IntegralPrior, lead_targets, with_prior
from training.policy import load_policy
from training.runner import train
from training.time_env import SoftArmTimeVecEnv

PERIOD = 0.1  # [s] the default arm's control period
TOLERANCE = 1e-6  # [m] the IK's tolerance (`IKSettings.tolerance`): what "the same inverse" can mean
RESIDUAL = EnvConfig(
    num_envs=8,
    episode_length=8,
    task_pool_size=32,
    task_pool_refresh=4,
    task_pool_refresh_interval=4,
    control_period=PERIOD,
    state_dtype="float64",
    prior="ff_reduced",
    observation="preview",
    moving_target=True,
)


@pytest.fixture(scope="module")
def model(spec):
    """The nominal static reduced map with one bending mode per direction (1.2 / 1.4 Hz)."""
    return modal_time_model(spec)


def _reference(model, payload: float, n: int = 24) -> np.ndarray:
    """A moving reference the reduced model reaches: its tips along a closed loop of in-bound pressures."""
    k = np.arange(n) / n
    phase = 2 * np.pi * k[:, None] + np.array([0.0, 2.1, 4.2])[None]
    p = np.concatenate([70e3 + 40e3 * np.cos(phase), 40e3 + 25e3 * np.sin(phase)], 1)
    return model.static.tip_position(p, np.full(n, payload))


def _observation(k: int, reference: np.ndarray, horizon: int, payload: float, commands: list) -> Observation:
    return Observation(
        k, k * PERIOD, reference[k], preview_window(reference, k, horizon), payload, np.array(commands), np.zeros(6)
    )


def test_the_batched_prior_decides_as_the_evaluations_feedforward(model, spec):
    payloads = (0.0, 0.25)
    references = [_reference(model, m) for m in payloads]
    prior = FeedforwardPrior(model.static, spec, PERIOD)  # the fallback on, as `Feedforward`
    assert prior.lead == pytest.approx(default_lead(spec, PERIOD)) and prior.preview == 2
    batch = []
    for k in range(len(references[0])):
        preview = torch.stack([torch.as_tensor(preview_window(r, k, prior.preview)) for r in references])
        batch.append((prior.start(preview, torch.tensor(payloads)) if k == 0 else prior.step(preview)).numpy())
    for i, (m, reference) in enumerate(zip(payloads, references, strict=True)):
        # the evaluation inverts the reduced model in float64 (`models.reduced_model`)
        ff = Feedforward(
            "ff_reduced", LevelInverse(copy.deepcopy(model.static).double(), continuation=True), spec, PERIOD
        )
        ff.reset(ControllerStart(PERIOD, len(reference), np.zeros(6), m))
        alone = np.stack([ff.decide(_observation(k, reference, ff.preview, m, [np.zeros(6)])) for k in range(24)])
        ours = np.stack([b[i] for b in batch])
        tips = [model.static.tip_position(c, np.full(len(c), m)) for c in (alone, ours)]
        # the same algorithm in float64: each decision reaches the same lead target within the IK's tolerance
        assert np.linalg.norm(tips[0] - tips[1], axis=1).max() < TOLERANCE
        assert np.abs(alone - ours).max() < 1.0  # [Pa] and on the same branch of the redundant inverse
        assert np.linalg.norm(np.diff(alone[:20], axis=0), axis=1).min() > 100.0  # [Pa] it follows the target


def test_the_batched_integral_prior_decides_as_the_evaluations_ff_integral(model, spec):
    payloads = (0.05, 0.3)
    references = [_reference(model, m) for m in payloads]
    rng = np.random.default_rng(0)
    # what a sensor might report: the reference late by two periods, a static offset and noise
    measured = [np.roll(r, 2, axis=0) + [2e-3, -1e-3, 1e-3] + rng.normal(0, 3e-4, r.shape) for r in references]
    gain, length = 2.0, 3  # [1/s], [periods]: a filter window that fills during the episode
    prior = IntegralPrior(FeedforwardPrior(model.static, spec, PERIOD), gain, length)
    batch = []
    for k in range(len(references[0])):
        preview = torch.stack([torch.as_tensor(preview_window(r, k, prior.preview)) for r in references])
        y = torch.as_tensor(np.stack([m[k] for m in measured]))
        batch.append((prior.start(preview, torch.tensor(payloads), y) if k == 0 else prior.step(preview, y)).numpy())
    for i, (m, reference) in enumerate(zip(payloads, references, strict=True)):
        inverse = LevelInverse(copy.deepcopy(model.static).double(), continuation=True)
        ff = Feedforward("ff_reduced", inverse, spec, PERIOD)
        alone = FeedforwardIntegral("ff_integral", ff, spec, IntegralConfig(gain=gain, filter_length=length))
        alone.reset(ControllerStart(PERIOD, len(reference), np.zeros(6), m))
        decisions, corrections = [], []
        for k in range(len(reference)):
            obs = Observation(
                k, k * PERIOD, measured[i][k], preview_window(reference, k, alone.preview), m, np.zeros((1, 6)),
                np.zeros(6),
            )  # fmt: skip
            decisions.append(alone.decide(obs))
            corrections.append(alone.correction)
        ours = np.stack([b[i] for b in batch])
        assert np.abs(np.stack(decisions) - ours).max() < 1.0  # [Pa] the same decisions
        assert np.abs(corrections[-1]).max() > 1e3  # [Pa] and the integrator did act on the offset


def test_the_remembered_jacobian_changes_no_decision_and_saves_passes(model, spec, monkeypatch):
    import fidelity_levels.ik as module

    calls = {"n": 0}
    real = module.level_tip_jacobian

    def counting(level, p, m, central=False):
        calls["n"] += 1
        return real(level, p, m, central=central)

    class Recomputing(FeedforwardPrior):
        def _jacobian(self, p, m):  # every call a fresh pass through the model, as without the memo
            tip, jac = counting(self.level, p, m, central=p.shape[0] <= CENTRAL_MAX_POINTS)
            return tip.double(), jac.double()

    monkeypatch.setattr(module, "level_tip_jacobian", counting)
    payloads = torch.tensor([0.05, 0.3])
    references = [_reference(model, float(m)) for m in payloads]
    runs = {}
    for name, cls in (("remembered", FeedforwardPrior), ("recomputed", Recomputing)):
        prior = IntegralPrior(cls(model.static, spec, PERIOD, fallback=False), 2.0, 3)
        calls["n"], out = 0, []
        for k in range(len(references[0])):
            preview = torch.stack([torch.as_tensor(preview_window(r, k, prior.preview)) for r in references])
            y = preview[:, 0] + 1e-3
            out.append((prior.start(preview, payloads, y) if k == 0 else prior.step(preview, y)).numpy())
        runs[name] = (np.stack(out), calls["n"])
    np.testing.assert_array_equal(runs["remembered"][0], runs["recomputed"][0])  # bit for bit
    # the continuation starts where the integral linearised last: at least one pass of each step is a repeat
    assert runs["remembered"][1] <= runs["recomputed"][1] - (len(references[0]) - 2)


def test_the_prior_built_and_run_in_inference_mode_still_inverts(model, spec):
    # an evaluation under torch.inference_mode builds the prior: its Jacobians are autograd passes all the same
    reach = model.static.tip_position(np.array([[90e3, 30e3, 40e3, 50e3, 20e3, 60e3]]), np.array([0.1]))
    with torch.inference_mode():
        prior = FeedforwardPrior(model.static, spec, PERIOD)
        p = prior.inverse(torch.as_tensor(reach), torch.tensor([0.1]))
    np.testing.assert_allclose(model.static.tip_position(p.numpy(), np.array([0.1])), reach, atol=TOLERANCE)


def test_lead_targets_interpolate_the_preview_and_hold_its_end():
    preview = torch.tensor([[[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]]])
    assert torch.equal(lead_targets(preview, 0.1, 0.15), torch.tensor([[1.5, 0, 0]]))
    assert torch.equal(lead_targets(preview, 0.1, 0.0), torch.tensor([[0.0, 0, 0]]))
    assert torch.equal(lead_targets(preview, 0.1, 5.0), torch.tensor([[2.0, 0, 0]]))


INTEGRAL = dataclasses.replace(RESIDUAL, prior="ff_integral", prior_gain=2.0, prior_filter_length=2)


@pytest.mark.parametrize("cfg", [RESIDUAL, INTEGRAL], ids=["ff_reduced", "ff_integral"])
def test_a_zero_residual_is_the_prior_and_the_observation_carries_the_reference_ahead(model, cfg):
    env = SoftArmTimeVecEnv(model, cfg, seed=3)
    ep = env.episodes
    h = RESIDUAL.preview_steps
    assert env.get_observations()["policy"].shape == (8, RESIDUAL.obs_dim) and RESIDUAL.obs_dim == 22 + 3 * h + 6
    moved = 0.0
    for k in range(RESIDUAL.episode_length - 1):
        command = ep.prior_command.clone()
        obs = env.get_observations()["policy"].double()
        # the reference ahead, computed again from the tasks' paths, relative to the current target
        ahead = torch.stack(
            [env.mdp.targets_at(ep.tasks, min((k + j) / RESIDUAL.episode_length, 1.0)) for j in range(1, h + 1)], 1
        )
        expected = ((ahead - ep.targets[:, None]) / RESIDUAL.error_scale).reshape(8, 3 * h)
        torch.testing.assert_close(obs[:, 22 : 22 + 3 * h], expected, rtol=0, atol=1e-6)
        torch.testing.assert_close(obs[:, -6:], env.mdp.normalised_pressures(command), rtol=0, atol=1e-6)
        previous = ep.pressures.clone()
        env.step(torch.zeros(8, 6))
        assert torch.equal(ep.pressures, command)  # exactly the prior's command
        moved = max(moved, float((ep.pressures - previous).abs().max()))
    assert moved > 1e3  # [Pa] the prior follows the moving target


def test_the_residual_adds_to_the_prior_not_to_the_last_command(model):
    env = SoftArmTimeVecEnv(model, RESIDUAL, seed=4)
    ep = env.episodes
    env.step(torch.zeros(8, 6))
    command = ep.prior_command.clone()
    action = torch.full((8, 6), 0.5)
    env.step(action)
    expected = torch.minimum(torch.maximum(command + 0.5 * RESIDUAL.action_scale, env.mdp.lower), env.mdp.upper)
    torch.testing.assert_close(ep.pressures, expected, rtol=0, atol=0)


def test_a_zero_residual_in_the_evaluations_loop_decides_exactly_as_its_prior(model, spec):
    from validation.studies.evaluation.in_time.controllers import PolicyController

    payload = 0.1
    reference = _reference(model, payload)
    mdp_cfg = dataclasses.replace(RESIDUAL, num_envs=1)
    from training.mdp import ReachMDP

    mdp = ReachMDP(spec, mdp_cfg, lambda p, m: p[:, :3], dtype=torch.float64)

    def build() -> Feedforward:
        return Feedforward("ff_reduced", LevelInverse(model.static, continuation=True), spec, PERIOD)

    def zero(obs: torch.Tensor) -> torch.Tensor:
        assert obs.shape == (1, mdp_cfg.obs_dim)
        return torch.zeros(1, 6)

    residual = PolicyController("rrl_ff_reduced", zero, mdp, prior=build())  # type: ignore[arg-type]
    alone = build()
    start = ControllerStart(PERIOD, len(reference), np.zeros(6), payload)
    residual.reset(start)
    alone.reset(start)
    assert residual.preview == max(mdp_cfg.preview_steps, alone.preview)
    commands = [np.zeros(6)]
    for k in range(len(reference)):
        obs = _observation(k, reference, residual.preview, payload, commands)
        ours = residual.decide(obs)
        np.testing.assert_array_equal(ours, alone.decide(obs))
        commands.append(ours)


def test_the_configs_refuse_what_does_not_fit():
    with pytest.raises(SoftarmInputError, match="prior 'ff_reduced'.*need the MDP in time"):
        EnvConfig(prior="ff_reduced")
    with pytest.raises(SoftarmInputError, match="observation 'preview'.*need the MDP in time"):
        EnvConfig(observation="preview")
    with pytest.raises(SoftarmInputError, match=r"preview_steps = 0 control instants must be an integer >= 1"):
        dataclasses.replace(RESIDUAL, preview_steps=0)
    with pytest.raises(SoftarmInputError, match=r"preview_steps = 51 control instants must be within \[1, 50\]"):
        dataclasses.replace(RESIDUAL, preview_steps=51)
    with pytest.raises(SoftarmInputError, match=r"prior_lead = 3.0 s must be a finite number >= 0 s and <= 2 s"):
        dataclasses.replace(RESIDUAL, prior_lead=3.0)
    with pytest.raises(SoftarmInputError, match=r"prior 'ff_integral' needs its integral gain prior_gain \[1/s\]"):
        dataclasses.replace(RESIDUAL, prior="ff_integral")
    with pytest.raises(SoftarmInputError, match=r"prior_filter_length = 101 control periods must be within"):
        dataclasses.replace(RESIDUAL, prior="ff_integral", prior_gain=1.0, prior_filter_length=101)
    with pytest.raises(
        SoftarmInputError, match="prior 'ff_integral' needs its gain and filter length from softarm tune"
    ):
        with_prior(RESIDUAL, "ff_integral", None)
    rate = RateTuning(
        control_hz=10.0, lead=0.12, first_mode_hz=1.08, filter_length=9, integral_gain_limit=4.28, integral_gain=2.14,
        jacobian_gain_limit=0.043, jacobian_gain=0.022, gain_margin=2.0, phase_margin_deg=39.0, mpc_horizon=1.0,
    )  # fmt: skip
    tuned = with_prior(RESIDUAL, "ff_integral", rate)
    assert (tuned.prior_lead, tuned.prior_gain, tuned.prior_filter_length) == (0.12, 2.14, 9)
    assert dataclasses.replace(RESIDUAL, prior="none").obs_dim == 22 + 3 * RESIDUAL.preview_steps  # no prior command


# ---------------------------------------------------------------------------------------------------- training
TRAIN = tiny_time_train_config(env={"prior": "ff_reduced", "observation": "preview", "moving_target": True})


@pytest.fixture(scope="module")
def residual_run(model, tmp_path_factory):
    torch.set_num_threads(1)
    return train(model, TRAIN, tmp_path_factory.mktemp("rrl_ff_reduced"))


def test_a_short_ppo_run_with_the_model_based_prior_and_the_preview(residual_run, model):
    assert [row["env_steps"] for row in residual_run.curve] == [0, 2 * 64 * 24, 4 * 64 * 24]
    assert all(math.isfinite(row["mae_mm"]) for row in residual_run.curve)
    assert residual_run.prior == "ff_reduced" and residual_run.onnx_max_abs_diff <= 1e-4
    policy = load_policy(residual_run.directory, model.spec)
    assert policy.config.env.obs_dim == 22 + 3 * 4 + 6
    with pytest.raises(SoftarmInputError, match="residual on the model-based controller 'ff_reduced'.*in time"):
        policy.check_loop(None)


def test_a_policy_trained_on_one_prior_is_refused_by_a_loop_that_would_give_it_another(residual_run, model):
    from validation.studies.evaluation.in_time.controllers import time_controller
    from validation.studies.evaluation.registry import RL, RRL

    for name in (RRL, RL):
        with pytest.raises(
            SoftarmInputError, match=r"trained on the prior 'ff_reduced' \(controller 'rrl_ff_reduced'\)"
        ):
            time_controller(name, model.spec, TRAIN.env, str(residual_run.directory), control_period=PERIOD)


def test_the_residual_policy_runs_in_the_evaluations_loop_on_its_prior(residual_run, model, tmp_path):
    from validation.studies.evaluation.in_time.controllers import PolicyController, time_controller
    from validation.studies.evaluation.in_time.models import ControllerModels
    from validation.studies.evaluation.registry import RRL_FF_REDUCED

    folder = model.static.save(tmp_path / "reduced")
    with pytest.raises(SoftarmInputError, match="controller 'rrl_ff_reduced' needs the reduced model: pass --reduced"):
        time_controller(RRL_FF_REDUCED, model.spec, TRAIN.env, str(residual_run.directory), control_period=PERIOD)
    controller, _ = time_controller(
        RRL_FF_REDUCED,
        model.spec,
        TRAIN.env,
        str(residual_run.directory),
        control_period=PERIOD,
        models=ControllerModels(reduced=str(folder)),
    )
    assert isinstance(controller, PolicyController) and isinstance(controller.prior, Feedforward)
    assert controller.prior.lead == pytest.approx(default_lead(model.spec, PERIOD))
    assert controller.preview == TRAIN.env.preview_steps
    payload = 0.1
    reference = _reference(model, payload)
    controller.reset(ControllerStart(PERIOD, len(reference), np.zeros(6), payload))
    commands = [np.zeros(6)]
    lower, upper = model.spec.pressure_bounds
    for k in range(4):
        command = controller.decide(_observation(k, reference, controller.preview, payload, commands))
        assert np.all(command >= lower) and np.all(command <= upper)
        commands.append(command)


def test_the_efficiency_in_time_runs_the_residual_policy_on_the_fe_arm(residual_run, model):
    from fidelity_levels.fem import FEModel
    from softarm_fem.provenance import load_tensors
    from validation.studies.training_in_time.efficiency import fe_time_mae, policy_time_mdp

    spec = model.spec
    policy = load_policy(residual_run.directory, spec)
    with pytest.raises(SoftarmInputError, match="residual on 'ff_reduced'.*give that model"):
        policy_time_mdp(policy, spec)
    mdp = policy_time_mdp(policy, spec, model)
    reach = model.static.tip_position(np.array([[90e3, 30e3, 40e3, 50e3, 20e3, 60e3]]), np.array([0.1]))
    targets = torch.as_tensor(reach, dtype=mdp.dtype)  # a tip the reduced model reaches
    tasks = mdp.tasks_for(targets, torch.tensor([0.1], dtype=mdp.dtype))  # from rest at the reduced model's inverse
    np.testing.assert_allclose(
        model.static.tip_position(tasks.start_pressures.double().numpy(), np.array([0.1])), reach, atol=2 * TOLERANCE
    )  # the inverse within the IK's tolerance (and the float32 rounding of the target and pressures, ~1e-8 m)
    state = load_tensors(residual_run.directory / "model_final.pt")["actor_state_dict"]
    start = fe_time_mae(policy, state, spec, tasks, steps=0, level=model)
    # independently: the static FE tip at the start pressures (the arm at rest in equilibrium there)
    tip = FEModel(spec).tip_position(tasks.start_pressures.double().numpy(), np.array([0.1]))
    assert start == pytest.approx(np.linalg.norm(targets.double().numpy() - tip) * 1e3, rel=0, abs=1e-6)
    moved = fe_time_mae(policy, state, spec, tasks, steps=3, level=model)
    assert math.isfinite(moved) and abs(moved - start) > 1e-3  # the prior and its residual moved the arm


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_the_residual_mdp_runs_on_cuda_as_on_the_cpu(model):
    # the same episodes on both devices: the prior's commands and the plant's tips within float tolerance
    runs = []
    for device in ("cpu", "cuda"):
        env = SoftArmTimeVecEnv(model.with_effects(model.effects), INTEGRAL, device=device, seed=5)
        commands = []
        for _ in range(4):
            env.step(torch.full((8, 6), 0.1, device=device))
            commands.append(env.episodes.pressures.cpu())
        runs.append((torch.stack(commands), env.tip.cpu()))
        assert env.episodes.prior_command.device.type == device
    torch.testing.assert_close(runs[1][0], runs[0][0], rtol=0, atol=1.0)  # [Pa]
    torch.testing.assert_close(runs[1][1], runs[0][1], rtol=0, atol=1e-6)  # [m]
