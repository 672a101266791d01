"""The arm description in time: valve and tube dynamics, the tip sensor, the control period, the silicone's creep.

`ArmSpec` (softarm_fem.spec) carries one table of each (`[actuation]`, `[sensing]`, `[control]` in TOML); the Prony
series of the silicone's relaxation is part of `[material]` and checked here by `check_prony`. The models that use
these numbers are `softarm_fem.actuation`, `softarm_fem.creep` and `softarm_fem.sensing`; docs/modelling.md ("The
arm in time") gives the equations and why the defaults are what they are. SI units: s, Pa/s, m, Hz.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from softarm_fem.errors import SoftarmInputError
from softarm_fem.plausibility import check_plausible, field_name, set_field, type_name


@dataclass(frozen=True)
class ActuationSpec:
    """Valve + tube between a commanded and a chamber pressure (softarm_fem.actuation).

    The chamber pressure p follows the command u through a transport delay and a rate-limited first-order lag:
    dp/dt = clip((u(t - dead_time) - p) / time_constant, -max_rate, max_rate).
    """

    time_constant: float = 0.05  # [s] first-order response of valve + tube; 0 = instantaneous (rate limit only)
    max_rate: float = 1.0e6  # [Pa/s] largest rate of change of a chamber pressure (1 kPa per ms)
    dead_time: float = 0.02  # [s] transport delay valve -> chamber (pressure wave along ~1-2 m of tubing)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, owner: str = "actuation") -> None:
        """Raise `SoftarmInputError` naming the field, its value and unit if the actuation is invalid."""
        set_field(self, "time_constant", check_plausible(owner, "time_constant", self.time_constant, "time_constant"))
        set_field(self, "max_rate", check_plausible(owner, "max_rate", self.max_rate, "pressure_rate", positive=True))
        set_field(self, "dead_time", check_plausible(owner, "dead_time", self.dead_time, "delay"))


@dataclass(frozen=True)
class SensingSpec:
    """Tip sensor (optical motion capture) of the lab's arm (softarm_fem.sensing)."""

    noise: float = 0.2e-3  # [m] standard deviation of each tip coordinate of one sample
    latency: float = 0.01  # [s] from the instant a sample is taken to the instant the controller can read it
    rate: float = 120.0  # [Hz] sampling rate; samples are taken at t_k = k / rate
    seed: int = 0  # [-] seed of the noise sequence (numpy PCG64), an integer >= 0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, owner: str = "sensing") -> None:
        """Raise `SoftarmInputError` naming the field, its value and unit if the sensing is invalid."""
        set_field(self, "noise", check_plausible(owner, "noise", self.noise, "sensor_noise"))
        set_field(self, "latency", check_plausible(owner, "latency", self.latency, "delay"))
        set_field(self, "rate", check_plausible(owner, "rate", self.rate, "sample_rate", positive=True))
        set_field(self, "seed", check_seed(owner, "seed", self.seed))


@dataclass(frozen=True)
class ControlSpec:
    """The controller of the lab's arm."""

    period: float = 0.1  # [s] control period: a new pressure command every `period` seconds (zero-order hold)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, owner: str = "control") -> None:
        """Raise `SoftarmInputError` naming the field, its value and unit if the control is invalid."""
        set_field(self, "period", check_plausible(owner, "period", self.period, "control_period", positive=True))


def check_seed(owner: str, name: str, value: Any) -> int:
    """A seed: an integer >= 0 (a boolean or a float such as 1.0 is refused), as a Python int."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise SoftarmInputError(
            f"{field_name(owner, name)} = {value!r} is {type_name(value)}; it must be an integer >= 0"
        )
    if value < 0:
        raise SoftarmInputError(f"{field_name(owner, name)} = {value} is invalid: it must be an integer >= 0")
    return int(value)


def check_prony(owner: str, moduli: Any, times: Any) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The Prony series of a material: relative moduli g_i in [0, 1) with sum < 1, relaxation times tau_i > 0 [s].

    Returns:
        (moduli, times) as float tuples of equal length (both empty: an elastic material).
    """
    g = _number_list(owner, "prony_moduli", moduli, "-")
    tau = _number_list(owner, "prony_times", times, "s")
    if len(g) != len(tau):
        raise SoftarmInputError(
            f"{owner}.prony_moduli has {len(g)} entries but {owner}.prony_times has {len(tau)}; give one relaxation "
            "time [s] per relative modulus (both empty: elastic)"
        )
    g = tuple(check_plausible(owner, f"prony_moduli[{i}]", v, "prony_modulus") for i, v in enumerate(g))
    tau = tuple(check_plausible(owner, f"prony_times[{i}]", v, "relaxation_time", True) for i, v in enumerate(tau))
    if sum(g) >= 1.0:
        raise SoftarmInputError(
            f"{owner}.prony_moduli sum to {sum(g):g}; the relaxed share 1 - sum must stay > 0 (each g_i is the "
            "fraction of the instantaneous modulus that relaxes, so the sum must be < 1)"
        )
    return g, tau


def _number_list(owner: str, name: str, value: Any, unit: str) -> tuple[Any, ...]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise SoftarmInputError(
            f"{field_name(owner, name)} = {value!r} is {type_name(value)}; it must be a list of numbers in {unit}"
        )
    return tuple(value)
