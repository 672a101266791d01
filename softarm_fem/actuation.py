"""Valve + tube dynamics: how a commanded pressure reaches the chamber (pure numpy, batched).

The controller sets a command u per chamber at discrete times and holds it (zero-order hold). It reaches the
chamber after a transport delay T_d (`ActuationSpec.dead_time`), and the chamber pressure p then follows a
first-order lag with a rate limit R (`max_rate`):

    dp/dt = clip((u(t - T_d) - p) / tau, -R, R)

With the delayed command w held constant, the solution is closed form: while |w - p| > R tau the pressure ramps
at rate R; from then on the error decays as exp(-t / tau). With tau = 0 the pressure ramps at R until it reaches w.
`Actuation` strings these pieces together between breakpoints (delayed command changes and sample times), so it
integrates the ODE exactly, with no time step. The chamber pressure always lies between the commands it has seen,
so commands within the spec's pressure bounds keep the chamber within them.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ._checks import check_int
from .errors import SoftarmInputError
from .spec import NUM_CHAMBERS
from .spec_time import ActuationSpec


def _relax(p: np.ndarray, w: np.ndarray, dt: np.ndarray | float, tau: float, rate: float) -> np.ndarray:
    """Chamber pressure [Pa] a time dt [s] >= 0 after p [Pa], with the delayed command held at w [Pa] (broadcast)."""
    e = w - p
    sign = np.sign(e)
    a = np.abs(e)
    # on the rate limit while |e| > R tau: the ramp lasts (|e| - R tau) / R
    t_ramp = np.maximum(a - rate * tau, 0.0) / rate
    ramp = p + sign * rate * np.minimum(dt, t_ramp)
    if tau == 0.0:
        return np.where(dt < t_ramp, ramp, w)
    # after the ramp (or from the start if |e| <= R tau): e(t) = e_1 exp(-(t - t_ramp) / tau), |e_1| = min(|e|, R tau)
    tail = w - sign * np.minimum(a, rate * tau) * np.exp(-np.maximum(dt - t_ramp, 0.0) / tau)
    return np.where(dt < t_ramp, ramp, tail)


def actuation_step_response(
    p0: np.ndarray | float, u: np.ndarray | float, t: np.ndarray | float, spec: ActuationSpec
) -> np.ndarray:
    """Chamber pressure [Pa] after a command step from p0 to u [Pa] at t = 0, the chamber at rest at p0 before.

    p(t) = p0 until the dead time T_d; then a ramp at the rate limit R while |u - p| > R tau, then the exponential
    u - sign(u - p0) R tau exp(-(t - T_d - t_r) / tau), t_r = (|u - p0| - R tau) / R (tau = 0: p = u after the ramp).

    Args:
        p0: pressure before the step [Pa], any shape broadcastable with `u` and `t`.
        u: commanded pressure from t = 0 on [Pa].
        t: times [s] (t < T_d gives p0).
        spec: the valve + tube.
    """
    p0_, u_, t_ = np.broadcast_arrays(np.asarray(p0, float), np.asarray(u, float), np.asarray(t, float))
    s = np.maximum(t_ - spec.dead_time, 0.0)
    return _relax(p0_, u_, s, spec.time_constant, spec.max_rate)


class Actuation:
    """The valves and tubes of a batch of arms, integrated exactly between the times the caller asks for.

    Usage: `reset(p)` at rest, then alternately `command(t, u)` (a new held command from time t) and
    `advance(times)` (chamber pressures at increasing times). With `ideal=True` the chamber pressure equals the
    command instantly (no delay, lag or rate limit): the switch that turns the effect off.

    Args:
        spec: the valve + tube (`ArmSpec.actuation`).
        batch: number of arms B.
        ideal: chamber pressure = command, instantly.
    """

    def __init__(self, spec: ActuationSpec, batch: int, *, ideal: bool = False) -> None:
        check_int("Actuation", "batch", batch, 1, 2**31 - 1)
        self.spec = spec
        self.batch = int(batch)
        self.ideal = bool(ideal)
        self.reset(np.zeros((self.batch, NUM_CHAMBERS)))

    @property
    def time(self) -> float:
        """Current time [s]."""
        return self._time

    @property
    def pressures(self) -> np.ndarray:
        """Chamber pressures at the current time [Pa]. Shape: (batch, 6)."""
        return self._p.copy()

    @property
    def target(self) -> np.ndarray:
        """The delayed command acting on the chamber now, u(t - T_d) [Pa]. Shape: (batch, 6)."""
        return self._w.copy()

    @property
    def delay(self) -> float:
        """Time [s] from a command to the moment it acts on the chamber (0 when ideal)."""
        return 0.0 if self.ideal else self.spec.dead_time

    def reset(self, pressures: np.ndarray, time: float = 0.0) -> None:
        """Start at rest: chamber pressure = command = `pressures` [Pa] (B, 6), the delay line full of them."""
        self._time = _finite_time(time, "reset time")
        self._p = self._check_pressures(pressures, "reset pressures")
        self._w = self._p.copy()
        self._last_command = self._time
        self._pending: deque[tuple[float, np.ndarray]] = deque()

    def command(self, time: float, pressures: np.ndarray) -> None:
        """A new command [Pa] (B, 6), held from `time` [s] on; it reaches the chambers `delay` seconds later.

        Raises:
            SoftarmInputError: if `time` is before the current time or before the previous command.
        """
        t = _finite_time(time, "command time")
        if t < self._time or t < self._last_command:
            raise SoftarmInputError(
                f"command time {t:g} s is before the current time {self._time:g} s or the previous command "
                f"({self._last_command:g} s); commands must come at non-decreasing times >= the current time"
            )
        u = self._check_pressures(pressures, "commanded pressures")
        self._last_command = t
        effective = t + self.delay
        if effective <= self._time:  # no delay: acts now, and an ideal chamber follows at once
            self._w = u
            if self.ideal:
                self._p = u.copy()
        else:
            self._pending.append((effective, u))

    def advance(self, times: np.ndarray) -> np.ndarray:
        """Integrate to each of `times` [s] (K,), increasing and after the current time; chamber pressures [Pa].

        Returns:
            Shape (K, batch, 6); the state ends at `times[-1]`.
        """
        ts = np.asarray(times, dtype=float)
        if ts.ndim != 1 or ts.size == 0 or not np.isfinite(ts).all():
            raise SoftarmInputError(f"times must be a non-empty 1-D array of finite times [s], got shape {ts.shape}")
        if ts[0] <= self._time or np.any(np.diff(ts) <= 0.0):
            raise SoftarmInputError(
                f"times must increase strictly, starting after the current time {self._time:g} s; got "
                f"{ts[0]:g} s first and {int(np.sum(np.diff(ts) <= 0.0))} non-increasing step(s)"
            )
        out = np.empty((ts.size, self.batch, NUM_CHAMBERS))
        for k, t_k in enumerate(ts):
            while self._pending and self._pending[0][0] <= t_k:
                t_e, u = self._pending.popleft()
                self._move_to(t_e)
                self._w = u
            self._move_to(float(t_k))
            out[k] = self._p
        return out

    def _move_to(self, t: float) -> None:
        if self.ideal:
            self._p = self._w.copy()
        else:
            self._p = _relax(self._p, self._w, t - self._time, self.spec.time_constant, self.spec.max_rate)
        self._time = t

    def _check_pressures(self, pressures: np.ndarray, what: str) -> np.ndarray:
        p = np.array(pressures, dtype=float)  # a copy: the caller's array is never aliased
        if p.shape != (self.batch, NUM_CHAMBERS):
            raise SoftarmInputError(f"{what} must have shape ({self.batch}, 6) [Pa], got {p.shape}")
        if not np.isfinite(p).all():
            raise SoftarmInputError(f"{what} must be finite [Pa]; got {p[~np.isfinite(p)][0]}")
        return p


def _finite_time(value: float, what: str) -> float:
    t = float(value)
    if not math.isfinite(t):
        raise SoftarmInputError(f"{what} = {value!r} s must be a finite number of seconds")
    return t
