"""Training efficiency on the FE arm in time (`validation.studies.training_in_time.efficiency`): the bisection on its
own, and a tiny real run trained in time on the dynamic reduced model whose checkpoints are simulated on the FE arm in
time."""

from __future__ import annotations

import dataclasses
import json
import math
from collections import Counter
from collections.abc import Callable

import numpy as np
import pytest
import torch

from fidelity_levels import FEModel, PCCModel
from fidelity_levels.fem import TaskwiseFE
from fidelity_levels.reduced import ReducedModel
from fidelity_levels.reduced_time import ModalLaw, ReducedTimeConfig, ReducedTimeModel
from fidelity_levels.time_fe import Effects
from softarm_fem import default_arm
from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import load_tensors
from tests.factories import tiny_time_train_config
from training.checkpoint import checkpoint_env_steps
from training.config import EnvConfig
from training.evaluation import held_out_tasks
from training.mdp import Tasks
from training.policy import load_policy
from training.runner import train
from validation.studies.training_in_time.efficiency import (
    TimeCrossing,
    bisect_crossing,
    fe_time_mae,
    time_crossing,
    time_crossings,
)

SPEC = default_arm()
PERIOD = 0.1  # [s] the default arm's control period
# the tiny run in time, for three iterations, with an evaluation (and so a checkpoint) after every one and a held-out
# set of two payloads
TRAIN = tiny_time_train_config(
    env={"observation": "extended"},
    total_env_steps=64 * 24 * 3,
    eval_interval=1,
    eval_targets_per_payload=1,
    eval_payloads=(0.0, 0.2),
)
STEPS = 2  # [-] control steps per FE episode in time (the episode is 12)


# ---------------------------------------------------------------------------------------------------- bisection
def _counted(maes: dict[int, float]) -> tuple[Counter[int], Callable[[int], float]]:
    calls: Counter[int] = Counter()

    def mae_of(steps: int) -> float:
        calls[steps] += 1
        return maes[steps]

    return calls, mae_of


@pytest.mark.parametrize("n", [2, 3, 17, 33])
def test_bisection_finds_the_adjacent_pair_of_a_monotone_curve_in_log_evaluations(n):
    steps = [100 * (k + 1) for k in range(n)]
    maes = {s: 50.0 - 1.5 * k for k, s in enumerate(steps)}  # [mm] strictly decreasing
    for k in range(1, n):  # the threshold first reached at point k
        threshold = (maes[steps[k - 1]] + maes[steps[k]]) / 2
        calls, mae_of = _counted(maes)
        interval, evaluated = bisect_crossing(steps, mae_of, threshold)
        assert interval == [steps[k - 1], steps[k]]
        assert set(calls.values()) == {1} and set(calls) == set(evaluated)  # never one point twice
        assert len(calls) <= 2 + math.ceil(math.log2(n - 1))
        assert all(evaluated[s] == maes[s] for s in evaluated)
    # at the threshold counts as reached
    interval, _ = bisect_crossing(steps, _counted(maes)[1], maes[steps[n - 1]])
    assert interval == [steps[n - 2], steps[n - 1]]


def test_bisection_never_reached_and_already_reached():
    steps = [0, 10, 20, 30, 40]
    calls, mae_of = _counted(dict(zip(steps, [9.0, 8.0, 7.0, 6.0, 5.5], strict=True)))
    assert bisect_crossing(steps, mae_of, 5.0) == (None, {40: 5.5}) and list(calls) == [40]
    calls, mae_of = _counted(dict(zip(steps, [4.0, 3.0, 2.0, 1.0, 0.5], strict=True)))
    assert bisect_crossing(steps, mae_of, 5.0) == ([0, 0], {40: 0.5, 0: 4.0}) and list(calls) == [40, 0]
    assert bisect_crossing([7], lambda s: 1.0, 5.0) == ([7, 7], {7: 1.0})
    assert bisect_crossing([7], lambda s: 6.0, 5.0) == (None, {7: 6.0})
    assert bisect_crossing([1, 2], lambda s: math.nan, 5.0)[0] is None  # NaN: not reached


def test_bisection_refuses_no_points_and_unsorted_points():
    with pytest.raises(ValueError, match="at least one"):
        bisect_crossing([], lambda s: 0.0, 5.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        bisect_crossing([0, 20, 10], lambda s: 0.0, 5.0)


# ---------------------------------------------------------------------------------------------------- a real run
def _model(spec) -> ReducedTimeModel:
    """The nominal static reduced map (no FE fit) with one constant bending mode per direction (1.2 / 1.4 Hz)."""
    law = ModalLaw(float(spec.pressure_bounds[1].max()), 1)
    with torch.no_grad():
        law.eig[:, 0] = torch.tensor([math.log(1.2), math.log(1.4)], dtype=torch.float64)
        law.damping[:, 0] = torch.log(torch.tensor([0.013, 0.011], dtype=torch.float64))
    return ReducedTimeModel(ReducedModel(spec), law, ReducedTimeConfig())


@pytest.fixture(scope="module")
def timed_run(tmp_path_factory):
    torch.set_num_threads(1)
    return train(_model(SPEC), TRAIN, tmp_path_factory.mktemp("rrl_time"))


@pytest.fixture(scope="module")
def held_out(timed_run):
    policy = load_policy(timed_run.directory, SPEC)
    mdp = policy.mdp(TaskwiseFE(SPEC), SPEC, control_period=PERIOD)
    return held_out_tasks(mdp, policy.config)  # one static FE target per payload


def test_the_checkpoints_env_steps_are_the_iterations_they_hold(timed_run):
    # model_{it}.pt is saved after iteration it (0-based) is done: the runner records it + 1 iterations done
    recorded = json.loads((timed_run.directory / "train_state.json").read_text())["checkpoints"]
    numbered = {name: rec for name, rec in recorded.items() if name[6:-3].isdigit()}
    assert sorted(numbered) == ["model_0.pt", "model_1.pt", "model_2.pt"]
    spi = TRAIN.steps_per_iteration
    for name, rec in numbered.items():
        assert checkpoint_env_steps(int(name[6:-3]), spi) == rec["iterations_done"] * spi
        assert load_tensors(timed_run.directory / name)["infos"]["iterations_done"] == rec["iterations_done"]


def test_fe_time_mae_at_the_start_is_the_static_fe_error(timed_run, held_out):
    policy = load_policy(timed_run.directory, SPEC)
    state = load_tensors(timed_run.directory / "model_1.pt")["actor_state_dict"]
    assert len(held_out) == 2
    start = fe_time_mae(policy, state, SPEC, held_out, steps=0)
    # independently: the static FE tip at the start pressures (the arm at rest in equilibrium there)
    p, m = held_out.start_pressures.double().numpy(), held_out.payloads.double().numpy()
    tips = FEModel(SPEC).tip_position(p, m)
    expected = np.linalg.norm(held_out.targets.double().numpy() - tips, axis=-1).mean()  # [m]
    assert abs(start - expected * 1e3) * 1e-3 <= 1e-9
    moved = fe_time_mae(policy, state, SPEC, held_out, steps=STEPS)
    assert math.isfinite(moved) and moved > 0 and abs(moved - start) > 1e-3  # the policy acted on the arm


def test_fe_time_mae_runs_the_loop_of_the_evaluation_in_time(timed_run, held_out):
    # the same episode through the evaluation in time's own loop (validation.studies.evaluation.in_time.episodes),
    # an independent implementation of the extended observation: previous action, measured motion, time in the episode
    from validation.studies.evaluation.in_time.episodes import Episode, run_episode

    policy = load_policy(timed_run.directory, SPEC)
    one = held_out.subset(torch.tensor([1]))
    mae = fe_time_mae(policy, policy.actor.state_dict(), SPEC, one, steps=3, seed=5)
    episode = Episode(
        task="points", trajectory="test", point=0, payload=float(one.payloads[0]), controller="rrl",
        plant="fem_time", effects=Effects(), control_hz=1 / PERIOD,
        targets=np.repeat(one.targets.double().numpy(), 4, 0), ik=np.repeat(one.start_pressures.double().numpy(), 4, 0),
        start=one.start_pressures[0].double().numpy(), seed=5, policy_dir=str(timed_run.directory),
        env=policy.config.env,
    )  # fmt: skip
    result = run_episode(SPEC, episode)
    assert result.failure is None
    assert mae == pytest.approx(result.errors[-1] * 1e3, rel=0, abs=1e-6)
    assert mae != pytest.approx(fe_time_mae(policy, policy.actor.state_dict(), SPEC, one, steps=3, seed=6), abs=1e-9)


def test_time_crossing_bisects_only_the_checkpoints_it_needs(timed_run, tmp_path):
    spi = TRAIN.steps_per_iteration
    lines: list[str] = []
    reached = time_crossing(timed_run.directory, SPEC, 1000.0, targets_per_payload=1, steps=STEPS, log=lines.append)
    assert reached.interval == [spi, spi]  # model_0.pt: one iteration of training
    assert [c.iteration for c in reached.evaluated] == [0, 2] and [c.env_steps for c in reached.evaluated] == [
        spi,
        3 * spi,
    ]
    assert reached.targets == 2 and reached.threshold_mm == 1000.0 and len(lines) == 2
    assert all(math.isfinite(c.mae_mm) and 0 < c.mae_mm < 1000.0 for c in reached.evaluated)
    never = time_crossing(timed_run.directory, SPEC, 1e-6, targets_per_payload=1, steps=STEPS)
    assert never.interval is None and [c.iteration for c in never.evaluated] == [2]
    assert never.evaluated[0] == reached.evaluated[1]  # the same tasks, the same episodes
    both = time_crossings(
        timed_run.directory, SPEC, (1000.0, 1e-6), targets_per_payload=1, steps=STEPS, log=lines.append
    )
    assert both == [reached, never] and len(lines) == 4  # one search per threshold, each checkpoint simulated once
    assert TimeCrossing.from_json(json.loads(json.dumps(reached.to_json()))) == reached
    assert TimeCrossing.from_json(json.loads(json.dumps(never.to_json()))) == never
    # the MAE of a checkpoint is fe_time_mae on the held-out set of the FE arm
    policy = load_policy(timed_run.directory, SPEC)
    mdp = policy.mdp(TaskwiseFE(SPEC), SPEC, control_period=PERIOD)
    tasks = held_out_tasks(mdp, policy.config)
    state = load_tensors(timed_run.directory / "model_0.pt")["actor_state_dict"]
    fixed = Tasks(tasks.targets, tasks.payloads, tasks.start_pressures)
    assert fe_time_mae(policy, state, SPEC, fixed, steps=STEPS) == reached.evaluated[0].mae_mm
    with pytest.raises(SoftarmInputError, match="threshold"):
        time_crossing(timed_run.directory, SPEC, 0.0)
    with pytest.raises(SoftarmInputError, match="no saved checkpoint"):
        empty = tmp_path / "empty"
        empty.mkdir()
        for f in ("policy.json", "config.json", "policy.onnx"):  # a finished policy, without iteration checkpoints
            (empty / f).write_bytes((timed_run.directory / f).read_bytes())
        (empty / "model_final.pt").write_bytes((timed_run.directory / "model_final.pt").read_bytes())
        time_crossing(empty, SPEC)


def test_a_policy_trained_statically_is_refused(tmp_path):
    torch.set_num_threads(1)
    static = dataclasses.replace(
        TRAIN,
        env=EnvConfig(num_envs=16, episode_length=4, task_pool_size=32, task_pool_refresh=8),
        total_env_steps=16 * 24,
    )
    run = train(PCCModel(SPEC), static, tmp_path / "static")
    with pytest.raises(SoftarmInputError, match=r"trained statically.*softarm train --level reduced_time") as err:
        time_crossing(run.directory, SPEC)
    assert str(run.directory) in str(err.value)
