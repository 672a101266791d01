"""The fidelity-level protocols: what every model of the arm (PCC, reduced, FE) provides, batched.

`FidelityLevel` (and `TorchLevel`, `BackboneLevel`) is the arm at rest: a static tip map. `TimePlant` is the arm in
time: a batch of arms stepped one control period at a time ("fem_time", "reduced_time"). Environments, calibration
and validation talk to these protocols only, so a new level plugs in without touching them.
"""

from __future__ import annotations

from typing import Protocol, TypeVar, runtime_checkable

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


Batch = TypeVar("Batch", np.ndarray, torch.Tensor)
"""The array type at a plant in time's boundary: numpy (the FE plant) or torch (the reduced model in time)."""


@runtime_checkable
class TimePlant(Protocol[Batch]):
    """A batch of arms in time, stepped one control period at a time: the levels in time.

    Each step holds a command for one control period through the arm's behaviour in time (inertia, valve and tube
    lag, creep, a sampled, late and noisy tip sensor, as far as the level simulates them) and returns what the
    sensor reads and where the tip truly is. Row i is one arm from `reset` to the next reset; B is the batch given
    to the last reset. The arrays are numpy for the FE plant (`fidelity_levels.time_fe.TimeFEBatch`:
    ``TimePlant[np.ndarray]``) and torch for the reduced model in time
    (`fidelity_levels.reduced_time.ReducedTimeModel`: ``TimePlant[torch.Tensor]``, dtype and device following the
    start pressures). A level may take more keyword arguments in `reset` (sensor seeds or generator, per-row
    variation) and offer more (its static map, the true tip, the effects it simulates); this is what all share.

    Attributes:
        name: short level name used on the command line and in reports ("fem_time", "reduced_time").
        spec: the arm this level models.
        control_period: how long one `step` holds its command [s].
    """

    name: str
    spec: ArmSpec
    control_period: float

    def reset(self, pressures: Batch, payload: Batch) -> Batch:
        """Every arm at rest in static equilibrium, at time 0.

        Args:
            pressures: start chamber pressures, shape (B, 6) [Pa], within `spec.pressure_bounds`.
            payload: mass hanging at each tip, shape (B,) [kg].

        Returns:
            Measured tips at time 0 in the world frame, shape (B, 3) [m].
        """
        ...

    def step(self, commands: Batch) -> tuple[Batch, Batch]:
        """Hold the commanded chamber pressures for one control period.

        Args:
            commands: commanded gauge pressures, shape (B, 6) [Pa], within `spec.pressure_bounds`; B as at the
                last reset.

        Returns:
            (measured tips, true tips) at the end of the period in the world frame, each shape (B, 3) [m].
        """
        ...
