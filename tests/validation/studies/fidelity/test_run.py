import dataclasses

import numpy as np
import pytest

from fidelity_levels import PCCModel
from softarm_fem import default_arm
from validation.studies.fidelity.run import ValidationConfig, make_levels, run_validation

SPEC = default_arm()


@pytest.fixture(scope="module")
def report():
    config = ValidationConfig(trajectories=("circle", "viviani"), payloads=(0.0, 0.3), points=8)
    return run_validation(SPEC, [PCCModel(SPEC)], config)


def test_a_row_for_every_trajectory_payload_and_metric(report):
    keys = {(r.trajectory, r.payload_g, r.metric) for r in report.rows}
    assert keys == {(t, g, m) for t in ("circle", "viviani") for g in (0.0, 300.0) for m in ("forward", "ik_open_loop")}
    assert all(r.n == 8 and r.failed == 0 for r in report.rows)
    d = report.to_dict()
    assert set(d["rows"][0]) >= {"level", "trajectory", "payload_g", "metric", "mae_mm", "max_mm", "n"}
    assert set(d["budget"][0]) == {"trajectory", "payload_g", "effects", "mae_mm"}


def test_budget_with_every_effect_off_is_the_pcc_limit(report):
    none = [b for b in report.budget if b.effects == "none"]
    assert len(none) == 4 and all(b.mae_mm < 0.01 for b in none)


def test_budget_grows_with_the_effects_and_matches_the_open_loop_row(report):
    for traj in ("circle", "viviani"):
        rows = {b.effects: b.mae_mm for b in report.budget if b.trajectory == traj and b.payload_g == 300.0}
        # gravity is what PCC lacks: self-weight alone costs millimetres, the payload more
        assert rows["self_weight"] > 1.0 and rows["payload"] > 1.0
        full = report.row("pcc", traj, 300.0, "ik_open_loop").mae_mm
        assert rows["self_weight+connector+payload"] == pytest.approx(full, rel=1e-12)
        # at zero payload the payload switch changes nothing
        zero = {b.effects: b.mae_mm for b in report.budget if b.trajectory == traj and b.payload_g == 0.0}
        assert zero["payload"] == pytest.approx(zero["none"], abs=1e-9)


def test_open_loop_error_grows_with_payload(report):
    for traj in ("circle", "viviani"):
        heavy = report.row("pcc", traj, 300.0, "ik_open_loop").mae_mm
        assert heavy > report.row("pcc", traj, 0.0, "ik_open_loop").mae_mm


def test_pcc_forward_equals_open_loop_because_its_ik_is_exact(report):
    for traj in ("circle", "viviani"):
        f = report.row("pcc", traj, 0.0, "forward").mae_mm
        assert f == pytest.approx(report.row("pcc", traj, 0.0, "ik_open_loop").mae_mm, abs=1e-3)  # 1 micron IK


def test_unknown_names_are_clear_errors():
    with pytest.raises(ValueError, match="unknown level 'mujoco'; valid levels: pcc, reduced"):
        make_levels(["mujoco"], SPEC)
    with pytest.raises(ValueError, match="valid trajectories: circle, viviani"):
        ValidationConfig(trajectories=("square",))
    with pytest.raises(ValueError, match="needs a calibrated artifact"):
        make_levels(["reduced"], SPEC)
    with pytest.raises(ValueError, match=r"payload -100 g is outside"):
        ValidationConfig(payloads=(-0.1,))


def test_a_level_for_another_arm_is_refused():
    other = dataclasses.replace(SPEC, tip_mass=0.01)
    with pytest.raises(ValueError, match="models arm"):
        run_validation(SPEC, [PCCModel(other)], ValidationConfig(points=2, payloads=(0.0,)))


def test_validate_command_json(tmp_path):
    import json

    from validation.cli import main

    out = tmp_path / "v.json"
    rc = main(["validate", "--trajectories", "circle", "--payloads", "0,100", "--no-budget", "--json", str(out)])
    assert rc == 0
    data = json.loads(out.read_text())
    assert {(r["payload_g"], r["metric"]) for r in data["rows"]} == {
        (g, m) for g in (0.0, 100.0) for m in ("forward", "ik_open_loop")
    }
    assert data["budget"] == []
    assert np.isfinite([r["mae_mm"] for r in data["rows"]]).all()
