"""Tests for `controllers.kalman`: the disturbance estimate converges to a constant output offset, the state estimate
of an exact noiseless model tracks the true state, the covariance stays symmetric positive definite, config ranges."""

from __future__ import annotations

import re

import numpy as np
import pytest
import scipy.linalg

from controllers.kalman import KalmanConfig, TipKalmanFilter
from controllers.linear_model import LinearArm
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import default_arm

SPEC = default_arm()
# a plausible tip Jacobian (3, 6) [m/Pa]: ~1 mm per kPa, rank 3 (the two modules' chambers at 0/120/240 degrees)
JACOBIAN = 1e-6 * np.array(
    [
        [1.0, -0.5, -0.5, 1.5, -0.75, -0.75],
        [0.0, 0.87, -0.87, 0.0, 1.3, -1.3],
        [-0.3, -0.3, -0.3, -0.4, -0.4, -0.4],
    ]
)


def modal_arm(
    freq: float = 1.5, zeta: float = 0.2, period: float = 0.1, u0: float = 50e3, jacobian: np.ndarray = JACOBIAN
) -> LinearArm:
    """A `LinearArm` of six uncoupled damped oscillators, q'' + 2 zeta w q' + w^2 (q - u) = 0 (w = 2 pi freq [Hz]),
    state (q - u0 [Pa], q' [Pa/s]), discretised exactly under a zero-order hold at `period` [s]; unit DC gain."""
    w = 2 * np.pi * freq
    eye, zero = np.eye(6), np.zeros((6, 6))
    ac = np.block([[zero, eye], [-(w**2) * eye, -2 * zeta * w * eye]])
    bc = np.vstack([zero, w**2 * eye])
    aug = np.zeros((18, 18))
    aug[:12, :12], aug[:12, 12:] = ac, bc
    e = scipy.linalg.expm(aug * period)
    return LinearArm(
        period=period,
        a=e[:12, :12],
        b=e[:12, 12:],
        c=np.hstack([eye, zero]),
        u0=np.full(6, u0),
        payload=0.0,
        tip0=np.array([0.0, 0.0, -0.3]),
        jacobian=np.array(jacobian, dtype=float),
    )


def plant_tip(arm: LinearArm, x: np.ndarray) -> np.ndarray:
    """The linear arm's tip (3,) [m] at state x: tip0 + J C x."""
    return arm.tip0 + arm.jacobian @ (arm.c @ x)


def commands(rng: np.random.Generator, steps: int, hold: int = 10) -> np.ndarray:
    """Piecewise-constant commands (steps, 6) [Pa] in 30 .. 70 kPa, a new one every `hold` steps."""
    return np.repeat(rng.uniform(30e3, 70e3, (steps // hold + 1, 6)), hold, axis=0)[:steps]


@pytest.mark.parametrize("disturbance_noise", [KalmanConfig().disturbance_noise, 0.0])
def test_disturbance_estimate_converges_to_a_constant_output_offset(disturbance_noise):
    arm = modal_arm()
    kf = TipKalmanFilter(arm, SPEC, KalmanConfig(disturbance_noise=disturbance_noise))
    rng = np.random.default_rng(3)
    offset = np.array([3.0e-3, -2.0e-3, 1.5e-3])  # [m] the constant output disturbance of the plant
    x = np.zeros(arm.order)
    kf.reset()
    for u in commands(rng, 400):
        measured = plant_tip(arm, x) + offset + rng.normal(0.0, SPEC.sensing.noise, 3)
        kf.update(measured, arm.u0, arm.tip0, arm.jacobian)
        kf.predict(u)
        x = arm.a @ x + arm.b @ (u - arm.u0)
    # the filter's own posterior std bounds the error: the plant is the filter's model with a constant d and no
    # process noise (zero increments of its random walks), so the error is within the model's N(0, P): 4 sigma per
    # coordinate. With a random walk on d, sigma settles near sqrt(sigma_v sigma_d sqrt(T)) ~ 1e-4 m; with a
    # constant d it shrinks like sigma_v / sqrt(k) ~ 1e-5 m
    sigma = kf.disturbance_std()
    assert np.all(4.0 * sigma < 0.5 * np.abs(offset).min())  # the bound is informative: far below the offset
    np.testing.assert_array_less(np.abs(kf.disturbance - offset), 4.0 * sigma)


def test_state_estimate_of_an_exact_noiseless_model_tracks_the_true_state():
    arm = modal_arm()
    kf = TipKalmanFilter(arm, SPEC)
    rng = np.random.default_rng(4)
    x = np.concatenate([rng.uniform(-10e3, 10e3, 6), rng.uniform(-20e3, 20e3, 6)])  # [Pa, Pa/s] unknown start
    kf.reset()  # the estimate starts at rest at u0: an initial error of ~1e4 Pa
    first_error = np.abs(kf.state - x).max()
    for u in commands(rng, 300):
        kf.update(plant_tip(arm, x), arm.u0, arm.tip0, arm.jacobian)
        kf.predict(u)
        x = arm.a @ x + arm.b @ (u - arm.u0)
    # the pose directions that J does not see are unobservable and their error decays at the plant's own rate,
    # |eig A| = exp(-zeta w T) = 0.83 per step: 1e4 Pa x 0.83^300 ~ 1e-20 Pa; the observed ones decay faster. What
    # is left is float round-off on ~1e5 Pa numbers (~1e-10 Pa), far below 1e-6 Pa
    assert first_error > 1e3
    np.testing.assert_allclose(kf.state, x, rtol=0.0, atol=1e-6)
    np.testing.assert_allclose(kf.disturbance, 0.0, rtol=0.0, atol=1e-12)  # 1e-6 Pa x |J| ~ 1e-12 m


@pytest.mark.parametrize("disturbance_noise", [1e-4, 0.0])
def test_covariance_stays_symmetric_positive_definite_with_a_time_varying_output_map(disturbance_noise):
    arm = modal_arm()
    kf = TipKalmanFilter(arm, SPEC, KalmanConfig(disturbance_noise=disturbance_noise))
    rng = np.random.default_rng(5)
    kf.reset()
    for u in commands(rng, 500):
        jac = JACOBIAN * rng.uniform(0.5, 1.5, (3, 6))  # the output map of a moving reference
        q_ref = rng.uniform(0.0, 100e3, 6)
        kf.update(rng.normal(0.0, 0.01, 3), q_ref, rng.normal(0.0, 0.1, 3), jac)
        assert_symmetric_positive_definite(kf.covariance)
        kf.predict(u)
        assert_symmetric_positive_definite(kf.covariance)


def assert_symmetric_positive_definite(p: np.ndarray) -> None:
    """P exactly symmetric and positive definite. Its entries span ~1e-10 (d in m^2) to ~1e9 (velocities in
    (Pa/s)^2), so definiteness is judged on the correlation matrix D^-1/2 P D^-1/2 (the same signature as P), whose
    eigenvalues carry no unit spread."""
    np.testing.assert_array_equal(p, p.T)
    scale = 1.0 / np.sqrt(np.diag(p))
    corr = p * scale[:, None] * scale[None, :]
    assert np.linalg.eigvalsh(corr).min() > 0.0


def test_measurement_std_defaults_to_the_arm_sensor_noise():
    arm = modal_arm()
    assert TipKalmanFilter(arm, SPEC).measurement_std == SPEC.sensing.noise
    assert TipKalmanFilter(arm, SPEC, KalmanConfig(measurement_noise=1e-3)).measurement_std == 1e-3


def test_rest_state_is_the_fixed_point_of_the_model():
    arm = modal_arm()
    kf = TipKalmanFilter(arm, SPEC)
    u = np.linspace(20e3, 80e3, 6)
    x = kf.rest_state(u)
    np.testing.assert_allclose(arm.a @ x + arm.b @ (u - arm.u0), x, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(arm.c @ x, u - arm.u0, rtol=0.0, atol=1e-9)  # unit DC gain of the oscillators


@pytest.mark.parametrize(
    ("field", "value", "unit"),
    [
        ("measurement_noise", -1e-3, "[m]"),
        ("pose_noise", 0.0, "[Pa/sqrt(s)]"),
        ("disturbance_noise", float("nan"), "[m/sqrt(s)]"),
        ("state_floor", 2.0, "[-]"),
        ("initial_pose_std", 0.0, "[Pa]"),
        ("initial_disturbance_std", -1.0, "[m]"),
    ],
)
def test_config_out_of_range_is_refused_naming_value_unit_and_range(field, value, unit):
    with pytest.raises(SoftarmInputError, match=re.escape(f"KalmanConfig.{field} {value!r} {unit} is outside [")):
        KalmanConfig(**{field: value})
