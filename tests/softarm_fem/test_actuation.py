"""Tests of `softarm_fem/actuation.py`: the valve + tube model against its closed form written out by hand and
against an independent integration of dp/dt = clip((u(t - T_d) - p) / tau, -R, R) with scipy's solve_ivp."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from softarm_fem.actuation import Actuation, actuation_step_response
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec_time import ActuationSpec

SPEC = ActuationSpec()  # tau = 50 ms, R = 1 MPa/s, T_d = 20 ms: R tau = 50 kPa
P_SCALE = 200e3  # [Pa] the default arm's pressure range


def test_step_response_written_out_by_hand():
    tau, td = SPEC.time_constant, SPEC.dead_time
    assert SPEC.max_rate * tau == pytest.approx(50e3)  # the numbers below are for R tau = 50 kPa
    # a 200 kPa step: held for T_d, ramps at R until 50 kPa (= R tau) short of the command, i.e. for 0.15 s, then
    # decays as exp(-t / tau)
    t = np.array([0.0, 0.019, td, td + 0.1, td + 0.15, td + 0.15 + tau, td + 0.15 + 3 * tau])
    want = [0.0, 0.0, 0.0, 100e3, 150e3, 200e3 - 50e3 / math.e, 200e3 - 50e3 * math.exp(-3.0)]
    assert actuation_step_response(0.0, 200e3, t, SPEC) == pytest.approx(want, rel=1e-14, abs=1e-9)  # round-off
    # a 10 kPa step down never reaches the rate limit (|e| / tau = 200 kPa/s < R): a pure first-order lag
    s = np.array([0.03, 0.1, 0.5])
    want_small = 90e3 + 10e3 * np.exp(-(s - td) / tau)
    assert actuation_step_response(100e3, 90e3, s, SPEC) == pytest.approx(want_small, rel=1e-14)
    # and a large step down mirrors the step up
    assert actuation_step_response(200e3, 0.0, t, SPEC) == pytest.approx(200e3 - np.asarray(want), rel=1e-14, abs=1e-9)


def test_step_response_broadcasts_over_arms_chambers_and_times():
    p0 = np.linspace(0.0, 200e3, 6)[None, :]
    u = np.full((3, 1), 80e3)
    t = np.linspace(0.0, 0.5, 4)[:, None, None]
    p = actuation_step_response(p0, u, t, SPEC)
    assert p.shape == (4, 3, 6)
    assert p[0] == pytest.approx(np.broadcast_to(p0, (3, 6)))


def test_the_class_reproduces_the_step_response():
    rng = np.random.default_rng(1)
    p0, u = rng.uniform(0.0, P_SCALE, (2, 3, 6))
    act = Actuation(SPEC, 3)
    act.reset(p0)
    act.command(0.0, u)
    times = np.sort(rng.uniform(0.0, 0.6, 40))
    # the class integrates piece by piece (sample to sample); the composition of 40 pieces must match the one-piece
    # closed form to round-off (observed 7e-16)
    got = np.concatenate([act.advance(times[:15]), act.advance(times[15:])])
    assert got == pytest.approx(actuation_step_response(p0, u, times[:, None, None], SPEC), rel=1e-13, abs=1e-9)
    assert act.time == times[-1] and act.pressures == pytest.approx(got[-1])


def _command_sequence(rng: np.random.Generator, batch: int, n: int) -> list[tuple[float, np.ndarray]]:
    times = np.cumsum(rng.uniform(0.01, 0.12, n))
    return [(float(t), rng.uniform(0.0, P_SCALE, (batch, 6))) for t in times]


def _ode_reference(spec: ActuationSpec, p0: np.ndarray, commands, times: np.ndarray) -> np.ndarray:
    """solve_ivp of the ODE per chamber, restarted where the right side is not smooth: where the delayed command
    jumps, and where the clip lets go (an event at |w - p| = R tau), so that the error estimate stays valid."""
    tau, rate = spec.time_constant, spec.max_rate
    pieces = [(0.0, p0.ravel())] + [(t + spec.dead_time, u.ravel()) for t, u in commands]
    out = np.empty((times.size, p0.size))

    def run(t: float, end: float, y: float, w: float, until_kink: bool) -> tuple[float, float]:
        def kink(_t, p):
            return abs(w - p[0]) - rate * tau

        kink.terminal = True
        # on the rate limit the right side is the constant +-R (|w - p| > R tau saturates the clip); integrating the
        # clip itself across the kink would let one step straddle it, and the step's error estimate is then invalid
        ramp = np.sign(w - y) * rate
        sol = solve_ivp(
            (lambda _t, p: np.full_like(p, ramp))
            if until_kink
            else (lambda _t, p: np.clip((w - p) / tau, -rate, rate)),
            (t, end),
            [y],
            method="DOP853",
            dense_output=True,
            events=kink if until_kink else None,
            rtol=1e-13,
            atol=1e-8,
        )
        assert sol.success
        # stop at the located event itself (its own root solve), not at the last accepted step's end
        hit = until_kink and sol.t_events is not None and sol.t_events[0].size > 0
        stop = float(sol.t_events[0][0]) if hit else float(sol.t[-1])
        inside = (times > t) & (times <= stop)
        if inside.any():
            out[inside, c] = sol.sol(times[inside])[0]
        return stop, float(sol.y_events[0][0, 0]) if hit else float(sol.y[0, -1])

    for c in range(p0.size):
        y = float(p0.ravel()[c])
        for j, (start, target) in enumerate(pieces):
            end = pieces[j + 1][0] if j + 1 < len(pieces) else float(times[-1])
            t, w = start, float(target[c])
            if t < end and abs(w - y) > rate * tau:  # on the rate limit until |w - p| = R tau, then never again
                t, y = run(t, end, y, w, until_kink=True)
            if t < end:
                t, y = run(t, end, y, w, until_kink=False)
    return out.reshape(times.size, *p0.shape)


@pytest.mark.parametrize("spec", [SPEC, ActuationSpec(time_constant=0.2, max_rate=3e5, dead_time=0.0)])
def test_a_random_command_sequence_matches_solve_ivp(spec):
    rng = np.random.default_rng(2)
    p0 = rng.uniform(0.0, P_SCALE, (2, 6))
    commands = _command_sequence(rng, 2, 12)
    times = np.sort(rng.uniform(0.0, commands[-1][0] + 0.3, 80))
    act = Actuation(spec, 2)
    act.reset(p0)
    got, start = [], 0
    for t_c, u in commands:  # the control loop: advance to the command time, then command
        stop = int(np.searchsorted(times, t_c, side="right"))
        if stop > start:
            got.append(act.advance(times[start:stop]))
        start = stop
        act.command(t_c, u)
    got.append(act.advance(times[start:]))
    want = _ode_reference(spec, p0, commands, times)
    # DOP853 at rtol 1e-13 on smooth pieces reaches ~5e-7 Pa (2.5e-12 of the 200 kPa range) over these ~1.5 s; a
    # model without dead time or without the rate limit is off by kPa
    assert np.abs(np.concatenate(got) - want).max() < 1e-11 * P_SCALE


def test_dead_time_delays_exactly():
    rng = np.random.default_rng(3)
    p0 = rng.uniform(0.0, P_SCALE, (1, 6))
    commands = _command_sequence(rng, 1, 8)
    times = np.linspace(0.01, commands[-1][0] + 0.5, 200)
    delayed, prompt = Actuation(SPEC, 1), Actuation(ActuationSpec(dead_time=0.0), 1)
    for act in (delayed, prompt):
        act.reset(p0)
        for t_c, u in commands:
            act.command(t_c, u)
    # commands may be scheduled ahead: a command at t acts on the chamber from t + T_d (equal up to the round-off
    # of the shifted times, ~1e-16 s x R)
    assert delayed.advance(times + SPEC.dead_time) == pytest.approx(prompt.advance(times), rel=1e-12, abs=1e-9)


def test_the_rate_limit_is_never_exceeded_and_is_reached():
    rng = np.random.default_rng(4)
    act = Actuation(SPEC, 4)
    act.reset(np.zeros((4, 6)))
    for t_c, u in _command_sequence(rng, 4, 10):
        act.command(t_c, u)
    times = np.linspace(1e-4, 1.5, 15000)
    p = act.advance(times)
    rates = np.abs(np.diff(p, axis=0)) / np.diff(times)[:, None, None]
    assert rates.max() <= SPEC.max_rate * (1.0 + 1e-9)
    assert rates.max() > 0.99 * SPEC.max_rate  # 200 kPa steps are far beyond R tau = 50 kPa: the limit is active


def test_zero_time_constant_is_a_pure_ramp():
    spec = ActuationSpec(time_constant=0.0, max_rate=1e6, dead_time=0.01)
    t = np.array([0.005, 0.01, 0.06, 0.11, 0.2])
    # ramps at 1 MPa/s from the end of the dead time and stops exactly at the 100 kPa command after 0.1 s
    assert actuation_step_response(0.0, 100e3, t, spec) == pytest.approx([0.0, 0.0, 50e3, 100e3, 100e3], rel=1e-12)
    act = Actuation(spec, 1)
    act.command(0.0, np.full((1, 6), 100e3))
    assert act.advance(t)[:, 0, 0] == pytest.approx([0.0, 0.0, 50e3, 100e3, 100e3], rel=1e-12)


def test_ideal_actuation_follows_the_command_at_once():
    act = Actuation(SPEC, 2, ideal=True)
    first, second = np.full((2, 6), 50e3), np.full((2, 6), 150e3)
    act.command(0.0, first)
    assert act.pressures == pytest.approx(first) and act.delay == 0.0
    act.command(0.1, second)
    p = act.advance(np.array([0.05, 0.0999, 0.1, 0.3]))
    assert p[:, 0, 0] == pytest.approx([50e3, 50e3, 150e3, 150e3], rel=0, abs=0)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([0.0, 0.01, 0.2]))
def test_the_chamber_stays_between_the_commands_it_has_seen(seed, tau):
    rng = np.random.default_rng(seed)
    spec = ActuationSpec(time_constant=tau)
    act = Actuation(spec, 1)
    p0 = rng.uniform(0.0, P_SCALE, (1, 6))
    act.reset(p0)
    commands = _command_sequence(rng, 1, 5)
    for t_c, u in commands:
        act.command(t_c, u)
    p = act.advance(np.linspace(0.001, commands[-1][0] + 0.2, 300))
    seen = np.stack([p0] + [u for _, u in commands])
    assert (p >= seen.min(axis=0) - 1e-9).all() and (p <= seen.max(axis=0) + 1e-9).all()


def test_misuse_is_refused():
    act = Actuation(SPEC, 2)
    act.advance(np.array([0.1]))
    with pytest.raises(SoftarmInputError, match=r"command time 0.05 s is before the current time 0.1 s"):
        act.command(0.05, np.zeros((2, 6)))
    with pytest.raises(SoftarmInputError, match=r"commanded pressures must have shape \(2, 6\) \[Pa\], got \(6,\)"):
        act.command(0.1, np.zeros(6))
    with pytest.raises(SoftarmInputError, match="times must increase strictly, starting after the current time 0.1"):
        act.advance(np.array([0.1, 0.2]))
    with pytest.raises(SoftarmInputError, match="times must increase strictly"):
        act.advance(np.array([0.3, 0.2]))
    with pytest.raises(SoftarmInputError, match="Actuation.batch = 0 must be an integer"):
        Actuation(SPEC, 0)
