"""A Kalman filter for the linear arm with a tip output disturbance: offset-free estimation of the pose.

The `LinearArm` is augmented with a tip output disturbance d (3,) [m] that follows a random walk (Muske & Badgwell
2002; Pannocchia & Rawlings 2003). It absorbs what the linear model misses at steady state (model error, the slow
creep drift, an unknown payload's static offset), so a controller that cancels d is offset-free::

    x_{k+1} = A x_k + B (u_k - u0) + w_k                       w_k ~ N(0, Q_x)
    d_{k+1} = d_k + w_d,k                                      w_d,k ~ N(0, Q_d)
    y_k     = tip_ref_k + J_k (u0 + C x_k - q_ref_k) + d_k + v_k   v_k ~ N(0, sigma_v^2 I)

The output map is linearised at a point (q_ref_k, tip_ref_k, J_k) that may change every step (a linear
time-varying output: a controller passes the point of its current reference), so it is given to each `update`.

The process noise on x is specified on the pose q = u0 + C x, in pressure units, and mapped to the states through the
pseudo-inverse of C, S = C^+ C^+^T, with a small relative floor on every state so that states C does not see (valve
lag, dead time, velocities) keep a positive definite covariance: Q_x = sigma_q^2 T (S + floor tr(S) / n I). The
filter is time-varying (predict / update, Joseph form, symmetrised); internally d and the measurement are in units
of sigma_v so that the measurement covariance is the identity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softarm_fem.spec import ArmSpec

from .linear_model import LinearArm
from .protocol import check_range


@dataclass(frozen=True)
class KalmanConfig:
    """Noise model of `TipKalmanFilter`."""

    measurement_noise: float | None = None  # [m] std of each measured tip coordinate; None: spec.sensing.noise
    pose_noise: float = 300.0  # [Pa/sqrt(s)] random-walk intensity on the pose q = u0 + C x (unmodelled dynamics)
    disturbance_noise: float = 1.0e-4  # [m/sqrt(s)] random-walk intensity of d (0: a constant disturbance)
    state_floor: float = 1e-6  # [-] relative floor of the state process noise on every state (see module doc)
    initial_pose_std: float = 5.0e3  # [Pa] prior std of the pose about the initial state
    initial_disturbance_std: float = 5.0e-3  # [m] prior std of each coordinate of d

    def __post_init__(self) -> None:
        if self.measurement_noise is not None:
            check_range("KalmanConfig.measurement_noise", self.measurement_noise, "[m]", 1e-12, 0.1)
        check_range("KalmanConfig.pose_noise", self.pose_noise, "[Pa/sqrt(s)]", 1e-9, 1e7)
        check_range("KalmanConfig.disturbance_noise", self.disturbance_noise, "[m/sqrt(s)]", 0.0, 1.0)
        check_range("KalmanConfig.state_floor", self.state_floor, "[-]", 1e-12, 1.0)
        check_range("KalmanConfig.initial_pose_std", self.initial_pose_std, "[Pa]", 1e-6, 1e7)
        check_range("KalmanConfig.initial_disturbance_std", self.initial_disturbance_std, "[m]", 1e-12, 1.0)


class TipKalmanFilter:
    """Time-varying Kalman filter of the augmented state (x, d) of a `LinearArm`.

    Use: `reset(x0)` at the start of an episode, then per control step `update(measured, q_ref, tip_ref, jacobian)`
    with the tip measured at t_k and the output linearisation point of t_k, and `predict(u_k)` with the command held
    over [t_k, t_{k+1}].

    Attributes:
        linear: the model.
        config: the noise model.
        measurement_std: sigma_v [m].
    """

    def __init__(self, linear: LinearArm, spec: ArmSpec, config: KalmanConfig | None = None) -> None:
        """Build the filter.

        Args:
            linear: the linear arm (its period T sets the per-step noise).
            spec: the arm (its sensor noise `spec.sensing.noise` is the default measurement std).
            config: noise model (default `KalmanConfig()`).
        """
        self.linear = linear
        self.config = config or KalmanConfig()
        cfg = self.config
        self.measurement_std = float(spec.sensing.noise if cfg.measurement_noise is None else cfg.measurement_noise)
        n = linear.order
        self._n = n
        self._a = np.asarray(linear.a, dtype=float)
        self._b = np.asarray(linear.b, dtype=float)
        self._c = np.asarray(linear.c, dtype=float)
        self._u0 = np.asarray(linear.u0, dtype=float)
        c_pinv = np.linalg.pinv(self._c)
        s = c_pinv @ c_pinv.T
        s = s + cfg.state_floor * max(float(np.trace(s)), 1e-300) / n * np.eye(n)
        sv = self.measurement_std
        period = float(linear.period)
        self._q = np.zeros((n + 3, n + 3))
        self._q[:n, :n] = cfg.pose_noise**2 * period * s
        self._q[n:, n:] = (cfg.disturbance_noise**2 * period / sv**2) * np.eye(3)
        self._p0 = np.zeros((n + 3, n + 3))
        self._p0[:n, :n] = cfg.initial_pose_std**2 * s
        self._p0[n:, n:] = (cfg.initial_disturbance_std / sv) ** 2 * np.eye(3)
        self._x = np.zeros(n)
        self._d = np.zeros(3)  # in units of sigma_v
        self._p = self._p0.copy()

    # ------------------------------------------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """The state estimate x. Shape: (n,) [state units of the `LinearArm`]."""
        return self._x.copy()

    @property
    def disturbance(self) -> np.ndarray:
        """The tip output disturbance estimate d. Shape: (3,) [m]."""
        return self._d * self.measurement_std

    @property
    def pose(self) -> np.ndarray:
        """The pose estimate q = u0 + C x. Shape: (6,) [Pa]."""
        return self._u0 + self._c @ self._x

    @property
    def covariance(self) -> np.ndarray:
        """Covariance of (x, d), x in state units and d in metres. Shape: (n + 3, n + 3)."""
        scale = np.ones(self._n + 3)
        scale[self._n :] = self.measurement_std
        return self._p * scale[:, None] * scale[None, :]

    def rest_state(self, u: np.ndarray) -> np.ndarray:
        """The state at rest under a constant command u (6,) [Pa]: x = (I - A)^-1 B (u - u0). Shape: (n,)."""
        return np.linalg.solve(np.eye(self._n) - self._a, self._b @ (np.asarray(u, dtype=float) - self._u0))

    def reset(self, x0: np.ndarray | None = None, d0: np.ndarray | None = None) -> None:
        """Start a new episode: the estimate at x0 (n,) (default 0, the arm at rest at u0) and d0 (3,) [m] (default
        0), the covariance at its prior."""
        self._x = np.zeros(self._n) if x0 is None else np.array(x0, dtype=float).reshape(self._n)
        self._d = np.zeros(3) if d0 is None else np.array(d0, dtype=float).reshape(3) / self.measurement_std
        self._p = self._p0.copy()

    def predict(self, u: np.ndarray) -> None:
        """Propagate over one period with the command u (6,) [Pa] held: x <- A x + B (u - u0), d <- d."""
        n = self._n
        self._x = self._a @ self._x + self._b @ (np.asarray(u, dtype=float) - self._u0)
        p = self._p
        p_new = np.empty_like(p)
        a = self._a
        p_new[:n, :n] = a @ p[:n, :n] @ a.T
        p_new[:n, n:] = a @ p[:n, n:]
        p_new[n:, :n] = p_new[:n, n:].T
        p_new[n:, n:] = p[n:, n:]
        p_new += self._q
        self._p = 0.5 * (p_new + p_new.T)

    def update(self, measured: np.ndarray, q_ref: np.ndarray, tip_ref: np.ndarray, jacobian: np.ndarray) -> np.ndarray:
        """Correct the estimate with the tip measured now, the output map linearised at (q_ref, tip_ref, jacobian).

        Args:
            measured: the sensor's tip. Shape: (3,) [m].
            q_ref: pressures of the linearisation point. Shape: (6,) [Pa].
            tip_ref: the static tip at q_ref. Shape: (3,) [m].
            jacobian: d tip / d q at q_ref. Shape: (3, 6) [m/Pa].

        Returns:
            The innovation y - y_predicted (before the correction). Shape: (3,) [m].
        """
        n, sv = self._n, self.measurement_std
        jac = np.asarray(jacobian, dtype=float)
        h = np.empty((3, n + 3))
        h[:, :n] = (jac @ self._c) / sv
        h[:, n:] = np.eye(3)
        offset = (np.asarray(tip_ref, dtype=float) + jac @ (self._u0 - np.asarray(q_ref, dtype=float))) / sv
        z = np.concatenate([self._x, self._d])
        innovation = np.asarray(measured, dtype=float) / sv - offset - h @ z
        ph = self._p @ h.T
        s = h @ ph + np.eye(3)
        gain = np.linalg.solve(s, ph.T).T
        z = z + gain @ innovation
        self._x, self._d = z[:n], z[n:]
        # Joseph form: (I - K H) P (I - K H)^T + K R K^T stays symmetric positive definite under round-off
        ikh = np.eye(n + 3) - gain @ h
        p = ikh @ self._p @ ikh.T + gain @ gain.T
        self._p = 0.5 * (p + p.T)
        return innovation * sv

    def disturbance_std(self) -> np.ndarray:
        """Posterior std of each coordinate of d. Shape: (3,) [m]."""
        return np.sqrt(np.diag(self._p)[self._n :]) * self.measurement_std


__all__ = ["KalmanConfig", "TipKalmanFilter"]
