"""Tests for `controllers.integral`: the computed gain limit against the closed loop on the nonlinear dynamic reduced
model, the anti-windup against the closed form of a clipped integrator, the config's refusals, gain 0 and the
moving average's start."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from controllers.feedforward import Feedforward, FeedforwardConfig
from controllers.integral import (
    DEFAULT_DAMPING,
    MAX_INTEGRAL_GAIN,
    PRESSURE_SCALE,
    FeedforwardIntegral,
    IntegralConfig,
    scaled_dls_inverse,
)
from controllers.inverse import LevelInverse
from controllers.linear_model import first_mode, identify_linear_arm
from controllers.margins import closed_loop_matrix, filter_length_for, integral_gain_limit, spectral_radius
from controllers.protocol import ControllerStart, Observation
from fidelity_levels.reduced import ReducedModel
from fidelity_levels.reduced_time import ModalLaw, ReducedTimeModel
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import default_arm

ARM = default_arm()
SPEC = dataclasses.replace(ARM, sensing=dataclasses.replace(ARM.sensing, noise=0.0))  # late, not noisy
T = float(SPEC.control.period)  # [s]
U0 = np.array([60e3, 20e3, 20e3, 50e3, 30e3, 20e3])  # [Pa] mid-range, ~40 kPa of bending
PAYLOAD = 0.2  # [kg]
LOWER, UPPER = SPEC.pressure_bounds


class FixedInverse:
    """`InverseModel` stub: the feedforward is u0 whatever the target; a linear tip map tip0 + J (p - u0)."""

    name = "fixed"

    def __init__(self, u0: np.ndarray, tip0: np.ndarray, jac: np.ndarray) -> None:
        self.u0, self.tip0, self.jac = u0, tip0, jac

    def solve(self, targets: np.ndarray, payload: float, initial: np.ndarray | None = None) -> np.ndarray:
        return np.tile(self.u0, (len(np.atleast_2d(targets)), 1))

    def jacobian(self, pressures: np.ndarray, payload: float) -> tuple[np.ndarray, np.ndarray]:
        p = np.atleast_2d(pressures)
        return self.tip0 + (p - self.u0) @ self.jac.T, np.broadcast_to(self.jac, (len(p), 3, 6)).copy()


def _controller(inverse: FixedInverse, gain: float, m: int = 1) -> FeedforwardIntegral:
    ff = Feedforward("ff", inverse, SPEC, T, FeedforwardConfig(lead=0.0))
    c = FeedforwardIntegral("ff_integral", ff, SPEC, IntegralConfig(gain=gain, filter_length=m))
    c.reset(ControllerStart(T, 100, inverse.u0, PAYLOAD))
    return c


def _observe(k: int, measured: np.ndarray, target: np.ndarray, commands: list[np.ndarray]) -> Observation:
    return Observation(k, k * T, measured, target[None], PAYLOAD, np.array(commands), commands[0])


# ------------------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def arm():
    """The nonlinear dynamic reduced model (15 % split of the first pair), its linearisation at U0, J, J^+ and M."""
    law = ModalLaw(float(UPPER.max()), modes=2)
    with torch.no_grad():
        law.eig[:, 0] = torch.tensor([math.log(1.2), math.log(1.4)], dtype=torch.float64)
        law.damping[:, 0] = math.log(2 * 0.05 / (2 * math.pi * 1.3))
    model = ReducedTimeModel(ReducedModel(SPEC), law)
    linear = identify_linear_arm(model, U0, PAYLOAD, record=5.0)
    tip0, jac = LevelInverse(model.static).jacobian(U0[None], PAYLOAD)
    omega, _ = first_mode(model, U0, PAYLOAD)
    m = filter_length_for(float(omega.min()) / (2.0 * math.pi), T)
    return model, linear, tip0[0], jac[0], scaled_dls_inverse(jac[0], DEFAULT_DAMPING), m


def _sample_age() -> float:
    """How old [s] the sensor's sample is at a control instant: the latency rounded up to its tick (1/120 s)."""
    s = SPEC.sensing
    return math.ceil(s.latency * s.rate - 1e-9) / s.rate


def _closed_loop(model: ReducedTimeModel, controller: FeedforwardIntegral, target: np.ndarray, steps: int):
    """Tip errors |target - measured| (steps,) [m] of the controller on the model from rest at U0."""
    errors = []
    with torch.no_grad():
        measured = model.reset(torch.as_tensor(U0[None]), torch.tensor([PAYLOAD], dtype=torch.float64))
        commands = [U0]
        for k in range(steps):
            y = measured[0].numpy()
            errors.append(float(np.linalg.norm(target - y)))
            commands.append(controller.decide(_observe(k, y, target, commands)))
            measured, _ = model.step(torch.as_tensor(commands[-1][None]))
    return np.array(errors)


def test_the_margin_holds_on_the_nonlinear_dynamic_model(arm):
    # the limit of the linearisation (with the sensor's sample age as a fractional delay) separates a converging
    # from a diverging loop on the nonlinear model for a 1 mm step: 0.7 k_max converges, 1.4 k_max diverges
    model, linear, tip0, jac, pinv, m = arm
    assert m > 1 and np.abs(linear.jacobian - jac).max() < 1e-6 * np.abs(jac).max()
    latency = _sample_age()
    k_max = integral_gain_limit(linear, pinv, m, latency=latency).k_max
    assert math.isfinite(k_max) and k_max < MAX_INTEGRAL_GAIN
    target = tip0 + np.array([1e-3, -0.5e-3, 0.5e-3])
    inverse = FixedInverse(U0, tip0, jac)
    for factor in (0.7, 1.4):
        gain = factor * k_max
        rho = spectral_radius(closed_loop_matrix(linear, pinv, m, gain, latency=latency))
        assert (rho < 1.0) == (factor < 1.0)
        # periods for the envelope rho^n to pass 1/10 (or 10), plus 5 filter windows for the transients
        steps = int(math.ceil(math.log(10.0) / abs(math.log(rho)))) + 5 * m
        e = _closed_loop(model, _controller(inverse, gain, m), target, steps)
        if factor < 1.0:
            assert e[-m:].max() < 0.1 * e[0]
        else:
            assert e[-m:].max() > e[0]


# ------------------------------------------------------------------------------------------------------------------
G = 1e-6  # [m/Pa] the static plant's gain: tip = TIP0 + G (p_1 - u0_1, p_2 - u0_2, p_3 - u0_3)
JAC = G * np.hstack([np.eye(3), np.zeros((3, 3))])
TIP0 = np.array([0.0, 0.0, 0.3])  # [m]


def test_anti_windup_holds_at_the_bound_and_recovers_at_the_closed_form_rate():
    # static plant y_(k+1) = TIP0 + J (u_k - U0); J has orthogonal rows of norm G, so J J^+ = c I with
    # c = (G s)^2 / ((G s)^2 + lambda^2) (s the pressure scale) and, off the bounds, e_(k+1) = (1 - k_i T c) e_k
    gain = 5.0  # [1/s]: k_i T = 0.5
    c = (G * PRESSURE_SCALE) ** 2 / ((G * PRESSURE_SCALE) ** 2 + DEFAULT_DAMPING**2)
    controller = _controller(FixedInverse(U0, TIP0, JAC), gain)
    far = TIP0 + np.array([G * (UPPER[0] - U0[0] + 50e3), 0.0, 0.0])  # chamber 1 would need 50 kPa above its bound
    near = TIP0 + np.array([G * 20e3, 0.0, 0.0])  # 20 kPa above U0 in chamber 1: reachable
    commands = [U0]
    y = TIP0.copy()
    for k in range(30):
        u = controller.decide(_observe(k, y, far, commands))
        commands.append(u)
        y = TIP0 + JAC @ (u - U0)
        assert (u >= LOWER).all() and (u <= UPPER).all()
        np.testing.assert_array_equal(controller.correction, u - U0)
    assert u[0] == UPPER[0]  # saturated, and the integrator did not wind beyond the bound
    assert controller.correction[0] == UPPER[0] - U0[0]
    e0 = float(np.linalg.norm(near - y))
    errors = []
    for k in range(30, 36):
        u = controller.decide(_observe(k, y, near, commands))
        commands.append(u)
        y = TIP0 + JAC @ (u - U0)
        errors.append(float(np.linalg.norm(near - y)))
    expected = e0 * (1.0 - gain * T * c) ** np.arange(1, 7)
    np.testing.assert_allclose(errors, expected, rtol=1e-9)
    assert errors[-1] < 0.05 * e0  # a few periods (a wound-up integrator would still be at the bound)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"gain": -0.1},
        {"gain": MAX_INTEGRAL_GAIN * 1.01},
        {"gain": math.nan},
        {"gain": 1.0, "filter_length": 0},
        {"gain": 1.0, "filter_length": 1.5},
        {"gain": 1.0, "filter_length": True},
        {"gain": 1.0, "filter_length": 101},
        {"gain": 1.0, "damping": -1e-3},
    ],
)
def test_config_refusals(kwargs):
    with pytest.raises(SoftarmInputError):
        IntegralConfig(**kwargs)


def test_gain_zero_is_the_feedforward_alone():
    inverse = FixedInverse(U0, TIP0, JAC)
    controller = _controller(inverse, 0.0, 3)
    alone = Feedforward("ff", inverse, SPEC, T, FeedforwardConfig(lead=0.0))
    alone.reset(ControllerStart(T, 100, U0, PAYLOAD))
    commands = [U0]
    rng = np.random.default_rng(1)
    for k in range(10):
        obs = _observe(k, TIP0 + rng.normal(0.0, 1e-3, 3), TIP0 + 0.01, commands)
        u = controller.decide(obs)
        np.testing.assert_array_equal(u, alone.decide(obs))
        commands.append(u)
    np.testing.assert_array_equal(controller.correction, np.zeros(6))


def test_the_moving_average_waits_for_a_full_window():
    m, gain = 4, 2.0
    controller = _controller(FixedInverse(U0, TIP0, JAC), gain, m)
    rng = np.random.default_rng(2)
    errors = rng.normal(0.0, 1e-3, (m + 1, 3))
    target = TIP0 + 0.01
    pinv = scaled_dls_inverse(JAC, DEFAULT_DAMPING)
    commands = [U0]
    for k in range(m - 1):
        commands.append(controller.decide(_observe(k, target - errors[k], target, commands)))
        np.testing.assert_array_equal(controller.correction, np.zeros(6))
    commands.append(controller.decide(_observe(m - 1, target - errors[m - 1], target, commands)))
    first = gain * T * pinv @ errors[:m].mean(axis=0)
    np.testing.assert_allclose(controller.correction, first, rtol=1e-12)
    controller.decide(_observe(m, target - errors[m], target, commands))  # the window slides by one
    np.testing.assert_allclose(controller.correction, first + gain * T * pinv @ errors[1:].mean(axis=0), rtol=1e-12)
