"""Tests for `controllers.mpc`: the bounds and rate limits hold where the unconstrained optimum breaks them, an
exact linear plant reaches a fixed target and stays offset-free under a constant output disturbance, the fallback
path, the reference cache, a run on the reduced model's IK, config ranges."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from controllers.linear_model import LinearArm
from controllers.mpc import ModelPredictiveController, MPCConfig
from controllers.protocol import Controller, ControllerStart, Observation
from fidelity_levels.reduced import ReducedConfig, ReducedModel
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import default_arm
from tests.controllers.test_kalman import modal_arm, plant_tip

SPEC = default_arm()
LOWER, UPPER = SPEC.pressure_bounds


class LinearInverse:
    """The exact inverse of the linear arm's tip map, tip0 + J (q - u0): least-norm pressures, not clipped (a
    target past the bounds asks for pressures past them). Records the targets it is asked to solve and whether it
    was given a warm start."""

    name = "linear"

    def __init__(self, arm: LinearArm) -> None:
        self.arm = arm
        self.solved: list[int] = []
        self.warm: list[bool] = []

    def solve(self, targets: np.ndarray, payload: float, initial: np.ndarray | None = None) -> np.ndarray:
        self.solved.append(len(targets))
        self.warm.append(initial is not None)
        return self.arm.u0 + (np.linalg.pinv(self.arm.jacobian) @ (targets - self.arm.tip0).T).T

    def jacobian(self, pressures: np.ndarray, payload: float) -> tuple[np.ndarray, np.ndarray]:
        tip = self.arm.tip0 + (self.arm.jacobian @ (pressures - self.arm.u0).T).T
        return tip, np.repeat(self.arm.jacobian[None], len(pressures), axis=0)


def target_of(arm: LinearArm, dq: np.ndarray) -> np.ndarray:
    """The tip (3,) [m] of the pressures u0 + dq on the linear map."""
    return arm.tip0 + arm.jacobian @ dq


def controller(arm: LinearArm, config: MPCConfig | None = None) -> tuple[ModelPredictiveController, LinearInverse]:
    inverse = LinearInverse(arm)
    return ModelPredictiveController("mpc", SPEC, None, arm, config, inverse=inverse), inverse


def run(mpc, arm, targets, steps, offset=None, start=None):
    """Close the loop on the linear arm itself (no noise); targets (K, 3) per instant (the last one held).

    Returns:
        (true tips (steps, 3) [m], commands (steps + 1, 6) [Pa] with the start first, plans per step).
    """
    start = arm.u0.copy() if start is None else start
    offset = np.zeros(3) if offset is None else offset
    x = np.linalg.solve(np.eye(arm.order) - arm.a, arm.b @ (start - arm.u0))
    mpc.reset(ControllerStart(arm.period, steps, start, 0.0))
    cmds, tips, plans = [start], [], []
    for k in range(steps):
        idx = np.minimum(np.arange(k, k + mpc.preview + 1), len(targets) - 1)
        obs = Observation(k, k * arm.period, plant_tip(arm, x) + offset, targets[idx], 0.0, np.array(cmds), start)
        u = mpc.decide(obs)
        cmds.append(u)
        plans.append(mpc.last_plan)
        x = arm.a @ x + arm.b @ (u - arm.u0)
        tips.append(plant_tip(arm, x))
    return np.array(tips), np.array(cmds), plans


def solver_tolerance(mpc: ModelPredictiveController) -> float:
    """[Pa] OSQP's primal residual bound, eps_abs + eps_rel max(|A z|, |z|) in the QP's kPa, back in Pa."""
    qp = mpc.last_qp
    assert qp is not None
    size = np.abs(np.concatenate([qp.lower, qp.upper])).max()
    return qp.scale * (mpc.config.eps_abs + mpc.config.eps_rel * size)


def unconstrained_plan(mpc: ModelPredictiveController) -> np.ndarray:
    """The last QP without its constraints, solved with numpy: (N, 6) [Pa]."""
    qp = mpc.last_qp
    assert qp is not None
    return (np.linalg.solve(qp.hessian, -qp.gradient) * qp.scale).reshape(-1, 6)


def test_is_a_controller_with_the_horizon_as_preview():
    mpc, _ = controller(modal_arm())
    assert isinstance(mpc, Controller)
    assert mpc.preview == mpc.steps == 10  # ceil(1.0 s / 0.1 s)


def test_rate_limit_holds_where_the_unconstrained_optimum_jumps_past_it():
    arm = modal_arm()
    rate = 1.0e5  # [Pa/s]: 10 kPa per 0.1 s step
    mpc, _ = controller(arm, MPCConfig(rate_limit=rate))
    target = target_of(arm, np.array([60e3, -40e3, -20e3, 60e3, -40e3, -20e3]))  # ~60 kPa away
    tips, cmds, plans = run(mpc, arm, target[None], 1)
    free = unconstrained_plan(mpc)
    assert np.abs(free[0] - arm.u0).max() > 2 * rate * arm.period  # the unconstrained first move breaks it
    tol = solver_tolerance(mpc)
    moves = np.diff(np.vstack([arm.u0, plans[0]]), axis=0)
    assert np.abs(moves).max() <= rate * arm.period + tol
    assert np.abs(moves).max() >= rate * arm.period - tol  # it is active: the plan moves as fast as it may
    assert np.abs(cmds[1] - cmds[0]).max() <= rate * arm.period * (1 + 1e-12)  # the applied command: exact


def test_pressure_bounds_hold_where_the_unconstrained_optimum_passes_them():
    arm = modal_arm(u0=150e3)
    mpc, _ = controller(arm)
    dq = np.array([120e3, -60e3, -60e3, 120e3, -60e3, -60e3])  # 270 kPa asked of chambers 1 and 4 (max 200)
    tips, cmds, plans = run(mpc, arm, target_of(arm, dq)[None], 20)
    tol = solver_tolerance(mpc)
    free = unconstrained_plan(mpc)
    assert free.max() > UPPER.max() + 10e3  # the unconstrained plan passes the upper bound
    for plan in plans:
        assert plan is not None
        assert np.all(plan <= UPPER + tol) and np.all(plan >= LOWER - tol)
    assert np.all(cmds <= UPPER) and np.all(cmds >= LOWER)
    assert np.isclose(cmds[-1].max(), UPPER.max(), rtol=0.0, atol=tol)  # it presses against the bound
    assert mpc.fallbacks == 0


@pytest.mark.parametrize("offset", [np.zeros(3), np.array([2e-3, -1e-3, 1.5e-3])])
def test_exact_linear_plant_reaches_a_fixed_target_offset_free(offset):
    arm = modal_arm()
    mpc, _ = controller(arm)
    dq = np.array([20e3, -10e3, 5e3, 25e3, -15e3, 0.0])  # within the bounds about u0 = 50 kPa: reachable
    target = target_of(arm, dq)
    tips, cmds, _ = run(mpc, arm, target[None], 150, offset=offset)
    error = np.linalg.norm(tips + offset - target, axis=1)  # offset-free: the measured tip reaches the target
    # the QP's tolerance, 1e-6 kPa = 1e-3 Pa on the commands, moves the tip by |J| 1e-3 Pa ~ 2e-9 m; the estimator's
    # error (the disturbance split between d and x) decays geometrically to round-off. 1e-8 m is << 1 um
    assert error[0] > 1e-3  # the target is far at the start
    assert np.all(error[-20:] < 1e-8)
    assert mpc.fallbacks == 0 and mpc.stats()["decisions"] == 150
    np.testing.assert_allclose(mpc.filter.disturbance, offset, rtol=0.0, atol=1e-8)


def test_fixed_target_is_solved_once_and_a_sliding_preview_adds_one_target_per_step():
    arm = modal_arm()
    mpc, inverse = controller(arm)
    target = target_of(arm, np.full(6, 5e3))
    run(mpc, arm, target[None], 10)
    assert inverse.solved == [1]
    ramp = np.array([target_of(arm, np.full(6, 1e3 * k + 0.5e3)) for k in range(30)])  # none cached yet
    inverse.solved.clear()
    inverse.warm.clear()
    run(mpc, arm, ramp, 5)
    assert inverse.solved == [mpc.preview + 1, 1, 1, 1, 1]
    assert inverse.warm == [False, True, True, True, True]  # each new target starts from its neighbour's point


def test_a_failed_solve_falls_back_to_the_clipped_feedforward_and_counts():
    arm = modal_arm()
    rate = 1.0e5  # [Pa/s]
    mpc, inverse = controller(arm, MPCConfig(max_iter=1, rate_limit=rate))  # OSQP cannot converge in 1 iteration
    dq = np.array([60e3, -40e3, -20e3, 200e3, -40e3, -20e3])  # q_ref past the upper bound and beyond one move
    target = target_of(arm, dq)
    tips, cmds, plans = run(mpc, arm, target[None], 5)
    q_ref = inverse.solve(target[None], 0.0)[0]
    for k in range(5):
        expected = np.clip(np.clip(q_ref, LOWER, UPPER), cmds[k] - rate * arm.period, cmds[k] + rate * arm.period)
        np.testing.assert_allclose(cmds[k + 1], expected, rtol=0.0, atol=1e-9)
        assert plans[k] is None
    stats = mpc.stats()
    assert mpc.fallbacks == 5 and stats["fallbacks"] == 5 and stats["decisions"] == 5
    assert set(stats) >= {"fallbacks", "decisions", "solve_ms_mean", "solve_ms_max"}
    mpc.reset(ControllerStart(arm.period, 5, arm.u0, 0.0))
    assert mpc.fallbacks == 0 and mpc.stats()["decisions"] == 0


def test_runs_on_the_reduced_model_inverse_kinematics():
    model = ReducedModel(SPEC, ReducedConfig(residual=False))
    p_goal = np.array([40e3, 10e3, 10e3, 30e3, 5e3, 5e3])
    target = model.tip_position(p_goal[None], np.zeros(1))[0]
    arm = modal_arm(u0=20e3)
    mpc = ModelPredictiveController("mpc", SPEC, model, arm, MPCConfig(horizon=0.3))
    tips, cmds, _ = run(mpc, arm, target[None], 3)
    q_ref, tip_ref, jac, _ = (v[0] for v in mpc.reference_points(target[None], 0.0))
    # the IK reaches the target within its 1 um tolerance, and the Jacobian is the model's (central differences)
    assert np.linalg.norm(model.tip_position(q_ref[None], np.zeros(1))[0] - target) < 1e-6
    np.testing.assert_allclose(tip_ref, target, rtol=0.0, atol=1e-6)
    h = 10.0  # [Pa]
    fd = np.stack(
        [
            (
                model.tip_position((q_ref + h * e)[None], np.zeros(1))[0]
                - model.tip_position((q_ref - h * e)[None], np.zeros(1))[0]
            )
            / (2 * h)
            for e in np.eye(6)
        ],
        axis=1,
    )
    # central differences err by h^2 |d3 tip| / 6 ~ 1e-2 Pa^2 x 1e-16 m/Pa^3: far below 1e-3 of |J| ~ 1e-6 m/Pa
    np.testing.assert_allclose(jac, fd, rtol=0.0, atol=1e-3 * np.abs(fd).max())
    assert np.all(cmds <= UPPER) and np.all(cmds >= LOWER) and mpc.fallbacks == 0


@pytest.mark.parametrize(
    ("field", "value", "unit"),
    [
        ("horizon", 0.0, "[s]"),
        ("tip_weight", -1.0, "[1/m^2]"),
        ("move_weight", float("inf"), "[1/Pa^2]"),
        ("feedforward_weight", -1e-9, "[1/Pa^2]"),
        ("rate_limit", 0.0, "[Pa/s]"),
        ("eps_abs", 0.0, "[kPa]"),
        ("eps_rel", 2.0, "[-]"),
    ],
)
def test_config_out_of_range_is_refused_naming_value_unit_and_range(field, value, unit):
    with pytest.raises(SoftarmInputError, match=re.escape(f"MPCConfig.{field} {value!r} {unit} is outside [")):
        MPCConfig(**{field: value})


@pytest.mark.parametrize(("field", "value"), [("max_iter", 0), ("max_iter", 1.5), ("cache_size", True)])
def test_integer_fields_out_of_range_are_refused(field, value):
    with pytest.raises(SoftarmInputError, match=re.escape(f"MPCConfig.{field} {value!r} [-] must be an integer")):
        MPCConfig(**{field: value})


def test_horizon_past_the_step_cap_and_a_wrong_period_are_refused():
    arm = modal_arm(period=0.05)
    with pytest.raises(SoftarmInputError, match=r"200 steps; it must be in \[1, 100\] steps"):
        controller(arm, MPCConfig(horizon=10.0))
    mpc, _ = controller(arm)
    with pytest.raises(SoftarmInputError, match=r"control period 0.1 s differs from the linear model's 0.05 s"):
        mpc.reset(ControllerStart(0.1, 10, arm.u0, None))
    assert dataclasses.replace(MPCConfig(), horizon=2.0).horizon == 2.0
