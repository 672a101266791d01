"""Creep of the chamber law: quasi-linear viscoelasticity with a Prony series (pure numpy, batched).

The silicone relaxes as G(t) / G_0 = 1 - sum_i g_i (1 - exp(-t / tau_i)) (`MaterialSpec.prony_moduli`,
`prony_times`); its relaxed modulus mu (`shear_modulus`) is the one of the static chamber law
p A_c = mu A_w (lambda - lambda^-3). Write f(lambda) = lambda - lambda^-3 and c = A_c / (mu A_w)
(`softarm_fem.chamber.load_ratio`). Quasi-linear viscoelasticity puts the relaxation on f:

    p A_c = mu_0 A_w (f(lambda) - sum_i q_i),   dq_i/dt = (g_i f(lambda) - q_i) / tau_i,   mu_0 = mu / (1 - G)

with G = sum_i g_i. The *effective pressure* P_e is the pressure that, through the elastic (relaxed) law, gives the
current stretch: c P_e = f(lambda). With r_i = q_i / c this is a linear ODE driven by the chamber pressure p:

    P_e = (1 - G) p + sum_i r_i,   dr_i/dt = (g_i P_e - r_i) / tau_i

At constant p it relaxes to P_e = p (the static FE model is the fully relaxed arm); a step gives P_e(0+) = (1 - G) p
(the stiffer instantaneous response, a smaller stretch), after which the chamber keeps lengthening. For one term and a
step from 0 held since t = 0: P_e(t) = p [1 - g exp(-(1 - g) t / tau)]. P_e is a weighted average of the pressure
history (the creep function of a Prony series is monotone), so it never leaves the range of the pressures applied.

`Creep` integrates the ODE exactly for a chamber pressure taken piecewise linear between samples: the state
(r, p, dp/dt) of each step evolves by the matrix exponential of the augmented linear system.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from ._checks import check_int
from .errors import SoftarmInputError
from .spec import NUM_CHAMBERS, ArmSpec, MaterialSpec

_CACHE_SIZE = 256  # step lengths whose propagators are kept; a fixed-step caller needs one


def creep_step_response(p: np.ndarray | float, t: np.ndarray | float, material: MaterialSpec) -> np.ndarray:
    """Effective pressure [Pa] for a pressure step from 0 to p [Pa] at t = 0 (closed form, at most one Prony term).

    P_e(t) = p [1 - g exp(-(1 - g) t / tau)] for t >= 0, 0 before; an elastic material gives P_e = p.

    Raises:
        SoftarmInputError: if the material has more than one Prony term (use `Creep` for those).
    """
    p_, t_ = np.broadcast_arrays(np.asarray(p, float), np.asarray(t, float))
    if len(material.prony_moduli) > 1:
        raise SoftarmInputError(
            f"material.prony_moduli has {len(material.prony_moduli)} terms; the closed-form step response is for "
            "at most one (integrate with softarm_fem.creep.Creep for more)"
        )
    if not material.prony_moduli:
        return np.where(t_ >= 0.0, p_, 0.0)
    g, tau = material.prony_moduli[0], material.prony_times[0]
    return np.where(t_ >= 0.0, p_ * (1.0 - g * np.exp(-(1.0 - g) * np.maximum(t_, 0.0) / tau)), 0.0)


def creep_system(material: MaterialSpec) -> tuple[np.ndarray, np.ndarray]:
    """The internal-variable ODE dr/dt = A r + b p of the Prony series, for one chamber.

    Returns:
        A (n, n) [1/s] and b (n,) [1/s], n the number of Prony terms: A = diag(1/tau) (g 1^T - I),
        b = (1 - G) g / tau.
    """
    g = np.asarray(material.prony_moduli, dtype=float)
    tau = np.asarray(material.prony_times, dtype=float)
    a = (np.outer(g, np.ones_like(g)) - np.eye(g.size)) / tau[:, None]
    return a, (1.0 - g.sum()) * g / tau


class Creep:
    """Effective pressures of a batch of arms' chambers, integrated exactly for piecewise-linear chamber pressures.

    Usage: `reset(p)` (fully relaxed at p), then `advance(times, pressures)` with the chamber pressures at
    increasing times; between the previous sample and each new one the pressure is taken linear. With
    `enabled=False`, or a material without Prony terms, P_e = p (the elastic chamber law).

    Args:
        material: the silicone (`ArmSpec.material`).
        batch: number of arms B.
        enabled: False switches the creep off.
    """

    def __init__(self, material: MaterialSpec, batch: int, *, enabled: bool = True) -> None:
        check_int("Creep", "batch", batch, 1, 2**31 - 1)
        self.material = material
        self.batch = int(batch)
        self.enabled = bool(enabled) and len(material.prony_moduli) > 0
        self._g = np.asarray(material.prony_moduli, dtype=float)
        self._relaxed_share = 1.0 - float(self._g.sum())
        self._a, self._b = creep_system(material)
        self._propagators: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.reset(np.zeros((self.batch, NUM_CHAMBERS)))

    @property
    def time(self) -> float:
        """Current time [s]."""
        return self._time

    @property
    def effective(self) -> np.ndarray:
        """Effective pressures at the current time [Pa]. Shape: (batch, 6)."""
        return self._effective(self._p)

    @property
    def pressures(self) -> np.ndarray:
        """The last chamber pressures given [Pa]. Shape: (batch, 6)."""
        return self._p.copy()

    def reset(self, pressures: np.ndarray, time: float = 0.0) -> None:
        """Fully relaxed at `pressures` [Pa] (B, 6) (held there forever before `time` [s]): r_i = g_i p."""
        t = float(time)
        if not math.isfinite(t):
            raise SoftarmInputError(f"reset time = {time!r} s must be a finite number of seconds")
        self._time = t
        self._p = self._check_pressures(pressures, (self.batch, NUM_CHAMBERS))
        self._r = self._p[..., None] * self._g  # (B, 6, n)

    def advance(self, times: np.ndarray, pressures: np.ndarray) -> np.ndarray:
        """Integrate to `times` [s] (K,) with chamber `pressures` [Pa] (K, B, 6) there; effective pressures [Pa].

        The chamber pressure is linear between the previous sample (the current time) and each new one.

        Returns:
            Shape (K, batch, 6); the state ends at `times[-1]`.
        """
        ts = np.asarray(times, dtype=float)
        if ts.ndim != 1 or ts.size == 0 or not np.isfinite(ts).all():
            raise SoftarmInputError(f"times must be a non-empty 1-D array of finite times [s], got shape {ts.shape}")
        if ts[0] <= self._time or np.any(np.diff(ts) <= 0.0):
            raise SoftarmInputError(
                f"times must increase strictly, starting after the current time {self._time:g} s; got {ts[0]:g} s first"
            )
        ps = self._check_pressures(pressures, (ts.size, self.batch, NUM_CHAMBERS))
        out = np.empty_like(ps)
        for k in range(ts.size):
            if self.enabled:
                phi, gamma0, gamma1 = self._propagator(float(ts[k]) - self._time)
                # r(t + h) = Phi r + Gamma_0 p(t) + Gamma_1 p(t + h), exact for p linear over the step
                self._r = self._r @ phi.T + self._p[..., None] * gamma0 + ps[k][..., None] * gamma1
            self._p = ps[k].copy()
            self._time = float(ts[k])
            out[k] = self._effective(self._p)
        return out

    def _effective(self, p: np.ndarray) -> np.ndarray:
        if not self.enabled:
            return p.copy()
        # P_e = (1 - G) p + sum_i r_i
        return self._relaxed_share * p + self._r.sum(axis=-1)

    def _propagator(self, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Phi (n, n), Gamma_0 (n,), Gamma_1 (n,) of one step of length h [s] with p linear over it."""
        cached = self._propagators.get(h)
        if cached is not None:
            return cached
        entry = creep_propagator(self._a, self._b, h)
        if len(self._propagators) >= _CACHE_SIZE:
            self._propagators.clear()
        self._propagators[h] = entry
        return entry

    @staticmethod
    def _check_pressures(pressures: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        p = np.array(pressures, dtype=float)  # a copy: the caller's array is never aliased
        if p.shape != shape:
            raise SoftarmInputError(f"chamber pressures must have shape {shape} [Pa], got {p.shape}")
        if not np.isfinite(p).all():
            raise SoftarmInputError(f"chamber pressures must be finite [Pa]; got {p[~np.isfinite(p)][0]}")
        return p


def creep_propagator(a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact one-step propagator of dr/dt = A r + b p with p linear over a step of length h [s] (`creep_system`):
    r1 = Phi r0 + Gamma_0 p0 + Gamma_1 p1; returns Phi (n, n), Gamma_0 (n,), Gamma_1 (n,)."""
    n = b.size
    # augmented state z = (r, p, s), s = dp/dt constant over the step: dz/dt = M z
    m = np.zeros((n + 2, n + 2))
    m[:n, :n] = a
    m[:n, n] = b
    m[n, n + 1] = 1.0
    e = expm(m * h)
    # p(t) = p0 + s (t - t0), s = (p1 - p0) / h: r1 = E_rr r0 + (E_rp - E_rs / h) p0 + (E_rs / h) p1
    slope = e[:n, n + 1] / h
    return e[:n, :n].copy(), e[:n, n] - slope, slope


def chamber_stretch_history(effective: np.ndarray, spec: ArmSpec) -> np.ndarray:
    """Chamber stretches lambda [-] from effective pressures [Pa] (..., 6): f(lambda) = c P_e through the relaxed law.

    A model fed with P_e in place of p gets the crept chamber lengths; its stiffness against gravity and payload
    stays the relaxed one (the quasi-linear model creeps the actuation, not the tangent stiffness of the wall).
    """
    # imported here: softarm_fem.chamber also serves torch tensors and loads torch, which this numpy module does not
    from .chamber import load_ratio, stretch_from_load

    return stretch_from_load(np.asarray(effective, dtype=float) * load_ratio(spec))
