"""The physical parameters of an arm description that `identify` can fit, and how each maps to a least-squares variable.

Each `Parameter` reads and writes one number of an `ArmSpec` (through `dataclasses.replace` on the nested spec) and
defines a dimensionless variable x, 0 at the start value, one unit of which is a plausible deviation of the real arm
from its description (`span`): a "log" parameter (a positive modulus, density or scale) is
value = start exp(span x), a "linear" one (a mass that may be zero, an angle, an offset) is value = start + span x.
The least squares works in x, so its variables are all O(1), and a standard error in x says how well the data pin a
parameter relative to how far it plausibly is off (`identifiability.SE_THRESHOLD`).

Three parameters act on the arm in time only (`Parameter.dynamic`: the damping ratio, the actuation time constant
and dead time); the statics do not see them, so `fit` fits them to step responses in a stage of their own, with a
larger finite-difference step (`DYNAMIC_FD_STEP`).

The mounting rotation is three small angles (a rotation vector, world frame) composed with the start rotation:
R = exp([theta]_x) R_start, so the start is theta = 0 whatever the start rotation is.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any, Literal

import numpy as np

from softarm_fem.errors import SoftarmInputError
from softarm_fem.plausibility import PLAUSIBLE
from softarm_fem.spec import NUM_CHAMBERS, ArmSpec

Kind = Literal["log", "linear"]

FD_STEP = 1e-3
"""[-] forward-difference step in x of a static parameter: 0.02 % of a modulus or scale, 0.1 g of tip mass, 5e-5 rad,
10 um. The tips then move by ~5-20 um, far above the static FE's path-dependent round-off (~3e-10 m,
fidelity_levels.sweep.workers), and the truncation error is ~FD_STEP relative: it changes the steps, not the
optimum."""

DYNAMIC_FD_STEP = 2e-2
"""[-] forward-difference step in x of a parameter of the arm in time: 1 % of the damping ratio, 0.4 ms of the time
constant or dead time. A step response integrated with Newton's tolerance (softarm_fem.beam.stepping) carries
~10 um of tolerance noise that does not vary smoothly with the parameters, so the step must move the tips by
~0.1-1 mm; the truncation error (~2 % of a column) only slows the Gauss-Newton steps."""

RELATIVE_SPAN = 0.2
"""[-] plausible relative deviation of a modulus, density or chamber scale from its description (a lab's arm
differs by 5-20 %)."""


@dataclass(frozen=True)
class Parameter:
    """One fitted number of an arm description.

    `get(spec, start)` returns its value [unit] in `spec`, `set(spec, value, start)` a copy of `spec` with it set;
    `start` is the start arm (only the mounting angles, defined relative to the start rotation, use it).
    """

    name: str  # as `--parameters` names it, e.g. "area_scale[3]"
    unit: str  # SI unit of the value ("-" for a dimensionless scale)
    kind: Kind  # "log" (positive quantity) or "linear"
    span: float  # plausible deviation: relative [-] for "log", in `unit` for "linear"; one unit of x
    deviation: tuple[float, float]  # search bounds about the start: factors for "log", offsets [unit] for "linear"
    limits: tuple[float, float]  # absolute bounds [unit] (the spec's plausible range)
    get: Callable[[ArmSpec, ArmSpec], float]
    set: Callable[[ArmSpec, float, ArmSpec], ArmSpec]
    description: str = ""
    dynamic: bool = False  # acts on the arm in time only (fitted to step responses; the statics do not see it)
    fd_step: float = FD_STEP  # [-] forward-difference step in x

    def to_x(self, value: float, start: float) -> float:
        """The least-squares variable of `value` [unit] about `start` [unit]."""
        return math.log(value / start) / self.span if self.kind == "log" else (value - start) / self.span

    def from_x(self, x: float, start: float) -> float:
        """The value [unit] of the least-squares variable `x` about `start` [unit]."""
        return start * math.exp(self.span * x) if self.kind == "log" else start + self.span * x

    def bounds(self, start: float) -> tuple[float, float]:
        """Search bounds [unit] about the start value: `deviation` about it, within `limits`."""
        lo, hi = self.deviation
        a, b = (start * lo, start * hi) if self.kind == "log" else (start + lo, start + hi)
        return max(a, self.limits[0]), min(b, self.limits[1])

    def std_error(self, value: float, std_x: float) -> float:
        """Standard error [unit] of the value from that of x (first order: d value / d x)."""
        return float(abs(value) * self.span * std_x if self.kind == "log" else self.span * std_x)

    def span_at(self, value: float) -> float:
        """The plausible deviation [unit] at `value`: one unit of x."""
        return abs(value) * self.span if self.kind == "log" else self.span


# ------------------------------------------------------------------------------------------- get / set helpers
def _get_material(spec: ArmSpec, start: ArmSpec, field: str) -> float:
    return float(getattr(spec.material, field))


def _set_material(spec: ArmSpec, value: float, start: ArmSpec, field: str) -> ArmSpec:
    changes: dict[str, Any] = {field: float(value)}
    return dataclasses.replace(spec, material=dataclasses.replace(spec.material, **changes))


def _get_chamber(spec: ArmSpec, start: ArmSpec, field: str, k: int) -> float:
    return float(getattr(spec, field)[k])


def _set_chamber(spec: ArmSpec, value: float, start: ArmSpec, field: str, k: int) -> ArmSpec:
    values = list(getattr(spec, field))
    values[k] = float(value)
    changes: dict[str, Any] = {field: tuple(values)}
    return dataclasses.replace(spec, **changes)


def _get_actuation(spec: ArmSpec, start: ArmSpec, field: str) -> float:
    return float(getattr(spec.actuation, field))


def _set_actuation(spec: ArmSpec, value: float, start: ArmSpec, field: str) -> ArmSpec:
    changes: dict[str, Any] = {field: float(value)}
    return dataclasses.replace(spec, actuation=dataclasses.replace(spec.actuation, **changes))


def _get_tip_mass(spec: ArmSpec, start: ArmSpec) -> float:
    return float(spec.tip_mass)


def _set_tip_mass(spec: ArmSpec, value: float, start: ArmSpec) -> ArmSpec:
    return dataclasses.replace(spec, tip_mass=float(value))


def _get_position(spec: ArmSpec, start: ArmSpec, k: int) -> float:
    return float(spec.mounting.base_position[k])


def _set_position(spec: ArmSpec, value: float, start: ArmSpec, k: int) -> ArmSpec:
    pos = list(spec.mounting.base_position)
    pos[k] = float(value)
    mounting = dataclasses.replace(spec.mounting, base_position=(pos[0], pos[1], pos[2]))
    return dataclasses.replace(spec, mounting=mounting)


def rotation_angles(spec: ArmSpec, start: ArmSpec) -> np.ndarray:
    """The mounting angles [rad], shape (3,): the rotation vector (world frame) of R_spec R_start^T."""
    from scipy.spatial.transform import Rotation

    return np.asarray(Rotation.from_matrix(spec.mounting.rotation @ start.mounting.rotation.T).as_rotvec())


def _get_angle(spec: ArmSpec, start: ArmSpec, k: int) -> float:
    return float(rotation_angles(spec, start)[k])


def _set_angle(spec: ArmSpec, value: float, start: ArmSpec, k: int) -> ArmSpec:
    from scipy.spatial.transform import Rotation

    theta = rotation_angles(spec, start)
    theta[k] = float(value)
    rot = Rotation.from_rotvec(theta).as_matrix() @ start.mounting.rotation
    rows = tuple(tuple(float(v) for v in row) for row in rot)
    return dataclasses.replace(spec, mounting=dataclasses.replace(spec.mounting, base_rotation=rows))


# -------------------------------------------------------------------------------------------------- catalogue
def _catalogue() -> dict[str, Parameter]:
    scale = PLAUSIBLE["scale"]
    rel = (0.5, 2.0)  # a factor 2 either way: far outside the plausible deviation, inside the plausible range
    out = [
        Parameter(
            "shear_modulus", "Pa", "log", RELATIVE_SPAN, rel,
            (PLAUSIBLE["shear_modulus"].lo, PLAUSIBLE["shear_modulus"].hi),
            partial(_get_material, field="shear_modulus"), partial(_set_material, field="shear_modulus"),
            "silicone's relaxed shear modulus mu (actuation ~ 1/mu, stiffness ~ mu)",
        ),
        Parameter(
            "density", "kg/m^3", "log", RELATIVE_SPAN, rel, (PLAUSIBLE["density"].lo, PLAUSIBLE["density"].hi),
            partial(_get_material, field="density"), partial(_set_material, field="density"),
            "silicone density (the arm's own weight)",
        ),
        Parameter(
            "tip_mass", "kg", "linear", 0.1, (-1.0, 1.0), (0.0, PLAUSIBLE["mass"].hi), _get_tip_mass, _set_tip_mass,
            "end-effector mount at the tip (adds to every payload)",
        ),
    ]  # fmt: skip
    for field, what in (("area_scale", "chamber area"), ("modulus_scale", "chamber wall modulus")):
        for k in range(NUM_CHAMBERS):
            out.append(
                Parameter(
                    f"{field}[{k}]",
                    "-",
                    "log",
                    RELATIVE_SPAN,
                    rel,
                    (scale.lo, scale.hi),
                    partial(_get_chamber, field=field, k=k),
                    partial(_set_chamber, field=field, k=k),
                    f"{what} scale of segment {k // 3 + 1} chamber {k % 3 + 1}",
                )  # fmt: skip
            )
    for k, axis in enumerate("xyz"):
        out.append(
            Parameter(
                f"base_rotation_{axis}",
                "rad",
                "linear",
                0.05,
                (-0.5, 0.5),
                (-math.pi, math.pi),
                partial(_get_angle, k=k),
                partial(_set_angle, k=k),
                f"mounting rotation about the world {axis} axis, after the start rotation",
            )  # fmt: skip
        )
    position = PLAUSIBLE["position"]
    for k, axis in enumerate("xyz"):
        out.append(
            Parameter(
                f"base_position[{k}]",
                "m",
                "linear",
                0.01,
                (-0.2, 0.2),
                (position.lo, position.hi),
                partial(_get_position, k=k),
                partial(_set_position, k=k),
                f"base centre, world {axis}",
            )  # fmt: skip
        )
    out += [
        Parameter(
            "damping_ratio", "-", "log", 0.5, (0.1, 10.0),
            (1e-4, PLAUSIBLE["damping_ratio"].hi),
            partial(_get_material, field="damping_ratio"), partial(_set_material, field="damping_ratio"),
            "damping ratio of the first bending mode (Kelvin-Voigt); a factor ~1.6 is a plausible deviation",
            dynamic=True, fd_step=DYNAMIC_FD_STEP,
        ),
    ]  # fmt: skip
    for field, plausible, span, deviation, what in (
        ("time_constant", "time_constant", 0.02, (-0.2, 0.5), "first-order time constant of valve + tube"),
        ("dead_time", "delay", 0.01, (-0.1, 0.2), "transport delay valve -> chamber"),
    ):
        out.append(
            Parameter(
                field,
                "s",
                "linear",
                span,
                deviation,
                (PLAUSIBLE[plausible].lo, PLAUSIBLE[plausible].hi),
                partial(_get_actuation, field=field),
                partial(_set_actuation, field=field),
                what,
                dynamic=True,
                fd_step=DYNAMIC_FD_STEP,
            )  # fmt: skip
        )
    return {p.name: p for p in out}


PARAMETERS: dict[str, Parameter] = _catalogue()
"""Every parameter `identify` can fit, by name."""

GROUPS: dict[str, tuple[str, ...]] = {
    "area_scale": tuple(f"area_scale[{k}]" for k in range(NUM_CHAMBERS)),
    "modulus_scale": tuple(f"modulus_scale[{k}]" for k in range(NUM_CHAMBERS)),
    "base_rotation": tuple(f"base_rotation_{a}" for a in "xyz"),
    "base_position": tuple(f"base_position[{k}]" for k in range(3)),
}
"""Names that stand for several parameters: all six chambers, or all three mounting components."""

DEFAULT_PARAMETERS: tuple[str, ...] = (
    "shear_modulus",
    *GROUPS["area_scale"],
    *GROUPS["modulus_scale"],
    "tip_mass",
    "density",
    *GROUPS["base_rotation"],
    *GROUPS["base_position"],
)
"""Everything the static tips can in principle separate (21 parameters). The per-chamber modulus scales are only
weakly separable from the area scales (the chamber law sees their ratio; only the bending stiffness, a module's
stretch-weighted mean of its three wall moduli, sees the modulus alone), so on small data sets the identifiability
analysis reports them; a caller who knows that picks a subset by name."""


DEFAULT_DYNAMIC_PARAMETERS: tuple[str, ...] = ("damping_ratio", "time_constant")
"""What step responses add by default: the damping and the pneumatic lag. The dead time is fitted only when named:
the tips see a delayed, lagged step, and a short dead time and the time constant trade off against each other."""


def valid_names() -> tuple[str, ...]:
    """Every name `resolve_parameters` accepts: the parameters and the groups."""
    return (*PARAMETERS, *GROUPS)


def resolve_parameters(names: Sequence[str | Parameter] | str) -> tuple[Parameter, ...]:
    """The parameters named (a group name stands for its members), in the order given.

    Args:
        names: parameter or group names (or `Parameter` objects), or one comma-separated string of names.

    Raises:
        SoftarmInputError: an unknown name (listing the valid ones), a parameter named twice, or none at all.
    """
    items: Sequence[str | Parameter] = names if not isinstance(names, str) else [s.strip() for s in names.split(",")]
    items = [i for i in items if not isinstance(i, str) or i]
    out: list[Parameter] = []
    for item in items:
        if isinstance(item, Parameter):
            members = [item]
        elif item in GROUPS:
            members = [PARAMETERS[n] for n in GROUPS[item]]
        elif item in PARAMETERS:
            members = [PARAMETERS[item]]
        else:
            raise SoftarmInputError(f"unknown parameter {item!r}; valid: {', '.join(valid_names())}")
        for p in members:
            if any(q.name == p.name for q in out):
                raise SoftarmInputError(f"parameter {p.name!r} is named twice; name each parameter once")
            out.append(p)
    if not out:
        raise SoftarmInputError(f"no parameter named; choose among {', '.join(valid_names())}")
    return tuple(out)


def apply_values(start: ArmSpec, parameters: Sequence[Parameter], values: Sequence[float] | np.ndarray) -> ArmSpec:
    """`start` with each parameter set to its value [unit] (the others as in `start`)."""
    spec = start
    for p, v in zip(parameters, values, strict=True):
        spec = p.set(spec, float(v), start)
    return spec


__all__ = [
    "DEFAULT_DYNAMIC_PARAMETERS",
    "DEFAULT_PARAMETERS",
    "DYNAMIC_FD_STEP",
    "FD_STEP",
    "GROUPS",
    "PARAMETERS",
    "RELATIVE_SPAN",
    "Parameter",
    "apply_values",
    "resolve_parameters",
    "rotation_angles",
    "valid_names",
]
