"""What a controller in time sees and does: one decision per control period, from what a real controller has.

At control instant t_k = k T a controller is given a `Observation`: the tip as the sensor reports it (never the true
tip), the reference over its preview horizon (the target at t_k .. t_{k+H}; a lab's trajectory is planned, so it is
known in advance), the payload the lab states (None when it is not told), its own past commands and the time. It
returns the chamber pressures (6,) [Pa] that the plant holds until t_{k+1}.

A `Controller` is an object with a frozen config, its models and its estimator state: `reset(start)` at the start of
each episode, `decide(observation)` once per period. `ControllerStart` is what it is told before the first decision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from softarm_fem.errors import SoftarmInputError


@dataclass(frozen=True)
class ControllerStart:
    """What a controller is told at the start of an episode.

    Attributes:
        control_period: T, seconds between decisions [s].
        steps: decisions in the episode (N) [-].
        start: pressures the arm rests at, held until the first decision takes effect. Shape: (6,) [Pa].
        payload: the payload the lab states [kg]; None when it is not told (the controller must do without or
            estimate it from the sensor).
    """

    control_period: float
    steps: int
    start: np.ndarray
    payload: float | None


@dataclass(frozen=True)
class Observation:
    """What a controller sees at control instant t_k.

    Attributes:
        step: k, the index of this decision (0 .. N - 1) [-].
        time: t_k = k T [s].
        measured: the tip as the sensor reports it at t_k (late and noisy; never the true tip). Shape: (3,) [m].
        preview: the reference at t_k, t_{k+1}, .., t_{k+H} (H the preview horizon the loop was given; row 0 the
            current target; a fixed target repeats). Shape: (H + 1, 3) [m].
        payload: the payload the lab states [kg]; None when it is not told.
        commands: the controller's own commands so far: row 0 the start pressures, row j + 1 the command decided
            at t_j (the last row is the one held now). Shape: (k + 1, 6) [Pa].
        prior: the PCC inverse kinematics of the current target at zero payload, the paper's prior (what the
            static study's controllers start from). Shape: (6,) [Pa].
    """

    step: int
    time: float
    measured: np.ndarray
    preview: np.ndarray
    payload: float | None
    commands: np.ndarray
    prior: np.ndarray

    @property
    def commanded(self) -> np.ndarray:
        """The command held now (the last decided, or the start pressures). Shape: (6,) [Pa]."""
        return self.commands[-1]

    @property
    def target(self) -> np.ndarray:
        """The current target. Shape: (3,) [m]."""
        return self.preview[0]


@runtime_checkable
class Controller(Protocol):
    """A controller in time: built once from its name and config, reset per episode, asked once per period.

    Attributes:
        name: its registry name (`validation.studies.evaluation.registry`).
        preview: H, the control instants past the current one that it reads from the reference [-].
    """

    name: str
    preview: int

    def reset(self, start: ControllerStart) -> None:
        """Forget the last episode; start a new one."""
        ...

    def decide(self, observation: Observation) -> np.ndarray:
        """The command for the next period. Returns: chamber pressures, shape (6,) [Pa], within the bounds."""
        ...


def preview_window(targets: np.ndarray, k: int, horizon: int) -> np.ndarray:
    """Rows k .. k + horizon of `targets` (K, 3) [m], the last row repeated past the end (the reference holds its
    final value). Shape: (horizon + 1, 3)."""
    idx = np.minimum(np.arange(k, k + horizon + 1), len(targets) - 1)
    return targets[idx]


def lead_target(preview: np.ndarray, period: float, lead: float) -> np.ndarray:
    """The reference `lead` seconds after the current instant, linear between the preview's instants; past the
    preview's end, its last row (so with a preview of 0 instants it is the current target, whatever the lead).

    Args:
        preview: (H + 1, 3) [m], the reference at t_k .. t_{k+H}.
        period: T [s].
        lead: [s] >= 0.
    """
    x = min(lead / period, len(preview) - 1.0)
    i = min(int(math.floor(x)), len(preview) - 1)
    if i >= len(preview) - 1:
        return np.array(preview[-1], dtype=float)
    f = x - i
    return (1.0 - f) * preview[i] + f * preview[i + 1]


def preview_needed(period: float, lead: float) -> int:
    """The preview horizon H [-] that covers a lead of `lead` [s] at period T: ceil(lead / T)."""
    return max(0, math.ceil(lead / period - 1e-9))


def check_range(name: str, value: float, unit: str, low: float, high: float) -> float:
    """`value` as a float, checked finite and within [low, high] (in `unit`).

    Raises:
        SoftarmInputError: naming the field, the value, the unit and the range.
    """
    v = float(value)
    if not (math.isfinite(v) and low <= v <= high):
        raise SoftarmInputError(f"{name} {value!r} {unit} is outside [{low:g}, {high:g}] {unit}")
    return v


__all__ = [
    "Controller",
    "ControllerStart",
    "Observation",
    "check_range",
    "lead_target",
    "preview_needed",
    "preview_window",
]
