"""Tests for `controllers.feedforward`: the default lead from the arm's lags, the config's refusals, the preview's
effect on a stub inverse (a linear map, exact), and the warm-started bounded solve of `LevelInverse` on PCC."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.feedforward import Feedforward, FeedforwardConfig, default_lead
from controllers.inverse import LevelInverse
from controllers.protocol import ControllerStart, Observation, preview_window
from fidelity_levels.ik import IKSettings
from fidelity_levels.pcc import PCCModel
from softarm_fem import default_arm
from softarm_fem.errors import SoftarmInputError

SPEC = default_arm()
T = 0.1  # [s]
P0 = np.full(6, 50e3)  # [Pa]
K = np.random.default_rng(3).uniform(-1e6, 1e6, (6, 3))  # [Pa/m] the stub's inverse map


class LinearInverse:
    """`InverseModel` stub: pressures = P0 + K target, tip = K^+ (p - P0) (so tip(solve(r)) = r)."""

    name = "linear"

    def __init__(self) -> None:
        self.kp = np.linalg.pinv(K)  # (3, 6) [m/Pa]

    def solve(self, targets: np.ndarray, payload: float, initial: np.ndarray | None = None) -> np.ndarray:
        return P0 + np.atleast_2d(targets) @ K.T

    def jacobian(self, pressures: np.ndarray, payload: float) -> tuple[np.ndarray, np.ndarray]:
        p = np.atleast_2d(pressures)
        return (p - P0) @ self.kp.T, np.broadcast_to(self.kp, (len(p), 3, 6)).copy()


def _reference(moving: bool, steps: int = 12) -> np.ndarray:
    """(steps, 3) [m]: a line at 63 mm/s (moving) or a fixed point."""
    r0 = np.array([0.01, -0.02, 0.3])
    v = np.array([0.063, 0.0, 0.0]) if moving else np.zeros(3)
    return r0 + np.arange(steps)[:, None] * T * v


def _commands(controller: Feedforward, reference: np.ndarray) -> np.ndarray:
    controller.reset(ControllerStart(T, len(reference), P0, 0.1))
    out = [P0]
    for k in range(len(reference)):
        preview = preview_window(reference, k, controller.preview)
        obs = Observation(k, k * T, reference[k], preview, 0.1, np.array(out), P0)
        out.append(controller.decide(obs))
    return np.array(out[1:])


def test_default_lead_is_half_a_period_plus_the_arms_lags():
    a = SPEC.actuation
    assert default_lead(SPEC, T) == pytest.approx(0.5 * T + a.dead_time + a.time_constant, rel=1e-12)
    assert default_lead(SPEC, 0.2) - default_lead(SPEC, T) == pytest.approx(0.05, rel=1e-12)
    # the default arm: 50 ms + 20 ms dead time + 50 ms valve time constant
    assert (a.dead_time, a.time_constant) == (0.02, 0.05)
    assert default_lead(SPEC, T) == pytest.approx(0.12, rel=1e-12)


@pytest.mark.parametrize(
    "kwargs",
    [{"lead": -1.0}, {"lead": 3.0}, {"lead": float("nan")}, {"preview": -1}, {"preview": 1.5}, {"preview": True}],
)
def test_config_refusals(kwargs):
    with pytest.raises(SoftarmInputError):
        FeedforwardConfig(**kwargs)


def test_the_default_preview_covers_the_default_lead():
    ff = Feedforward("ff", LinearInverse(), SPEC, T)
    assert ff.lead == pytest.approx(0.12) and ff.preview == 2


def test_no_preview_is_the_inverse_of_the_current_target():
    moving = _reference(True)
    no_preview = _commands(Feedforward("ff", LinearInverse(), SPEC, T, FeedforwardConfig(preview=0)), moving)
    no_lead = _commands(Feedforward("ff", LinearInverse(), SPEC, T, FeedforwardConfig(lead=0.0)), moving)
    np.testing.assert_array_equal(no_preview, no_lead)
    np.testing.assert_allclose(no_lead, P0 + moving @ K.T, rtol=1e-12)


def test_the_default_preview_inverts_the_target_a_lead_ahead():
    moving, fixed = _reference(True), _reference(False)
    ff = Feedforward("ff", LinearInverse(), SPEC, T)
    now = Feedforward("ff", LinearInverse(), SPEC, T, FeedforwardConfig(preview=0))
    ahead = _commands(ff, moving)
    # a line: the target 0.12 s ahead is exact by linear interpolation, until the preview reaches the last row
    r0, v = moving[0], (moving[1] - moving[0]) / T
    ahead_of = np.minimum(np.arange(len(moving)) * T + ff.lead, (len(moving) - 1) * T)  # the reference holds
    expected = P0 + (r0 + ahead_of[:, None] * v) @ K.T
    np.testing.assert_allclose(ahead, expected, rtol=1e-9, atol=1e-6)
    assert np.abs(ahead - _commands(now, moving)).max() > 1.0  # [Pa] 7.6 mm ahead: kPa apart
    np.testing.assert_allclose(_commands(ff, fixed), _commands(now, fixed), rtol=1e-12, atol=1e-9)


# ------------------------------------------------------------------------------------------------------------------
PCC = LevelInverse(PCCModel(SPEC))
P_TRUE = np.array([[60e3, 20e3, 30e3, 50e3, 30e3, 10e3]])  # [Pa] well inside the bounds


def test_a_warm_started_solve_reaches_a_reachable_target():
    target, _ = PCC.jacobian(P_TRUE, 0.0)
    initial = P_TRUE + np.array([[3e3, -2e3, 1e3, -1e3, 2e3, -3e3]])
    p = PCC.solve(target, 0.0, initial=initial)
    tip, _ = PCC.jacobian(p, 0.0)
    assert float(np.linalg.norm(tip - target)) < IKSettings().tolerance
    lower, upper = SPEC.pressure_bounds
    assert (p >= lower).all() and (p <= upper).all()


def test_the_gauss_newton_continuation_keeps_the_bounds():
    # a start at the bounds and a far target: each step is clipped, the result stays in the box
    lower, upper = SPEC.pressure_bounds
    target, _ = PCC.jacobian(np.array([[190e3, 5e3, 5e3, 190e3, 5e3, 5e3]]), 0.0)
    initial = np.array([[upper[0], lower[1], upper[2], lower[3], upper[4], lower[5]]])
    p, residual = PCC.continue_from(target, 0.0, initial)
    assert (p >= lower).all() and (p <= upper).all()
    tip, _ = PCC.jacobian(p, 0.0)
    np.testing.assert_allclose(residual, np.linalg.norm(tip - target, axis=1), rtol=1e-12)
    # from nearby, a few steps reach a reachable target
    near, _ = PCC.jacobian(P_TRUE, 0.0)
    p, residual = PCC.continue_from(near, 0.0, P_TRUE + 1e3)
    assert float(residual[0]) < IKSettings().tolerance


class _CountingLevel:
    """PCC's tip with a count of the model evaluations (its Jacobian by autograd: no analytic one here)."""

    def __init__(self) -> None:
        self.pcc = PCCModel(SPEC)
        self.spec, self.name, self.calls = SPEC, "pcc", 0

    def tip_position_torch(self, p, m):
        self.calls += 1
        return self.pcc.tip_position_torch(p, m)


def test_the_jacobian_at_the_point_just_linearised_is_not_computed_twice():
    level = _CountingLevel()
    inverse = LevelInverse(level)
    tip, jac = inverse.jacobian(P_TRUE, 0.1)
    first = level.calls
    assert first > 0
    again_tip, again_jac = inverse.jacobian(P_TRUE.copy(), 0.1)
    assert level.calls == first  # the same pressures and payload: the remembered arrays
    np.testing.assert_array_equal(again_tip, tip)
    np.testing.assert_array_equal(again_jac, jac)
    again_jac[:] = 0.0  # a copy: what the caller does with it does not reach the next answer
    np.testing.assert_array_equal(inverse.jacobian(P_TRUE, 0.1)[1], jac)
    # another payload, another point: computed again, and equal to a fresh inverse's answer
    for pressures, payload in ((P_TRUE, 0.2), (P_TRUE + 1.0, 0.1)):
        calls = level.calls
        got = inverse.jacobian(pressures, payload)
        assert level.calls > calls
        fresh = LevelInverse(_CountingLevel()).jacobian(pressures, payload)
        np.testing.assert_array_equal(got[0], fresh[0])
        np.testing.assert_array_equal(got[1], fresh[1])


def test_a_continuation_solve_leaves_its_end_point_linearised():
    # the controllers linearise where the Gauss-Newton solve stopped: that costs no second pass through the model
    level = _CountingLevel()
    inverse = LevelInverse(level, continuation=True)
    near, _ = PCC.jacobian(P_TRUE, 0.0)
    p = inverse.solve(near, 0.0, initial=P_TRUE + 1e3)
    calls = level.calls
    tip, jac = inverse.jacobian(p, 0.0)
    assert level.calls == calls
    fresh = LevelInverse(_CountingLevel()).jacobian(p, 0.0)
    np.testing.assert_array_equal(tip, fresh[0])
    np.testing.assert_array_equal(jac, fresh[1])
