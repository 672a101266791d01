"""Tests of `softarm_fem/creep.py`: the Prony-series creep of the chamber law against closed forms (one term:
step and ramp responses) and against an independent solve_ivp integration of the internal-variable ODE."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from softarm_fem.chamber import load_ratio, stretch_from_load
from softarm_fem.creep import Creep, chamber_stretch_history, creep_step_response, creep_system
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import MaterialSpec, default_arm

MATERIAL = MaterialSpec()  # g = (0.06, 0.04), tau = (1, 20) s
ONE_TERM = MaterialSpec(prony_moduli=(0.3,), prony_times=(2.0,))
P_SCALE = 200e3  # [Pa] the default arm's pressure range


def _ramp_response(t: np.ndarray, g: float, tau: float) -> np.ndarray:
    """Response to a unit-slope ramp from 0 at t = 0, one term: the integral of the unit step response
    1 - g exp(-a t), a = (1 - g) / tau, which is t - (g / a) (1 - exp(-a t)); zero before t = 0."""
    a = (1.0 - g) / tau
    s = np.maximum(t, 0.0)
    return s - g / a * (1.0 - np.exp(-a * s))


def _ode_reference(material: MaterialSpec, p0: np.ndarray, times: np.ndarray, pressures: np.ndarray) -> np.ndarray:
    """solve_ivp of dr_i/dt = (g_i P_e - r_i) / tau_i, P_e = (1 - G) p + sum r, written from the equations (not
    from `creep_system`), with p interpolated linearly, one run per linear piece (the right side kinks there)."""
    g, tau = np.asarray(material.prony_moduli), np.asarray(material.prony_times)
    n, big_g = g.size, g.sum()
    knots = np.concatenate([[0.0], times])
    values = np.concatenate([p0[None], pressures]).reshape(knots.size, -1)
    r = (values[0][:, None] * g).ravel()  # fully relaxed: r_i = g_i p
    out = np.empty_like(values[1:])
    for k in range(times.size):
        t0, t1, v0, v1 = knots[k], knots[k + 1], values[k], values[k + 1]

        def rhs(t, y, t0=t0, t1=t1, v0=v0, v1=v1):
            p = v0 + (v1 - v0) * (t - t0) / (t1 - t0)
            ri = y.reshape(-1, n)
            pe = (1.0 - big_g) * p + ri.sum(axis=1)
            return ((g * pe[:, None] - ri) / tau).ravel()

        sol = solve_ivp(rhs, (t0, t1), r, method="DOP853", rtol=1e-13, atol=1e-9 * P_SCALE)
        assert sol.success
        r = sol.y[:, -1]
        out[k] = (1.0 - big_g) * v1 + r.reshape(-1, n).sum(axis=1)
    return out.reshape(pressures.shape)


def test_one_term_step_response_against_solve_ivp():
    g, tau, p = 0.3, 2.0, 150e3
    t = np.array([0.0, 0.5, 2.0, 10.0])
    # the ODE from r = 0 with p held: P_e = (1 - g) p + r, dr/dt = (g P_e - r) / tau
    sol = solve_ivp(
        lambda _t, r: [(g * ((1 - g) * p + r[0]) - r[0]) / tau], (0.0, 10.0), [0.0], t_eval=t, rtol=1e-13, atol=1e-9
    )
    want = (1 - g) * p + sol.y[0]
    # RK45 at rtol 1e-13 on this smooth exponential: ~1e-14 relative
    assert creep_step_response(p, t, ONE_TERM) == pytest.approx(want, rel=1e-12)
    assert creep_step_response(p, -1.0, ONE_TERM) == 0.0
    with pytest.raises(SoftarmInputError, match="prony_moduli has 2 terms; the closed-form step response"):
        creep_step_response(p, t, MATERIAL)


def test_one_term_ramp_and_hold_is_exact():
    g, tau = ONE_TERM.prony_moduli[0], ONE_TERM.prony_times[0]
    p0, p1, h = 20e3, 180e3, 3.0
    creep = Creep(ONE_TERM, 1)
    creep.reset(np.full((1, 6), p0))
    # one step over the whole 3 s ramp, then the hold in a few unequal steps: exact, not step-size dependent
    times = np.array([h, 3.5, 7.0, 30.0])
    pressures = np.full((4, 1, 6), p1)
    got = creep.advance(times, pressures)[:, 0, 0]
    slope = (p1 - p0) / h
    want = p0 + slope * (_ramp_response(times, g, tau) - _ramp_response(times - h, g, tau))
    assert got == pytest.approx(want, rel=1e-13)  # one matrix exponential per step: round-off only


def test_a_short_ramp_is_the_step_response():
    # a ramp of h = 1 ns lags the step by h/2: the difference is h/2 dP_e/dt <= h/2 g a p (a = (1 - g) / tau), at
    # most 7.5e-11 of P_e >= (1 - g) p
    creep = Creep(ONE_TERM, 1)
    creep.advance(np.array([1e-9]), np.full((1, 1, 6), 100e3))
    t = np.array([0.1, 1.0, 5.0])
    got = creep.advance(t + 1e-9, np.full((3, 1, 6), 100e3))[:, 0, 0]
    assert got == pytest.approx(creep_step_response(100e3, t, ONE_TERM), rel=2e-10)


@pytest.mark.parametrize("material", [MATERIAL, MaterialSpec(prony_moduli=(0.2, 0.1, 0.3), prony_times=(0.5, 3, 40))])
def test_multi_term_piecewise_linear_history_against_solve_ivp(material):
    rng = np.random.default_rng(5)
    p0 = rng.uniform(0.0, P_SCALE, (2, 6))
    times = np.cumsum(rng.uniform(0.05, 4.0, 25))
    pressures = rng.uniform(0.0, P_SCALE, (25, 2, 6))
    creep = Creep(material, 2)
    creep.reset(p0)
    got = np.concatenate([creep.advance(times[:10], pressures[:10]), creep.advance(times[10:], pressures[10:])])
    want = _ode_reference(material, p0, times, pressures)
    # DOP853 at rtol 1e-13 leaves ~6e-11 of the pressure range; g_i x 1.001 moves P_e by 5e-5 of it
    assert np.abs(got - want).max() < 3e-10 * P_SCALE


def test_the_long_time_limit_is_the_relaxed_law():
    creep = Creep(MATERIAL, 1)
    creep.advance(np.array([1e-3]), np.full((1, 1, 6), 120e3))
    a, _ = creep_system(MATERIAL)
    slowest = np.abs(np.linalg.eigvals(a).real).min()  # [1/s] the slowest mode of the creep
    after = creep.advance(np.array([40.0 / slowest]), np.full((1, 1, 6), 120e3))
    assert after == pytest.approx(np.full((1, 1, 6), 120e3), rel=1e-12)  # exp(-40) ~ 4e-18


def test_the_instantaneous_response_is_stiffer():
    # a ramp over h: during it |dr_i/dt| <= 2 g_i p / tau_i, so P_e(h) = (1 - G) p within 2 h p sum(g_i / tau_i)
    h, p = 1e-6, 150e3
    creep = Creep(MATERIAL, 1)
    got = creep.advance(np.array([h]), np.full((1, 1, 6), p))
    bound = 2.0 * h * p * sum(g / tau for g, tau in zip(MATERIAL.prony_moduli, MATERIAL.prony_times, strict=True))
    assert np.abs(got - (1.0 - MATERIAL.relaxing_fraction) * p).max() <= bound


def test_the_stretch_creeps_monotonically_at_constant_pressure():
    spec = default_arm()
    creep = Creep(spec.material, 1)
    p = np.linspace(20e3, 200e3, 6)[None, :]
    first = creep.advance(np.array([1e-6]), p[None])  # within ~1e-7 of the step response (see above)
    times = np.geomspace(1e-3, 500.0, 200)
    lam = chamber_stretch_history(np.concatenate([first, creep.advance(times, np.broadcast_to(p, (200, 1, 6)))]), spec)
    relaxed = stretch_from_load(p * load_ratio(spec))
    instantaneous = stretch_from_load((1.0 - spec.material.relaxing_fraction) * p * load_ratio(spec))
    assert (np.diff(lam, axis=0) > 0.0).all()
    assert (lam < relaxed).all() and lam[0] == pytest.approx(instantaneous, rel=1e-6)
    assert lam[-1] == pytest.approx(relaxed, rel=1e-10)  # the slowest mode, 0.048 /s, is down to exp(-24) = 4e-11


def test_elastic_modes():
    p = np.random.default_rng(6).uniform(0.0, P_SCALE, (3, 2, 6))
    times = np.array([0.1, 0.2, 5.0])
    for creep in (
        Creep(MATERIAL, 2, enabled=False),
        Creep(dataclasses.replace(MATERIAL, prony_moduli=(), prony_times=()), 2),
    ):
        assert not creep.enabled
        assert (creep.advance(times, p) == p).all() and (creep.effective == p[-1]).all()


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_effective_pressure_stays_within_the_pressure_history(seed):
    rng = np.random.default_rng(seed)
    material = MaterialSpec(prony_moduli=tuple(rng.uniform(0.0, 0.3, 3)), prony_times=tuple(rng.uniform(0.1, 50, 3)))
    creep = Creep(material, 1)
    p0 = rng.uniform(0.0, P_SCALE, (1, 6))
    creep.reset(p0)
    pressures = rng.uniform(0.0, P_SCALE, (30, 1, 6))
    pe = creep.advance(np.cumsum(rng.uniform(1e-3, 10.0, 30)), pressures)
    history = np.concatenate([p0[None], pressures])
    lo, hi = history.min(axis=0), history.max(axis=0)
    assert (pe >= lo - 1e-9 * P_SCALE).all() and (pe <= hi + 1e-9 * P_SCALE).all()


def test_misuse_is_refused():
    creep = Creep(MATERIAL, 2)
    with pytest.raises(SoftarmInputError, match=r"chamber pressures must have shape \(1, 2, 6\) \[Pa\]"):
        creep.advance(np.array([1.0]), np.zeros((1, 6)))
    with pytest.raises(SoftarmInputError, match="times must increase strictly, starting after the current time 0"):
        creep.advance(np.array([0.0]), np.zeros((1, 2, 6)))
