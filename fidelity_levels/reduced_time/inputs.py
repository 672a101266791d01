"""What drives the arm in time, in torch: valve + tube (`TorchActuation`) and the creep filter (`TorchCreep`).

Exact ports of `softarm_fem.actuation.Actuation` and `softarm_fem.creep.Creep` for a batch that shares one clock:
the same closed form of the rate-limited first-order lag behind a dead time, and the same exact discretisation of
the Prony creep for a chamber pressure linear between samples (the same propagators, from `scipy.linalg.expm`).
Times are Python floats (every row of the batch is at the same time); pressures are (B, 6) tensors [Pa] of any
float dtype and device. tests/fidelity_levels/test_reduced_time.py holds them against the numpy models.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import torch

from softarm_fem.creep import creep_propagator, creep_system
from softarm_fem.spec import MaterialSpec
from softarm_fem.spec_time import ActuationSpec


def relax(p: torch.Tensor, w: torch.Tensor, dts: list[float], tau: float, rate: float) -> torch.Tensor:
    """Chamber pressures [Pa] (K, B, 6) at the times dts [s] (K floats >= 0) after p [Pa] (B, 6), the delayed command
    held at w [Pa] (B, 6).

    dp/dt = clip((w - p) / tau, -R, R): a ramp at R while |w - p| > R tau, then e(t) = e_1 exp(-(t - t_ramp) / tau)
    (`softarm_fem.actuation._relax`, term by term; the times are scalars, so every operation is on (B, 6) tensors).
    """
    e = w - p
    sign = torch.sign(e)
    a = torch.abs(e)
    t_ramp = torch.clamp(a - rate * tau, min=0.0) / rate
    ramping = sign * rate
    settling = sign * torch.clamp(a, max=rate * tau)
    out = []
    for dt in dts:
        ramp = torch.addcmul(p, ramping, torch.clamp(t_ramp, max=dt))
        if tau == 0.0:
            out.append(torch.where(dt < t_ramp, ramp, w))
            continue
        tail = w - settling * torch.exp(torch.clamp(dt - t_ramp, min=0.0) * (-1.0 / tau))
        out.append(torch.where(dt < t_ramp, ramp, tail))
    return torch.stack(out)


class TorchActuation:
    """The valves and tubes of a batch of arms (`softarm_fem.actuation.Actuation` in torch, one shared clock).

    Usage: `reset(p)`, then alternately `command(t, u)` and `advance(times)`. `ideal=True`: chamber = command.

    Args:
        spec: the valve + tube (`ArmSpec.actuation`).
        ideal: chamber pressure = command, instantly (the lag effect off).
    """

    def __init__(self, spec: ActuationSpec, *, ideal: bool = False) -> None:
        self.spec = spec
        self.ideal = bool(ideal)
        self.delay = 0.0 if self.ideal else float(spec.dead_time)
        self._time = 0.0
        self._pending: deque[tuple[float, torch.Tensor]] = deque()

    @property
    def pressures(self) -> torch.Tensor:
        """Chamber pressures at the current time [Pa]. Shape: (B, 6)."""
        return self._p

    def reset(self, pressures: torch.Tensor, time: float = 0.0) -> None:
        """At rest at `pressures` [Pa] (B, 6) at `time` [s], the delay line full of them."""
        self._time = float(time)
        self._p = pressures.clone()
        self._w = self._p
        self._last_command = self._time
        self._pending = deque()

    def command(self, time: float, pressures: torch.Tensor) -> None:
        """A new command [Pa] (B, 6), held from `time` [s] (>= the current time and the previous command) on."""
        t = float(time)
        if t < self._time or t < self._last_command:
            raise ValueError(f"command time {t:g} s is before the current time {self._time:g} s or the last command")
        self._last_command = t
        effective = t + self.delay
        if effective <= self._time:
            self._w = pressures
            if self.ideal:
                self._p = pressures
        else:
            self._pending.append((effective, pressures))

    def advance(self, times: list[float]) -> torch.Tensor:
        """Chamber pressures [Pa] (K, B, 6) at `times` [s] (K increasing floats after the current time).

        Between breakpoints (the delayed commands' arrivals) the closed form is evaluated at every sample at once.
        """
        if not times or times[0] <= self._time or any(b <= a for a, b in zip(times, times[1:], strict=False)):
            raise ValueError(f"times must increase strictly, starting after the current time {self._time:g} s")
        out: list[torch.Tensor] = []
        k = 0
        while k < len(times):
            t_e = self._pending[0][0] if self._pending else math.inf
            j = k
            while j < len(times) and times[j] < t_e:
                j += 1
            if j > k:  # samples before the next arrival
                out.append(self._relax_to(times[k:j]))
                self._p, self._time = out[-1][-1], times[j - 1]
                k = j
            if k < len(times):  # the next command arrives at t_e <= times[k]
                self._p = self._relax_to([t_e])[0]
                self._time = t_e
                self._w = self._pending.popleft()[1]
        return torch.cat(out)

    def _relax_to(self, times: list[float]) -> torch.Tensor:
        if self.ideal:
            return self._w.expand(len(times), *self._w.shape)
        s = self.spec
        return relax(self._p, self._w, [t - self._time for t in times], float(s.time_constant), float(s.max_rate))


class TorchCreep:
    """Effective pressures of a batch of arms' chambers (`softarm_fem.creep.Creep` in torch, one shared clock).

    The chamber pressure is linear between the samples given; `enabled=False` (or no Prony terms): P_e = p. The
    internal variables are kept as one (B, 6) tensor per Prony term, and the propagator's entries (the same for every
    row) are Python floats, so every operation is on (B, 6) tensors.
    """

    def __init__(self, material: MaterialSpec, *, enabled: bool = True) -> None:
        self.material = material
        self.enabled = bool(enabled) and len(material.prony_moduli) > 0
        self._g = [float(g) for g in material.prony_moduli]
        self._relaxed_share = 1.0 - float(sum(self._g))
        self._a, self._b = creep_system(material)
        self._cache: dict[float, tuple[list[list[float]], list[float], list[float]]] = {}
        self._time = 0.0

    def reset(self, pressures: torch.Tensor, time: float = 0.0) -> None:
        """Fully relaxed at `pressures` [Pa] (B, 6): r_i = g_i p."""
        self._time = float(time)
        self._p = pressures.clone()
        self._r = [self._p * g for g in self._g]

    def advance(self, times: list[float], pressures: torch.Tensor) -> torch.Tensor:
        """Effective pressures [Pa] (K, B, 6) at `times` [s] (K floats) with chamber `pressures` (K, B, 6) there."""
        if not self.enabled:
            self._p, self._time = pressures[-1], times[-1]
            return pressures
        out = []
        n = len(self._g)
        for k, t in enumerate(times):
            phi, gamma0, gamma1 = self._propagator(t - self._time)
            p1 = pressures[k]
            # r(t + h) = Phi r + Gamma_0 p(t) + Gamma_1 p(t + h), exact for p linear over the step
            new = []
            for i in range(n):
                acc = torch.add(self._p * gamma0[i], p1, alpha=gamma1[i])
                for j in range(n):
                    acc = torch.add(acc, self._r[j], alpha=phi[i][j])
                new.append(acc)
            self._r, self._p, self._time = new, p1, t
            # P_e = (1 - G) p + sum_i r_i
            pe = p1 * self._relaxed_share
            for r in self._r:
                pe = pe + r
            out.append(pe)
        return torch.stack(out)

    def _propagator(self, h: float) -> tuple[list[list[float]], list[float], list[float]]:
        hit = self._cache.get(h)
        if hit is not None:
            return hit
        phi, gamma0, gamma1 = creep_propagator(np.asarray(self._a), np.asarray(self._b), h)
        entry = (phi.tolist(), gamma0.tolist(), gamma1.tolist())
        if len(self._cache) >= 256:
            self._cache.clear()
        self._cache[h] = entry
        return entry


__all__ = ["TorchActuation", "TorchCreep", "relax"]
