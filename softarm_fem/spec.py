"""The arm description: every geometric, material and actuation parameter of a two-module pneumatic arm.

The static parameters live here; what the arm has in time (valve and tube dynamics, the tip sensor, the control
period) in `softarm_fem.spec_time`, and the silicone's creep in `MaterialSpec`. All fields are SI
(m, Pa, kg, rad, m/s^2, s, Hz). A spec is validated on construction and has a stable content hash
(`ArmSpec.spec_hash`) that artifacts record so that a model trained or calibrated for another arm is refused.

Validation checks each field's type (a number, not a string or a boolean; lists of the right length), its sign,
and a plausibility range for a soft arm (`PLAUSIBLE`): a value outside it is refused with the unit it was
probably typed in (140 for a length in metres is "probably mm"). Numbers are stored as floats, so `tip_mass = 0`
and `tip_mass = 0.0` describe, and hash as, the same arm. Every refusal is a `SoftarmInputError`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from softarm_fem.errors import SoftarmInputError
from softarm_fem.plausibility import (
    PLAUSIBLE,
    check_matrix3,
    check_numbers,
    check_plausible,
    set_field,
    type_name,
)
from softarm_fem.spec_time import ActuationSpec, ControlSpec, SensingSpec, check_prony

NUM_SEGMENTS = 2
CHAMBERS_PER_SEGMENT = 3
NUM_CHAMBERS = NUM_SEGMENTS * CHAMBERS_PER_SEGMENT


@dataclass(frozen=True)
class SegmentSpec:
    """One three-chamber actuator module: an active (chambered) length between two passive end sections."""

    active_length: float = 0.140  # [m] chambered length at zero pressure (docs/modelling.md, the default arm)
    base_length: float = 0.010  # [m] uninflated section below the chambers (fixation side); paper §2.1
    cap_length: float = 0.010  # [m] uninflated section above the chambers (load-mounting side); paper §2.1
    outer_radius: float = 0.030  # [m] silicone cylinder; sized so 300 g at 100 mm offset does not collapse the arm
    chamber_radius: float = 0.009  # [m] circular chamber cross-section (docs/modelling.md, checked vs a Cosserat rod)
    chamber_offset: float = 0.017  # [m] b, distance of each chamber centre from the axis
    chamber_angles: tuple[float, float, float] = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)
    """Angular position [rad] of chambers 1..3 about the module's axis, from the arm's local +x axis (a module
    mounted with a twist on the connector simply has its chamber angles shifted)."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, owner: str = "segment") -> None:
        """Raise `SoftarmInputError` naming the field, its value and unit if the module is invalid."""
        for name, kind in (("active_length", "length"), ("outer_radius", "radius"), ("chamber_radius", "radius")):
            set_field(self, name, check_plausible(owner, name, getattr(self, name), kind, positive=True))
        for name, kind in (("base_length", "short_length"), ("cap_length", "short_length")):
            set_field(self, name, check_plausible(owner, name, getattr(self, name), kind))
        set_field(self, "chamber_offset", check_plausible(owner, "chamber_offset", self.chamber_offset, "offset"))
        angles = check_numbers(
            owner, "chamber_angles", self.chamber_angles, CHAMBERS_PER_SEGMENT, "rad", "one per chamber"
        )
        set_field(
            self,
            "chamber_angles",
            tuple(check_plausible(owner, f"chamber_angles[{k}]", a, "angle") for k, a in enumerate(angles)),
        )
        outer_extent = self.chamber_offset + self.chamber_radius
        if outer_extent >= self.outer_radius:
            raise SoftarmInputError(
                f"{owner}: chamber does not fit in the wall: chamber_offset + chamber_radius = "
                f"{outer_extent * 1e3:.3g} mm must be < outer_radius = {self.outer_radius * 1e3:.3g} mm"
            )
        # neighbouring chambers must not overlap: chord between centres > 2 r
        wrapped = sorted(a % (2 * math.pi) for a in self.chamber_angles)
        gaps = [wrapped[1] - wrapped[0], wrapped[2] - wrapped[1], 2 * math.pi - wrapped[2] + wrapped[0]]
        chord = 2.0 * self.chamber_offset * math.sin(min(gaps) / 2.0)
        if chord <= 2.0 * self.chamber_radius:
            raise SoftarmInputError(
                f"{owner}: chambers overlap: centre distance {chord * 1e3:.3g} mm must exceed "
                f"2 x chamber_radius = {2e3 * self.chamber_radius:.3g} mm"
            )
        # the three chamber positions must span the plane, or the bending state is not identifiable
        pos = np.array([[1.0, math.cos(a), math.sin(a)] for a in self.chamber_angles])
        if self.chamber_offset == 0.0 or abs(np.linalg.det(pos)) < 1e-6:
            raise SoftarmInputError(
                f"{owner}: the chamber layout (offset, angles) cannot bend the module in every plane"
            )

    @property
    def passive_length(self) -> float:
        """Base + cap length [m]."""
        return self.base_length + self.cap_length


@dataclass(frozen=True)
class MaterialSpec:
    """Silicone of the modules (incompressible Neo-Hookean, quasi-linear viscoelastic).

    `shear_modulus` is the relaxed (long-term) modulus mu, so the static FE model is the fully relaxed arm. The
    relaxation G(t) / G_0 = 1 - sum_i g_i (1 - exp(-t / tau_i)) is a Prony series (`prony_moduli` g_i relative to
    the instantaneous modulus G_0 = mu / (1 - sum g), `prony_times` tau_i; both empty: elastic); it gives the slow
    creep of the chamber law (softarm_fem.creep, tau >= ~1 s). `damping_ratio` is separate: Kelvin-Voigt damping on
    the bending rates, the fast dissipation at the bending modes (~1 Hz) in dynamic FE runs.
    """

    shear_modulus: float = 100e3  # [Pa] mu, relaxed; Ecoflex/Dragon-Skin-class silicone (docs/modelling.md)
    density: float = 1070.0  # [kg/m^3] cured silicone rubber
    damping_ratio: float = 0.05  # [-] damping ratio of the first bending mode of the straight, unloaded arm without
    # gravity (ArmFEModel.damping_time calibrates the Kelvin-Voigt time constant on it); for dynamic runs only
    prony_moduli: tuple[float, ...] = (0.06, 0.04)  # [-] g_i, relative to G_0; each in [0, 1), sum < 1
    prony_times: tuple[float, ...] = (1.0, 20.0)  # [s] tau_i, one per g_i

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, owner: str = "material") -> None:
        """Raise `SoftarmInputError` naming the field, its value and unit if the material is invalid."""
        set_field(
            self, "shear_modulus", check_plausible(owner, "shear_modulus", self.shear_modulus, "shear_modulus", True)
        )
        set_field(self, "density", check_plausible(owner, "density", self.density, "density", positive=True))
        set_field(self, "damping_ratio", check_plausible(owner, "damping_ratio", self.damping_ratio, "damping_ratio"))
        moduli, times = check_prony(owner, self.prony_moduli, self.prony_times)
        set_field(self, "prony_moduli", moduli)
        set_field(self, "prony_times", times)

    @property
    def relaxing_fraction(self) -> float:
        """G = sum g_i [-]: the share of the instantaneous modulus that relaxes (G_0 = mu / (1 - G))."""
        return float(sum(self.prony_moduli))


@dataclass(frozen=True)
class ConnectorSpec:
    """Rigid 3D-printed connector between module 1's cap and module 2's base."""

    length: float = 0.020  # [m] axial length of the printed part (paper Fig. 2b, estimated)
    mass: float = 0.030  # [kg] PLA part with its fittings and tubing clamps (estimated)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, owner: str = "connector") -> None:
        """Raise `SoftarmInputError` naming the field, its value and unit if the connector is invalid."""
        set_field(self, "length", check_plausible(owner, "length", self.length, "short_length"))
        set_field(self, "mass", check_plausible(owner, "mass", self.mass, "mass"))


def _hanging_rotation() -> tuple[tuple[float, ...], ...]:
    # local z (rest axis) -> world -z, local x -> world x, local y -> world -y: a half turn about x
    return ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0))


@dataclass(frozen=True)
class MountingSpec:
    """Where and how the arm base is fixed in the world frame."""

    base_position: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m] base centre in the world frame
    base_rotation: tuple[tuple[float, ...], ...] = field(default_factory=_hanging_rotation)
    """Rotation matrix [-] (row-major 3x3) from the arm's local frame (z = rest axis) to the world frame."""
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)  # [m/s^2] gravitational acceleration, world frame

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, owner: str = "mounting") -> None:
        """Raise `SoftarmInputError` naming the field, its value and unit if the mounting is invalid."""
        pos = check_numbers(owner, "base_position", self.base_position, 3, "m", "x, y, z")
        set_field(
            self,
            "base_position",
            tuple(check_plausible(owner, f"base_position[{k}]", v, "position") for k, v in enumerate(pos)),
        )
        grav = check_numbers(owner, "gravity", self.gravity, 3, "m/s^2", "x, y, z")
        check_plausible(owner, "|gravity|", math.hypot(*grav), "gravity")
        set_field(self, "gravity", grav)
        rows = check_matrix3(owner, "base_rotation", self.base_rotation)
        set_field(self, "base_rotation", rows)
        rot = np.asarray(rows)
        err = np.abs(rot @ rot.T - np.eye(3)).max()
        if err > 1e-9 or np.linalg.det(rot) < 0:
            raise SoftarmInputError(
                f"{owner}.base_rotation is not a proper rotation (|R R^T - I| = {err:.2e}, det {np.linalg.det(rot):.3g}"
                "; it must be orthonormal with det +1)"
            )

    @property
    def rotation(self) -> np.ndarray:
        """Base rotation as a (3, 3) array."""
        return np.asarray(self.base_rotation, dtype=float)


_PER_CHAMBER = (
    ("pressure_min", "pressure_min"),
    ("pressure_max", "pressure_max"),
    ("area_scale", "scale"),
    ("modulus_scale", "scale"),
)


@dataclass(frozen=True)
class ArmSpec:
    """A two-module, three-chamber pneumatic arm.

    Chamber order everywhere (pressures, deviations, bounds): segment 1 chambers 1..3, then segment 2 chambers 1..3,
    shape (6,). Segment 1 is at the base.
    """

    name: str = "default"
    segments: tuple[SegmentSpec, SegmentSpec] = field(default_factory=lambda: (SegmentSpec(), SegmentSpec()))
    material: MaterialSpec = field(default_factory=MaterialSpec)
    connector: ConnectorSpec = field(default_factory=ConnectorSpec)
    mounting: MountingSpec = field(default_factory=MountingSpec)
    actuation: ActuationSpec = field(default_factory=ActuationSpec)
    sensing: SensingSpec = field(default_factory=SensingSpec)
    control: ControlSpec = field(default_factory=ControlSpec)
    pressure_min: tuple[float, ...] = (0.0,) * NUM_CHAMBERS  # [Pa] gauge; chambers cannot be evacuated usefully
    pressure_max: tuple[float, ...] = (200e3,) * NUM_CHAMBERS  # [Pa] gauge; fibre-reinforced chamber burst margin
    area_scale: tuple[float, ...] = (1.0,) * NUM_CHAMBERS  # [-] per-chamber chamber-area deviation (manufacturing)
    modulus_scale: tuple[float, ...] = (1.0,) * NUM_CHAMBERS  # [-] per-chamber wall-modulus deviation
    tip_mass: float = 0.0  # [kg] end-effector mount carried at the tip in addition to the payload

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise `SoftarmInputError` naming the field, its value and unit if any part of the spec is invalid."""
        if not isinstance(self.name, str) or not self.name.strip():
            raise SoftarmInputError(f'name = {self.name!r} must be a non-empty string (in TOML: name = "my-arm")')
        if not isinstance(self.segments, Sequence) or len(self.segments) != NUM_SEGMENTS:
            count = len(self.segments) if isinstance(self.segments, Sequence) else self.segments
            raise SoftarmInputError(f"segments has {count} modules; softarm models exactly 2")
        for i, (seg, cls) in enumerate(zip(self.segments, (SegmentSpec, SegmentSpec), strict=True)):
            _require(seg, cls, f"segments[{i}]")
            seg.validate(f"segments[{i}]")
        for name, section_cls in _SECTION_TYPES.items():
            _require(getattr(self, name), section_cls, name)
            getattr(self, name).validate(name)
        set_field(self, "tip_mass", check_plausible("", "tip_mass", self.tip_mass, "mass"))
        for name, kind in _PER_CHAMBER:
            values = check_numbers("", name, getattr(self, name), NUM_CHAMBERS, PLAUSIBLE[kind].unit, "one per chamber")
            set_field(self, name, tuple(check_plausible("", f"{name}[{k}]", v, kind) for k, v in enumerate(values)))
        for k in range(NUM_CHAMBERS):
            lo, hi = self.pressure_min[k], self.pressure_max[k]
            if lo > hi:
                raise SoftarmInputError(
                    f"pressure_min[{k}] = {lo / 1e3:g} kPa exceeds pressure_max[{k}] = {hi / 1e3:g} kPa"
                )
            if lo == hi:
                raise SoftarmInputError(
                    f"pressure_min[{k}] = pressure_max[{k}] = {lo / 1e3:g} kPa: chamber {k + 1}'s pressure range has "
                    "zero width (nothing could command it); give pressure_max above pressure_min"
                )

    # ----------------------------------------------------------------------------------------------------------
    @property
    def pressure_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) chamber pressure bounds [Pa], each of shape (6,)."""
        return np.asarray(self.pressure_min, dtype=float), np.asarray(self.pressure_max, dtype=float)

    @property
    def rest_length(self) -> float:
        """Unactuated arm length [m] from base to tip along the axis."""
        return sum(s.active_length + s.passive_length for s in self.segments) + self.connector.length

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (JSON/TOML-serialisable) of the whole spec."""
        return _to_plain(dataclasses.asdict(self))

    @property
    def spec_hash(self) -> str:
        """Stable content hash (16 hex digits) of every field; independent of Python version and field order."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"), default=repr)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def validate_pressures(self, pressures: np.ndarray) -> np.ndarray:
        """Check a pressure batch against shape, finiteness and the bounds; returns it as float (B, 6) [Pa].

        Raises:
            SoftarmInputError: naming the first offending chamber, its value in kPa and the valid range.
        """
        p = np.asarray(pressures, dtype=float)
        if p.ndim == 1:
            p = p[None, :]
        if p.ndim != 2 or p.shape[1] != NUM_CHAMBERS:
            raise SoftarmInputError(f"pressures must have shape (batch, 6) [Pa], got {np.shape(pressures)}")
        lower, upper = self.pressure_bounds
        tol = 1e-9 * np.maximum(upper, 1.0)  # bound checks are exact up to float round-off of a clipped value
        bad = ~np.isfinite(p) | (p < lower - tol) | (p > upper + tol)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise SoftarmInputError(
                f"chamber pressure {p[row, col] / 1e3:g} kPa is outside [{lower[col] / 1e3:g}, {upper[col] / 1e3:g}] "
                f"kPa (sample {row}, segment {col // 3 + 1}, chamber {col % 3 + 1})"
            )
        return p


def _require(value: Any, cls: type, owner: str) -> None:
    if not isinstance(value, cls):
        raise SoftarmInputError(f"{owner} must be a {cls.__name__} (in TOML: a [{owner}] table), got {value!r}")


def validate_payload(payload: np.ndarray | float, batch: int, max_payload: float = 5.0) -> np.ndarray:
    """Check a payload batch [kg]; returns it as float (B,). The ceiling guards against grams passed as kg."""
    m = np.asarray(payload, dtype=float)
    if m.ndim == 0:
        m = np.full(batch, float(m))
    if m.shape != (batch,):
        raise SoftarmInputError(f"payload must have shape ({batch},) [kg], got {m.shape}")
    bad = ~np.isfinite(m) | (m < 0) | (m > max_payload)
    if bad.any():
        k = int(np.argwhere(bad)[0, 0])
        raise SoftarmInputError(f"payload {m[k]:g} kg (sample {k}) is outside [0, {max_payload:g}] kg")
    return m


def _to_plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _to_plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_to_plain(v) for v in obj]
    if isinstance(obj, float | int | str | bool):
        return obj
    return float(obj)


def default_arm() -> ArmSpec:
    """The embedded, paper-like default arm (every number documented in the dataclass defaults above).

    Two identical modules (active 140 mm, 10 mm passive base and cap each), a 20 mm / 30 g connector, hanging from
    the origin along -z, pressures 0-200 kPa. Sized as docs/modelling.md describes, checked against an
    independent Cosserat-rod solution to give PCC-vs-gravity tip errors of the paper's order under 0-300 g.
    """
    return ArmSpec()


_SECTION_TYPES: dict[str, type] = {
    "material": MaterialSpec,
    "connector": ConnectorSpec,
    "mounting": MountingSpec,
    "actuation": ActuationSpec,
    "sensing": SensingSpec,
    "control": ControlSpec,
}


def arm_from_dict(data: dict[str, Any]) -> ArmSpec:
    """Build a spec from a nested dict (as read from TOML); unknown keys are an error, missing ones take defaults.

    Layout: top-level scalars/lists of `ArmSpec`, tables `[material]`, `[connector]`, `[mounting]`, `[actuation]`,
    `[sensing]`, `[control]`, and either one `[segment]` table applied to both modules or an array of two
    `[[segments]]` tables. A per-chamber list (`pressure_max`, ...) may be given as one number, which then applies
    to all six chambers.
    """
    data = dict(data)
    kwargs: dict[str, Any] = {}
    seg_tables = data.pop("segments", None)
    one_seg = data.pop("segment", None)
    if seg_tables is not None and one_seg is not None:
        raise SoftarmInputError("give either [segment] (both modules) or [[segments]] (one table each), not both")
    if one_seg is not None:
        kwargs["segments"] = (_build(SegmentSpec, one_seg, "segment"),) * NUM_SEGMENTS
    elif seg_tables is not None:
        if not isinstance(seg_tables, list) or len(seg_tables) != NUM_SEGMENTS:
            count = len(seg_tables) if isinstance(seg_tables, list) else type_name(seg_tables)
            raise SoftarmInputError(
                f"[[segments]] must be {NUM_SEGMENTS} tables (one per module, base first), got {count}"
            )
        kwargs["segments"] = tuple(_build(SegmentSpec, t, f"segments[{i}]") for i, t in enumerate(seg_tables))
    for key, cls in _SECTION_TYPES.items():
        if key in data:
            kwargs[key] = _build(cls, data.pop(key), key)
    known = {f.name for f in dataclasses.fields(ArmSpec)} - {"segments", *_SECTION_TYPES}
    for key, value in data.items():
        if key not in known:
            raise SoftarmInputError(f"unknown arm field '{key}'; valid fields: {sorted(known | {'segment'})}")
        if key in dict(_PER_CHAMBER) and isinstance(value, int | float) and not isinstance(value, bool):
            value = [value] * NUM_CHAMBERS
        kwargs[key] = tuple(value) if isinstance(value, list) else value
    return ArmSpec(**kwargs)


def _build(cls: type, table: Any, owner: str) -> Any:
    """One sub-table as `cls`; errors name the table as the TOML file does (`segments[1].active_length`)."""
    names = {f.name for f in dataclasses.fields(cls)}
    if not isinstance(table, dict):
        raise SoftarmInputError(
            f"[{owner}] must be a table of fields {sorted(names)}, got {type_name(table)} ({table!r})"
        )
    unknown = set(table) - names
    if unknown:
        raise SoftarmInputError(f"unknown field(s) {sorted(unknown)} in [{owner}]; valid fields: {sorted(names)}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}
    obj: Any = object.__new__(cls)  # fields first, checks after (the spec classes keep object's __new__)
    for f in dataclasses.fields(cls):
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        set_field(obj, f.name, values.get(f.name, default))
    obj.validate(owner)
    return obj


def load_arm(path: str | Path) -> ArmSpec:
    """Read an arm description from a TOML file (see `arms/default.toml` for every field with its unit).

    The file must be UTF-8 text (a byte-order mark is allowed) and set at least one field. Every problem with
    the file or a value in it raises `SoftarmInputError` naming the file.
    """
    path = Path(path)
    if not path.exists():
        raise SoftarmInputError(f"arm description {path} does not exist")
    if path.is_dir():
        raise SoftarmInputError(f"arm description {path} is a directory; give the TOML file itself")
    if not path.is_file():
        raise SoftarmInputError(f"arm description {path} is not a regular file (a device or pipe?); give a TOML file")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise SoftarmInputError(
            f"arm description {path} is not UTF-8 text (byte {exc.start} is {raw[exc.start]:#04x}); it must be a "
            "TOML text file"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SoftarmInputError(f"arm description {path} is not valid TOML: {exc}") from None
    if not data:
        raise SoftarmInputError(
            f"arm description {path} sets no field; to use the default arm leave out --arm, or copy "
            "softarm_fem/arms/default.toml and change what differs"
        )
    try:
        return arm_from_dict(data)
    except SoftarmInputError as exc:
        raise SoftarmInputError(f"{path}: {exc}") from None
