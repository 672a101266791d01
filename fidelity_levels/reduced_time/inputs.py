"""What drives the arm in time, in torch: valve + tube (`TorchActuation`) and the creep filter (`TorchCreep`).

Exact ports of `softarm_fem.actuation.Actuation` and `softarm_fem.creep.Creep` for a batch that shares one clock:
the same closed form of the rate-limited first-order lag behind a dead time, and the same exact discretisation of
the Prony creep for a chamber pressure linear between samples (the same propagators, from `scipy.linalg.expm`).
Times are Python floats (every row of the batch is at the same time); pressures are (B, 6) tensors [Pa] of any
float dtype and device. tests/fidelity_levels/test_reduced_time.py holds them against the numpy models.

Per-row variation (domain randomisation, `config.RowVariation`): `TorchActuation.reset` takes a time constant per
row, `TorchCreep.reset` a factor on the Prony moduli per row; without them the arm's scalars are used, as before.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import torch

from softarm_fem.creep import creep_propagator, creep_system
from softarm_fem.spec import MaterialSpec
from softarm_fem.spec_time import ActuationSpec


def _expm(x: torch.Tensor) -> torch.Tensor:
    """exp of every matrix of x (..., k, k), to round-off (float64: ~1e-16 relative, as `scipy.linalg.expm`).

    The Taylor series of y = x / 2^s (1-norm <= 1/2) up to the term where the next one is below 2^-60 (Horner), then
    s squarings. `torch.linalg.matrix_exp` is ~1e-13 off on the creep's propagators, which the exact port would see.
    """
    norm = float(x.abs().sum(-2).amax()) if x.numel() else 0.0
    s = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    y = x / 2.0**s
    r = norm / 2.0**s
    degree, term = 0, r  # term: r^(degree + 1) / (degree + 1)!, the size of the first term left out
    while term > 2.0**-60 and degree < 40:
        degree += 1
        term *= r / (degree + 1)
    eye = torch.eye(x.shape[-1], dtype=x.dtype, device=x.device).expand_as(x)
    e = eye
    for j in range(degree, 0, -1):  # I + y (I + y / 2 (I + y / 3 (...)))
        e = eye + (y @ e) / j
    for _ in range(s):
        e = e @ e
    return e


_RowPropagator = tuple[list[list[torch.Tensor]], list[torch.Tensor], list[torch.Tensor]]
"""Phi (n x n), Gamma_0 (n), Gamma_1 (n) of one creep step, one (B, 6) tensor per entry (a propagator per row)."""


def relax(p: torch.Tensor, w: torch.Tensor, dts: list[float], tau: float | torch.Tensor, rate: float) -> torch.Tensor:
    """Chamber pressures [Pa] (K, B, 6) at the times dts [s] (K floats >= 0) after p [Pa] (B, 6), the delayed command
    held at w [Pa] (B, 6).

    dp/dt = clip((w - p) / tau, -R, R): a ramp at R while |w - p| > R tau, then e(t) = e_1 exp(-(t - t_ramp) / tau)
    (`softarm_fem.actuation.actuation_step_response` after its dead time, term by term; the times are scalars, so
    every operation is on (B, 6) tensors).
    `tau` [s]: one float (>= 0; 0: the rate limit alone), or a tensor per row (B, 1) or (B, 6), each > 0.
    """
    e = w - p
    sign = torch.sign(e)
    a = torch.abs(e)
    t_ramp = torch.clamp(a - rate * tau, min=0.0) / rate
    ramping = sign * rate
    settling = sign * (torch.clamp(a, max=rate * tau) if isinstance(tau, float) else torch.minimum(a, rate * tau))
    instant = isinstance(tau, float) and tau == 0.0
    decay = 0.0 if instant else -1.0 / tau
    out = []
    for dt in dts:
        ramp = torch.addcmul(p, ramping, torch.clamp(t_ramp, max=dt))
        if instant:
            out.append(torch.where(dt < t_ramp, ramp, w))
            continue
        tail = w - settling * torch.exp(torch.clamp(dt - t_ramp, min=0.0) * decay)
        out.append(torch.where(dt < t_ramp, ramp, tail))
    return torch.stack(out)


class TorchActuation:
    """The valves and tubes of a batch of arms (`softarm_fem.actuation.Actuation` in torch, one shared clock).

    Usage: `reset(p)`, then alternately `command(t, u)` and `advance(times)`. `ideal=True`: chamber = command.
    `reset(p, time_constant=tau)` gives each row its own time constant until the next reset (dead time and rate
    limit stay the spec's).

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
        self._tau: float | torch.Tensor = float(spec.time_constant)

    @property
    def pressures(self) -> torch.Tensor:
        """Chamber pressures at the current time [Pa]. Shape: (B, 6)."""
        return self._p

    def reset(self, pressures: torch.Tensor, time: float = 0.0, time_constant: torch.Tensor | None = None) -> None:
        """At rest at `pressures` [Pa] (B, 6) at `time` [s], the delay line full of them.

        Args:
            time_constant: per-row first-order time constants [s] (B, 1), each > 0 (checked by the caller), in the
                pressures' dtype and device; None: the spec's `time_constant` for every row.
        """
        self._time = float(time)
        self._p = pressures.clone()
        if time_constant is None:
            self._tau = float(self.spec.time_constant)
        else:
            # expanded to the pressures' shape: same-shaped elementwise work is faster than broadcasting on the CPU
            self._tau = time_constant.reshape(-1, 1).expand_as(self._p).contiguous()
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
        return relax(self._p, self._w, [t - self._time for t in times], self._tau, float(self.spec.max_rate))


class TorchCreep:
    """Effective pressures of a batch of arms' chambers (`softarm_fem.creep.Creep` in torch, one shared clock).

    The chamber pressure is linear between the samples given; `enabled=False` (or no Prony terms): P_e = p. The
    internal variables are kept as one (B, 6) tensor per Prony term, and the propagator's entries (the same for every
    row) are Python floats, so every operation is on (B, 6) tensors.

    `reset(p, scale=c)` multiplies every Prony modulus of row b by c_b until the next reset. The moduli enter the
    system matrix too (A = diag(1/tau) (g 1^T - I): the internal variables feed back through P_e), so the scaled
    creep is not the nominal one rescaled: each row gets its own exact propagator (`_expm`, a batched exponential of the
    rows' augmented systems, in float64, once per step length and reset), with entries (B, 6) tensors.
    """

    def __init__(self, material: MaterialSpec, *, enabled: bool = True) -> None:
        self.material = material
        self.enabled = bool(enabled) and len(material.prony_moduli) > 0
        self._g = [float(g) for g in material.prony_moduli]
        self._relaxed_share = 1.0 - float(sum(self._g))
        self._a, self._b = creep_system(material)
        self._cache: dict[float, tuple[list[list[float]], list[float], list[float]]] = {}
        self._row_cache: dict[float, _RowPropagator] = {}
        self._scale: torch.Tensor | None = None
        self._time = 0.0

    def reset(self, pressures: torch.Tensor, time: float = 0.0, scale: torch.Tensor | None = None) -> None:
        """Fully relaxed at `pressures` [Pa] (B, 6): r_i = g_i p.

        Args:
            scale: per-row factors [-] (B, 1) on every Prony modulus, each >= 0 with scale * sum(g) < 1 (checked by
                the caller), in the pressures' dtype and device; None: the material's moduli for every row. Ignored
                when the creep is off.
        """
        self._time = float(time)
        self._p = pressures.clone()
        self._row_cache = {}
        if scale is None or not self.enabled:
            self._scale = None
            self._r = [self._p * g for g in self._g]
            return
        c = scale.reshape(-1, 1)
        self._scale = c
        self._row_share = (1.0 - c * float(sum(self._g))).expand_as(self._p).contiguous()
        self._r = [self._p * (c * g) for g in self._g]

    def advance(self, times: list[float], pressures: torch.Tensor) -> torch.Tensor:
        """Effective pressures [Pa] (K, B, 6) at `times` [s] (K floats) with chamber `pressures` (K, B, 6) there."""
        if not self.enabled:
            self._p, self._time = pressures[-1], times[-1]
            return pressures
        if self._scale is not None:
            return self._advance_rows(times, pressures)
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

    def _advance_rows(self, times: list[float], pressures: torch.Tensor) -> torch.Tensor:
        """`advance` with a propagator per row (a creep scale per row)."""
        out = []
        n = len(self._g)
        for k, t in enumerate(times):
            phi, gamma0, gamma1 = self._row_propagator(t - self._time)
            p1 = pressures[k]
            new = []
            for i in range(n):
                acc = torch.addcmul(self._p * gamma0[i], p1, gamma1[i])
                for j in range(n):
                    acc = torch.addcmul(acc, self._r[j], phi[i][j])
                new.append(acc)
            self._r, self._p, self._time = new, p1, t
            # P_e = (1 - c G) p + sum_i r_i
            pe = p1 * self._row_share
            for r in self._r:
                pe = pe + r
            out.append(pe)
        return torch.stack(out)

    def _row_propagator(self, h: float) -> _RowPropagator:
        """Phi, Gamma_0, Gamma_1 of a step of length h [s] per row, as `creep_propagator` (entries (B, 6))."""
        hit = self._row_cache.get(h)
        if hit is not None:
            return hit
        assert self._scale is not None
        like = self._p
        c = self._scale[:, 0].to(torch.float64)  # (B,)
        n = len(self._g)
        g = torch.tensor(self._g, dtype=torch.float64, device=c.device)
        tau = torch.tensor(self.material.prony_times, dtype=torch.float64, device=c.device)
        gc = c[:, None] * g  # (B, n) the rows' moduli
        # creep_system with the rows' moduli: A = diag(1/tau) (g 1^T - I), b = (1 - G) g / tau
        m = torch.zeros(c.shape[0], n + 2, n + 2, dtype=torch.float64, device=c.device)
        m[:, :n, :n] = (gc[:, :, None] - torch.eye(n, dtype=torch.float64, device=c.device)) / tau[:, None]
        m[:, :n, n] = (1.0 - gc.sum(1, keepdim=True)) * gc / tau
        m[:, n, n + 1] = 1.0
        e = _expm(m * h)
        slope = e[:, :n, n + 1] / h

        def rows(v: torch.Tensor) -> torch.Tensor:  # (B,) float64 -> (B, 6) in the model's dtype
            return v.to(like.dtype)[:, None].expand_as(like).contiguous()

        entry = (
            [[rows(e[:, i, j]) for j in range(n)] for i in range(n)],
            [rows(e[:, i, n] - slope[:, i]) for i in range(n)],
            [rows(slope[:, i]) for i in range(n)],
        )
        if len(self._row_cache) >= 256:
            self._row_cache.clear()
        self._row_cache[h] = entry
        return entry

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
