"""The fidelity-level protocol: what every model of the arm (PCC, reduced, FE) provides, batched.

Environments, calibration and validation talk to this protocol only, so a new level plugs in without touching them.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import torch

from softarm_fem.spec import ArmSpec


@runtime_checkable
class FidelityLevel(Protocol):
    """A model of the arm's static tip position.

    Attributes:
        name: short level name used on the command line and in reports ("pcc", "reduced", "fem").
        spec: the arm this level models.
    """

    name: str
    spec: ArmSpec

    def tip_position(self, pressures: np.ndarray, payload: np.ndarray) -> np.ndarray:
        """Static tip position.

        Args:
            pressures: gauge chamber pressures, shape (batch, 6) [Pa], within `spec.pressure_bounds`.
            payload: mass hanging at the tip, shape (batch,) [kg].

        Returns:
            Tip positions in the world frame, shape (batch, 3) [m].
        """
        ...


@runtime_checkable
class TorchLevel(FidelityLevel, Protocol):
    """A fidelity level that also runs batched in torch (CPU or GPU): the levels that RL trains on.

    A level may also offer `tip_and_jacobian_torch(pressures, payload) -> (tip (batch, 3) [m], d tip / d pressures
    (batch, 3, 6) [m/Pa])` when it knows its Jacobian in closed form (PCC does); `fidelity_levels.ik.level_tip_jacobian`
    uses it and otherwise differentiates `tip_position_torch` by autograd.
    """

    def tip_position_torch(self, pressures: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
        """Tip positions (batch, 3) [m] for pressures (batch, 6) [Pa] and payload (batch,) [kg].

        dtype and device follow `pressures`; differentiable with respect to the pressures. Inputs are not
        bounds-checked here (this is the hot path of training): callers keep pressures within bounds.
        """
        ...

    def to(self, device: str | torch.device) -> TorchLevel:
        """This level with its parameters on `device`."""
        ...


@runtime_checkable
class BackboneLevel(FidelityLevel, Protocol):
    """A fidelity level that can also return the backbone curve (for plots)."""

    def backbone(self, pressures: np.ndarray, payload: np.ndarray) -> np.ndarray:
        """Backbone points, shape (batch, n_points, 3) [m], base to tip, world frame."""
        ...
