"""The `softarm bench` MPC entry: every key, finite, on the model built in code; the reference it tracks; the thread
count it leaves (timings themselves are not asserted)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import validation.bench.mpc as bench
from softarm_fem.spec import default_arm
from validation.trajectories import CircleSpec

TIMINGS = ("mpc_decide_ms", "mpc_decide_ms_max", "mpc_solve_ms", "mpc_decide_ms_full_ik")


@pytest.fixture
def no_artifact(monkeypatch, tmp_path):
    monkeypatch.setenv("SOFTARM_REDUCED_TIME", str(tmp_path / "no-artifact"))


def test_quick_run_reports_every_key_on_the_model_built_here_and_restores_threads(no_artifact):
    before = torch.get_num_threads()
    torch.set_num_threads(2 if before != 2 else 3)
    wanted = torch.get_num_threads()
    try:
        out = bench.bench_mpc(quick=True)
        assert torch.get_num_threads() == wanted
    finally:
        torch.set_num_threads(before)
    assert set(out) == {*TIMINGS, "mpc_tracking_mae_mm", "mpc_model_is_calibrated"}
    for key in TIMINGS:
        assert math.isfinite(out[key]) and out[key] > 0.0, key
    assert out["mpc_decide_ms_max"] >= out["mpc_decide_ms"]
    # the solve is part of the decision, so its median cannot exceed the decision's slowest
    assert out["mpc_solve_ms"] <= out["mpc_decide_ms_max"]
    assert math.isfinite(out["mpc_tracking_mae_mm"]) and out["mpc_tracking_mae_mm"] >= 0.0
    assert out["mpc_model_is_calibrated"] == 0.0


def test_circle_reference_moves_at_the_lap_speed_from_the_first_point():
    period, decisions, preview = 0.1, 20, 10
    targets = bench.circle_reference(period, decisions, preview)
    assert targets.shape == (decisions + preview + 1, 3)
    circle = CircleSpec()
    radius = circle.radius
    np.testing.assert_allclose(targets[0], [circle.centre_xy[0] + radius, circle.centre_xy[1], circle.height])
    np.testing.assert_allclose(np.hypot(targets[:, 0], targets[:, 1]), radius, rtol=1e-12)
    # uniform in arc length: each step covers the chord of 2 pi / (lap / period) of the circle
    chord = 2.0 * radius * math.sin(math.pi * period / bench.LAP_TIME)
    np.testing.assert_allclose(np.linalg.norm(np.diff(targets, axis=0), axis=1), chord, rtol=1e-5)


def test_model_built_here_runs_at_the_arm_control_period(no_artifact):
    spec = default_arm()
    model, calibrated = bench.bench_model(spec)
    assert not calibrated
    assert model.control_period == pytest.approx(float(spec.control.period))
