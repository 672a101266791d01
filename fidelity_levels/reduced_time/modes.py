"""The modal law of the dynamic reduced model: frequencies and damping of the first bending pair, in torch.

The arm's first bending modes come in a near-degenerate pair (softarm_fem.fe_model.ArmFEModel.eigenfrequencies):
the swing in the plane the arm is bent in and the swing across it, 0-15 % apart on the default arm. Their
eigenfrequencies are smooth functions of the pose and the payload; the law regresses log f of the lower and the
higher one on invariant features of the pressures (per module: mean pressure, squared bending magnitude; the dot
product of the two modules' bending vectors; the payload), a full quadratic in them:

    log f_j(P, m) = c_j . phi(P, m),   j = low, high   (ridge least squares on FE eigen-analyses)

The transients then calibrate what an eigen-analysis cannot see, per direction d (in-plane, out-of-plane):

    omega_d = exp(s_d) 2 pi f_{j(d)}                      (s_d: the large-swing and integrator period shift)
    zeta_d  = omega_d exp(k_d . (1, m / m_ref, sigma)) / 2   (a damping time: Kelvin-Voigt makes zeta ~ omega tau/2;
                                                          the undamped pendulum share of the stiffness lowers it)

with the in-plane swing on the higher frequency of the pair (a planar bend's FE transient swings at the higher one).
`zeta` is capped at `ZETA_MAX` so that each mode stays underdamped (the exact propagator below is written for that).

With `modes=2` (pressure form) the two modules' bending coordinates along each direction, y = (y_1, y_2), are the
sum of two mode shapes, y = V eta, V = [[1, 1], [r_1, r_2]]: the first bending mode (both modules bend the same way,
r_1 > 0) at omega_d and the second (S-shaped, r_2 < 0) at exp(s2_d) omega_d with its own damping time; r_1, r_2,
s2_d and its damping are fitted on the transients. With `modes=1` both modules follow the first mode (V = I).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import nn

from softarm_fem.spec import ArmSpec

ZETA_MAX = 0.9  # [-] cap of the damping ratio (the propagator is the underdamped closed form)
PAYLOAD_REF = 0.3  # [kg] payload normalisation of the features
DIRECTIONS = ("in_plane", "out_of_plane")


def bending_matrix(spec: ArmSpec, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """(6, 6) map from chamber pressures to (mean, bending x, bending y) per module [Pa]: q = p @ M.T.

    Mean = (p_1 + p_2 + p_3) / 3, bending = (2/3) sum_i p_i (cos a_i, sin a_i), a_i the chamber angles; invertible
    for three chambers at distinct angles.
    """
    m = np.zeros((6, 6))
    for s, seg in enumerate(spec.segments):
        a = np.asarray(seg.chamber_angles, dtype=float)
        block = np.stack([np.full(3, 1.0 / 3.0), np.cos(a) * 2.0 / 3.0, np.sin(a) * 2.0 / 3.0])
        m[3 * s : 3 * s + 3, 3 * s : 3 * s + 3] = block
    return torch.as_tensor(m, dtype=dtype)


def features(q: torch.Tensor, payload: torch.Tensor, pressure_scale: float) -> torch.Tensor:
    """Quadratic invariant features (B, 28) from module coordinates q (B, 6) [Pa] and payload (B,) [kg]."""
    x = q / pressure_scale
    b1, b2 = x[:, 1:3], x[:, 4:6]
    base = torch.stack(
        [x[:, 0], x[:, 3], (b1 * b1).sum(1), (b2 * b2).sum(1), (b1 * b2).sum(1), payload.to(q.dtype) / PAYLOAD_REF],
        1,
    )
    i, j = torch.triu_indices(6, 6, device=q.device)
    return torch.cat([torch.ones_like(base[:, :1]), base, base[:, i] * base[:, j]], 1)


def damping_features(q: torch.Tensor, payload: torch.Tensor, pressure_scale: float) -> torch.Tensor:
    """(B, 3): 1, payload / PAYLOAD_REF, total squared bending (normalised)."""
    x = q / pressure_scale
    sigma = (x[:, 1:3] ** 2).sum(1) + (x[:, 4:6] ** 2).sum(1)
    return torch.stack([torch.ones_like(sigma), payload.to(q.dtype) / PAYLOAD_REF, sigma], 1)


N_FEATURES = 28
N_DAMPING = 3


class ModalLaw(nn.Module):
    """omega, zeta (B, 2) of the in-plane and out-of-plane swing from module coordinates and payload.

    Attributes:
        eig: (2, 28) buffer, log-frequency coefficients of the lower and higher eigenfrequency [log Hz].
        log_scale: (2,) parameter, s_d [-].
        damping: (2, 3) parameter, k_d (log damping time [log s]).
        pressure_scale: feature normalisation [Pa].
    """

    eig: torch.Tensor

    def __init__(self, pressure_scale: float, modes: int = 1) -> None:
        super().__init__()
        if modes not in (1, 2):
            raise ValueError(f"ModalLaw modes = {modes!r}; 1 (first bending pair) or 2 (and the second pair)")
        self.pressure_scale = float(pressure_scale)
        self.modes = int(modes)
        self.register_buffer("eig", torch.zeros(2, N_FEATURES, dtype=torch.float64))
        self.log_scale = nn.Parameter(torch.zeros(2, dtype=torch.float64))
        # a damping time of 2 zeta / omega ~ 2 * 0.05 / (2 pi 1.5 Hz): the default arm's Kelvin-Voigt tau
        init = torch.zeros(2, N_DAMPING, dtype=torch.float64)
        init[:, 0] = math.log(0.01)
        self.damping = nn.Parameter(init)
        # second mode (modes=2): shape ratios r_1, r_2, log frequency ratio s2_d and log damping time
        self.shape = nn.Parameter(torch.tensor([0.8, -4.0], dtype=torch.float64))
        self.log_ratio2 = nn.Parameter(torch.full((2,), math.log(3.5), dtype=torch.float64))
        init2 = torch.zeros(2, N_DAMPING, dtype=torch.float64)
        init2[:, 0] = math.log(0.003)
        self.damping2 = nn.Parameter(init2)

    def fitted(self) -> list[nn.Parameter]:
        """The parameters the transients fit (the second mode's only with modes=2)."""
        first = [self.log_scale, self.damping]
        return first + ([self.shape, self.log_ratio2, self.damping2] if self.modes == 2 else [])

    def shapes(self, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
        """V (2, 2) and its inverse: module coordinates y = V eta of the modal ones (identity with modes=1)."""
        if self.modes == 1:
            eye = torch.eye(2, dtype=dtype, device=self.shape.device)
            return eye, eye
        r = self.shape.to(dtype)
        one = torch.ones_like(r)
        v = torch.stack([one, r])  # columns: the modes, rows: the modules
        return v, torch.linalg.inv(v)

    def eigenfrequencies(self, q: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
        """Regressed (low, high) eigenfrequencies [Hz], shape (B, 2)."""
        return torch.exp(features(q, payload, self.pressure_scale) @ self.eig.to(q.dtype).T)

    def forward(self, q: torch.Tensor, payload: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """omega [rad/s] and zeta [-] at module coordinates q (B, 6) [Pa], each (B, 2, 2): direction (in-plane,
        out-of-plane) x mode (first, second; with modes=1 both columns are the first mode)."""
        f = self.eigenfrequencies(q, payload).flip(1)  # (high, low) = (in-plane, out-of-plane)
        omega = 2.0 * math.pi * f * torch.exp(self.log_scale.to(q.dtype))
        x = damping_features(q, payload, self.pressure_scale)
        zeta = torch.clamp(0.5 * omega * torch.exp(x @ self.damping.to(q.dtype).T), max=ZETA_MAX)
        if self.modes == 1:
            return torch.stack([omega, omega], 2), torch.stack([zeta, zeta], 2)
        omega2 = omega * torch.exp(self.log_ratio2.to(q.dtype))
        zeta2 = torch.clamp(0.5 * omega2 * torch.exp(x @ self.damping2.to(q.dtype).T), max=ZETA_MAX)
        return torch.stack([omega, omega2], 2), torch.stack([zeta, zeta2], 2)

    def fit_eigen(self, q: np.ndarray, payload: np.ndarray, freqs: np.ndarray, ridge: float = 1e-6) -> np.ndarray:
        """Set `eig` by ridge least squares on FE eigenfrequencies (n, 2) [Hz] at module coordinates q (n, 6) [Pa]
        and payloads (n,) [kg]; returns the relative fit residuals (n, 2) [-]."""
        x = features(torch.as_tensor(q), torch.as_tensor(payload), self.pressure_scale).numpy()
        y = np.log(np.sort(freqs, axis=1))
        coef = np.linalg.solve(x.T @ x + ridge * len(x) * np.eye(x.shape[1]), x.T @ y)
        self.eig.copy_(torch.as_tensor(coef.T))
        return np.exp(x @ coef - y) - 1.0

    def to_dict(self) -> dict[str, Any]:
        """The law as JSON-ready lists (what the artifact stores)."""
        return {
            "pressure_scale_pa": self.pressure_scale,
            "modes": self.modes,
            "eig_log_hz": self.eig.tolist(),
            "log_scale": self.log_scale.detach().tolist(),
            "damping_log_s": self.damping.detach().tolist(),
            "shape": self.shape.detach().tolist(),
            "log_ratio2": self.log_ratio2.detach().tolist(),
            "damping2_log_s": self.damping2.detach().tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ModalLaw:
        """Inverse of `to_dict`."""
        law = cls(float(d["pressure_scale_pa"]), int(d["modes"]))
        with torch.no_grad():
            for name, key in (
                ("eig", "eig_log_hz"),
                ("log_scale", "log_scale"),
                ("damping", "damping_log_s"),
                ("shape", "shape"),
                ("log_ratio2", "log_ratio2"),
                ("damping2", "damping2_log_s"),
            ):
                getattr(law, name).copy_(torch.tensor(d[key], dtype=torch.float64))
        return law


def propagator(
    omega: torch.Tensor, zeta: torch.Tensor, h: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Exact one-step map of e'' + 2 zeta omega e' + omega^2 e = 0 over h [s] (underdamped), elementwise.

    (e, e')(h) = [[f11, f12], [f21, f22]] (e, e')(0), with sigma = zeta omega, omega_d = omega sqrt(1 - zeta^2):
    f11 = E (cos + sigma sin / omega_d), f12 = E sin / omega_d, f21 = -E omega^2 sin / omega_d,
    f22 = E (cos - sigma sin / omega_d), E = exp(-sigma h), cos/sin of omega_d h.
    """
    sigma = zeta * omega
    wd = omega * torch.sqrt(1.0 - zeta * zeta)
    e = torch.exp(-sigma * h)
    c, s = torch.cos(wd * h), torch.sin(wd * h)
    s_wd = e * s / wd
    return e * c + sigma * s_wd, s_wd, -omega * omega * s_wd, e * c - sigma * s_wd


__all__ = [
    "DIRECTIONS",
    "N_DAMPING",
    "N_FEATURES",
    "PAYLOAD_REF",
    "ZETA_MAX",
    "ModalLaw",
    "bending_matrix",
    "damping_features",
    "features",
    "propagator",
]
