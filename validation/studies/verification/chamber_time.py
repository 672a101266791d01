"""The chamber's laws in time against independent solutions: creep (``creep_*``) and the valve + tube (``actuation_*``).

- ``creep_one_term``: `softarm_fem.creep.Creep` after a pressure step, one Prony term, against the closed form
  P_e(t) = p_1 - g (p_1 - p_0) exp(-(1 - g) t / tau); compared as chamber stretches (lambda - lambda^-3 = c P_e).
- ``creep_two_term``: the default two-term series against `solve_ivp` of the quasi-linear viscoelastic law in its
  own variables (the relaxing parts q_i of f(lambda) = lambda - lambda^-3, not the effective pressure):
  f = (1 - G) c p + sum_i q_i, dq_i/dt = (g_i f - q_i) / tau_i.
- ``creep_long_time_limit``: `TimeFEPlant` with creep only, held at a command for 8x the longest Prony time: the
  tip against the static FE at the command (the static model is the fully relaxed arm), within the tip change that
  the relaxation still left implies.
- ``actuation_*``: `softarm_fem.actuation.Actuation` after a command step against the closed form written here
  from its ODE dp/dt = clip((u(t - T_d) - p) / tau, -R, R): the dead time, a ramp at R while |u - p| > R tau, then
  the exponential; a small step (no rate limit) and a large one, up and down. ``actuation_closed_form`` checks that
  closed form against `solve_ivp` of the ODE.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.integrate import solve_ivp

from fidelity_levels.time_fe import Effects, TimeFEPlant
from softarm_fem.actuation import Actuation
from softarm_fem.chamber import load_ratio
from softarm_fem.creep import Creep, chamber_stretch_history
from softarm_fem.fe_model import ArmFEModel
from softarm_fem.spec import NUM_CHAMBERS, ArmSpec, MaterialSpec
from softarm_fem.spec_time import ActuationSpec
from validation.studies.verification.cases import CaseResult, check

CREEP_PRESSURE = 150e3  # [Pa] chamber 1 of both modules, from 0 at t = 0 (the others stay at 0)
CREEP_PAYLOAD = 0.3  # [kg] of the long-time case
CREEP_JUMP = 1e-9  # [s] `Creep` takes the pressure linear between samples: the step is a ramp this short
LONG_TIME_FACTOR = 8.0  # [-] hold for this many longest Prony times
LONG_TIME_STEPS = 8  # [-] control periods of the hold (each a few static solves: it is quasi-static)
LONG_TIME_SUBSTEPS = 4  # [-] integrator steps per control period


def _stretch(q: np.ndarray) -> np.ndarray:
    """lambda > 0 with lambda - lambda^-3 = q (elementwise), by Newton from lambda = 1 + q / 4, to round-off."""
    lam = 1.0 + np.asarray(q, dtype=float) / 4.0
    for _ in range(50):
        step = (lam - lam**-3 - q) / (1.0 + 3.0 * lam**-4)
        lam = lam - step
        if np.all(np.abs(step) <= 1e-15 * lam):
            return lam
    raise RuntimeError(f"stretch did not converge: last Newton step {np.max(np.abs(step)):.2e}")


def _step_pressures(p: float) -> np.ndarray:
    out = np.zeros(NUM_CHAMBERS)
    out[[0, 3]] = p
    return out


def _materials(spec: ArmSpec) -> tuple[MaterialSpec, MaterialSpec]:
    """(one Prony term, two terms): the spec's first term and its series (the default ones if it has fewer)."""
    m = spec.material if len(spec.material.prony_moduli) >= 2 else MaterialSpec()
    one = replace(m, prony_moduli=m.prony_moduli[:1], prony_times=m.prony_times[:1])
    return one, m


def qlv_step_response(material: MaterialSpec, times: np.ndarray) -> np.ndarray:
    """f(t) / (c p_1) [-] after a unit step of the chamber pressure from a relaxed 0 at t = 0, by `solve_ivp` of the
    quasi-linear viscoelastic law in its relaxing parts q_i (per c p_1): f = (1 - G) + sum q_i, dq_i/dt =
    (g_i f - q_i) / tau_i, q_i(0) = 0. At tolerance 1e-13: ~1e-12 of f."""
    g = np.asarray(material.prony_moduli, dtype=float)
    tau = np.asarray(material.prony_times, dtype=float)
    relaxed = 1.0 - float(g.sum())

    def rhs(_t: float, q: np.ndarray) -> np.ndarray:
        return (g * (relaxed + q.sum()) - q) / tau

    sol = solve_ivp(rhs, (0.0, float(times[-1])), np.zeros(g.size), t_eval=times, rtol=1e-13, atol=1e-16)
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed on the creep law: {sol.message}")
    return relaxed + sol.y.sum(axis=0)


def creep_law_cases(spec: ArmSpec, time_scale: float = 1.0) -> list[CaseResult]:
    """`Creep` after a step of chambers 1 and 4 to 150 kPa, against the closed form (one term) and solve_ivp (two).

    Args:
        spec: the arm (its chamber law and its Prony series).
        time_scale: multiplies the relaxation times `Creep` runs with (a deliberately wrong model for the tests;
            the references keep the right ones).
    """
    c = load_ratio(spec)
    p1 = _step_pressures(CREEP_PRESSURE)
    out = []
    for name, material in zip(("creep_one_term", "creep_two_term"), _materials(spec), strict=True):
        tau_max = max(material.prony_times)
        times = np.linspace(0.0, 5.0 * tau_max, 201)[1:]
        model = replace(material, prony_times=tuple(time_scale * t for t in material.prony_times))
        creep = Creep(model, 1)
        creep.reset(np.zeros((1, NUM_CHAMBERS)))
        creep.advance(np.array([CREEP_JUMP]), p1[None, None, :])
        effective = creep.advance(times, np.broadcast_to(p1, (times.size, 1, NUM_CHAMBERS)))[:, 0, :]
        lam = chamber_stretch_history(effective, spec)
        if len(material.prony_moduli) == 1:
            g, tau = material.prony_moduli[0], material.prony_times[0]
            # P_e = p_1 - g (p_1 - p_0) exp(-(1 - g) t / tau), p_0 = 0
            ratio = 1.0 - g * np.exp(-(1.0 - g) * times / tau)
            reference = "closed form P_e = p (1 - g exp(-(1 - g) t / tau))"
        else:
            ratio = qlv_step_response(material, times)
            reference = "solve_ivp of the law in its relaxing parts q_i, rtol 1e-13"
        lam_ref = _stretch(ratio[:, None] * c * p1)
        err = float(np.max(np.abs(lam - lam_ref)))
        # tolerance on lambda: `Creep` is exact for a piecewise-linear pressure (matrix exponentials, 200 steps of
        # round-off ~1e-15 each); the step is a ramp over 1e-9 s, off by g p_1 1e-9 s / (2 tau) ~ 5e-12 of P_e; the
        # references are exact (closed form) or at ~1e-12 of f (solve_ivp), and d lambda / d f <= 1/4: 1e-11 in all
        out.append(
            check(
                name,
                "max |lambda - lambda_ref| over 5 tau_max [-]",
                0.0,
                err,
                1e-11,
                f"{reference}; {CREEP_PRESSURE / 1e3:g} kPa, g = {material.prony_moduli}, "
                f"tau = {material.prony_times} s",
            )
        )
    return out


def creep_long_time_case(spec: ArmSpec) -> CaseResult:
    """`TimeFEPlant` with creep only, held at the command for 8x the longest Prony time, against the static FE."""
    material = spec.material
    if not material.prony_moduli:
        raise ValueError("the arm's material has no Prony terms: there is no creep to verify")
    hold = LONG_TIME_FACTOR * max(material.prony_times)
    period = hold / LONG_TIME_STEPS
    effects = Effects(inertia=False, lag=False, creep=True, sensing=False)
    plant = TimeFEPlant(spec, effects=effects, step_size=period / LONG_TIME_SUBSTEPS, control_period=period)
    plant.reset(np.zeros(NUM_CHAMBERS), CREEP_PAYLOAD)
    command = _step_pressures(CREEP_PRESSURE)
    for _ in range(LONG_TIME_STEPS):
        last = plant.step(command)
    model = ArmFEModel(spec)
    static = model.solve(command, CREEP_PAYLOAD).tip
    # what the relaxation leaves at the end: with the lag off the chamber pressure jumps at t = 0, but the plant's
    # creep filter takes it linear over the first integrator step h_1 (a superposition of steps applied in
    # [0, h_1]), so it is relaxed at least as far as a step applied at h_1: P_e >= p - p (1 - f(hold - h_1) / c p),
    # with the step response f / c p of the independent solve_ivp. The tolerance is the tip change between the
    # static FE at p and at that lower bound (the tip is monotone in P_e here), plus 1e-8 m for the two static
    # solves (Newton relative tolerance 1e-9 on a ~0.3 m arm, warm vs cold starts)
    h1 = period / LONG_TIME_SUBSTEPS
    left = 1.0 - float(qlv_step_response(material, np.array([hold - h1]))[0])
    bound = model.solve(command * (1.0 - left), CREEP_PAYLOAD).tip
    tol = float(np.linalg.norm(bound - static)) + 1e-8
    return check(
        "creep_long_time_limit",
        "|tip(plant, creep only) - tip(static FE)| [m]",
        0.0,
        float(np.linalg.norm(last.tip - static)),
        tol,
        f"held {hold:g} s ({LONG_TIME_FACTOR:g} x tau_max) at {CREEP_PRESSURE / 1e3:g} kPa, {CREEP_PAYLOAD * 1e3:g} g; "
        f"relaxation left {left:.2e} of the step",
    )


# ------------------------------------------------------------------------------------------------ actuation
def actuation_closed_form(p0: float, u: float, t: np.ndarray, spec: ActuationSpec) -> np.ndarray:
    """Chamber pressure [Pa] after a command step p0 -> u at t = 0 (at rest at p0 before), from the ODE's pieces:
    p0 until T_d; then p0 + s R (t - T_d) while |u - p| > R tau (until t_r = (|u - p0| - R tau) / R, or 0); then
    u - s min(|u - p0|, R tau) exp(-(t - T_d - t_r) / tau) (tau = 0: u after the ramp), s = sign(u - p0)."""
    r, tau = spec.max_rate, spec.time_constant
    s = math.copysign(1.0, u - p0)
    ramp_end = max(abs(u - p0) - r * tau, 0.0) / r
    out = np.empty_like(t, dtype=float)
    for k, tk in enumerate(np.asarray(t, dtype=float)):
        x = tk - spec.dead_time
        if x <= 0.0:
            out[k] = p0
        elif x < ramp_end:
            out[k] = p0 + s * r * x
        elif tau == 0.0:
            out[k] = u
        else:
            out[k] = u - s * min(abs(u - p0), r * tau) * math.exp(-(x - ramp_end) / tau)
    return out


ACTUATION_STEPS = {  # case: ((p0, u) per chamber of the batch's arm [Pa]), chambers 0, 1 stepped, the rest held
    "actuation_small_step": ((0.0, 20e3), (60e3, 30e3)),  # |u - p0| < R tau = 50 kPa: no rate limit
    "actuation_large_step": ((0.0, 150e3), (200e3, 20e3)),  # ramps of 100 and 130 ms at 1 kPa/ms
}
ACTUATION_DURATION = 0.5  # [s]
ACTUATION_SAMPLE = 1e-3  # [s]


def actuation_cases(spec: ArmSpec, model: ActuationSpec | None = None) -> list[CaseResult]:
    """`Actuation` after command steps, against `actuation_closed_form`, and that closed form against solve_ivp.

    Args:
        spec: the arm (its `actuation`).
        model: the valve + tube `Actuation` runs with (a deliberately wrong one for the tests).
    """
    a = spec.actuation
    times = ACTUATION_SAMPLE * np.arange(1, int(round(ACTUATION_DURATION / ACTUATION_SAMPLE)) + 1)
    out = []
    for name, steps in ACTUATION_STEPS.items():
        start, command = np.full(NUM_CHAMBERS, 10e3), np.full(NUM_CHAMBERS, 10e3)
        for k, (p0, u) in enumerate(steps):
            start[k], command[k] = p0, u
        act = Actuation(model or a, 1)
        act.reset(start[None, :])
        act.command(0.0, command[None, :])
        p = act.advance(times)[:, 0, :]
        ref = np.stack([actuation_closed_form(start[k], command[k], times, a) for k in range(NUM_CHAMBERS)], axis=1)
        scale = float(np.max(np.abs(command - start)))
        # tolerance: both are exact, so only round-off is left: `Actuation` chains 500 sample intervals, each
        # relaxing the error by a rounded exp (2 eps relative): at worst 500 x 2 x 1.1e-16 = 1.1e-13 of the step
        # (the rounding errors do not all add up: ~1e-15 is typical)
        out.append(
            check(
                name,
                "max |p - p_closed_form| / |step| [-]",
                0.0,
                float(np.max(np.abs(p - ref))) / scale,
                1.1e-13,
                f"steps {[(p0 / 1e3, u / 1e3) for p0, u in steps]} kPa; "
                f"R tau = {a.max_rate * a.time_constant / 1e3:g} kPa",
            )
        )
    p0, u = ACTUATION_STEPS["actuation_large_step"][0]
    ode = _actuation_ode(p0, u, times, a)
    # tolerance: solve_ivp at rtol 1e-12 (atol 1e-9 Pa), restarted at the two kinks (dead time, end of the ramp):
    # 1e-12 per step, accumulated over the ~100 steps of 0.5 s: 1e-10 of the step at worst
    out.append(
        check(
            "actuation_closed_form",
            "max |closed form - solve_ivp| / |step| [-]",
            0.0,
            float(np.max(np.abs(actuation_closed_form(p0, u, times, a) - ode))) / abs(u - p0),
            1e-10,
            "the closed form against the ODE dp/dt = clip((u(t - T_d) - p) / tau, -R, R)",
        )
    )
    return out


def _actuation_ode(p0: float, u: float, times: np.ndarray, spec: ActuationSpec) -> np.ndarray:
    """The actuation ODE after a step p0 -> u at t = 0, by solve_ivp in three pieces split at its kinks."""
    r, tau, td = spec.max_rate, spec.time_constant, spec.dead_time

    def rhs(_t: float, p: np.ndarray) -> np.ndarray:
        return np.clip((u - p) / tau, -r, r) if tau > 0 else np.sign(u - p) * r

    ramp_end = td + max(abs(u - p0) - r * tau, 0.0) / r
    out = np.full(times.shape, p0, dtype=float)
    state, t0 = p0, td
    for t1 in (ramp_end, float(times[-1])):
        if t1 <= t0:
            continue
        sel = (times > t0) & (times <= t1)
        sol = solve_ivp(rhs, (t0, t1), [state], t_eval=times[sel], rtol=1e-12, atol=1e-9, dense_output=True)
        out[sel] = sol.y[0]
        state, t0 = float(sol.sol(t1)[0]), t1
    return out


__all__ = [
    "actuation_cases",
    "actuation_closed_form",
    "creep_law_cases",
    "creep_long_time_case",
    "qlv_step_response",
]
