"""The verification cases in time: each passes on the model, and each tolerance fails a deliberately wrong one."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from softarm_fem import creep, default_arm, fe_dynamics
from softarm_fem.fe_dynamics import DEFAULT_TIME_STEP, ArmDynamics
from validation.studies.verification import chamber_time, dynamics, timestep

SPEC = default_arm()


def _by_name(cases):
    return {c.name: c for c in cases}


def _all_pass(cases):
    failed = [f"{c.name}: {c.computed} vs {c.reference} (tol {c.tolerance})" for c in cases if not c.passed]
    assert cases and not failed, failed


def _all_fail(cases):
    checked = [c for c in cases if c.tolerance is not None]
    assert checked and not any(c.passed for c in checked), [c.name for c in checked if c.passed]


# ------------------------------------------------------------------------------------------ the integrator
@pytest.mark.parametrize("omega_h", [0.05, 0.2, 0.6])
def test_trapezoidal_rule_has_no_numerical_damping_and_its_known_period_elongation(omega_h):
    xi, elongation = dynamics.generalized_alpha_spectrum(omega_h, 1.0)
    assert xi == pytest.approx(0.0, abs=1e-13)
    # tan(omega_bar h / 2) = omega h / 2 exactly for the trapezoidal rule
    assert elongation == pytest.approx(omega_h / (2 * math.atan(omega_h / 2)) - 1, rel=1e-9)
    assert elongation == pytest.approx(omega_h**2 / 12, rel=omega_h**2)


def test_generalized_alpha_damps_more_at_a_lower_spectral_radius_and_at_larger_steps():
    xi = {(w, r): dynamics.generalized_alpha_spectrum(w, r)[0] for w in (0.1, 0.3) for r in (0.9, 0.8, 0.5)}
    assert 0 < xi[(0.1, 0.9)] < xi[(0.1, 0.8)] < xi[(0.1, 0.5)]
    assert xi[(0.3, 0.8)] > 10 * xi[(0.1, 0.8)]  # third order in omega h


# ------------------------------------------------------------------------------------------ the cantilever
def test_cantilever_period_and_energy():
    cases = _by_name(dynamics.cantilever_energy_cases())
    _all_pass(list(cases.values()))
    assert cases["dynamics_energy_cantilever_period"].reference == pytest.approx(2 * math.pi / 1.875104**2)


def test_cantilever_period_fails_an_ei_error_of_one_percent():
    period = _by_name(dynamics.cantilever_energy_cases(ei_scale=1.01))["dynamics_energy_cantilever_period"]
    assert not period.passed
    assert period.rel_error == pytest.approx(0.005, abs=0.001)  # T ~ 1 / sqrt(EI)


def test_energy_bound_fails_the_numerical_damping_of_spectral_radius_0_8():
    """Spectral radius 0.8 at 20 steps a period removes 1.3e-3 of the energy in 5 periods, 130x the bound; and the
    measurement reads exactly what the integrator's spectrum predicts, so it sees dissipation, not noise."""
    drift = _by_name(dynamics.cantilever_energy_cases(spectral_radius=0.8))["dynamics_energy_cantilever_drift"]
    assert not drift.passed
    xi, _ = dynamics.generalized_alpha_spectrum(2 * math.pi / 20, 0.8)  # 20 steps a period
    predicted = math.expm1(-4 * math.pi * 5 * xi / math.sqrt(1 - xi * xi))
    assert drift.computed == pytest.approx(predicted, rel=0.02)


# ------------------------------------------------------------------------------------------------- the arm
@pytest.fixture(scope="module")
def arm_modes():
    return _by_name(dynamics.arm_mode_cases(SPEC))


def test_arm_free_response_matches_its_eigenfrequencies(arm_modes):
    _all_pass(list(arm_modes.values()))


def test_arm_free_response_sees_a_one_percent_stiffer_dynamic_model(arm_modes, monkeypatch):
    """EI x 1.01 in the time integration only: the hanging arm's first modes owe much of their stiffness to gravity
    and the payload, so they move by ~0.1 %, still several times the tolerance."""
    dyn = ArmDynamics(SPEC, step_size=dynamics.ARM_STEP, spectral_radius=1.0, damping=False)
    real = dyn.model._sections
    monkeypatch.setattr(dyn.model, "_sections", lambda *a, **k: [replace(s, EI=1.01 * s.EI) for s in real(*a, **k)])
    wrong = _by_name(dynamics.arm_mode_cases(SPEC, dyn))
    _all_fail(list(wrong.values()))
    for name, case in wrong.items():
        shift = case.computed - arm_modes[name].computed
        assert shift > 4 * case.tolerance


# ------------------------------------------------------------------------------------------------ damping
@pytest.fixture(scope="module")
def damping():
    return _by_name(dynamics.damping_cases(SPEC))["dynamics_damping_mode1"]


def test_damping_ratio_of_the_first_mode_is_the_spec_s(damping):
    assert damping.passed


def test_the_damping_ratio_holds_for_an_arm_with_a_tip_mass_on_a_tilted_mount():
    """The Kelvin-Voigt time constant is calibrated on the arm as built, its tip mass on: 30 g of end-effector
    mount lowers the first mode by ~3 %, which a calibration without it turned into a 5-6 % low damping ratio.
    The mount tilted by 2 mrad about y, in the plane of the decay (as an identified arm's may be): the decay is
    measured about the unloaded straight arm, which the gravity-free dynamics settle to (the statics' tip weight
    would shift the centre sideways and bias it 0.2 %)."""
    from scipy.spatial.transform import Rotation

    arm = default_arm()
    tilt = Rotation.from_rotvec([0.0, 2e-3, 0.0]).as_matrix() @ np.asarray(arm.mounting.rotation)
    mounting = replace(arm.mounting, base_rotation=tuple(tuple(float(v) for v in row) for row in tilt))
    (case, _) = dynamics.damping_cases(replace(arm, tip_mass=0.03, mounting=mounting))
    assert case.passed, case


def test_damping_case_fails_a_doubled_time_constant_and_measures_it(damping):
    """zeta_1 = tau omega_1 / 2 (x the bending share) is linear in tau: twice tau must read twice the ratio."""
    wrong = _by_name(dynamics.damping_cases(SPEC, tau_scale=2.0))["dynamics_damping_mode1"]
    assert not wrong.passed
    assert wrong.computed / damping.computed == pytest.approx(2.0, rel=0.02)


def test_damping_tolerance_is_tighter_than_a_one_percent_tau_error(damping):
    assert damping.tolerance < 0.01 * damping.reference


# ----------------------------------------------------------------------------------------------- time step
@pytest.fixture(scope="module")
def ladder_10ms():  # ~10 s
    return _by_name(timestep.timestep_cases(SPEC, default_step=0.01))


def test_time_step_convergence_is_second_order(ladder_10ms):
    assert ladder_10ms["dynamics_timestep_order"].passed
    errors = [ladder_10ms[f"dynamics_timestep_error_h={h}ms"].computed for h in (20, 10, 5)]
    assert errors[0] > errors[1] > errors[2] > 0


def test_the_10_ms_step_meets_its_tolerance_and_a_20_ms_step_would_not(ladder_10ms):
    """The deliberately wrong model of the error tolerance: a step twice too coarse. The ladder about 10 ms also
    holds the 20 ms trajectory, and second order makes its error ~4x the 10 ms one."""
    case = ladder_10ms["dynamics_timestep_default_step"]
    assert case.passed
    coarse = ladder_10ms["dynamics_timestep_error_h=20ms"].computed
    assert coarse > case.tolerance


@pytest.mark.slow
def test_a_reference_lagging_one_step_is_first_order(monkeypatch):  # ~20 s
    """The plant sets the reference to its value at the step's end, where generalized-alpha enforces the equations;
    the value at the step's start (one step late) gives an O(h) error, and the order case must see it."""
    real = fe_dynamics.ArmDynamics.advance

    def lagged(self, pressures, times):
        # the last pressure set is kept on the plant itself (keyed by id(), a freed plant's id is reused by the next)
        p = np.asarray(pressures, dtype=float)
        previous = getattr(self, "_lagged_last", self._pressures)
        self._lagged_last = p[-1]
        return real(self, np.vstack([previous[None, :], p[:-1]]), times)

    monkeypatch.setattr(fe_dynamics.ArmDynamics, "advance", lagged)
    order = _by_name(timestep.timestep_cases(SPEC, default_step=0.01, duration=1.0))["dynamics_timestep_order"]
    assert not order.passed and order.computed == pytest.approx(1.0, abs=0.2)


def test_the_ladder_in_the_tests_is_the_default_step_s():
    assert DEFAULT_TIME_STEP == 0.01  # else the fixture above checks another step than the plant's


# ------------------------------------------------------------------------------------------------- creep
def test_creep_law_against_its_closed_form_and_solve_ivp():
    _all_pass(chamber_time.creep_law_cases(SPEC))


@pytest.mark.parametrize("time_scale", [1.001, 0.999])
def test_creep_law_fails_relaxation_times_a_tenth_of_a_percent_off(time_scale):
    """A 0.1 % error in tau moves the stretch by ~1e-6, 1e5x the tolerance (the law is integrated exactly)."""
    _all_fail(chamber_time.creep_law_cases(SPEC, time_scale))


def test_creep_relaxes_to_the_static_fe():
    _all_pass([chamber_time.creep_long_time_case(SPEC)])


def test_creep_long_time_limit_fails_a_creep_driven_by_the_whole_pressure(monkeypatch):
    """Internal variables driven by g p / tau instead of (1 - G) g p / tau relax to P_e = p (1 + G^2 / (1 - G)):
    1.1 % too high, ~1 mm at the tip."""
    real = creep.creep_system

    def whole(material):
        a, b = real(material)
        return a, b / (1.0 - material.relaxing_fraction)

    monkeypatch.setattr(creep, "creep_system", whole)
    case = chamber_time.creep_long_time_case(SPEC)
    assert not case.passed and case.abs_error > 100 * case.tolerance


# ----------------------------------------------------------------------------------------------- actuation
def test_actuation_against_its_closed_form():
    cases = _by_name(chamber_time.actuation_cases(SPEC))
    _all_pass(list(cases.values()))
    assert set(cases) == {"actuation_small_step", "actuation_large_step", "actuation_closed_form"}


@pytest.mark.parametrize(
    "change", [{"dead_time": 0.0201}, {"time_constant": 0.0505}, {"max_rate": 1.01e6}], ids=lambda c: next(iter(c))
)
def test_actuation_fails_a_one_percent_error(change):
    """The small step sees the dead time and the time constant, the large one also the rate limit."""
    cases = _by_name(chamber_time.actuation_cases(SPEC, replace(SPEC.actuation, **change)))
    assert not cases["actuation_large_step"].passed
    if "max_rate" not in change:
        assert not cases["actuation_small_step"].passed


def test_actuation_closed_form_is_the_ode_s():
    t = np.linspace(0.0, 0.3, 301)
    a = SPEC.actuation
    p = chamber_time.actuation_closed_form(0.0, 150e3, t, a)
    assert np.all(p[t <= a.dead_time] == 0.0)
    ramp = (t > a.dead_time) & (t < a.dead_time + 0.1)  # (150 - R tau) kPa at R = 1 kPa/ms: 100 ms
    assert np.allclose(np.diff(p[ramp]) / np.diff(t[ramp]), a.max_rate)
    assert p[-1] == pytest.approx(150e3 - 50e3 * math.exp(-(0.3 - a.dead_time - 0.1) / a.time_constant))
