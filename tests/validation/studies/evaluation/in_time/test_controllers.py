"""The controllers in time are built by name through one table: what each builder returns; the ported baselines
decide exactly as the law they replace (the static study's damped-least-squares step through the MDP's action law);
the refusals of a name the registry does not know, of a learned controller without its policy, and of a
model-based controller without the models it plans with (no policy trained, no FE work)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from controllers import Controller, ControllerStart, Observation
from fidelity_levels import PCCModel
from fidelity_levels.ik import level_tip_jacobian
from softarm_fem import default_arm
from softarm_fem.errors import SoftarmInputError
from training.config import EnvConfig
from training.mdp import ReachMDP
from validation.studies.evaluation.in_time.controllers import BUILDERS, TIME_CONTROLLERS, time_controller
from validation.studies.evaluation.registry import (
    CONTROLLERS,
    IK_OPEN_LOOP,
    JACOBIAN_CLOSED_LOOP,
    LEARNED,
    MODEL_BASED,
)
from validation.studies.evaluation.static.controllers import DEFAULT_DAMPING, dls_actions

SPEC = default_arm()
TARGET = np.array([0.1, 0.0, -0.36])  # [m] the circle's first point


def _observe(measured: np.ndarray, commanded: np.ndarray, prior: np.ndarray, payload: float = 0.1) -> Observation:
    return Observation(0, 0.0, measured, TARGET[None], payload, commanded[None], prior)


def test_ik_open_loop_commands_the_ik_pressures_whatever_it_measures():
    law, dtype = time_controller(IK_OPEN_LOOP, SPEC, EnvConfig())
    assert isinstance(law, Controller)
    ik = np.linspace(1e3, 6e3, 6)  # [Pa]
    law.reset(ControllerStart(0.1, 10, ik, 0.1))
    out = law.decide(_observe(TARGET + 0.05, np.zeros(6), ik))
    assert dtype == torch.float64
    np.testing.assert_array_equal(out, ik)
    assert out is not ik  # a new command, not the caller's array


def test_the_jacobian_loop_is_the_static_studys_step_law_bit_for_bit():
    """The port decides exactly as the function it replaced: a = dls(J * scale, target - measured, lambda) through
    `ReachMDP.apply_action`, the PCC Jacobian at the commanded pressures (computed here the old way)."""
    env = EnvConfig()
    law, dtype = time_controller(JACOBIAN_CLOSED_LOOP, SPEC, env)
    start = np.full(6, 20e3)  # [Pa]
    measured = TARGET + np.array([0.004, -0.01, 0.02])
    law.reset(ControllerStart(0.1, 10, start, 0.1))
    out = law.decide(_observe(measured, start, start))
    mdp = ReachMDP(SPEC, dataclasses.replace(env, prior="none"), lambda p, m: p[:, :3], dtype=torch.float64)
    p = torch.as_tensor(start, dtype=torch.float64).reshape(1, 6)
    _, jac = level_tip_jacobian(PCCModel(SPEC), p, torch.full((1,), 0.1, dtype=torch.float64))
    e = torch.as_tensor(TARGET - measured).reshape(1, 3)
    expected, *_ = mdp.apply_action(p, dls_actions(jac * env.action_scale, e, DEFAULT_DAMPING))
    np.testing.assert_array_equal(out, expected[0].numpy())
    step = np.abs(out - start)
    assert dtype == torch.float64 and step.max() > 0.0  # a 20 mm error moves the arm
    assert step.max() <= env.action_scale * (1 + 1e-12)  # the MDP's action law: one action scale per period [Pa]


def test_an_unknown_controller_is_refused_listing_the_valid_ones():
    with pytest.raises(SoftarmInputError) as info:
        time_controller("pid", SPEC, EnvConfig())
    assert str(info.value) == f"unknown controller 'pid'; valid controllers: {', '.join(TIME_CONTROLLERS)}"


@pytest.mark.parametrize("name", LEARNED)
def test_a_learned_controller_needs_its_policy_directory(name):
    with pytest.raises(SoftarmInputError, match=f"controller '{name}' needs a policy directory"):
        time_controller(name, SPEC, EnvConfig())


@pytest.mark.parametrize("name", [n for n in MODEL_BASED if CONTROLLERS[n].needs])
def test_a_model_based_controller_needs_its_models(name):
    flags = {"reduced": "--reduced DIR", "reduced_time": "--reduced-time DIR", "tuning": "--tuning FILE"}
    one_of = "|".join(flags[n] for n in CONTROLLERS[name].needs)
    with pytest.raises(SoftarmInputError, match=f"controller '{name}' needs .*({one_of})"):
        time_controller(name, SPEC, EnvConfig())


def test_every_controller_in_time_has_a_builder():
    assert set(BUILDERS) == set(TIME_CONTROLLERS)


def test_an_episode_through_the_protocol_is_the_old_callable_loop_bit_for_bit():
    """The loop before the controller protocol called ``law(measured, target, payload, commanded, ik)`` once per
    period and stepped the plant with its output; run that loop here with the static study's step law and compare
    the whole episode (commands, tips, readings) with `run_episode` through the protocol."""
    from fidelity_levels.time_fe import TimeFEPlant
    from validation.studies.evaluation.in_time.episodes import run_episode
    from validation.studies.evaluation.in_time.run import TimeEvaluationConfig, plan_episodes

    cfg = TimeEvaluationConfig(
        trajectories=("circle",), payloads=(0.1,), controllers=(JACOBIAN_CLOSED_LOOP,), plants=("fem_time",),
        tasks=("moving",), lap_times=(("circle", 0.6),), control_hz=(10.0,), effects_budget=False,
    )  # fmt: skip
    (ep,) = plan_episodes(SPEC, {}, cfg)
    new = run_episode(SPEC, ep)
    env = ep.env
    mdp = ReachMDP(SPEC, dataclasses.replace(env, prior="none"), lambda p, m: p[:, :3], dtype=torch.float64)
    pcc = PCCModel(SPEC)

    def old_law(measured, target, payload, commanded, ik):  # the callable the loop used to call
        p = torch.as_tensor(commanded, dtype=torch.float64).reshape(1, 6)
        _, jac = level_tip_jacobian(pcc, p, torch.full((1,), payload, dtype=torch.float64))
        e = torch.as_tensor(target - measured, dtype=torch.float64).reshape(1, 3)
        out, *_ = mdp.apply_action(p, dls_actions(jac * env.action_scale, e, DEFAULT_DAMPING))
        return out[0].double().numpy()

    plant = TimeFEPlant(SPEC, ep.fe_settings, ep.effects, ep.step_size, 1.0 / ep.control_hz)
    command = np.asarray(ep.start, dtype=float)
    measured = [plant.reset(command, ep.payload, seed=ep.seed)]
    commands, tips = [command], [plant.last.tip]
    for k in range(ep.steps):
        command = old_law(measured[k], ep.targets[k], ep.payload, command, ep.ik[k])
        step = plant.step(command)
        commands.append(command)
        tips.append(step.tip)
        measured.append(step.measured)
    np.testing.assert_array_equal(new.commands, np.array(commands))
    np.testing.assert_array_equal(new.tips, np.array(tips))
    np.testing.assert_array_equal(new.measured, np.array(measured))
