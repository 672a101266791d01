"""Tests for `controllers.margins`: the integral controller's gain limit against closed forms (first-order plant,
moving averages of 1 and 2, a fractional-delay latency), its phase margin against python-control, and the closed
loop of an identified arm simulated from the controller's equations."""

from __future__ import annotations

import math
from collections import deque

import control
import numpy as np
import pytest
import torch

from controllers.linear_model import LinearArm, first_mode, identify_linear_arm
from controllers.margins import (
    choose_integral_gain,
    closed_loop_matrix,
    damped_pinv,
    filter_length_for,
    integral_gain_limit,
    margins_at,
    spectral_radius,
)
from fidelity_levels.reduced import ReducedModel
from fidelity_levels.reduced_time import ModalLaw, ReducedTimeModel
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import default_arm

T = 0.1  # [s]
SELECT = np.hstack([np.eye(3), np.zeros((3, 3))])  # J: the first three chambers' coordinates, J J^T = I


def _first_order(a: float) -> LinearArm:
    """q_(k+1) = a q_k + (1 - a) u_k per chamber, tip = J q."""
    eye = np.eye(6)
    return LinearArm(T, a * eye, (1.0 - a) * eye, eye, np.zeros(6), 0.0, np.zeros(3), SELECT)


@pytest.mark.parametrize("a", [0.0, 0.5, 0.8, 0.95])
def test_moving_average_of_one_meets_the_closed_form(a):
    # x_(k+1) = a x_k + (1 - a) d_k, d_k = d_(k-1) - g x_k (g = k_i T): (z - a)(z - 1) + g (1 - a) z = 0, i.e.
    # z^2 - (1 + a - g (1 - a)) z + a. Jury: P(1) = g (1 - a) > 0, |a| < 1, and P(-1) = 2 (1 + a) - g (1 - a) > 0:
    # the loop leaves the unit disc at z = -1 for g = 2 (1 + a) / (1 - a)
    limit = integral_gain_limit(_first_order(a), SELECT.T, 1)
    assert limit.k_max == pytest.approx(2.0 * (1.0 + a) / ((1.0 - a) * T), rel=1e-6)
    assert spectral_radius(closed_loop_matrix(_first_order(a), SELECT.T, 1, limit.k_max)) == pytest.approx(1.0)


@pytest.mark.parametrize("a", [0.3, 0.8])
def test_moving_average_of_two_meets_the_closed_form(a):
    # ebar = (e_k + e_(k-1)) / 2: (z - a)(z - 1) + c (z + 1) = 0, c = g (1 - a) / 2, i.e. z^2 - (1 + a - c) z + a + c;
    # P(-1) = 2 (1 + a) > 0 always, so the limit is the complex pair's |z|^2 = a + c = 1: g = 2, whatever a
    assert integral_gain_limit(_first_order(a), SELECT.T, 2).k_max == pytest.approx(2.0 / T, rel=1e-6)


def test_a_latency_is_a_fractional_delay_and_meets_the_closed_form():
    # measured_k = (1 - f) y_k + f y_(k-1): z^2 - (1 + a - c (1 - f)) z + a + c f = 0 (c = g (1 - a)); the limit is the
    # smaller of |a + c f| = 1 and P(-1) = 2 (1 + a) - c (1 - 2 f) = 0
    a, latency = 0.8, 0.01
    f = latency / T
    c = min((1.0 - a) / f, 2.0 * (1.0 + a) / (1.0 - 2.0 * f))
    limit = integral_gain_limit(_first_order(a), SELECT.T, 1, latency=latency)
    assert limit.k_max == pytest.approx(c / ((1.0 - a) * T), rel=1e-6)
    assert limit.k_max < integral_gain_limit(_first_order(a), SELECT.T, 1).k_max


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # python-control evaluates the integrator's pole at z = 1
@pytest.mark.parametrize("m", [1, 2, 5])
def test_margins_equal_python_controls_on_the_decoupled_loop(m):
    # J Jp = I and a diagonal plant: the three characteristic loci are one SISO loop
    # l(z) = (1 - a) / (z - a) * g F(z) z / (z - 1), F the moving average
    a = 0.8
    limit = integral_gain_limit(_first_order(a), SELECT.T, m)
    g = limit.gain * T
    z = control.tf([1.0, 0.0], [1.0], T)
    average = sum((z ** (-j) for j in range(1, m)), control.tf([1.0], [1.0], T)) / m
    gm, pm, _, _, wgc, _ = control.stability_margins((1.0 - a) / (z - a) * g * average * z / (z - 1.0))
    assert limit.phase_margin == pytest.approx(pm, abs=1e-6)
    assert limit.crossover == pytest.approx(wgc / (2.0 * math.pi), rel=1e-6)
    assert limit.gain_margin == pytest.approx(2.0)
    if math.isfinite(gm):  # python-control does not report a crossing at the Nyquist frequency itself (M = 1)
        assert gm == pytest.approx(limit.gain_margin, rel=1e-6)


def test_choose_integral_gain_divides_and_refuses():
    limit = integral_gain_limit(_first_order(0.5), SELECT.T, 1)
    assert choose_integral_gain(limit, 3.0) == pytest.approx(limit.k_max / 3.0)
    for bad in (1.0, 0.5, math.nan, math.inf):
        with pytest.raises(SoftarmInputError, match="gain_margin"):
            choose_integral_gain(limit, bad)


def test_refusals():
    arm = _first_order(0.5)
    with pytest.raises(SoftarmInputError, match="pinv"):
        integral_gain_limit(arm, SELECT, 1)
    with pytest.raises(SoftarmInputError, match="filter_length"):
        integral_gain_limit(arm, SELECT.T, 0)
    with pytest.raises(SoftarmInputError, match="latency"):
        integral_gain_limit(arm, SELECT.T, 1, latency=0.2)
    with pytest.raises(SoftarmInputError, match="not positive"):
        integral_gain_limit(arm, -SELECT.T, 1)  # positive feedback
    with pytest.raises(SoftarmInputError, match="unstable itself"):
        integral_gain_limit(_first_order(1.0), SELECT.T, 1)


# ------------------------------------------------------------------------------------------------------------------
SPEC = default_arm()
U0 = np.array([60e3, 20e3, 20e3, 50e3, 30e3, 20e3])  # [Pa]
PAYLOAD = 0.2  # [kg]


@pytest.fixture(scope="module")
def identified() -> tuple[LinearArm, np.ndarray, int]:
    law = ModalLaw(float(SPEC.pressure_bounds[1].max()), modes=2)
    with torch.no_grad():
        law.eig[:, 0] = torch.tensor([math.log(1.2), math.log(1.4)], dtype=torch.float64)
        law.damping[:, 0] = math.log(2 * 0.05 / (2 * math.pi * 1.3))
    model = ReducedTimeModel(ReducedModel(SPEC), law)
    linear = identify_linear_arm(model, U0, PAYLOAD, record=20.0)
    omega, _ = first_mode(model, U0, PAYLOAD)
    m = filter_length_for(float(omega.min()) / (2.0 * math.pi), linear.period)
    return linear, damped_pinv(linear.jacobian, 0.01), m


def _simulate(linear: LinearArm, pinv: np.ndarray, m: int, gain: float, steps: int) -> np.ndarray:
    """Tip errors (steps, 3) [m] of the controller's equations on the linear arm, a 5 mm step of the target."""
    target = linear.tip0 + np.array([5e-3, -3e-3, 2e-3])
    x, delta = np.zeros(linear.order), np.zeros(6)
    errors: deque[np.ndarray] = deque([np.zeros(3)] * m, maxlen=m)
    out = []
    for _ in range(steps):
        e = target - (linear.tip0 + linear.jacobian @ linear.c @ x)
        errors.append(e)
        delta = delta + gain * linear.period * pinv @ (sum(errors) / m)
        x = linear.a @ x + linear.b @ delta  # u_k - u0 = delta_k (u_ff = u0)
        out.append(e)
    return np.array(out)


def test_the_identified_arms_loop_converges_below_k_max_and_diverges_above(identified):
    linear, pinv, m = identified
    limit = integral_gain_limit(linear, pinv, m)
    assert math.isfinite(limit.k_max) and m > 1
    for factor in (0.9, 1.1):
        gain = factor * limit.k_max
        rho = spectral_radius(closed_loop_matrix(linear, pinv, m, gain))
        assert (rho < 1.0) == (factor < 1.0)
        # enough steps for rho^steps to pass 1e-6 (or 1e6): the error's envelope follows it
        steps = int(math.ceil(math.log(1e6) / abs(math.log(rho)))) + 200
        e = np.linalg.norm(_simulate(linear, pinv, m, gain, steps), axis=1)
        late, early = float(e[-50:].max()), float(e[:50].max())
        assert (late < 1e-3 * early) if factor < 1.0 else (late > 1e3 * early)


def test_the_closed_loop_matrix_is_the_controllers_equations(identified):
    # the matrix propagates the controller's equations (written out in `_simulate`) to round-off
    linear, pinv, m = identified
    gain = 0.5 * integral_gain_limit(linear, pinv, m).k_max
    steps = 80
    e_sim = _simulate(linear, pinv, m, gain, steps)
    # the matrix's loop driven by the target r: r enters e_k, hence w_k (through k_i T / M), x_(k+1) (through B Jp) and
    # the first delayed error; r is held as 3 constant states
    acl = closed_loop_matrix(linear, pinv, m, gain)
    n = linear.order
    r = np.array([5e-3, -3e-3, 2e-3])
    size = acl.shape[0]
    aug = np.zeros((size + 3, size + 3))
    aug[:size, :size] = acl
    aug[size:, size:] = np.eye(3)
    s = gain * linear.period / m
    drive = np.zeros((size, 3))
    drive[n : n + 3] = s * np.eye(3)
    drive[:n] = linear.b @ pinv @ drive[n : n + 3]
    if m > 1:
        drive[n + 3 : n + 6] = np.eye(3)
    aug[:size, size:] = drive
    z = np.concatenate([np.zeros(size), r])
    for k in range(steps):
        e = r - linear.jacobian @ linear.c @ z[:n]
        np.testing.assert_allclose(e, e_sim[k], rtol=0, atol=1e-12)
        z = aug @ z


def test_margins_at_reports_the_gain_asked(identified):
    linear, pinv, m = identified
    limit = integral_gain_limit(linear, pinv, m)
    at = margins_at(linear, pinv, m, 0.25 * limit.k_max, k_max=limit.k_max)
    assert at.gain_margin == pytest.approx(4.0)
    assert at.spectral_radius < 1.0 and at.phase_margin > limit.phase_margin > 0.0
