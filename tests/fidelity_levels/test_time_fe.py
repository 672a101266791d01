"""The time-domain FE plant: reductions to the static ground truth, determinism of the sensor, input checks."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fidelity_levels.time_fe import EFFECT_NAMES, Effects, TimeFEBatch, TimeFEPlant, replay
from softarm_fem.actuation import actuation_step_response
from softarm_fem.errors import SoftarmInputError
from softarm_fem.fe_model import ArmFEModel, FESettings
from softarm_fem.spec import default_arm

SPEC = default_arm()
POSE = np.array([120e3, 0.0, 0.0, 120e3, 0.0, 0.0])  # one chamber per module: a planar bend


def test_every_effect_off_is_the_static_fe_solve_at_the_command():
    plant = TimeFEPlant(SPEC, effects=Effects.none())
    plant.reset(np.zeros(6), 0.2)
    reference = ArmFEModel(SPEC)
    for u in (POSE, 0.5 * POSE, np.array([0.0, 80e3, 40e3, 0.0, 0.0, 150e3])):
        out = plant.step(u)
        # both are converged static solves of the same equations (Newton tolerance 1e-9 relative on ~0.35 m)
        assert np.allclose(out.tip, reference.solve(u, 0.2).tip, atol=1e-8)
        assert np.array_equal(out.measured, out.tip)  # no sensor effects: the controller reads the true tip
        assert np.array_equal(out.pressures, u) and np.array_equal(out.effective, u)
    assert out.time == pytest.approx(3 * SPEC.control.period)


def test_inertia_alone_settles_to_the_static_fe_within_the_decay_of_its_first_mode():
    # Without gravity the Kelvin-Voigt damping (on the bending and torsion rates) is proportional to the elastic
    # stiffness that drives the bending modes, so mode k decays with zeta_k omega_k = tau omega_k^2 / 2: the first
    # mode is the slowest. (With gravity part of the restoring stiffness is the undamped pendulum stiffness of the
    # hanging arm and payload, and the decay is slower than this.) Factor 2: modal vs Euclidean norm of the start.
    settings = FESettings(gravity=False, payload=False)
    spec = replace(SPEC, material=replace(SPEC.material, damping_ratio=0.3))  # settles in seconds, not minutes
    period = 5.0
    plant = TimeFEPlant(
        spec, settings, effects=Effects(inertia=True, lag=False, creep=False, sensing=False), control_period=period
    )
    start = plant.reset(np.zeros(6), 0.0)
    out = plant.step(POSE)
    model = ArmFEModel(spec, settings)
    static = model.solve(POSE, 0.0).tip
    omega = 2.0 * math.pi * float(model.eigenfrequencies(POSE, 0.0, count=1)[0])
    tau = plant._dynamics.tau  # type: ignore[union-attr]
    amplitude = float(np.linalg.norm(static - start))
    bound = 2.0 * amplitude * math.exp(-0.5 * tau * omega**2 * period)
    error = float(np.linalg.norm(out.tip - static))
    assert error <= bound
    assert bound < 1e-3 * amplitude  # the period is long enough for the check to mean something


def test_lag_gives_the_closed_form_chamber_pressure_after_one_period():
    plant = TimeFEPlant(SPEC, effects=Effects(inertia=False, lag=True, creep=False, sensing=False))
    plant.reset(np.zeros(6), 0.0)
    out = plant.step(POSE)
    expected = actuation_step_response(np.zeros(6), POSE, SPEC.control.period, SPEC.actuation)
    assert np.allclose(out.pressures, expected, rtol=1e-9, atol=1e-6)
    assert np.all(out.pressures[POSE > 0] < POSE[POSE > 0])  # dead time + lag: not there yet after one period


def test_same_seed_same_noisy_measurements_and_another_seed_differs():
    def run(seed: int) -> np.ndarray:
        plant = TimeFEPlant(SPEC, effects=Effects(inertia=False, lag=False, creep=False, sensing=True))
        rows = [plant.reset(np.zeros(6), 0.1, seed=seed)]
        rows += [plant.step(u).measured for u in (POSE, POSE, 0.5 * POSE)]
        return np.array(rows)

    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)
    # the noise is the sensor's: sub-millimetre about the true tip (|n| < 6 sigma per coordinate)
    plant = TimeFEPlant(SPEC, effects=Effects.none())
    plant.reset(np.zeros(6), 0.1)
    truth = plant.step(POSE).tip
    assert np.all(np.abs(a[1] - truth) < 6 * SPEC.sensing.noise)  # quasi-static: the tip is there at once


def test_batch_rows_are_independent_plants_with_independent_noise():
    batch = TimeFEBatch(SPEC, effects=Effects(inertia=False, lag=False, creep=False, sensing=True))
    measured0 = batch.reset(np.zeros((2, 6)), np.array([0.0, 0.0]))
    assert measured0.shape == (2, 3)
    measured, true = batch.step(np.stack([POSE, POSE]))
    assert np.allclose(true[0], true[1], atol=1e-9)  # same task, same physics
    assert not np.allclose(measured[0], measured[1])  # rows get their own noise (seeds spec seed + row)
    with pytest.raises(SoftarmInputError, match=r"commands must have shape \(2, 6\)"):
        batch.step(np.zeros((3, 6)))


def test_bad_inputs_are_refused_with_value_and_unit():
    plant = TimeFEPlant(SPEC, effects=Effects.none())
    with pytest.raises(RuntimeError, match="reset"):
        plant.step(POSE)
    plant.reset(np.zeros(6), 0.0)
    with pytest.raises(SoftarmInputError, match="250 kPa is outside"):
        plant.step(np.array([250e3, 0, 0, 0, 0, 0]))
    with pytest.raises(SoftarmInputError, match="control period"):
        TimeFEPlant(SPEC, control_period=0.0)
    with pytest.raises(SoftarmInputError, match="integrator step"):
        TimeFEPlant(SPEC, step_size=-1.0)
    with pytest.raises(SoftarmInputError, match="Effects.inertia"):
        Effects(inertia="yes")  # type: ignore[arg-type]
    with pytest.raises(SoftarmInputError, match="unknown effect 'gravity'"):
        Effects().without("gravity")


def test_effect_labels():
    assert Effects().label == "all" and Effects.none().label == "none"
    assert Effects().without("creep").label == "inertia+lag+sensing"
    assert Effects().on == EFFECT_NAMES


def test_replay_with_every_effect_off_is_the_static_fe_at_each_row():
    """A logged series with no dynamics: each row's tip is the static FE solve at that row's pressures."""
    spec = default_arm()
    lo, hi = spec.pressure_bounds
    p = lo + np.array([[0.1] * 6, [0.6, 0.0, 0.2, 0.0, 0.4, 0.1], [0.2, 0.5, 0.0, 0.3, 0.0, 0.0]]) * (hi - lo)
    tips = replay(spec, p, np.array([0.0, 0.3, 0.5]), 0.1, effects=Effects.none())
    model = ArmFEModel(spec)
    for i in range(3):
        np.testing.assert_allclose(tips[i], model.solve(p[i], 0.1).tip, atol=1e-9)


def test_replay_starts_at_rest_and_holds_each_command_until_its_row():
    """The first row is the static pose under its pressures; the dead time (20 ms) keeps the tip there at 10 ms."""
    spec = default_arm()
    lo, hi = spec.pressure_bounds
    p = np.vstack([lo, np.repeat((lo + 0.5 * (hi - lo) * np.array([1, 0, 0, 0, 1, 0]))[None], 2, axis=0)])
    tips = replay(spec, p, np.array([1.0, 1.01, 1.2]), 0.0)  # only time differences count
    static = ArmFEModel(spec).solve(lo, 0.0).tip
    np.testing.assert_allclose(tips[0], static, atol=1e-9)
    np.testing.assert_allclose(tips[1], static, atol=1e-7)  # still in the dead time: the arm has not been driven
    assert np.linalg.norm(tips[2] - static) > 1e-3  # 0.2 s after the step it moves


@pytest.mark.parametrize(
    ("pressures", "times", "match"),
    [
        (np.zeros((2, 6)), np.array([0.0, 0.0]), "replay times must be finite and increasing"),
        (np.zeros((2, 5)), np.array([0.0, 0.1]), r"replay needs pressures \(K, 6\)"),
    ],
)
def test_replay_refuses_bad_series(pressures, times, match):
    with pytest.raises(SoftarmInputError, match=match):
        replay(default_arm(), pressures, times, 0.0)


def test_a_step_of_its_own_duration_refuses_a_bad_one():
    plant = TimeFEPlant(default_arm(), effects=Effects.none())
    plant.reset(np.zeros(6), 0.0)
    with pytest.raises(SoftarmInputError, match="step duration -0.1 s must be a finite number > 0 s"):
        plant.step(np.zeros(6), -0.1)


def test_advancing_through_many_intervals_at_once_is_each_interval_in_turn():
    """`ArmDynamics.advance` computes every interval's reference (arcs, element lengths, node coordinates) in one
    batch; the tips are those of one interval per call, to the round-off of a batched numpy reduction (~1 ulp of
    the kinematics; a misaligned interval would be millimetres off)."""
    from softarm_fem.fe_dynamics import ArmDynamics

    spec = default_arm()
    lo, hi = spec.pressure_bounds
    u = np.linspace(0.0, 1.0, 6)[:, None] * (hi - lo) * np.array([0.8, 0.0, 0.3, 0.0, 0.6, 0.1]) + lo
    times = 0.01 * np.arange(1, 7)
    batch, single = ArmDynamics(spec), ArmDynamics(spec)
    batch.reset(lo, 0.2)
    single.reset(lo, 0.2)
    tips = batch.advance(u, times)
    for k in range(6):
        np.testing.assert_allclose(tips[k], single.step(u[k], 0.01), rtol=0.0, atol=1e-12)
