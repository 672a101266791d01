"""The gain limit of a task-space integral controller on a `LinearArm`, and its margins at a chosen gain.

The controller, per control period T, with a moving average of M errors::

    e_k     = target - measured_k                                   (3,) [m]
    ebar_k  = (e_k + e_(k-1) + .. + e_(k-M+1)) / M                  (zeros at multiples of 1 / (M T) Hz)
    delta_k = delta_(k-1) + k_i T Jp ebar_k                         (Jp (6, 3) a damped least-squares inverse of J)
    u_k     = u_ff + delta_k                                        (held over [t_k, t_(k+1)])

on the linear arm x_(k+1) = A x_k + B (u_k - u0), tip_k = tip0 + J C x_k. The measured tip is the tip at t_k, or,
with a sensor latency L in [0, T], the tip at t_k - L interpolated linearly between the sample instants (a fractional
delay: measured_k = (1 - L / T) tip_k + (L / T) tip_(k-1)). The target and u_ff only shift the equilibrium, so the
stability is that of the homogeneous loop. delta stays in the range of Jp (it starts there and only Jp's columns add
to it), so the integrator is written in task space, delta_k = Jp w_k: its 3 states, not 6 (the other 3 directions
of a 6-state integrator would be marginally stable for every gain). Closed-loop state::

    z_k = (x_k, w_(k-1), e_(k-1), .., e_(k-M+1)[, tip_(k-1) - tip0])       n + 3 M [+ 3] states

`k_max` is the smallest k_i > 0 at which the spectral radius of the closed-loop matrix reaches 1. The loop gain is
linear in k_i, so the gain margin at k_i is exactly k_max / k_i. The phase margin is that of the characteristic loci
(the eigenvalues of the 3 x 3 return ratio L(z) = J C (zI - A)^-1 B Jp k_i T F(z) z / (z - 1), F the moving average
and the latency's interpolation; the loop broken at the command, K P (6 x 6), has the same non-zero eigenvalues): the
smallest angle between -1 and a locus where it crosses the unit circle, the phase lag the loop takes in all three
task directions at once before it is unstable (the generalised Nyquist criterion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from softarm_fem.errors import SoftarmInputError

from .linear_model import LinearArm

SCAN_DECADES = (-6.0, 4.0)  # [-] range of k_i T scanned for the first instability (log10)
SCAN_PER_DECADE = 20  # [-] scan points per decade of k_i T before the bisection
FREQUENCIES = 4000  # [-] frequency points of the characteristic loci, log-spaced up to the Nyquist frequency


@dataclass(frozen=True)
class GainLimit:
    """The stability limit of the integral controller on a linear arm, and its margins at one gain.

    Attributes:
        k_max: the integral gain at which the closed loop first becomes unstable [1/s] (inf: stable for every gain
            scanned, up to 1e4 / T).
        gain: the integral gain k_i the margins are evaluated at [1/s].
        gain_margin: k_max / gain [-].
        phase_margin: the characteristic loci's phase margin at `gain` [deg] (inf: no locus crosses the unit circle).
        crossover: the frequency of the locus crossing that sets the phase margin [Hz] (nan: none).
        spectral_radius: the closed-loop spectral radius at `gain` [-] (< 1: stable).
        filter_length: M, the moving average's length [-].
        latency: the sensor latency modelled [s].
    """

    k_max: float
    gain: float
    gain_margin: float
    phase_margin: float
    crossover: float
    spectral_radius: float
    filter_length: int
    latency: float


def damped_pinv(jacobian: np.ndarray, damping: float, pressure_scale: float = 1e4) -> np.ndarray:
    """Damped least-squares inverse of J (3, 6) [m/Pa]: Js^T (Js Js^T + lambda^2 I)^-1 s on Js = s J.

    Args:
        jacobian: J. Shape: (3, 6) [m/Pa].
        damping: lambda [m], the tip displacement below which a direction is damped (for J scaled to `pressure_scale`).
        pressure_scale: s [Pa], the pressure unit in which J is damped.

    Returns:
        Jp. Shape: (6, 3) [Pa/m]; J Jp = Js Js^T (Js Js^T + lambda^2 I)^-1, close to I where the singular values
        of Js are well above lambda.
    """
    j = np.asarray(jacobian, dtype=float)
    if j.shape != (3, 6) or not np.isfinite(j).all():
        raise SoftarmInputError(f"jacobian must be a finite (3, 6) array [m/Pa], got shape {j.shape}")
    if not (math.isfinite(damping) and damping >= 0.0):
        raise SoftarmInputError(f"damping {damping!r} m must be a finite number >= 0 m")
    if not (math.isfinite(pressure_scale) and pressure_scale > 0.0):
        raise SoftarmInputError(f"pressure_scale {pressure_scale!r} Pa must be a finite number > 0 Pa")
    js = j * pressure_scale
    return pressure_scale * js.T @ np.linalg.inv(js @ js.T + damping**2 * np.eye(3))


def filter_length_for(frequency: float, period: float) -> int:
    """M = round(1 / (f T)) >= 1 [-]: a moving average over one period of the mode at `frequency` [Hz] (> 0) at
    control period `period` [s] (> 0)."""
    if not (math.isfinite(frequency) and frequency > 0.0 and math.isfinite(period) and period > 0.0):
        raise SoftarmInputError(f"frequency {frequency!r} Hz and period {period!r} s must be finite numbers > 0")
    return max(1, round(1.0 / (frequency * period)))


def closed_loop_matrix(
    linear: LinearArm, pinv: np.ndarray, filter_length: int, gain: float, *, latency: float = 0.0
) -> np.ndarray:
    """The closed loop's state matrix at integral gain `gain` [1/s]: z_(k+1) = A_cl z_k (module docstring).

    Args:
        linear: the arm.
        pinv: Jp. Shape: (6, 3) [Pa/m].
        filter_length: M >= 1 [-].
        gain: k_i >= 0 [1/s].
        latency: the sensor latency L in [0, T] [s].

    Returns:
        A_cl. Shape: (n + 3 M, n + 3 M), plus 3 with a latency > 0 [-].

    Raises:
        SoftarmInputError: pinv not finite (6, 3), M not an integer >= 1, gain or latency outside its range.
    """
    jp, m, f = _check(linear, pinv, filter_length, latency)
    if not (math.isfinite(gain) and gain >= 0.0):
        raise SoftarmInputError(f"integral gain {gain!r} 1/s must be a finite number >= 0 1/s")
    n = linear.order
    g = linear.jacobian @ linear.c  # (3, n): tip - tip0 of the state
    size = n + 3 * m + (3 if f > 0.0 else 0)
    iw, ie, iy = n, n + 3, n + 3 * m  # first rows of w, of the delayed errors and of the delayed tip
    # e_k as a row block on z_k
    e = np.zeros((3, size))
    e[:, :n] = -(1.0 - f) * g
    if f > 0.0:
        e[:, iy : iy + 3] = -f * np.eye(3)
    # w_k = w_(k-1) + (k_i T / M) (e_k + e_(k-1) + .. + e_(k-M+1))
    s = gain * linear.period / m
    w = s * e
    w[:, iw : iw + 3] += np.eye(3)
    for j in range(m - 1):
        w[:, ie + 3 * j : ie + 3 * j + 3] += s * np.eye(3)
    out = np.zeros((size, size))
    out[:n] = linear.b @ jp @ w  # x_(k+1) = A x_k + B Jp w_k
    out[:n, :n] += linear.a
    out[iw : iw + 3] = w
    if m > 1:
        out[ie : ie + 3] = e
        for j in range(m - 2):  # e_(k-j-1) moves one slot down
            out[ie + 3 * (j + 1) : ie + 3 * (j + 2), ie + 3 * j : ie + 3 * (j + 1)] = np.eye(3)
    if f > 0.0:
        out[iy : iy + 3, :n] = g
    return out


def spectral_radius(matrix: np.ndarray) -> float:
    """max |eigenvalue| of a square matrix [-]."""
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def integral_gain_limit(
    linear: LinearArm, pinv: np.ndarray, filter_length: int, *, latency: float = 0.0, gain_margin: float = 2.0
) -> GainLimit:
    """k_max of the integral controller on `linear`, and the margins at k_max / gain_margin.

    k_i T is scanned on a log grid (`SCAN_DECADES`, `SCAN_PER_DECADE`) for the first gain with a closed-loop
    spectral radius >= 1, then bisected between it and the last stable grid point to 1e-12 relative (an instability
    window narrower than the grid's step, 12 %, could be missed).

    Args:
        linear: the arm; its own A must be stable.
        pinv: Jp. Shape: (6, 3) [Pa/m].
        filter_length: M >= 1 [-].
        latency: the sensor latency L in [0, T] [s].
        gain_margin: the margins are evaluated at k_max / gain_margin (`choose_integral_gain`).

    Raises:
        SoftarmInputError: A itself unstable, the loop unstable at the smallest gain scanned (the loop's DC gain
            J C (I - A)^-1 B Jp is not positive), or an argument outside its range.
    """
    _check(linear, pinv, filter_length, latency)
    rho_a = spectral_radius(linear.a) if linear.order else 0.0
    if rho_a >= 1.0:
        raise SoftarmInputError(f"the linear arm is unstable itself: spectral radius of A = {rho_a:.12g} >= 1")
    period = linear.period

    def unstable(k: float) -> bool:
        return spectral_radius(closed_loop_matrix(linear, pinv, filter_length, k, latency=latency)) >= 1.0

    lo_dec, hi_dec = SCAN_DECADES
    grid = np.logspace(lo_dec, hi_dec, int(round((hi_dec - lo_dec) * SCAN_PER_DECADE)) + 1) / period
    if unstable(float(grid[0])):
        raise SoftarmInputError(
            f"the closed loop is unstable at k_i = {grid[0]:.3g} 1/s already: the loop's DC gain J C (I - A)^-1 B Jp "
            "is not positive definite (a wrong sign or a poor inverse)"
        )
    k_max = math.inf
    for lo, hi in zip(grid[:-1], grid[1:], strict=True):
        if unstable(float(hi)):
            a, b = float(lo), float(hi)
            while b - a > 1e-12 * b:
                mid = 0.5 * (a + b)
                a, b = (a, mid) if unstable(mid) else (mid, b)
            k_max = b
            break
    gain = choose_integral_gain_value(k_max, gain_margin) if math.isfinite(k_max) else 1.0 / period
    return margins_at(linear, pinv, filter_length, gain, latency=latency, k_max=k_max)


def choose_integral_gain(limit: GainLimit, gain_margin: float = 2.0) -> float:
    """k_i = k_max / gain_margin [1/s].

    Raises:
        SoftarmInputError: gain_margin not a finite number > 1, or no finite k_max to divide.
    """
    return choose_integral_gain_value(limit.k_max, gain_margin)


def choose_integral_gain_value(k_max: float, gain_margin: float) -> float:
    """k_max / gain_margin [1/s] (`choose_integral_gain` on a bare k_max [1/s])."""
    if not (isinstance(gain_margin, int | float) and math.isfinite(gain_margin) and gain_margin > 1.0):
        raise SoftarmInputError(f"gain_margin {gain_margin!r} [-] must be a finite number > 1")
    if not (math.isfinite(k_max) and k_max > 0.0):
        raise SoftarmInputError(f"k_max {k_max!r} 1/s must be a finite number > 0 1/s to set a gain from")
    return float(k_max) / float(gain_margin)


def margins_at(
    linear: LinearArm,
    pinv: np.ndarray,
    filter_length: int,
    gain: float,
    *,
    latency: float = 0.0,
    k_max: float | None = None,
) -> GainLimit:
    """The margins of the integral controller at `gain` [1/s] (> 0).

    Args:
        k_max: the limit if known [1/s] (None: `integral_gain_limit` finds it).

    Returns:
        A `GainLimit` at `gain`.
    """
    if not (math.isfinite(gain) and gain > 0.0):
        raise SoftarmInputError(f"integral gain {gain!r} 1/s must be a finite number > 0 1/s")
    if k_max is None:
        k_max = integral_gain_limit(linear, pinv, filter_length, latency=latency).k_max
    jp, m, f = _check(linear, pinv, filter_length, latency)
    rho = spectral_radius(closed_loop_matrix(linear, pinv, filter_length, gain, latency=latency))
    phase, crossover = _phase_margin(linear, jp, m, f, gain)
    return GainLimit(
        k_max=float(k_max),
        gain=float(gain),
        gain_margin=float(k_max) / float(gain),
        phase_margin=phase,
        crossover=crossover,
        spectral_radius=rho,
        filter_length=m,
        latency=f * linear.period,
    )


def return_ratio(
    linear: LinearArm, pinv: np.ndarray, filter_length: int, gain: float, omega: np.ndarray, *, latency: float = 0.0
) -> np.ndarray:
    """L(e^(j omega T)) = J C (zI - A)^-1 B Jp k_i T F(z) z / (z - 1) at angular frequencies `omega` (K,) [rad/s]
    in (0, pi / T]. Shape: (K, 3, 3) complex [-]."""
    jp, m, f = _check(linear, pinv, filter_length, latency)
    return _return_ratio(linear, jp, m, f, gain, np.asarray(omega, dtype=float))


def _return_ratio(linear: LinearArm, jp: np.ndarray, m: int, f: float, gain: float, omega: np.ndarray) -> np.ndarray:
    z = np.exp(1j * omega * linear.period)
    n = linear.order
    rhs = (linear.b @ jp).astype(complex)
    plant = np.linalg.solve(z[:, None, None] * np.eye(n) - linear.a, np.broadcast_to(rhs, (z.size, n, 3)))
    p = (linear.jacobian @ linear.c) @ plant  # (K, 3, 3)
    average = sum(z ** (-j) for j in range(m)) / m
    controller = gain * linear.period * average * z / (z - 1.0) * ((1.0 - f) + f / z)
    return p * controller[:, None, None]


def _phase_margin(linear: LinearArm, jp: np.ndarray, m: int, f: float, gain: float) -> tuple[float, float]:
    """(phase margin [deg], its crossover [Hz]) of the characteristic loci; (inf, nan) if none crosses |lambda| = 1.

    The k-th largest |eigenvalue| is continuous in omega; each of its crossings of 1 between grid points is
    bisected in omega, and the locus value there gives the angle to -1."""
    nyquist = math.pi / linear.period
    omega = np.logspace(math.log10(nyquist) - 5.0, math.log10(nyquist), FREQUENCIES)

    def loci(w: np.ndarray) -> np.ndarray:
        lam = np.linalg.eigvals(_return_ratio(linear, jp, m, f, gain, w))
        return np.take_along_axis(lam, np.argsort(-np.abs(lam), axis=1), axis=1)  # (K, 3), largest first

    lam = loci(omega)
    best, where = math.inf, math.nan
    for k in range(3):
        above = np.abs(lam[:, k]) >= 1.0
        for i in np.nonzero(above[:-1] != above[1:])[0]:
            a, b = float(omega[i]), float(omega[i + 1])
            for _ in range(60):
                mid = 0.5 * (a + b)
                if (abs(loci(np.array([mid]))[0, k]) >= 1.0) == bool(above[i]):
                    a = mid
                else:
                    b = mid
            value = loci(np.array([0.5 * (a + b)]))[0, k]
            pm = 180.0 - abs(math.degrees(float(np.angle(value))))
            if pm < best:
                best, where = pm, 0.5 * (a + b) / (2.0 * math.pi)
    return best, where


def _check(linear: LinearArm, pinv: np.ndarray, filter_length: int, latency: float) -> tuple[np.ndarray, int, float]:
    """(Jp, M, L / T), checked."""
    jp = np.asarray(pinv, dtype=float)
    if jp.shape != (6, 3) or not np.isfinite(jp).all():
        raise SoftarmInputError(f"pinv must be a finite (6, 3) array [Pa/m], got shape {jp.shape}")
    if not (isinstance(filter_length, int | np.integer) and filter_length >= 1):
        raise SoftarmInputError(f"filter_length {filter_length!r} [-] must be an integer >= 1")
    period = linear.period
    if not (math.isfinite(latency) and 0.0 <= latency <= period):
        raise SoftarmInputError(f"latency {latency!r} s is outside [0, {period:g}] s (one control period)")
    return jp, int(filter_length), float(latency) / period


__all__ = [
    "FREQUENCIES",
    "SCAN_DECADES",
    "SCAN_PER_DECADE",
    "GainLimit",
    "choose_integral_gain",
    "choose_integral_gain_value",
    "closed_loop_matrix",
    "damped_pinv",
    "filter_length_for",
    "integral_gain_limit",
    "margins_at",
    "return_ratio",
    "spectral_radius",
]
