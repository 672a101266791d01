"""Verification of the FE ground truth in time: free vibration, its energy and its damping.

- ``dynamics_energy_cantilever_period``: undamped free vibration of a slender cantilever (GE beam, L = EI = rho A
  = 1, no gravity, no dampers) integrated with spectral radius 1 (the trapezoidal rule): the period of the tip
  against the analytic first mode, omega_1 = (beta_1 L)^2 sqrt(EI / (rho A L^4)), beta_1 L = 1.875104.
- ``dynamics_energy_cantilever_drift``: the same vibration at a coarse step: its energy over 5 periods. The
  trapezoidal rule conserves the energy of a linear system exactly; generalized-alpha with spectral radius < 1
  dissipates it (the deliberately wrong model: 0.8, the plant's default).
- ``dynamics_energy_arm_mode1_*``: the default arm at an actuated pose with a payload, undamped, released from a
  small pressure perturbation: the frequencies of the tip's in-plane and out-of-plane response against the first
  bending pair of `ArmFEModel.eigenfrequencies`.
- ``dynamics_damping_mode1``: the damping ratio of the straight unloaded arm's first mode (where the spec's
  `damping_ratio` is defined, `ArmFEModel.damping_time` = 2 zeta / omega_1) from the logarithmic decrement of its
  simulated free decay.

The cantilever is released from its static deflection under the inertia load of its analytic first mode,
rho A omega_1^2 phi_1(x), which is the first mode to within the mesh error: a tip load would put 2.5 % of the tip
amplitude into mode 2 ((beta_1 / beta_2)^4), which shifts the zero crossings by up to 0.4 % of a period, more than
the tolerances here.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from softarm_fem.beam import BeamChain, BeamSection
from softarm_fem.beam.stepping import TimeStepper
from softarm_fem.fe_dynamics import DEFAULT_SPECTRAL_RADIUS, ArmDynamics
from softarm_fem.fe_model import ArmFEModel, FESettings
from softarm_fem.spec import NUM_CHAMBERS, ArmSpec
from validation.studies.verification.beam_builders import straight
from validation.studies.verification.cases import CaseResult, check, info
from validation.studies.verification.linear import CANTILEVER_BETA_L

CANTILEVER_ELEMENTS = 32  # [-] the mesh of `eigenfrequency_cases`
CANTILEVER_AMPLITUDE = 1e-3  # [L] tip amplitude: geometric nonlinearity ~ amplitude^2 = 1e-6
CANTILEVER_NEWTON_TOLERANCE = 1e-10  # [-] per step: at the stepper's default 1e-6, Newton stops after 2 iterations
# at 40 steps a period and the vibration loses 1e-3 of its energy in 3 periods (measured); 1e-8 and 1e-10 agree


# ------------------------------------------------------------------------------------------- the integrator
def generalized_alpha_spectrum(omega_h: float, spectral_radius: float) -> tuple[float, float]:
    """Numerical damping ratio [-] and relative period elongation [-] of generalized-alpha on u'' + omega^2 u = 0.

    Chung & Hulbert's parameters from the spectral radius rho: alpha_m = (2 rho - 1) / (rho + 1), alpha_f =
    rho / (rho + 1), gamma = 1/2 - alpha_m + alpha_f, beta = (1 - alpha_m + alpha_f)^2 / 4 (Exudyn's Lie-group form
    has the same spectrum on a linear system). The principal eigenvalues of the one-step map are
    exp(omega_bar h (-xi +- i)): xi = -ln|lambda| / arg(lambda), elongation = omega h / arg(lambda) - 1. At rho = 1
    (the trapezoidal rule) xi = 0 and the elongation is (omega h)^2 / 12 + O(h^4).
    """
    rho = spectral_radius
    am, af = (2 * rho - 1) / (rho + 1), rho / (rho + 1)
    gamma, beta = 0.5 - am + af, 0.25 * (1 - am + af) ** 2
    w2, h = omega_h**2, 1.0  # time in units of the step
    amp = np.empty((3, 3))
    for j, (u0, v0, a0) in enumerate(np.eye(3)):
        # (1 - am) a1 + am a0 + w^2 [(1 - af) u1 + af u0] = 0 with u1 = u0 + h v0 + h^2 [(1/2 - beta) a0 + beta a1]
        rest = u0 + h * v0 + h * h * (0.5 - beta) * a0
        a1 = -(am * a0 + w2 * ((1 - af) * rest + af * u0)) / ((1 - am) + w2 * (1 - af) * h * h * beta)
        amp[:, j] = (rest + h * h * beta * a1, v0 + h * ((1 - gamma) * a0 + gamma * a1), a1)
    lam = np.linalg.eigvals(amp)
    pair = lam[lam.imag > 0]  # the principal (complex) pair; the third, spurious root is real
    principal = pair[np.argmax(np.abs(pair))]
    phase = float(np.angle(principal))
    return -math.log(abs(principal)) / phase, omega_h / phase - 1.0


# ------------------------------------------------------------------------------------------- signal analysis
def zero_crossing_period(t: np.ndarray, x: np.ndarray) -> float:
    """Period [s] of an oscillation x(t) about 0: its zero crossings (cubic through the 4 samples around each sign
    change), fitted by a straight line in the crossing index (half a period apart)."""
    crossings = []
    for i in np.flatnonzero(np.sign(x[:-1]) * np.sign(x[1:]) < 0):
        j = slice(max(i - 1, 0), min(i + 3, len(t)))
        roots = np.roots(np.polyfit(t[j] - t[i], x[j], 3))
        real = roots[np.isreal(roots)].real
        inside = real[(real >= 0.0) & (real <= t[i + 1] - t[i])]
        crossings.append(t[i] + inside[0])
    if len(crossings) < 3:
        raise ValueError(f"only {len(crossings)} zero crossings: too short a record for a period")
    return 2.0 * float(np.polyfit(np.arange(len(crossings)), crossings, 1)[0])


def period_amplitudes(t: np.ndarray, x: np.ndarray, period: float) -> np.ndarray:
    """Amplitude of x(t) in each whole period from t = 0: the least-squares a cos + b sin at that period, |(a, b)|
    (exact for a single undamped mode; other modes at non-integer frequency ratios leak in only a little)."""
    w = 2.0 * math.pi / period
    out = []
    for k in range(int(t[-1] / period)):
        sel = (t >= k * period) & (t < (k + 1) * period)
        basis = np.stack([np.cos(w * t[sel]), np.sin(w * t[sel])], axis=1)
        coef, *_ = np.linalg.lstsq(basis, x[sel], rcond=None)
        out.append(float(np.hypot(*coef)))
    return np.asarray(out)


def _sinusoids(freqs: np.ndarray, t: np.ndarray) -> np.ndarray:
    cols = [np.ones_like(t)]
    for f in freqs:
        cols += [np.cos(2 * math.pi * f * t), np.sin(2 * math.pi * f * t)]
    return np.stack(cols, axis=1)


def _misfit(freqs: np.ndarray, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    basis = _sinusoids(freqs, t)
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return basis @ coef - x


def _spectral_peak(t: np.ndarray, x: np.ndarray) -> float:
    """Frequency [Hz] of the largest peak of the Hann-windowed spectrum of x (zero-padded 16x)."""
    n = 16 * len(t)
    spectrum = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(len(t)), n))
    return float(np.fft.rfftfreq(n, t[1] - t[0])[np.argmax(spectrum)])


def dominant_frequency(t: np.ndarray, x: np.ndarray, components: int = 4) -> float:
    """Frequency [Hz] of the largest sinusoid in x(t): an offset plus `components` undamped sinusoids fitted by
    least squares (variable projection on the frequencies), each new one started at the spectral peak of what the
    previous fit left; returns the first (the largest). The higher modes in the fit keep them from biasing it."""
    freqs: list[float] = []
    for _ in range(components):
        rest = _misfit(np.asarray(freqs), t, x) if freqs else x - x.mean()
        start = np.asarray([*freqs, _spectral_peak(t, rest)])
        fit = least_squares(_misfit, start, args=(t, x), x_scale=1e-3 * start, xtol=1e-15, ftol=1e-15, gtol=1e-15)
        freqs = [float(f) for f in fit.x]
    return freqs[0]


def turning_points(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and values |x| of the extrema of |x(t)| (a parabola through the 3 samples around each)."""
    times, values = [], []
    a = np.abs(x)
    for i in np.flatnonzero((a[1:-1] >= a[:-2]) & (a[1:-1] > a[2:])) + 1:
        h = t[i + 1] - t[i]
        c = np.polyfit([-h, 0.0, h], x[i - 1 : i + 2], 2)
        s = -c[1] / (2 * c[0])
        times.append(t[i] + s)
        values.append(abs(float(np.polyval(c, s))))
    return np.asarray(times), np.asarray(values)


# -------------------------------------------------------------------------------------------- the cantilever
def _mode1_shape(x: np.ndarray) -> np.ndarray:
    """Analytic first cantilever mode phi_1(x / L), 0 at the clamp, 1 at the tip."""
    b = CANTILEVER_BETA_L[0]
    s = (math.cosh(b) + math.cos(b)) / (math.sinh(b) + math.sin(b))

    def phi(y: np.ndarray | float) -> np.ndarray:
        return np.cosh(b * y) - np.cos(b * y) - s * (np.sinh(b * y) - np.sin(b * y))

    return np.asarray(phi(x) / phi(1.0))


def cantilever_free_vibration(
    steps_per_period: int, periods: float, spectral_radius: float = 1.0, ei_scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray, float]:
    """Tip deflection of the slender cantilever (L = EI = rho A = 1, N = 32, no gravity) released from rest.

    Args:
        steps_per_period: integrator steps per analytic period.
        periods: simulated time in analytic periods.
        spectral_radius: generalized-alpha spectral radius (1: trapezoidal rule).
        ei_scale: a deliberately wrong bending stiffness for the tests.

    Returns:
        (times (K,) [s], tip deflection (K,) [L], step [s]).
    """
    n = CANTILEVER_ELEMENTS
    pos, rot = straight(n)
    # rotary inertia and shear made negligible: the Euler-Bernoulli reference (as `eigenfrequency_cases`)
    sec = BeamSection(EA=1e4, GA=1e6, EI=ei_scale, GJ=1.0, mass_per_length=1.0, rotary_inertia_per_length=1e-8)
    chain = BeamChain(pos, rot, sec, "ge_beam")
    omega = CANTILEVER_BETA_L[0] ** 2
    share = np.full(n + 1, 1.0 / n)  # each node's share of the length (trapezoidal rule)
    share[-1] /= 2
    load = share * omega**2 * _mode1_shape(pos[:, 0]) * CANTILEVER_AMPLITUDE  # rho A omega_1^2 phi_1 a, tip a
    handles = [chain.add_force(i, [0.0, 0.0, -load[i]]) for i in range(1, n + 1)]
    w0 = -chain.solve_static().tip[2]
    for handle in handles:
        chain.set_load(handle, [0.0, 0.0, 0.0])
    step = 2.0 * math.pi / omega / steps_per_period
    stepper = TimeStepper(chain, step, spectral_radius, relative_tolerance=CANTILEVER_NEWTON_TOLERANCE)
    w = [w0]
    for _ in range(int(round(periods * steps_per_period))):
        stepper.advance(step)
        w.append(-chain.node_position(-1)[2])
    return step * np.arange(len(w)), np.asarray(w), step


def cantilever_energy_cases(ei_scale: float = 1.0, spectral_radius: float = 1.0) -> list[CaseResult]:
    """Period and energy drift of the undamped cantilever's free vibration (see the module docstring).

    `ei_scale` and `spectral_radius` make the deliberately wrong models of the tests: the period goes as
    1 / sqrt(EI), so EI x 1.01 shortens it by 0.5 %, 5x the period's tolerance; spectral radius 0.8 damps the
    energy by 1.3e-3 over 5 periods at 20 steps a period (`generalized_alpha_spectrum`), 130x its bound.
    """
    b1 = CANTILEVER_BETA_L[0]
    period_ref = 2.0 * math.pi / b1**2
    per_period = 100
    t, w, h = cantilever_free_vibration(per_period, 6.2, spectral_radius, ei_scale)
    period = zero_crossing_period(t, w)
    omega_h = b1**2 * h
    # tolerance: the mesh's a-priori error (beta_1 L / N)^2 / 6 (5.7e-4 at N = 32; verified by `eigenfrequency_mode1`,
    # not taken from this mesh's eigenvalue, which would hide a wrong EI), plus the trapezoidal rule's period
    # elongation (omega h)^2 / 12 (3.3e-4 at 100 steps a period), plus the measurement: the cubic zero crossings
    # are exact to (omega h)^4 ~ 2e-5 of a step and the other modes carry < 1e-4 of the tip amplitude, which
    # shifts 12 crossings by < 1e-4 / (2 pi) of a period each: 1e-5 relative in all
    tol = ((b1 / CANTILEVER_ELEMENTS) ** 2 / 6.0 + omega_h**2 / 12.0 + 1e-5) * period_ref
    out = [
        check(
            "dynamics_energy_cantilever_period",
            "first-mode period [s] (L = EI = rho A = 1)",
            period_ref,
            period,
            tol,
            f"N={CANTILEVER_ELEMENTS}, {per_period} steps a period, spectral radius {spectral_radius:g}",
        )
    ]
    coarse = 20
    t, w, h = cantilever_free_vibration(coarse, 7.2, spectral_radius, ei_scale)
    amplitudes = period_amplitudes(t, w, zero_crossing_period(t, w))
    # energy ~ amplitude^2 for one mode at small amplitude: the period-by-period amplitude is read exactly by a
    # least-squares sinusoid (the trapezoidal rule's discrete solution of one mode is an exact sinusoid), whereas a
    # sampled strain energy would need Exudyn's own element energy. From period 1 to period 6: the first period
    # also holds the start-up of generalized-alpha's spurious root (spectral radius < 1), ~1e-4 of the amplitude
    drift = float((amplitudes[6] / amplitudes[1]) ** 2 - 1.0)
    # bound: the trapezoidal rule conserves a linear system's energy exactly; what is left is geometric
    # nonlinearity (amplitude^2 = 1e-6 of the forces), the Newton tolerance (1e-10 relative per step, 100 steps:
    # 1e-8) and the leakage of the other modes' < 1e-4 of the amplitude into a one-period fit (< 1e-5 in
    # amplitude^2): 1e-5 in all. Generalized-alpha at 0.8 removes 1.3e-3 here
    xi, _ = generalized_alpha_spectrum(b1**2 * h, spectral_radius)
    out.append(
        check(
            "dynamics_energy_cantilever_drift",
            "relative energy change over 5 periods [-]",
            0.0,
            drift,
            1e-5,
            f"{coarse} steps a period, spectral radius {spectral_radius:g}: generalized-alpha predicts "
            f"{math.expm1(-4 * math.pi * 5 * xi / math.sqrt(1 - xi * xi)):.2e}",
        )
    )
    return out


# ------------------------------------------------------------------------------------------------- the arm
ARM_POSE = 100e3  # [Pa] chamber 1 of both modules: a bent arm, the x-z plane its plane of symmetry
ARM_PAYLOAD = 0.3  # [kg]
ARM_PERTURBATION = 2e3  # [Pa] on chamber 2 of both modules (at 120 deg: in and out of the plane), then released
ARM_STEP = 5e-3  # [s]
ARM_DURATION = 4.0  # [s] ~5 periods of the first pair


def arm_mode_cases(spec: ArmSpec, dynamics: ArmDynamics | None = None) -> list[CaseResult]:
    """The undamped arm's free response against its first bending pair (`ArmFEModel.eigenfrequencies`).

    The arm starts in equilibrium at the perturbed pressures and is released to the symmetric pose, so the free
    response happens about a pose whose x-z plane is a plane of symmetry: in-plane and out-of-plane motions
    decouple, and each tip component carries one member of the near-degenerate pair.

    Args:
        spec: the arm.
        dynamics: the undamped model to run (a deliberately wrong one for the tests); default
            `ArmDynamics(spec, step_size=ARM_STEP, spectral_radius=1, damping=False)`.
    """
    dyn = dynamics or ArmDynamics(spec, step_size=ARM_STEP, spectral_radius=1.0, damping=False)
    pose = np.zeros(NUM_CHAMBERS)
    pose[[0, 3]] = ARM_POSE
    start = pose.copy()
    start[[1, 4]] += ARM_PERTURBATION
    model = ArmFEModel(spec, dyn.model.settings)
    equilibrium = model.solve(pose, ARM_PAYLOAD).tip
    pair = np.sort(model.eigenfrequencies(pose, ARM_PAYLOAD, 2))
    tip0 = dyn.reset(start, ARM_PAYLOAD)
    h = dyn.step_size
    times = h * np.arange(1, int(round(ARM_DURATION / h)) + 1)
    tips = np.vstack([tip0, dyn.advance(np.repeat(pose[None, :], len(times), axis=0), times)]) - equilibrium
    t = np.concatenate([[0.0], times])
    frame = np.asarray(spec.mounting.rotation, dtype=float)  # the arm's local x (in plane), y (out of plane)
    measured = {
        "in_plane": dominant_frequency(t, tips @ frame[:, 0]),
        "out_of_plane": dominant_frequency(t, tips @ frame[:, 1]),
    }
    order = sorted(measured, key=measured.__getitem__)  # the pair is 5 % apart: matched by rank
    out = []
    for name, ref in zip(order, pair, strict=True):
        # tolerance: the integrator's period elongation at spectral radius 1, (omega h)^2 / 12 (1.3e-4 at 5 ms),
        # the fit (noise-free samples of ~5 periods, the next three modes fitted with it: < 1e-5) and the
        # nonlinearity at ~1 mm amplitude (measured independent of the amplitude to 1e-5 from 0.2 to 4 mm)
        omega_h = 2 * math.pi * ref * h
        tol = (omega_h**2 / 12.0 + 2e-5) * ref
        out.append(
            check(
                f"dynamics_energy_arm_mode1_{name}",
                "first bending frequency [Hz]",
                float(ref),
                measured[name],
                tol,
                f"{ARM_POSE / 1e3:g} kPa, {ARM_PAYLOAD * 1e3:g} g, undamped, {h * 1e3:g} ms, spectral radius "
                f"{dyn.spectral_radius:g}; reference ArmFEModel.eigenfrequencies",
            )
        )
    return out


# ----------------------------------------------------------------------------------------------- damping
DAMPING_PERTURBATION = 1e3  # [Pa] on chamber 1 of both modules, then released: ~1.7 mm at the tip
DAMPING_STEP = 5e-3  # [s]
DAMPING_DURATION = 3.0  # [s] ~4 periods of the first mode
DAMPING_SETTLE = 0.4  # [s] turning points before this are skipped: mode 2 (8 Hz, zeta ~0.25) decays by e^-5


def damping_cases(spec: ArmSpec, tau_scale: float = 1.0) -> list[CaseResult]:
    """The first mode's damping ratio of the straight unloaded arm, from its simulated free decay, against the
    spec's `damping_ratio`.

    Gravity is off: `ArmFEModel.damping_time` sets tau = 2 zeta / omega_1 from the gravity-free arm's first mode,
    which is where the spec's ratio is defined. The arm starts at rest, bent by a small pressure, and is released
    to zero pressure; the in-plane tip deflection decays about the straight arm.

    Args:
        spec: the arm.
        tau_scale: multiplies the Kelvin-Voigt time constant (a deliberately wrong model for the tests).
    """
    settings = FESettings(gravity=False)
    dyn = ArmDynamics(spec, settings, step_size=DAMPING_STEP, spectral_radius=DEFAULT_SPECTRAL_RADIUS)
    dyn.tau *= tau_scale
    start = np.zeros(NUM_CHAMBERS)
    start[[0, 3]] = DAMPING_PERTURBATION
    tip0 = dyn.reset(start, 0.0)
    h = dyn.step_size
    times = h * np.arange(1, int(round(DAMPING_DURATION / h)) + 1)
    tips = np.vstack([tip0, dyn.advance(np.zeros((len(times), NUM_CHAMBERS)), times)])
    # the equilibrium the free decay settles to: the straight reference. Gravity off, the dynamics carry no load at
    # all (the tip mass is inertia only), while the statics would still hang the tip mass's weight at the tip, which
    # on a tilted mount moves the centre sideways (7 um per mrad for 28 g) and biases the decrement
    straight_tip = ArmFEModel(spec, FESettings(gravity=False, payload=False)).solve(np.zeros(NUM_CHAMBERS), 0.0).tip
    x = (tips - straight_tip) @ np.asarray(spec.mounting.rotation, dtype=float)[:, 0]
    t_peak, peak = turning_points(np.concatenate([[0.0], times]), x)
    keep = t_peak > DAMPING_SETTLE
    # logarithmic decrement over all half-cycles at once: ln|x_k| = ln A - sigma t_k (the turning points of a
    # damped sinusoid are half a damped period apart), zeta = sigma / sqrt(sigma^2 + omega_d^2)
    sigma = -float(np.polyfit(t_peak[keep], np.log(peak[keep]), 1)[0])
    omega_d = math.pi / float(np.mean(np.diff(t_peak[keep])))
    zeta = sigma / math.hypot(sigma, omega_d)
    zeta_ref = spec.material.damping_ratio
    xi, _ = generalized_alpha_spectrum(omega_d * h, dyn.spectral_radius)
    amplitude = float(np.abs(x).max() / np.linalg.norm(straight_tip - np.asarray(spec.mounting.base_position)))
    # tolerance, relative to zeta: the implicit integrator's distortion of a damped mode, (omega h)^2 / 6 (the
    # trapezoidal rule's; 3.4e-4 at 5 ms), its numerical damping at spectral radius 0.8 (xi, ~1e-7, added), the
    # nonlinearity at the amplitude a / L ~ 5e-3 (the measured ratio moves by 4-6 (a / L)^2: +2.4e-3 at 8.7 mm,
    # +6.4e-4 at 3.5 mm; bounded by 10 (a / L)^2) and the fit (ln of the turning points scatters by 1e-4 over a
    # range of ~1.2: 1e-4); 7e-4 in all
    tol = zeta_ref * ((omega_d * h) ** 2 / 6.0 + 10.0 * amplitude**2 + 1e-4) + xi
    return [
        check(
            "dynamics_damping_mode1",
            "first-mode damping ratio [-]",
            zeta_ref,
            zeta,
            tol,
            f"straight, unloaded, no gravity; tau = {dyn.tau * 1e3:.3f} ms, {h * 1e3:g} ms steps, spectral radius "
            f"{dyn.spectral_radius:g}, log decrement over {int(keep.sum())} half-cycles",
        ),
        info(
            "dynamics_damping_mode1_frequency",
            "damped first-mode frequency [Hz] (informative)",
            omega_d / (2 * math.pi),
            "from the turning points' spacing",
        ),
    ]


__all__ = [
    "arm_mode_cases",
    "cantilever_energy_cases",
    "cantilever_free_vibration",
    "damping_cases",
    "dominant_frequency",
    "generalized_alpha_spectrum",
    "period_amplitudes",
    "turning_points",
    "zero_crossing_period",
]
