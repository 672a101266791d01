"""The PCC fidelity level: analytic forward kinematics, its Jacobian, and the bounded IK (the RL prior)."""

from __future__ import annotations

import numpy as np
import torch

from softarm_fem import kinematics
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import ArmSpec, validate_payload

from .ik import IKResult, IKSettings, StartTable, solve_ik


class PCCModel:
    """Piecewise-constant-curvature model of the arm (paper §2.2).

    PCC knows no gravity: the payload is accepted (so the level fits the protocol) and ignored. Its error against
    the FE ground truth is exactly what gravity, the payload and the section stiffness do to the arm.
    """

    name = "pcc"

    def __init__(self, spec: ArmSpec, ik_settings: IKSettings | None = None) -> None:
        self.spec = spec
        self.ik_settings = ik_settings or IKSettings()
        self.device = torch.device("cpu")
        self._table: StartTable | None = None

    def to(self, device: str | torch.device) -> PCCModel:
        """PCC has no parameters; records the device used for `inverse`."""
        self.device = torch.device(device)
        return self

    # protocol ----------------------------------------------------------------------------------------------------
    def tip_position(self, pressures: np.ndarray, payload: np.ndarray) -> np.ndarray:
        """Tip positions (B, 3) [m] for pressures (B, 6) [Pa]; payload (B,) [kg] is validated and ignored."""
        p = self.spec.validate_pressures(pressures)
        validate_payload(payload, p.shape[0])
        return kinematics.tip_position(p, self.spec)

    def tip_position_torch(self, pressures: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
        """Differentiable tip positions (B, 3) [m]; dtype and device follow `pressures`."""
        return kinematics.tip_position(pressures, self.spec)

    def backbone(self, pressures: np.ndarray, payload: np.ndarray, points_per_arc: int = 16) -> np.ndarray:
        """Backbone points (B, N, 3) [m], base to tip."""
        p = self.spec.validate_pressures(pressures)
        validate_payload(payload, p.shape[0])
        return kinematics.backbone(p, self.spec, points_per_arc=points_per_arc).positions

    # derivatives and inverse --------------------------------------------------------------------------------------
    def jacobian(self, pressures: np.ndarray) -> np.ndarray:
        """d tip / d pressures, shape (B, 3, 6) [m/Pa], analytic (chain rule through the three PCC mappings)."""
        return kinematics.tip_position_and_jacobian(self.spec.validate_pressures(pressures), self.spec)[1]

    def tip_and_jacobian_torch(
        self, pressures: torch.Tensor, payload: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Tip (B, 3) [m] and analytic Jacobian (B, 3, 6) [m/Pa] on tensors (no autograd graph); payload ignored."""
        return kinematics.tip_position_and_jacobian(pressures, self.spec)

    def inverse(self, targets: np.ndarray, payload: np.ndarray | float = 0.0) -> IKResult[np.ndarray]:
        """Bounded IK: pressures (B, 6) [Pa] that put the PCC tip at `targets` (B, 3) [m].

        Unreachable targets come back with success=False and the closest reachable tip found.
        """
        t = np.asarray(targets, dtype=float)
        if t.ndim == 1:
            t = t[None]
        if t.ndim != 2 or t.shape[1] != 3 or not np.all(np.isfinite(t)):
            raise SoftarmInputError(f"targets must be finite with shape (batch, 3) [m], got shape {np.shape(targets)}")
        m = validate_payload(payload, t.shape[0])
        res = self.inverse_torch(torch.as_tensor(t, device=self.device), torch.as_tensor(m, device=self.device))
        return res.numpy()

    def inverse_torch(self, targets: torch.Tensor, payload: torch.Tensor) -> IKResult[torch.Tensor]:
        """Bounded IK on tensors (no input checks; the RL reset path). Solved in float64, returned in the targets'
        dtype and device."""
        lower, upper = (
            torch.as_tensor(b, dtype=torch.float64, device=targets.device) for b in self.spec.pressure_bounds
        )
        if self._table is None and self.ik_settings.table_size > 0:
            self._table = StartTable(self.tip_position_torch, lower, upper, self.ik_settings)
        res = solve_ik(
            self.tip_position_torch,
            targets.double(),
            payload.double(),
            lower,
            upper,
            self.ik_settings,
            table=self._table,
            jacobian_fn=self.tip_and_jacobian_torch,
        )
        dt = targets.dtype
        return IKResult(res.pressures.to(dt), res.tip.to(dt), res.residual.to(dt), res.success)
