import dataclasses
import json

import pytest

from fidelity_levels import PCCModel
from fidelity_levels.reduced import ReducedModel
from softarm_fem import default_arm
from tests.factories import tiny_train_config
from training.policy import load_policy
from training.runner import train
from validation.paper import PAYLOADS_KG
from validation.studies.evaluation.static.run import EvaluationConfig, evaluate_controllers

SPEC = default_arm()


@pytest.fixture(scope="module")
def policies(tmp_path_factory):
    """Two tiny real rsl-rl runs on the PCC level (RRL and RL), a few PPO iterations each."""
    out = {}
    for prior, name in (("ik", "rrl"), ("none", "rl")):
        cfg = tiny_train_config(env={"prior": prior})
        d = tmp_path_factory.mktemp(name)
        train(PCCModel(SPEC), cfg, d, spec=SPEC)
        out[name] = load_policy(d, SPEC)
    return out


def test_jacobian_closed_loop_beats_open_loop_on_fem():
    cfg = EvaluationConfig(trajectories=("circle",), payloads=(0.3,), plants=("fem",), points=6)
    report = evaluate_controllers(SPEC, {}, None, cfg)
    ik = report.mae("ik_open_loop", "fem", "circle", 300.0)
    jac = report.mae("jacobian_closed_loop", "fem", "circle", 300.0)
    assert ik > 20.0  # gravity and 300 g: tens of millimetres of PCC error (paper: 33-65 mm)
    # tip feedback with the PCC Jacobian, 16 steps of at most 10 kPa: most of the error is removed
    assert jac < ik / 3.0


def test_every_controller_on_every_plant_and_the_gap(policies):
    reduced = ReducedModel(SPEC)  # uncalibrated physics: a real reduced level, enough to exercise the gap
    cfg = EvaluationConfig(trajectories=("circle", "viviani"), payloads=(0.0, 0.2), points=4)
    report = evaluate_controllers(SPEC, policies, reduced, cfg)
    keys = {(r.trajectory, r.payload_g, r.controller, r.plant) for r in report.rows}
    assert keys == {
        (t, g, c, p)
        for t in ("circle", "viviani")
        for g in (0.0, 200.0)
        for c in ("ik_open_loop", "jacobian_closed_loop", "rl", "rrl")
        for p in ("reduced", "fem")
    }
    for gap in report.gap:
        expected = report.mae(gap.policy, "fem", gap.trajectory, gap.payload_g) - report.mae(
            gap.policy, "reduced", gap.trajectory, gap.payload_g
        )
        assert gap.gap_mm == pytest.approx(expected, abs=1e-12)
    assert len(report.gap) == 2 * 2 * 2
    # the RRL policy starts where the IK open loop ends (same prior, same plant); on FE the two solves warm-start
    # from different states, so they agree to the Newton tolerance (1e-9 relative: ~1e-4 mm on these tips)
    for r in report.rows:
        if r.controller == "rrl":
            ik = next(
                x
                for x in report.rows
                if (x.trajectory, x.payload_g, x.plant, x.controller)
                == (r.trajectory, r.payload_g, r.plant, "ik_open_loop")
            )
            assert r.start_mae_mm == pytest.approx(ik.mae_mm, abs=1e-4)
    json.dumps(report.to_dict())  # serialisable as the pipeline writes it


def test_a_policy_for_another_arm_is_refused(policies):
    other = dataclasses.replace(SPEC, tip_mass=0.05)
    with pytest.raises(ValueError, match="trained for arm"):
        load_policy(policies["rrl"].directory, other)


def test_bad_configuration_is_a_clear_error():
    with pytest.raises(ValueError, match="valid plants: reduced, fem"):
        EvaluationConfig(plants=("mujoco",))
    with pytest.raises(ValueError, match="need a calibrated reduced model"):
        evaluate_controllers(SPEC, {}, None, EvaluationConfig(points=2))
    with pytest.raises(ValueError, match="unknown policy name"):
        evaluate_controllers(SPEC, {"ppo": None}, None, EvaluationConfig(plants=("fem",), points=2))
    with pytest.raises(ValueError, match="payload 6000 g is outside"):
        EvaluationConfig(payloads=(6.0,))  # kilograms, not grams: refused before any FE solve
    assert EvaluationConfig().payloads == PAYLOADS_KG == (0.0, 0.1, 0.2, 0.3)  # the paper's 0-300 g


def test_evaluate_command_without_policies(tmp_path):
    from validation.cli import main

    out = tmp_path / "e.json"
    args = ["evaluate", "--plants", "fem", "--payloads", "300", "--trajectories", "viviani", "--points", "3"]
    assert main([*args, "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert {r["controller"] for r in data["table1"]} == {"ik_open_loop", "jacobian_closed_loop"}
    assert data["gap_mm"] == []  # a gap needs both plants and a policy
    assert main(["evaluate", "--plants", "reduced", "--points", "2"]) == 2  # no artifact: a clear error, exit 2
