"""Feedforward + integral feedback: the reduced model's feedforward with preview, plus a slow task-space integrator
on the measured error that does not drive the bending modes.

Per control period T, with the feedforward u_ff (`controllers.feedforward.Feedforward` on the calibrated reduced
model at the stated payload)::

    e_k     = r_k - y_k                                (the current target minus the measured tip) [m]
    ebar_k  = (e_k + .. + e_{k-M+1}) / M               (moving average over one bending period: zeros at the
                                                        first mode and its harmonics, so the mode is not fed back)
    delta_k = delta_{k-1} + k_i T J^+ ebar_k           (J^+ the damped-least-squares inverse of the reduced model's
                                                        Jacobian at u_ff)
    u_k     = clip(u_ff + delta_k),  delta_k <- u_k - u_ff   (anti-windup: the integrator holds at a bound)

The gain k_i [1/s] and the filter length M come from `softarm tune` (`validation.studies.tuning`): M from the dynamic
reduced model's first modal period, k_i from the stability margin of this loop on that model's linearisation
(`controllers.margins`), never from the FE.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError

from .feedforward import Feedforward
from .inverse import InverseModel, dls_inverse
from .protocol import ControllerStart, Observation, check_range

MAX_INTEGRAL_GAIN = 100.0  # [1/s] an integral gain above it corrects more than the whole error ten times a second
PRESSURE_SCALE = 1e4  # [Pa] the pressure unit of the damped least squares (its lambda is in m per this unit)
DEFAULT_DAMPING = 2e-3  # [m] lambda of J^+ on J per 10 kPa (the static study's Jacobian loop's)


@dataclass(frozen=True)
class IntegralConfig:
    """Settings of `FeedforwardIntegral`."""

    gain: float  # [1/s] k_i in [0, MAX_INTEGRAL_GAIN] (`softarm tune`)
    filter_length: int = 1  # [-] M, errors averaged (1: no filter), in [1, 100]
    damping: float = DEFAULT_DAMPING  # [m] lambda of the damped least squares on J per PRESSURE_SCALE, in [0, 1]

    def __post_init__(self) -> None:
        check_range("integral gain", self.gain, "1/s", 0.0, MAX_INTEGRAL_GAIN)
        m = self.filter_length
        if isinstance(m, bool) or not isinstance(m, int) or not 1 <= m <= 100:
            raise SoftarmInputError(f"moving-average length {m!r} control periods must be an integer in [1, 100]")
        check_range("damping", self.damping, "m", 0.0, 1.0)


def scaled_dls_inverse(jacobian: np.ndarray, damping: float) -> np.ndarray:
    """J^+ (6, 3) [Pa/m] of J (3, 6) [m/Pa]: damped least squares on J per `PRESSURE_SCALE`, lambda `damping` [m]."""
    return dls_inverse(np.asarray(jacobian) * PRESSURE_SCALE, damping) * PRESSURE_SCALE


class FeedforwardIntegral:
    """Feedforward with preview + filtered task-space integral feedback with anti-windup (`Controller`).

    Args:
        name: the registry name.
        feedforward: the feedforward it corrects (its inverse model also gives the Jacobian).
        spec: the arm (pressure bounds).
        config: gain, filter length, damping.
    """

    def __init__(self, name: str, feedforward: Feedforward, spec: ArmSpec, config: IntegralConfig) -> None:
        self.name = name
        self.feedforward = feedforward
        self.inverse: InverseModel = feedforward.inverse
        self.config = config
        self.period = feedforward.period
        self.preview = feedforward.preview
        lower, upper = spec.pressure_bounds
        self._lower, self._upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        self._errors: list[np.ndarray] = []
        self._delta = np.zeros(6)

    def reset(self, start: ControllerStart) -> None:
        self.feedforward.reset(start)
        self._errors = []
        self._delta = np.zeros(6)

    @property
    def correction(self) -> np.ndarray:
        """delta, the integrator's pressures on top of the feedforward (6,) [Pa]."""
        return self._delta.copy()

    def decide(self, observation: Observation) -> np.ndarray:
        u_ff = self.feedforward.decide(observation)
        self._errors.append(np.asarray(observation.target - observation.measured, dtype=float))
        del self._errors[: -self.config.filter_length]
        # the average over a full window only: a shorter one would not have the filter's zeros at the mode
        if len(self._errors) == self.config.filter_length and self.config.gain > 0.0:
            ebar = np.mean(self._errors, axis=0)
            _, jac = self.inverse.jacobian(u_ff[None], self.feedforward.payload)
            pinv = scaled_dls_inverse(jac[0], self.config.damping)
            self._delta = self._delta + self.config.gain * self.period * (pinv @ ebar)
        u = np.clip(u_ff + self._delta, self._lower, self._upper)
        self._delta = u - u_ff  # anti-windup: what the bounds cut off is not integrated further
        return u


__all__ = [
    "DEFAULT_DAMPING",
    "MAX_INTEGRAL_GAIN",
    "PRESSURE_SCALE",
    "FeedforwardIntegral",
    "IntegralConfig",
    "scaled_dls_inverse",
]
