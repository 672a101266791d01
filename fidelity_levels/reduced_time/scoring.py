"""Scoring the dynamic reduced model as a model: per-transient rows, the error's growth with the horizon, the modal
parameters a free swing shows, and laws that put the FE's own values in the place of the model's.

- `heldout_rows`: MAE and max over time of each held-out transient (kind, name, payload, control rate).
- `horizon_errors`: the MAE over the first H seconds from rest, H = 0.5, 1, 2, 5 s (what a prediction horizon of
  H pays when the model starts from a known state).
- `swing_fit`: frequency and damping ratio of a free swing, a damped sinusoid fitted along the swing's principal
  axis; applied alike to the FE's tips and the model's, so both are seen through the same estimator.
- `SubstitutedLaw`: the modal law with the FE's eigenfrequencies, or the FE's swing frequency and damping, in the
  place of the law's (the error-by-cause table: what is left once that part is the FE's own).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from scipy.optimize import least_squares

from .fit import TransientData
from .modes import ModalLaw

HORIZONS = (0.5, 1.0, 2.0, 5.0)  # [s] prediction horizons of the horizon table
SWING_BAND = (0.5, 3.0)  # [Hz] where `swing_fit` looks for the free swing's frequency (the first bending modes)


@dataclass(frozen=True)
class HeldoutRow:
    """One held-out transient's tip-trajectory error (SI): kind ("step", "ramp", "chirp", "trajectory"), name,
    payload [kg], control rate [Hz], MAE and max over the control instants [m]."""

    kind: str
    name: str
    payload: float
    control_hz: float
    mae: float
    max: float

    def to_json(self) -> dict[str, Any]:
        """The row in mm and g."""
        return {
            "kind": self.kind,
            "trajectory_or_step": self.name,
            "payload_g": round(1e3 * self.payload, 6),
            "control_hz": self.control_hz,
            "mae_mm": 1e3 * self.mae,
            "max_mm": 1e3 * self.max,
        }


def tip_errors(pred: np.ndarray, data: TransientData) -> np.ndarray:
    """|predicted - FE| tips (N + 1, B) [m] for predicted tips (N + 1, B, 3)."""
    if pred.shape != data.tips.shape:
        raise ValueError(f"predicted tips of shape {pred.shape}, the FE's are {data.tips.shape}")
    return np.linalg.norm(pred - data.tips, axis=-1)


def heldout_rows(pred: np.ndarray, data: TransientData, control_hz: float) -> list[HeldoutRow]:
    """One row per transient of `data` for the predicted tips `pred` (N + 1, B, 3) [m]."""
    err = tip_errors(pred, data)
    names = data.names or tuple(f"{k} {i}" for i, k in enumerate(data.kinds))
    return [
        HeldoutRow(data.kinds[b], names[b], float(data.payload[b]), float(control_hz), float(e.mean()), float(e.max()))
        for b, e in enumerate(err.T)
    ]


def horizon_errors(
    errors: Sequence[np.ndarray], period: float, horizons: tuple[float, ...] = HORIZONS
) -> dict[float, float]:
    """MAE [m] over the control instants t <= H from rest, for each horizon H [s], pooled over the sets of tip
    errors `errors` (each (N + 1, B) [m] at the instants k `period`) that last at least H; a horizon no set lasts
    is left out."""
    tol = 1e-9 * period
    out = {}
    for h in horizons:
        parts = [e[period * np.arange(len(e)) <= h + tol] for e in errors if period * (len(e) - 1) >= h - tol]
        if parts:
            out[h] = float(np.concatenate([p.ravel() for p in parts]).mean())
    return out


@dataclass(frozen=True)
class Swing:
    """A free swing seen as a damped sinusoid: frequency [Hz] (undamped, omega_n / 2 pi), damping ratio [-],
    amplitude at the window's start [m], and the fit's RMS residual [m]."""

    frequency: float
    zeta: float
    amplitude: float
    rms: float


def swing_fit(swing: np.ndarray, period: float, skip_s: float) -> Swing:
    """Fit x(t) = exp(-sigma t) (a cos 2 pi f_d t + b sin 2 pi f_d t) + c along the principal axis of `swing`
    (K, 3) [m] (the tip less its quasi-static position, sampled every `period` [s]) from `skip_s` [s] on.

    Multi-start in f_d over `SWING_BAND`; the best least-squares fit gives f = f_d / sqrt(1 - zeta^2) and
    zeta = sigma / sqrt(sigma^2 + (2 pi f_d)^2).

    Raises:
        ValueError: fewer than 8 samples after `skip_s`.
    """
    times = period * np.arange(len(swing))
    keep = times >= skip_s - 1e-9 * period
    if keep.sum() < 8:
        raise ValueError(f"a swing fit needs >= 8 samples after {skip_s} s, got {int(keep.sum())}")
    t, y = times[keep] - times[keep][0], np.asarray(swing, dtype=float)[keep]
    centred = y - y.mean(0)
    axis = np.linalg.svd(centred, full_matrices=False)[2][0]
    z = y @ axis

    def residual(p: np.ndarray) -> np.ndarray:
        a, b, sigma, f, c = p
        w = 2.0 * math.pi * f
        return np.exp(-sigma * t) * (a * np.cos(w * t) + b * np.sin(w * t)) + c - z

    best = None
    for f0 in np.linspace(*SWING_BAND, 11):
        sol = least_squares(residual, [z[0], 0.0, 0.2, f0, 0.0], bounds=([-1, -1, -5, 0.1, -1], [1, 1, 50, 10, 1]))
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None
    a, b, sigma, fd, _ = best.x
    wd = 2.0 * math.pi * fd
    zeta = sigma / math.hypot(sigma, wd)
    freq = fd / math.sqrt(max(1.0 - zeta * zeta, 1e-12))
    return Swing(float(freq), float(zeta), float(math.hypot(a, b)), float(np.sqrt(2.0 * best.cost / len(z))))


class SubstitutedLaw(ModalLaw):
    """`law` with the FE's values in its place, per row of the batch it is used on.

    Args:
        law: the fitted law (its parameters are copied).
        frequencies: (B, 2) [Hz] the FE's two lowest eigenfrequencies at each row's pose, in the place of the
            eigen regression (the transients' frequency shifts still apply), or None.
        first_mode: (B, 2, 2) [rad/s, -] per row and direction (in-plane, out-of-plane): the first mode's omega and
            zeta (from the FE's eigen-analysis), in the place of the law's, or None. The second mode keeps its
            frequency ratio and damping time to the law's first.
    """

    def __init__(
        self, law: ModalLaw, frequencies: torch.Tensor | None = None, first_mode: torch.Tensor | None = None
    ) -> None:
        super().__init__(law.pressure_scale, law.modes)
        self.load_state_dict(law.state_dict())
        self._frequencies = frequencies
        self._first_mode = first_mode

    def eigenfrequencies(self, q: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
        if self._frequencies is None:
            return super().eigenfrequencies(q, payload)
        return torch.sort(self._frequencies.to(q.dtype), dim=1).values

    def forward(self, q: torch.Tensor, payload: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        omega, zeta = super().forward(q, payload)
        if self._first_mode is None:
            return omega, zeta
        first = self._first_mode.to(q.dtype)
        omega, zeta = omega.clone(), zeta.clone()
        omega[:, :, 0], zeta[:, :, 0] = first[:, :, 0], first[:, :, 1]
        if self.modes == 1:
            omega[:, :, 1], zeta[:, :, 1] = first[:, :, 0], first[:, :, 1]
        return omega, zeta


__all__ = [
    "HORIZONS",
    "SWING_BAND",
    "HeldoutRow",
    "SubstitutedLaw",
    "Swing",
    "heldout_rows",
    "horizon_errors",
    "swing_fit",
    "tip_errors",
]
