"""The evaluation in time, on the real time plant at tiny sizes: its loop against independent static solves and the
static study's Jacobian loop, what the controllers see, its determinism and its report."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from controllers import ControllerStart, Observation
from fidelity_levels import PCCModel
from fidelity_levels.fem import TaskwiseFE
from fidelity_levels.time_fe import EFFECT_NAMES, Effects
from softarm_fem import ArmFEModel, default_arm
from softarm_fem.errors import SoftarmInputError
from training.config import EnvConfig
from training.mdp import ReachMDP, Tasks, torch_plant
from validation.studies.evaluation.in_time.controllers import time_controller
from validation.studies.evaluation.in_time.episodes import run_episode
from validation.studies.evaluation.in_time.figures import plot_time_convergence, plot_time_tracking, time_markdown
from validation.studies.evaluation.in_time.results import ROW_KEYS
from validation.studies.evaluation.in_time.run import (
    TimeEvaluationConfig,
    evaluate_in_time,
    moving_targets,
    plan_episodes,
)
from validation.studies.evaluation.static.controllers import jacobian_rollout
from validation.trajectories import resolve_trajectory, trajectory

SPEC = default_arm()
TINY = TimeEvaluationConfig(
    trajectories=("circle",),
    payloads=(0.1,),
    points=2,
    budget=0.5,
    control_hz=(10.0,),
    lap_times=(("circle", 1.0), ("viviani", 2.0)),
    effects_budget=False,
)


def test_ik_open_loop_on_the_static_fe_is_the_static_fe_error_of_the_ik_pressures():
    cfg = dataclasses.replace(TINY, controllers=("ik_open_loop",), tasks=("points",))
    report = evaluate_in_time(SPEC, {}, cfg, workers=1)
    targets = trajectory("circle", 2)
    ik = PCCModel(SPEC).inverse(targets, np.zeros(2)).pressures
    # independent: one cold static solve per point (fresh model), no time loop
    static = [np.linalg.norm(ArmFEModel(SPEC).solve(ik[i], 0.1).tip - targets[i]) for i in range(2)]
    expected_mm = 1e3 * float(np.mean(static))
    row = report.row("points", "circle", 100.0, "ik_open_loop", "fem_static")
    # the same static solve at the same pressures (observed: 1e-14 mm apart)
    assert row.final_mm == pytest.approx(expected_mm, abs=1e-9)
    assert row.mae_mm == pytest.approx(expected_mm, abs=1e-9)
    assert expected_mm > 20.0  # the PCC IK's payload-free error: a loop that silently corrected it would fail
    # a constant command from its own equilibrium: the arm in time stays where the static FE puts it, to within the
    # implicit integrator's Newton tolerance (observed: 4e-8 mm)
    moving = report.row("points", "circle", 100.0, "ik_open_loop", "fem_time")
    assert moving.final_mm == pytest.approx(expected_mm, abs=1e-6)


def test_jacobian_loop_on_the_static_fe_is_the_static_studys_loop_and_reduces_the_error():
    cfg = dataclasses.replace(TINY, controllers=("jacobian_closed_loop",), plants=("fem_static",), tasks=("points",))
    report = evaluate_in_time(SPEC, {}, cfg, workers=1)
    (curve,) = report.convergence
    steps = round(cfg.budget * 10.0)
    assert len(curve.error_mm) == steps + 1 and curve.time_s[-1] == pytest.approx(cfg.budget)
    # the same law, plant and start in validation.studies.evaluation.static.run's batched loop
    targets = torch.as_tensor(trajectory("circle", 2))
    ik = torch.as_tensor(PCCModel(SPEC).inverse(targets.numpy(), np.zeros(2)).pressures)
    mdp = ReachMDP(SPEC, EnvConfig(prior="none"), torch_plant(TaskwiseFE(SPEC)), dtype=torch.float64)
    ref = jacobian_rollout(PCCModel(SPEC), mdp, Tasks(targets, torch.full((2,), 0.1, dtype=torch.float64), ik), steps)
    np.testing.assert_allclose(curve.error_mm, 1e3 * ref.errors.mean(1).numpy(), atol=1e-9)  # observed 1e-14 mm
    assert curve.error_mm[-1] < 0.5 * curve.error_mm[0]


def _sensor_only_episode(spec, noise: float):
    """A Jacobian-loop episode on a plant whose only effect is the sensor, with sensor noise `noise` [m]."""
    spec = dataclasses.replace(spec, sensing=dataclasses.replace(spec.sensing, noise=noise))
    cfg = dataclasses.replace(TINY, controllers=("jacobian_closed_loop",), plants=("fem_static",), tasks=("points",))
    ep = plan_episodes(spec, {}, cfg)[0]
    ep = dataclasses.replace(ep, effects=Effects(inertia=False, lag=False, creep=False, sensing=True))
    return spec, ep, run_episode(spec, ep)


def test_the_controller_decides_from_the_measured_tip_only():
    spec, ep, noisy = _sensor_only_episode(SPEC, noise=0.02)
    _, _, quiet = _sensor_only_episode(SPEC, noise=0.0)
    # same arm, same start: the true tips agree until the decisions differ, and they do differ
    np.testing.assert_allclose(noisy.tips[0], quiet.tips[0], atol=1e-12)
    assert np.abs(noisy.commands[1] - quiet.commands[1]).max() > 100.0  # [Pa]
    assert np.linalg.norm(noisy.measured[0] - noisy.tips[0]) > 1e-3  # 20 mm noise: the sensor is far off
    # the first decision is the law applied to what the sensor said, not to the true tip
    law, _ = time_controller("jacobian_closed_loop", spec, ep.env)

    def decide(measured: np.ndarray) -> np.ndarray:
        law.reset(ControllerStart(1.0 / ep.control_hz, ep.steps, noisy.commands[0], ep.payload))
        return law.decide(Observation(0, 0.0, measured, ep.targets[:1], ep.payload, noisy.commands[:1], ep.ik[0]))

    from_sensor, from_truth = decide(noisy.measured[0]), decide(noisy.tips[0])
    np.testing.assert_allclose(noisy.commands[1], from_sensor, rtol=0, atol=1e-9)
    assert np.abs(from_truth - from_sensor).max() > 100.0


def test_same_seed_same_rows_on_any_executor_and_another_sensor_seed_changes_them():
    cfg = dataclasses.replace(TINY, points=1, budget=0.3, lap_times=(("circle", 0.3),), tasks=("points", "moving"))
    serial = evaluate_in_time(SPEC, {}, cfg, workers=1).to_dict()
    pooled = evaluate_in_time(SPEC, {}, cfg, workers=2).to_dict()
    assert pooled["rows"] == serial["rows"] and pooled["convergence"] == serial["convergence"]
    other = evaluate_in_time(SPEC, {}, dataclasses.replace(cfg, sensor_seed=7), workers=1).to_dict()
    key = ("points", "jacobian_closed_loop", "fem_time")
    mine = [r for r in serial["rows"] if (r["task"], r["controller"], r["plant"]) == key]
    theirs = [r for r in other["rows"] if (r["task"], r["controller"], r["plant"]) == key]
    assert mine[0]["final_mm"] != theirs[0]["final_mm"]
    static = [r for r in serial["rows"] if r["plant"] == "fem_static"]
    assert static == [r for r in other["rows"] if r["plant"] == "fem_static"]  # no sensor on the static FE


def test_report_rows_keys_budget_and_figures(tmp_path):
    cfg = dataclasses.replace(
        TINY, points=1, budget=0.3, lap_times=(("circle", 0.5),), effects_budget=True, budget_payload=0.1
    )
    report = evaluate_in_time(SPEC, {}, cfg, workers=1)
    data = json.loads(json.dumps(report.to_dict()))
    assert data["rows"] and all(set(r) == set(ROW_KEYS) for r in data["rows"])
    assert {(r["plant"], r["effects"]) for r in data["rows"] if r["task"] == "points"} == {
        ("fem_static", "none"),
        ("fem_time", "all"),
    }
    labels = {r["effects"] for r in data["rows"] if r["task"] == "moving" and r["plant"] == "fem_time"}
    assert labels == {"all", *(Effects().without(e).label for e in EFFECT_NAMES)}
    budget = {(b["controller"], b["effect"]): b for b in data["effects_budget"]}
    assert set(budget) == {(c, e) for c in ("ik_open_loop", "jacobian_closed_loop") for e in (*EFFECT_NAMES, "total")}
    for b in budget.values():
        assert b["budget_mm"] == pytest.approx(b["mae_all_mm"] - b["mae_without_mm"])
    # the open loop never reads the sensor: switching the sensor off cannot change its error
    assert budget[("ik_open_loop", "sensing")]["budget_mm"] == 0.0
    static = report.row("moving", "circle", 100.0, "ik_open_loop", "fem_static")
    assert budget[("ik_open_loop", "total")]["mae_without_mm"] == static.mae_mm
    assert "| trajectory |" in time_markdown(report)
    for plot in (plot_time_tracking, plot_time_convergence):
        png = plot(report, tmp_path / f"{plot.__name__}.png")
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_moving_targets_run_along_the_trajectory_uniformly():
    for name in ("circle", "viviani"):
        pts = trajectory(name, 50)
        traj = resolve_trajectory(name, 50)
        on_points = moving_targets(traj, np.arange(50) / 50)
        # the 50 points are vertices of the fine polyline (every 20th of its 1000)
        np.testing.assert_allclose(on_points, pts, rtol=0, atol=1e-12)
        np.testing.assert_allclose(moving_targets(traj, np.array([1.0, 2.25])), moving_targets(traj, [0.0, 0.25]))
        steps = np.linalg.norm(np.diff(moving_targets(traj, np.linspace(0.0, 1.0, 401)), axis=0), axis=1)
        # uniform in arc length, to the fine resampling of trajectories.viviani (observed 1.6e-6)
        assert steps.max() / steps.min() < 1.0 + 1e-5


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"control_hz": (0.0,)}, "control rate 0.0 Hz is outside (0, 100] Hz"),
        ({"control_hz": (250.0,)}, "control rate 250.0 Hz is outside (0, 100] Hz"),
        ({"budget": -1.0}, "budget -1.0 s must be a finite number > 0 s"),
        ({"controllers": ("pid",)}, "unknown controller 'pid'; valid controllers: ik_open_loop, ff_pcc, ff_reduced,"),
        ({"controllers": ("rrl", "rrl")}, "controller 'rrl' named more than once; valid controllers: ik_open_loop"),
        ({"plants": ("fem",)}, "unknown plant 'fem'; valid: fem_static, fem_time"),
        ({"payloads": (9.0,)}, "payload 9000 g is outside [0, 5000] g"),
        ({"lap_times": (("circle", 0.0),)}, "lap time of 'circle' 0.0 s is outside (0, 600] s"),
        ({"lap_times": (("circle", 1e300),)}, "lap time of 'circle' 1e+300 s is outside (0, 600] s"),
        ({"budget": 1e6}, "time budget 1e+06 s per target is outside (0, 600] s"),
        ({"points": 100_000_000}, "points 100000000 must be an integer in [1, 1000]"),
        ({"budget_trajectories": ("square",)}, "unknown trajectory 'square'; valid trajectories: circle, viviani"),
    ],
)
def test_bad_configs_say_what_and_where(change, message):
    with pytest.raises(SoftarmInputError) as info:
        dataclasses.replace(TINY, **change)
    assert message in str(info.value)


def test_plan_refuses_an_evaluation_beyond_its_simulated_time_before_any_work():
    big = dataclasses.replace(TINY, points=1000, budget=600.0, tasks=("points",))
    with pytest.raises(SoftarmInputError, match=r"would simulate [0-9,]+ s of the FE in [0-9,]+ episodes; at most"):
        plan_episodes(SPEC, {}, big)


def test_plan_refuses_what_it_cannot_run():
    with pytest.raises(SoftarmInputError, match="controller 'rrl' needs its policy"):
        plan_episodes(SPEC, {}, dataclasses.replace(TINY, controllers=("rrl",)))
    with pytest.raises(SoftarmInputError, match=r"time budget 0.1 s per target is shorter than one control period"):
        plan_episodes(SPEC, {}, dataclasses.replace(TINY, budget=0.1, control_hz=(5.0,)))


@pytest.fixture(scope="module")
def policies(tmp_path_factory):
    """Two tiny real rsl-rl runs on the PCC level (RRL and RL), a few PPO iterations each."""
    from tests.factories import tiny_train_config
    from training.policy import load_policy
    from training.runner import train

    out = {}
    for prior, name in (("ik", "rrl"), ("none", "rl")):
        cfg = tiny_train_config(env={"prior": prior})
        d = tmp_path_factory.mktemp(name)
        train(PCCModel(SPEC), cfg, d, spec=SPEC)
        out[name] = load_policy(d, SPEC)
    return out


def test_policies_in_time_play_the_static_studys_episode_on_the_static_fe(policies):
    cfg = dataclasses.replace(TINY, controllers=("rrl", "rl"), plants=("fem_static",), tasks=("points",))
    episodes = plan_episodes(SPEC, policies, cfg)
    targets = torch.as_tensor(trajectory("circle", 2))
    payloads = torch.full((2,), 0.1, dtype=torch.float64)
    ik = PCCModel(SPEC).inverse(targets.numpy(), np.zeros(2)).pressures
    report = evaluate_in_time(SPEC, policies, cfg, workers=1)
    steps = round(cfg.budget * 10.0)
    for name, pol in policies.items():
        # the starts of validation.studies.evaluation.static.run: the IK for RRL, the seeded random guesses for RL
        mdp = pol.mdp(TaskwiseFE(SPEC), SPEC)
        gen = torch.Generator().manual_seed(cfg.seed)
        start = torch.as_tensor(ik) if name == "rrl" else mdp.start_pressures(targets, payloads, gen)
        mine = np.stack([e.start for e in sorted(episodes, key=lambda e: e.point) if e.controller == name])
        np.testing.assert_array_equal(mine, start.double().numpy())
        ref = pol.rollout(mdp, Tasks(targets, payloads, start), steps)
        (curve,) = [c for c in report.convergence if c.controller == name]
        # the static rollout keeps its tips in float32 (resolution 2.4e-5 mm at 0.4 m; observed 1.3e-5 mm apart),
        # the time loop its errors in float64
        np.testing.assert_allclose(curve.error_mm, 1e3 * ref.errors.mean(1).double().numpy(), atol=1e-4)
