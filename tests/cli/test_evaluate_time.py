"""`softarm evaluate --time` through the entry point: a tiny run writes its table, JSON and figures; every bad flag
is one line on stderr with exit status 2, before any episode runs."""

from __future__ import annotations

import json
import sys

import pytest

from validation.cli import main
from validation.studies.evaluation.in_time.controllers import TIME_CONTROLLERS
from validation.studies.evaluation.in_time.results import ROW_KEYS

TINY = [
    "evaluate", "--time", "--trajectories", "circle", "--payloads", "100", "--points", "1", "--time-budget", "0.3",
    "--control-hz", "10,5", "--lap-times", "circle=0.4", "--budget-payload", "100", "--workers", "1",
]  # fmt: skip


def test_evaluate_time_writes_table_json_and_figures(tmp_path, capsys):
    out = tmp_path / "time.json"
    assert main([*TINY, "--json", str(out), "--plots", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "fixed targets" in text and "moving targets" in text and "effects budget" in text and "[mm]" in text
    data = json.loads(out.read_text())
    rows = data["rows"]
    assert rows and all(set(r) == set(ROW_KEYS) for r in rows)
    assert {r["plant"] for r in rows} == {"fem_static", "fem_time"}
    assert {r["control_hz"] for r in rows} == {10.0, 5.0}
    assert {r["controller"] for r in rows} == {"ik_open_loop", "jacobian_closed_loop"}
    assert {b["effect"] for b in data["effects_budget"]} == {"inertia", "lag", "creep", "sensing", "total"}
    assert data["convergence"] and data["config"]["control_hz"] == [10.0, 5.0]
    assert data["failures"] == [] and data["spec_hash"]
    for name in ("time_tracking_circle.png", "time_convergence.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def one_line_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run `softarm argv`; assert exit status 2 and exactly one line on stderr; return that line."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        sys.exit(main(argv))
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert info.value.code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(("softarm evaluate: error: ", "softarm: error: ")), lines[0]
    return lines[0]


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        (
            ["--controllers", "pid,rl"],
            f"--controllers: unknown controller 'pid'; valid controllers: {', '.join(TIME_CONTROLLERS)}",
        ),
        (
            ["--controllers", "rl,ik_open_loop,rl"],
            "--controllers: controller 'rl' named more than once; valid controllers: ik_open_loop, ff_pcc",
        ),
        (["--controllers", ","], "--controllers ',' is empty; valid controllers: ik_open_loop, ff_pcc, ff_reduced"),
        (["--controllers", "rrl"], "controller 'rrl' needs its policy: pass --policy DIR of an RRL policy"),
        (["--time-budget", "-1"], "argument --time-budget: -1 s must be a finite number > 0 s"),
        (["--time-budget", "nan"], "argument --time-budget: nan is not a finite number [s]"),
        (["--control-hz", "10,,5"], "--control-hz '10,,5' has an empty item (item 2)"),
        (["--lap-times", "circle=10,circle=5"], "--lap-times names circle twice"),
        (["--controllers", "ik_open_loop,"], "--controllers 'ik_open_loop,' has an empty item (item 2)"),
        (["--control-hz", "0"], "--control-hz 0 Hz is outside (0, 100] Hz"),
        (["--control-hz", "10,500"], "--control-hz 500 Hz is outside (0, 100] Hz"),
        (["--control-hz", "ten"], "--control-hz 'ten' must be comma-separated numbers [Hz]"),
        (["--control-hz", "2", "--time-budget", "0.3"], "time budget 0.3 s per target is shorter than one control"),
        (["--plants", "fem"], "--plants: unknown 'fem'; valid: fem_static, fem_time"),
        (["--tasks", "square"], "--tasks: unknown 'square'; valid: points, moving"),
        (["--lap-times", "circle=-2"], "--lap-times circle=-2: -2 s must be a finite number > 0 s"),
        (["--lap-times", "square=2"], "--lap-times 'square=2' must be NAME=SECONDS with NAME among circle, viviani"),
        (["--budget-payload", "9000"], "payload 9000 g is outside [0, 5000] g"),
        (["--trajectories", "circle", "--budget-trajectories", "viviani"], "--budget-trajectories: unknown 'viviani'"),
        (["--payloads", "-100"], "payload -100 g is outside [0, 5000] g"),
        (["--reduced", "x.pt"], "x.pt does not exist"),
        (["--tuning", "nowhere.json"], "nowhere.json does not exist"),
        (["--controllers", "ff_integral"], "controller 'ff_integral' needs the reduced model: pass --reduced DIR"),
        (["--controllers", "ik_open_loop", "--animate", "ik_open_loop"], "--animate writes into the --plots folder"),
        (
            ["--controllers", "ik_open_loop", "--animate", "mpc", "--plots", "figs"],
            "--animate: controller 'mpc' cannot run in this evaluation; valid controllers: ik_open_loop",
        ),
        (
            ["--controllers", "ik_open_loop", "--tasks", "points", "--animate", "ik_open_loop", "--plots", "figs"],
            "--animate animates the moving task",
        ),
        (["--workers", "0"], "argument --workers: 0 must be an integer >= 1"),
    ],
)
def test_bad_time_flags(flags, expected, capsys):
    assert expected in one_line_error(["evaluate", "--time", *flags], capsys)


def test_time_flags_without_time_are_refused(capsys):
    line = one_line_error(["evaluate", "--control-hz", "10"], capsys)
    assert "--control-hz is an option of the evaluation in time; add --time" in line


@pytest.fixture(scope="module")
def policy_in_time(tmp_path_factory):
    """A real policy trained in time (two PPO iterations on the dynamic reduced model at the arm's 0.1 s period)."""
    import dataclasses
    import math

    import torch

    from fidelity_levels.reduced import ReducedModel
    from fidelity_levels.reduced_time import ModalLaw, ReducedTimeModel
    from softarm_fem.spec import default_arm
    from tests.factories import tiny_train_config
    from training.config import ModelConfig
    from training.runner import train

    spec = default_arm()
    law = ModalLaw(float(spec.pressure_bounds[1].max()), 1)
    with torch.no_grad():
        law.eig[:, 0] = torch.tensor([math.log(1.2), math.log(1.4)], dtype=torch.float64)
    env = {"num_envs": 32, "episode_length": 8, "task_pool_size": 64, "task_pool_refresh": 8, "control_period": 0.1}
    cfg = tiny_train_config(env=env, actor=ModelConfig(hidden_dims=(16,)), critic=ModelConfig(hidden_dims=(16,)),
                            total_env_steps=32 * 24 * 2, eval_interval=2, eval_targets_per_payload=2)  # fmt: skip
    out = tmp_path_factory.mktemp("rrl-time")
    train(ReducedTimeModel(ReducedModel(spec), law), dataclasses.replace(cfg, seed=1), out)
    return out


def test_a_policy_trained_in_time_is_refused_at_another_rate_before_any_episode(policy_in_time, capsys):
    line = one_line_error([*TINY, "--policy", str(policy_in_time)], capsys)  # TINY asks for 10 and 5 Hz
    assert "trained in time at a control period of 0.1 s (10 Hz)" in line and "evaluate it at 10 Hz" in line


def test_without_rates_a_policy_trained_in_time_runs_at_its_own(policy_in_time, tmp_path, capsys):
    argv = ["evaluate", "--time", "--trajectories", "circle", "--payloads", "100", "--tasks", "moving",
            "--lap-times", "circle=0.3", "--no-effects-budget", "--plants", "fem_time", "--controllers", "rrl",
            "--workers", "1", "--policy", str(policy_in_time), "--json", str(tmp_path / "t.json")]  # fmt: skip
    assert main(argv) == 0
    assert "control at their own rate (10 Hz)" in capsys.readouterr().out
    rows = json.loads((tmp_path / "t.json").read_text())["rows"]
    assert {(r["controller"], r["control_hz"]) for r in rows} == {("rrl", 10.0)}


def test_the_controllers_help_describes_every_controller_in_time(capsys, monkeypatch):
    from validation.studies.evaluation.in_time.controllers import TIME_CONTROLLERS
    from validation.studies.evaluation.registry import CONTROLLERS

    with pytest.raises(SystemExit) as info:
        main(["evaluate", "--help"])
    assert info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps the help: one space between words
    for name in TIME_CONTROLLERS:
        assert f"{name}: {CONTROLLERS[name].summary}" in text
