"""Feedforward with preview: the inverse of a static model, at the stated payload, of the target `lead` seconds ahead.

The arm answers a command late: the command decided at t_k is held over [t_k, t_{k+1}] (on average half a period
late), reaches the chambers after the valve's dead time and rises with the tube's time constant. A feedforward that
inverts the static model at the *current* target therefore trails a moving target by about
``lead = T / 2 + dead_time + time_constant`` (`default_lead`: 0.12 s at 10 Hz on the default arm, 7.5 mm at the
circle's 63 mm/s). Commanding the inverse of the target `lead` ahead cancels that lag for any smooth trajectory. The
sensor's latency is not part of it: it delays what a controller sees, not what the arm does, and a feedforward sees
nothing. The lightly damped bending modes add a lag of 2 zeta / omega_1 (about 0.01 s here), left out: it is below
the resolution of the arm description's lag.

The target `lead` ahead is read off the reference preview (linear between its instants); the preview horizon is the
smallest that covers the lead. With a preview of 0 instants the controller is the inverse of the current target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError

from .inverse import InverseModel
from .protocol import ControllerStart, Observation, check_range, lead_target, preview_needed

MAX_LEAD = 2.0  # [s] a lead beyond it is a mistake: the arm's lags are a few tenths of a second


def default_lead(spec: ArmSpec, period: float) -> float:
    """T / 2 + dead time + actuation time constant [s]: how late the arm follows a command held over a period."""
    a = spec.actuation
    return 0.5 * float(period) + float(a.dead_time) + float(a.time_constant)


@dataclass(frozen=True)
class FeedforwardConfig:
    """Settings of `Feedforward`."""

    lead: float | None = None  # [s] in [0, MAX_LEAD]; None: `default_lead` of the arm at the loop's period
    preview: int | None = None  # [-] preview instants read; None: the fewest that cover the lead (0: no preview)

    def __post_init__(self) -> None:
        if self.lead is not None:
            check_range("feedforward lead", self.lead, "s", 0.0, MAX_LEAD)
        if self.preview is not None and (
            isinstance(self.preview, bool) or not isinstance(self.preview, int) or not 0 <= self.preview <= 100
        ):
            raise SoftarmInputError(f"preview horizon {self.preview!r} control instants must be an integer in [0, 100]")


class Feedforward:
    """The static model's inverse, at the stated payload, of the target `lead` ahead (`Controller`).

    Args:
        name: the registry name.
        inverse: the model it inverts (`controllers.inverse.LevelInverse` of the PCC or the reduced model).
        spec: the arm (its lags give the default lead).
        period: the loop's control period T [s].
        config: lead and preview.
        assumed_payload: [kg] the payload it inverts at when the lab does not state one.
    """

    def __init__(
        self,
        name: str,
        inverse: InverseModel,
        spec: ArmSpec,
        period: float,
        config: FeedforwardConfig = FeedforwardConfig(),
        assumed_payload: float = 0.0,
    ) -> None:
        self.name = name
        self.inverse = inverse
        self.period = check_range("control period", period, "s", 1e-3, 10.0)
        self.lead = default_lead(spec, self.period) if config.lead is None else float(config.lead)
        self.preview = preview_needed(self.period, self.lead) if config.preview is None else config.preview
        self.assumed_payload = float(assumed_payload)
        self._last: np.ndarray | None = None
        self._last_target: np.ndarray | None = None
        self._payload = self.assumed_payload

    def reset(self, start: ControllerStart) -> None:
        self._last, self._last_target = None, None
        self._payload = self.assumed_payload if start.payload is None else float(start.payload)

    @property
    def payload(self) -> float:
        """The payload [kg] it inverts at in this episode."""
        return self._payload

    def set_payload(self, payload: float) -> None:
        """Invert at `payload` [kg] from now on (an online estimate of an unstated payload)."""
        if not math.isfinite(payload) or payload < 0.0:
            raise ValueError(f"payload estimate {payload!r} kg must be finite and >= 0 kg")
        self._payload = float(payload)
        self._last_target = None  # the next decision inverts again at the new payload

    def target(self, observation: Observation) -> np.ndarray:
        """The target `lead` ahead on the preview (3,) [m] (the current one beyond a preview of 0)."""
        return lead_target(observation.preview[: self.preview + 1], self.period, self.lead)

    def decide(self, observation: Observation) -> np.ndarray:
        target = self.target(observation)
        if self._last is None or self._last_target is None or not np.array_equal(target, self._last_target):
            # a fixed target is inverted once: a re-solve from the last solution would wander along the redundancy
            self._last = self.inverse.solve(target[None], self._payload, initial=self._last)[0][None]
            self._last_target = target
        return np.array(self._last[0], dtype=float)


__all__ = ["MAX_LEAD", "Feedforward", "FeedforwardConfig", "default_lead"]
