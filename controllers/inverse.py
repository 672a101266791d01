"""The inverse of a static model that a controller plans with: bounded IK and the tip Jacobian, on any torch level.

`LevelInverse` wraps a torch fidelity level (the PCC model or the calibrated static reduced model) for the controllers
in time: numpy in, numpy out, float64, a solve warm-started from the last one (consecutive targets of a trajectory are
close, so one Levenberg-Marquardt refinement from the last solution replaces the start-table search).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import torch

from fidelity_levels.ik import IKSettings, LastJacobian, level_inverse, solve_ik
from fidelity_levels.protocol import TorchLevel

CONTINUATION_STEPS = 6  # [-] Gauss-Newton steps of a warm-started solve before it falls back to the full IK
STEP_SCALE = 1e4  # [Pa] the pressure unit of a Gauss-Newton step's damped least squares
STEP_DAMPING = 1e-4  # [m] its lambda per STEP_SCALE: only a near-singular Jacobian is damped


class InverseModel(Protocol):
    """A static model's inverse: what the model-based controllers plan with."""

    name: str  # the level's name ("pcc", "reduced")

    def solve(self, targets: np.ndarray, payload: float, initial: np.ndarray | None = None) -> np.ndarray:
        """Pressures (K, 6) [Pa] within the bounds whose model tip is closest to `targets` (K, 3) [m] at `payload`
        [kg]; `initial` (K, 6) [Pa] a warm start."""
        ...

    def jacobian(self, pressures: np.ndarray, payload: float) -> tuple[np.ndarray, np.ndarray]:
        """(tips (K, 3) [m], d tip / d p (K, 3, 6) [m/Pa]) at `pressures` (K, 6) [Pa]."""
        ...


class LevelInverse:
    """`InverseModel` of a torch level (its own `inverse` for a first solve, warm-started LM after that).

    Args:
        level: a `fidelity_levels.protocol.TorchLevel` (PCC or the static reduced model).
        settings: IK settings.
        continuation: a warm-started solve first tries `continue_from` (a few Gauss-Newton steps, ~10x cheaper on
            a trajectory's next target) and runs the full bounded solve only where it stalls (the controllers in time
            use it; off by default for a one-off solve).

    `jacobian` is `fidelity_levels.ik.LastJacobian`'s (central differences in one forward pass at a controller's few
    points) and remembers its last answer: asked again at the same pressures and payload (the point a Gauss-Newton
    solve stopped at, whose linearisation the controller then wants), it answers without another pass through the
    model — the level is taken as fixed (a model whose weights change must get a new
    `LevelInverse`).
    """

    def __init__(self, level: TorchLevel, settings: IKSettings | None = None, continuation: bool = False) -> None:
        self.level = level
        self.continuation = continuation
        self.name = str(getattr(level, "name", type(level).__name__))
        self.settings = settings or IKSettings()
        lower, upper = level.spec.pressure_bounds
        self._lower = torch.as_tensor(lower, dtype=torch.float64)
        self._upper = torch.as_tensor(upper, dtype=torch.float64)
        self._float32 = any(p.dtype == torch.float32 for p in getattr(level, "parameters", lambda: iter(()))())
        self._jacobian = LastJacobian(level)

    def _tip(self, p: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        return self.level.tip_position_torch(
            p.float() if self._float32 else p, m.float() if self._float32 else m
        ).double()

    def solve(self, targets: np.ndarray, payload: float, initial: np.ndarray | None = None) -> np.ndarray:
        t = np.atleast_2d(np.asarray(targets, dtype=float))
        if initial is None:
            m = np.full(len(t), float(payload))
            return np.asarray(level_inverse(self.level, t, m, self.settings).pressures, dtype=float)
        start = np.atleast_2d(np.asarray(initial, dtype=float))
        if not self.continuation:  # the bounded LM solve from the warm start (regularisation schedule and all)
            p, residual = start.copy(), np.full(len(t), np.inf)
        else:
            p, residual = self.continue_from(t, payload, start)
        bad = residual >= self.settings.tolerance
        if bad.any():  # the Gauss-Newton continuation stalled (a bound, a far jump): the full bounded solve
            res = solve_ik(
                self._tip,
                torch.as_tensor(t[bad]),
                torch.as_tensor(np.full(int(bad.sum()), float(payload))),
                self._lower,
                self._upper,
                self.settings,
                initial=torch.as_tensor(p[bad]),
            )
            better = res.residual.numpy() < residual[bad]
            p[np.flatnonzero(bad)[better]] = res.pressures.numpy()[better]
        return p

    def continue_from(
        self, targets: np.ndarray, payload: float, initial: np.ndarray, iterations: int = CONTINUATION_STEPS
    ) -> tuple[np.ndarray, np.ndarray]:
        """Bounded Gauss-Newton from `initial` (K, 6) [Pa]: the minimum-norm change that reaches each target (a
        trajectory's next target is close to the last, so a few steps reach it and the pressures stay on the same
        branch of the redundant inverse). Returns (pressures (K, 6) [Pa], residuals (K,) [m])."""
        p = np.clip(initial, self._lower.numpy(), self._upper.numpy())
        residual = np.full(len(p), np.inf)
        for _ in range(iterations):
            tip, jac = self.jacobian(p, payload)
            err = targets - tip
            residual = np.linalg.norm(err, axis=1)
            if (residual < self.settings.tolerance).all():
                break
            js = jac * STEP_SCALE
            jjt = js @ js.transpose(0, 2, 1) + STEP_DAMPING**2 * np.eye(3)
            step = (js.transpose(0, 2, 1) @ np.linalg.solve(jjt, err[..., None]))[..., 0] * STEP_SCALE
            p = np.clip(p + step, self._lower.numpy(), self._upper.numpy())
        else:
            tip, _ = self.jacobian(p, payload)
            residual = np.linalg.norm(targets - tip, axis=1)
        return p, residual

    def jacobian(self, pressures: np.ndarray, payload: float) -> tuple[np.ndarray, np.ndarray]:
        p = torch.as_tensor(np.atleast_2d(np.asarray(pressures, dtype=float)))
        m = torch.full((p.shape[0],), float(payload), dtype=torch.float64)
        if self._float32:
            tip, jac = self._jacobian(p.float(), m.float())
        else:
            tip, jac = self._jacobian(p, m)
        return tip.double().numpy(), jac.double().numpy()


def dls_inverse(jacobian: np.ndarray, damping: float) -> np.ndarray:
    """Damped least-squares inverse J^T (J J^T + lambda^2 I)^-1 of `jacobian` (3, 6) [m/Pa]; `damping` lambda in
    the units of J (m/Pa times the pressure scale the caller works in). Shape: (6, 3)."""
    j = np.asarray(jacobian, dtype=float)
    return j.T @ np.linalg.inv(j @ j.T + damping**2 * np.eye(j.shape[0]))


__all__ = ["InverseModel", "LevelInverse", "dls_inverse"]
