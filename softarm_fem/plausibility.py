"""Type and plausibility checks of an arm description's values, with the unit a wrong value was probably typed in.

A value outside the range a soft arm plausibly has (`PLAUSIBLE`: lengths 1 mm-2 m, pressures 1 kPa-2 MPa, masses
<= 5 kg, |gravity| <= 20 m/s^2, ...) is refused with a `SoftarmInputError` that names the field, the value, its unit,
the range, and the unit it was probably typed in ("140 m ...; probably mm: 140 mm = 0.14 m").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from softarm_fem.errors import SoftarmInputError


@dataclass(frozen=True)
class Plausible:
    """The range a soft arm's parameter plausibly lies in, and the units a value outside it was likely typed in.

    `display` is the unit (name, SI value of one) the range is printed in; `likely` lists units a user may have
    typed by mistake: a value v outside the range with v * factor inside it is reported as "probably <unit>".
    """

    lo: float
    hi: float
    unit: str
    display: tuple[str, float] | None = None
    likely: tuple[tuple[str, float], ...] = ()

    def describe(self) -> str:
        name, scale = self.display or (self.unit, 1.0)
        return f"[{self.lo / scale:g}, {self.hi / scale:g}]" + ("" if name == "-" else f" {name}")

    def contains(self, value: float) -> bool:
        return self.lo <= value <= self.hi

    def hint(self, value: float) -> str:
        for name, factor in self.likely:
            if value != 0.0 and self.contains(value * factor):
                return f"; probably {name}: {value:g} {name} = {with_unit(value * factor, self.unit)}"
        return ""


_MM, _CM = ("mm", 1e-3), ("cm", 1e-2)
_KPA, _MPA = ("kPa", 1e3), ("MPa", 1e6)
_MS = ("ms", 1e-3)
PLAUSIBLE: dict[str, Plausible] = {
    "length": Plausible(1e-3, 2.0, "m", ("mm", 1e-3), (_MM, _CM)),
    "short_length": Plausible(0.0, 2.0, "m", ("mm", 1e-3), (_MM, _CM)),
    "radius": Plausible(1e-4, 1.0, "m", ("mm", 1e-3), (_MM, _CM)),
    "offset": Plausible(0.0, 1.0, "m", ("mm", 1e-3), (_MM, _CM)),
    "angle": Plausible(-2.0 * math.pi, 2.0 * math.pi, "rad", None, (("deg", math.pi / 180.0),)),
    "shear_modulus": Plausible(1e3, 100e6, "Pa", _KPA, (_KPA, _MPA)),
    "density": Plausible(100.0, 5000.0, "kg/m^3", None, (("g/cm^3", 1000.0),)),
    "damping_ratio": Plausible(0.0, 1.0, "-", None, (("%", 0.01),)),
    "mass": Plausible(0.0, 5.0, "kg", None, (("g", 1e-3),)),
    "pressure_max": Plausible(1e3, 2e6, "Pa", _KPA, (_KPA, _MPA)),
    "pressure_min": Plausible(0.0, 2e6, "Pa", _KPA, (_KPA, _MPA)),
    "scale": Plausible(0.1, 10.0, "-", None, (("%", 0.01),)),
    "position": Plausible(-10.0, 10.0, "m", None, (_MM, _CM)),
    "gravity": Plausible(0.0, 20.0, "m/s^2", None, (("mm/s^2", 1e-3),)),
    "prony_modulus": Plausible(0.0, 0.95, "-", None, (("%", 0.01),)),
    "relaxation_time": Plausible(1e-3, 1e6, "s", None, (_MS,)),
    "time_constant": Plausible(0.0, 5.0, "s", None, (_MS,)),
    "delay": Plausible(0.0, 1.0, "s", None, (_MS,)),
    "pressure_rate": Plausible(1e3, 1e9, "Pa/s", ("kPa/s", 1e3), (("kPa/s", 1e3), ("MPa/s", 1e6))),
    "sensor_noise": Plausible(0.0, 0.05, "m", ("mm", 1e-3), (_MM,)),
    "sample_rate": Plausible(1.0, 1e5, "Hz", None, (("kHz", 1e3),)),
    "control_period": Plausible(1e-4, 10.0, "s", None, (_MS,)),
}
"""Plausibility ranges of a soft arm's parameters (lengths 1 mm-2 m, pressures 1 kPa-2 MPa, masses <= 5 kg,
|gravity| <= 20 m/s^2, delays <= 1 s, ...), keyed by the kind of quantity."""


def with_unit(value: float, unit: str) -> str:
    """A value with its unit ('0.5' for a dimensionless one, '140 m' otherwise)."""
    return f"{value:g}" if unit == "-" else f"{value:g} {unit}"


def field_name(owner: str, name: str) -> str:
    return f"{owner}.{name}" if owner else name


def type_name(value: Any) -> str:
    names = {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "a list", tuple: "a list"}
    return {**names, dict: "a table"}.get(type(value), f"a {type(value).__name__}")


def check_number(owner: str, name: str, value: Any, unit: str) -> float:
    """`value` as a finite float, or a `SoftarmInputError` naming the field, what it got and the unit it wants."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise SoftarmInputError(
            f"{field_name(owner, name)} = {value!r} is {type_name(value)}; it must be a number in {unit}"
        )
    value = float(value)
    if not math.isfinite(value):
        raise SoftarmInputError(f"{field_name(owner, name)} = {value} {unit} is not a finite number")
    return value


def check_plausible(owner: str, name: str, value: Any, kind: str, positive: bool = False) -> float:
    """A number inside the plausible range of `kind` (and > 0 if `positive`), as a float."""
    rng = PLAUSIBLE[kind]
    v = check_number(owner, name, value, rng.unit)
    if v < 0.0 and rng.lo >= 0.0:
        raise SoftarmInputError(f"{field_name(owner, name)} = {with_unit(v, rng.unit)} is invalid: it must be >= 0")
    if positive and v == 0.0:
        raise SoftarmInputError(f"{field_name(owner, name)} = {with_unit(v, rng.unit)} is invalid: it must be > 0")
    if not rng.contains(v):
        raise SoftarmInputError(
            f"{field_name(owner, name)} = {with_unit(v, rng.unit)} is outside the plausible range "
            f"{rng.describe()} for a soft arm{rng.hint(v)}"
        )
    return v


def check_numbers(owner: str, name: str, value: Any, n: int, unit: str, what: str) -> tuple[float, ...]:
    """A list of `n` numbers as a float tuple; `what` says what the entries are (e.g. 'one per chamber')."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise SoftarmInputError(
            f"{field_name(owner, name)} = {value!r} is {type_name(value)}; it must be a list of {n} numbers in {unit} "
            f"({what})"
        )
    if len(value) != n:
        raise SoftarmInputError(f"{field_name(owner, name)} has {len(value)} entries; expected {n} ({what})")
    return tuple(check_number(owner, f"{name}[{k}]", v, unit) for k, v in enumerate(value))


def set_field(obj: Any, name: str, value: Any) -> None:
    """Set a (normalised) field of a frozen dataclass during validation."""
    object.__setattr__(obj, name, value)


def check_matrix3(owner: str, name: str, value: Any) -> tuple[tuple[float, ...], ...]:
    """A 3x3 matrix given as three rows of three numbers, as nested float tuples."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray) or len(value) != 3:
        raise SoftarmInputError(f"{field_name(owner, name)} must be a 3x3 matrix written as 3 rows of 3 numbers")
    return tuple(
        check_numbers(owner, f"{name}[{i}]", row, 3, "-", "one row of the 3x3 matrix") for i, row in enumerate(value)
    )
