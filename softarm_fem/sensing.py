"""The tip sensor of the lab's arm (optical motion capture): sampled, late and noisy (pure numpy, batched).

The sensor samples the true tip at its own ticks t_k = k / rate (`SensingSpec.rate`), whatever the plant's or the
controller's time steps are. A sample becomes available `latency` seconds after it was taken and carries Gaussian
noise N(0, noise^2) on each coordinate. A read at time t returns the newest available sample, the one of the tick
t_k <= t - latency, with the true tip at t_k linearly interpolated from the history the plant recorded.

The noise of tick k is the k-th draw (counted from the first tick after a reset) of
`numpy.random.Generator(PCG64(seed))`, drawn in tick order, so one seed gives one noise sequence however the
caller chunks time: the readings depend only on the read times, not on how often or where the plant recorded.
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import check_int
from .errors import SoftarmInputError
from .spec_time import SensingSpec, check_seed

TICK_TOLERANCE = 1e-9  # [ticks] a read within 1e-9 tick periods after a tick's availability sees it (float round-off)
_DRAW_CHUNK = 4096  # [ticks] noise drawn per call while catching up on ticks nobody read (bounds the memory)


class TipSensor:
    """Motion capture of a batch of arm tips.

    Usage: `reset(t0, tip)` with the arm at rest, then alternately `record(times, tips)` (the true tips at the
    plant's time steps) and `read(t)` at non-decreasing times. With `enabled=False` a read returns the true tip at t
    exactly (no sampling, latency or noise): the switch that turns the sensor's effects off.

    Args:
        spec: the sensor (`ArmSpec.sensing`).
        batch: number of arms B.
        seed: seed of the noise sequence; None takes `spec.seed`.
        enabled: False reads the true tip.
    """

    def __init__(self, spec: SensingSpec, batch: int, seed: int | None = None, *, enabled: bool = True) -> None:
        check_int("TipSensor", "batch", batch, 1, 2**31 - 1)
        self.spec = spec
        self.batch = int(batch)
        self.enabled = bool(enabled)
        self._rng = np.random.Generator(np.random.PCG64(spec.seed if seed is None else check_seed("", "seed", seed)))
        self.reset(0.0, np.zeros((self.batch, 3)))

    @property
    def time(self) -> float:
        """Time [s] up to which the true tip has been recorded."""
        return float(self._times[-1])

    def tick(self, t: float) -> int:
        """Index k of the newest sample available at time t [s]: the largest k with k / rate <= t - latency."""
        return math.floor((t - self.spec.latency) * self.spec.rate + TICK_TOLERANCE)

    def reset(self, t0: float, tip: np.ndarray, seed: int | None = None) -> None:
        """Start the history at rest: the true tip [m] (B, 3) held at `tip` until `t0` [s].

        Args:
            t0: reset time [s].
            tip: true tip positions [m]. Shape: (batch, 3).
            seed: restart the noise sequence from this seed; None continues the current sequence.
        """
        t = float(t0)
        if not math.isfinite(t):
            raise SoftarmInputError(f"reset time t0 = {t0!r} s must be a finite number of seconds")
        if seed is not None:
            self._rng = np.random.Generator(np.random.PCG64(check_seed("", "seed", seed)))
        self._times = np.array([t])
        self._tips = self._check_tips(tip, (self.batch, 3))[None]
        self._last_read = t
        self._next_tick = self.tick(t)  # the first tick a read after t0 can see
        self._noise = np.zeros((self.batch, 3))  # standard-normal draw of tick `_next_tick - 1`

    def record(self, times: np.ndarray, tips: np.ndarray) -> None:
        """Add the true tips [m] (K, B, 3) at `times` [s] (K,), increasing and after the last recorded time."""
        ts = np.asarray(times, dtype=float)
        if ts.ndim != 1 or ts.size == 0 or not np.isfinite(ts).all():
            raise SoftarmInputError(f"times must be a non-empty 1-D array of finite times [s], got shape {ts.shape}")
        if ts[0] <= self._times[-1] or np.any(np.diff(ts) <= 0.0):
            raise SoftarmInputError(
                f"times must increase strictly, starting after the last recorded time {self._times[-1]:g} s; got "
                f"{ts[0]:g} s first"
            )
        x = self._check_tips(tips, (ts.size, self.batch, 3))
        self._times = np.concatenate([self._times, ts])
        self._tips = np.concatenate([self._tips, x])

    def read(self, t: float) -> np.ndarray:
        """The reading at time t [s]: the newest available sample, noisy. Shape: (batch, 3) [m].

        Raises:
            SoftarmInputError: if t is before the previous read or the reset, or the sample needs a true tip
                that has not been recorded yet.
        """
        t = float(t)
        if not math.isfinite(t) or t < self._last_read:
            raise SoftarmInputError(
                f"read time {t:g} s is before the previous read ({self._last_read:g} s) or the reset; the sensor is "
                "read at non-decreasing times"
            )
        if not self.enabled:
            sample_time = t
        else:
            k = self.tick(t)
            self._draw_through(k)
            sample_time = k / self.spec.rate
        if sample_time > self._times[-1]:
            raise SoftarmInputError(
                f"the reading at {t:g} s needs the true tip at {sample_time:g} s, but it is recorded only up to "
                f"{self._times[-1]:g} s; record the plant's tip before reading"
            )
        self._last_read = t
        tip = self._interpolate(sample_time)
        self._forget_before(sample_time)
        if not self.enabled:
            return tip
        return tip + self.spec.noise * self._noise

    def _draw_through(self, k: int) -> None:
        """Draw the noise of every tick up to k in tick order; keep that of tick k."""
        while self._next_tick <= k:
            n = min(k - self._next_tick + 1, _DRAW_CHUNK)
            self._noise = self._rng.standard_normal((n, self.batch, 3))[-1]
            self._next_tick += n

    def _interpolate(self, tq: float) -> np.ndarray:
        i = int(np.searchsorted(self._times, tq, side="right")) - 1
        if i < 0:  # before the reset: the arm was at rest
            return self._tips[0].copy()
        if i >= self._times.size - 1:
            return self._tips[-1].copy()
        w = (tq - self._times[i]) / (self._times[i + 1] - self._times[i])
        return (1.0 - w) * self._tips[i] + w * self._tips[i + 1]

    def _forget_before(self, tq: float) -> None:
        # reads never go back in time, so the history before the last sample at or before tq is not needed again
        i = int(np.searchsorted(self._times, tq, side="right")) - 1
        if i > 0:
            self._times = self._times[i:]
            self._tips = self._tips[i:]

    def _check_tips(self, tips: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        x = np.array(tips, dtype=float)  # a copy: the caller's array is never aliased
        if x.shape != shape:
            raise SoftarmInputError(f"tip positions must have shape {shape} [m], got {x.shape}")
        if not np.isfinite(x).all():
            raise SoftarmInputError(f"tip positions must be finite [m]; got {x[~np.isfinite(x)][0]}")
        return x
