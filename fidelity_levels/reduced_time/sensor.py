"""The tip sensor in torch: sampled, late and noisy (`softarm_fem.sensing.TipSensor` for a batch on one clock).

A read at time t returns the sample of the newest tick t_k = k / rate <= t - latency, the true tip there linearly
interpolated from the tips the model recorded (as the numpy sensor does), plus N(0, noise^2) per coordinate.

Approximation, documented in docs/modelling.md: the noise comes from a `torch.Generator`, one standard-normal draw
(B, 3) per tick that a read sees (the ticks nobody reads draw nothing), so the noise has the numpy sensor's
distribution, independent across ticks, rows and coordinates, but not its PCG64 sequence. The same generator state
gives the same readings.

Per-row noise (domain randomisation, `config.RowVariation.noise`): `reset(..., noise=sigma)` scales the same
standard-normal draws by each row's own standard deviation, so the generator's sequence does not change.
"""

from __future__ import annotations

import math

import torch

from softarm_fem.sensing import TICK_TOLERANCE
from softarm_fem.spec_time import SensingSpec


class TorchTipSensor:
    """Motion capture of a batch of tips on one clock. `enabled=False` reads the true tip at the read time.

    Args:
        spec: the sensor (`ArmSpec.sensing`).
        enabled: False switches the sensor's effects off.
    """

    def __init__(self, spec: SensingSpec, *, enabled: bool = True) -> None:
        self.spec = spec
        self.enabled = bool(enabled)
        # history kept: the latency plus one tick, and one more recorded interval to interpolate across
        self._keep = float(spec.latency) + 1.0 / float(spec.rate)
        self._times: list[float] = [0.0]
        self._tips: list[torch.Tensor] = []
        self._generator: torch.Generator | None = None
        self._tick = -(2**62)
        self._noise: torch.Tensor | None = None
        self._sigma: float | torch.Tensor = float(spec.noise)

    @property
    def history(self) -> float:
        """How far back [s] from the newest read time a sample can lie (0 when disabled)."""
        return self._keep if self.enabled else 0.0

    def tick(self, t: float) -> int:
        """Index k of the newest sample available at time t [s]."""
        return math.floor((t - self.spec.latency) * self.spec.rate + TICK_TOLERANCE)

    def reset(
        self,
        t0: float,
        tip: torch.Tensor,
        generator: torch.Generator | None = None,
        noise: torch.Tensor | None = None,
    ) -> None:
        """At rest at `tip` [m] (B, 3) until `t0` [s]; the noise is drawn from `generator` (None: a fresh one seeded
        with the arm's `sensing.seed`).

        Args:
            noise: per-row standard deviations [m] (B, 1), each >= 0 (checked by the caller), in the tips' dtype and
                device; None: the spec's `noise` for every row.
        """
        if noise is None:
            self._sigma = float(self.spec.noise)
        else:
            self._sigma = noise.reshape(-1, 1).expand_as(tip).contiguous()
        if generator is None:
            generator = torch.Generator(device=tip.device).manual_seed(int(self.spec.seed))
        self._generator = generator
        self._times = [float(t0)]
        self._tips = [tip]
        self._tick = self.tick(float(t0)) - 1
        self._noise = torch.zeros_like(tip)

    def record(self, times: list[float], tips: torch.Tensor) -> None:
        """Add the true tips [m] (K, B, 3) at `times` [s] (K increasing floats after the last recorded time)."""
        self._times.extend(float(t) for t in times)
        self._tips.extend(tips.unbind(0))
        # forget what no later read can need (reads never go back in time)
        horizon = self._times[-1] - self._keep
        i = 0
        while i + 2 < len(self._times) and self._times[i + 1] <= horizon:
            i += 1
        if i:
            del self._times[:i], self._tips[:i]

    def read(self, t: float) -> torch.Tensor:
        """The reading at time t [s] (not before the previous read), shape (B, 3) [m]."""
        if not self.enabled:
            return self._interpolate(t)
        k = self.tick(t)
        if k > self._tick:  # a new sample: its own noise
            assert self._generator is not None and self._noise is not None
            tip = self._tips[-1]
            self._noise = torch.randn(tip.shape, generator=self._generator, dtype=tip.dtype, device=tip.device)
            self._tick = k
        assert self._noise is not None
        return self._interpolate(self._tick / self.spec.rate) + self._sigma * self._noise

    def _interpolate(self, tq: float) -> torch.Tensor:
        ts = self._times
        if tq <= ts[0]:
            return self._tips[0]
        if tq >= ts[-1]:
            return self._tips[-1]
        i = next(j for j in range(len(ts) - 1, -1, -1) if ts[j] <= tq)
        w = (tq - ts[i]) / (ts[i + 1] - ts[i])
        return torch.lerp(self._tips[i], self._tips[i + 1], w)


__all__ = ["TorchTipSensor"]
