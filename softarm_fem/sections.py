"""Cross-section properties: stiffness and mass of each piece of the arm, consistent with the chamber law.

The chamber law `p A_c = mu A_w (lambda - lambda^-3)` is a force-stretch law per unit *rest* length: its slope
dF/d lambda = mu A_w (1 + 3 lambda^-4) is the wall's axial tangent modulus E_t(lambda) = mu (1 + 3 lambda^-4) (4 mu at
rest, not the 3 mu of a free uniaxial Neo-Hookean bar: the fibres hold the circumferential stretch at 1). A beam's
strain is per unit *actuated* length: an increment d eps of it is an increment d lambda = lambda d eps of the chamber
stretch, so the beam stiffnesses consistent with the law carry a factor lambda:

    EA = lambda E_t(lambda) A,   EI = lambda E_t(lambda) I          (docs/modelling.md, "Tangent stiffness")

Mass is conserved: a module stretched to arc length s = lambda_s L_0 keeps its rest mass rho A L_0, so its mass per
actuated length is rho A / lambda_s (and its rotary inertia per length rho I / lambda_s). Under the PCC kinematics the
stretch across the section is linear (plane sections), so every fibre's rest length per unit backbone length is
1 / lambda_s and the mass per length is uniform across the section: the centroid stays on the backbone.

Shear and torsion use the shear modulus mu with the Saint-Venant constants of the real section (the disc with three
chamber holes: `section_constants.holed_disc_constants`), not the solid-disc values: on the default arm J = 0.81 Ip
(the polar moment overstates GJ by 23 %) and the energy-equivalent shear coefficient is k = 0.611 (0.9 for a solid
circle at nu = 0.5 in Cowper's definition, 0.844 in the energy one).
"""

from __future__ import annotations

import functools
import math
import typing
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ._checks import check_choice, check_range
from .layout import length_matrix
from .section_constants import SectionConstants, holed_disc_constants
from .spec import CHAMBERS_PER_SEGMENT, ArmSpec, SegmentSpec

TangentModulus = Literal["actuated", "rest"]
TorsionConstant = Literal["saint_venant", "polar"]
ShearCoefficient = Literal["saint_venant", "cowper", "solid_disc"]

SOLID_DISC_SHEAR_COEFFICIENT = 0.9  # [-] Cowper's 6(1+nu)/(7+6 nu) of a solid circle at nu = 0.5 (incompressible)
POISSON_RATIO = 0.5  # [-] silicone is incompressible
SHEAR_FACTOR_RANGE = (1e-3, 1e6)  # [-] valid scale factors of GA
CONNECTOR_STIFFNESS_FACTOR_RANGE = (1.0, 1e6)  # [-] valid connector stiffness / solid-section stiffness


@dataclass(frozen=True)
class SectionModel:
    """The modelling choices behind the section constants (each one is a row of the model-form table); checked on
    construction."""

    tangent_modulus: TangentModulus = "actuated"
    """"actuated": lambda E_t(lambda), the chamber law's linearisation about the actuated state, per actuated length;
    "rest": 4 mu everywhere (a linear material that ignores the pre-stretch)."""
    torsion: TorsionConstant = "saint_venant"
    """"saint_venant": J of the holed section from its warping function; "polar": J = Ip = 2 I (exact only for a
    solid or concentric section)."""
    shear_coefficient: ShearCoefficient = "saint_venant"
    """"saint_venant": the energy-equivalent k of the real section from its Saint-Venant flexure solution (Gruttmann &
    Wagner 2001; the shear energy of a hyperelastic rod); "cowper": Cowper's (1966) k of the same solution (mean
    deflection and rotation); "solid_disc": 0.9 (Cowper's solid circle at nu = 0.5) for every section."""
    shear_factor: float = 1.0  # [-] scales GA (1e3: effectively unshearable, to compare with an unshearable rod)
    connector_stiffness_factor: float = 1e3  # [-] connector stiffness / solid-section stiffness ("rigid")
    connector_mass: bool = True  # the connector carries its mass (its geometry is always there)

    def __post_init__(self) -> None:
        owner = "SectionModel"
        check_choice(owner, "tangent_modulus", self.tangent_modulus, typing.get_args(TangentModulus))
        check_choice(owner, "torsion", self.torsion, typing.get_args(TorsionConstant))
        check_choice(owner, "shear_coefficient", self.shear_coefficient, typing.get_args(ShearCoefficient))
        check_range(owner, "shear_factor", self.shear_factor, *SHEAR_FACTOR_RANGE, "-")
        check_range(
            owner, "connector_stiffness_factor", self.connector_stiffness_factor, *CONNECTOR_STIFFNESS_FACTOR_RANGE, "-"
        )


@dataclass(frozen=True)
class SectionProperties:
    """Stiffness and inertia of one beam cross-section (isotropic in bending for three chambers at 120 deg)."""

    area: float  # [m^2] load-carrying material area at rest (wall, without chambers)
    mass_per_length: float  # [kg/m] per actuated length: rho A / lambda (the air in the chambers is massless)
    axial_stiffness: float  # [N] EA
    shear_stiffness: float  # [N] k G A
    bending_stiffness: float  # [N m^2] EI about any transverse axis
    torsional_stiffness: float  # [N m^2] G J, J the Saint-Venant torsion constant of the section
    second_moment: float  # [m^4] I of the wall section about a transverse axis through the centre
    tangent_modulus: float  # [Pa] effective axial modulus EA / A (lambda E_t(lambda) for an actuated section)

    @property
    def EA(self) -> float:
        return self.axial_stiffness

    @property
    def GA(self) -> float:
        return self.shear_stiffness

    @property
    def EI(self) -> float:
        return self.bending_stiffness

    @property
    def GJ(self) -> float:
        return self.torsional_stiffness

    @property
    def rotary_inertia_per_length(self) -> float:
        """rho I per actuated length [kg m] (mass per length times the squared radius of gyration I / A)."""
        return self.mass_per_length * self.second_moment / self.area


def chamber_area(spec: ArmSpec, segment: int) -> float:
    """Nominal chamber cross-section A_c [m^2] of one module (before per-chamber deviations)."""
    return math.pi * spec.segments[segment].chamber_radius ** 2


def wall_area_per_chamber(spec: ArmSpec, segment: int) -> float:
    """Wall area A_w [m^2] carried by one chamber: the solid part of the section shared equally by the 3 chambers."""
    seg = spec.segments[segment]
    return (math.pi * seg.outer_radius**2 - 3.0 * math.pi * seg.chamber_radius**2) / 3.0


def tangent_modulus(spec: ArmSpec, stretch: float = 1.0) -> float:
    """Axial tangent modulus [Pa] per unit rest length of the fibre-constrained Neo-Hookean wall at `stretch`."""
    # d/d lambda [mu (lambda - lambda^-3)] = mu (1 + 3 lambda^-4)
    return spec.material.shear_modulus * (1.0 + 3.0 * stretch**-4)


def _geometry(spec: ArmSpec, segment: int, part: str) -> tuple[float, float, SectionConstants]:
    """(area [m^2], I [m^4], Saint-Venant constants) of a section at rest."""
    return _segment_geometry(spec.segments[segment], part)


@functools.lru_cache(maxsize=64)
def _segment_geometry(seg: SegmentSpec, part: str) -> tuple[float, float, SectionConstants]:
    # kept per (frozen) module description: the FE model asks for its sections at every solve
    holes = 3.0 * math.pi * seg.chamber_radius**2 if part == "active" else 0.0
    area = math.pi * seg.outer_radius**2 - holes
    R = seg.outer_radius
    if part == "passive":
        inertia = math.pi * R**4 / 4.0
        return area, inertia, holed_disc_constants(R, poisson_ratio=POISSON_RATIO)
    r, b = seg.chamber_radius, seg.chamber_offset
    # I = pi R^4/4 - sum_i [pi r^4/4 + pi r^2 (b sin a_i)^2]; for 3 chambers at 120 deg sum sin^2 = sum cos^2 = 3/2
    # (for other layouts, the mean of the two principal values keeps the section isotropic on average)
    sin2 = sum(math.sin(a) ** 2 for a in seg.chamber_angles)
    cos2 = sum(math.cos(a) ** 2 for a in seg.chamber_angles)
    inertia = math.pi * R**4 / 4.0 - (3.0 * math.pi * r**4 / 4.0 + math.pi * r**2 * b**2 * 0.5 * (sin2 + cos2))
    angles = tuple(float(a) for a in seg.chamber_angles)
    return area, inertia, holed_disc_constants(R, r, b, angles, poisson_ratio=POISSON_RATIO)


def section_properties(
    spec: ArmSpec, segment: int, part: str = "active", stretch: float = 1.0, model: SectionModel | None = None
) -> SectionProperties:
    """Section properties of module `segment` (0 or 1), uniformly stretched by `stretch`.

    Args:
        spec: the arm.
        segment: module index, 0 at the base.
        part: "active" (the chambered section: a disc with three circular holes at radius b) or "passive"
            (the solid base/cap sections, never stretched).
        stretch: axial stretch lambda [-] of all three chambers (1.0: at rest).
        model: the modelling choices; default `SectionModel()`.
    """
    if part not in ("active", "passive"):
        raise ValueError(f"part must be 'active' or 'passive', got {part!r}")
    if not (0 <= segment < len(spec.segments)):
        raise ValueError(f"segment index {segment} is outside [0, {len(spec.segments) - 1}]")
    if not (stretch > 0 and math.isfinite(stretch)):
        raise ValueError(f"stretch {stretch} must be a positive finite number")
    lam = np.full(CHAMBERS_PER_SEGMENT, stretch if part == "active" else 1.0)
    return _section(spec, segment, part, lam, np.ones(CHAMBERS_PER_SEGMENT), float(lam[0]), model or SectionModel())


def _section(
    spec: ArmSpec,
    segment: int,
    part: str,
    stretches: np.ndarray,
    modulus_scale: np.ndarray,
    arc_stretch: float,
    model: SectionModel,
) -> SectionProperties:
    """A section whose three chamber walls are stretched by `stretches` (3,) with moduli scaled by `modulus_scale`
    (3,), its backbone by `arc_stretch` (both 1 for a passive section)."""
    area, inertia, constants = _geometry(spec, segment, part)
    mu = spec.material.shear_modulus
    if model.tangent_modulus == "actuated":
        # each chamber's wall share carries lambda_i E_t(lambda_i) per actuated length (module docstring)
        modulus = float((modulus_scale * stretches * mu * (1.0 + 3.0 * stretches**-4)).sum()) / len(stretches)
    else:
        modulus = float(modulus_scale.sum()) / len(modulus_scale) * 4.0 * mu
    g = float(modulus_scale.sum()) / len(modulus_scale) * mu
    torsion = 2.0 * inertia if model.torsion == "polar" else constants.torsion_constant
    shear = {
        "saint_venant": constants.shear_coefficient_energy,
        "cowper": constants.shear_coefficient_cowper,
        "solid_disc": SOLID_DISC_SHEAR_COEFFICIENT,
    }[model.shear_coefficient]
    return SectionProperties(
        area=area,
        mass_per_length=spec.material.density * area / arc_stretch,
        axial_stiffness=modulus * area,
        shear_stiffness=model.shear_factor * shear * g * area,
        bending_stiffness=modulus * inertia,
        torsional_stiffness=g * torsion,
        second_moment=inertia,
        tangent_modulus=modulus,
    )


def module_arc_stretch(spec: ArmSpec, segment: int, stretches: np.ndarray) -> float:
    """Backbone stretch s / L_0 [-] of module `segment` whose chambers are stretched by `stretches` (3,).

    For chambers at 0/120/240 deg this is their mean stretch; for any layout it is the PCC arc length's share.
    """
    # s = (M^-1 l)[0] with l = lambda L_0 (`kinematics.bend_state`), so s / L_0 = (M^-1)[0] . lambda
    return float(_arc_length_row(spec, segment) @ np.asarray(stretches, dtype=float))


@functools.lru_cache(maxsize=64)
def _arc_length_row(spec: ArmSpec, segment: int) -> np.ndarray:
    """First row of M^-1 (`layout.length_matrix`): the arc length's weights on the chamber lengths, (3,)."""
    return np.linalg.inv(length_matrix(spec, segment))[0]


@functools.lru_cache(maxsize=64)
def _passive_section(spec: ArmSpec, segment: int, model: SectionModel) -> SectionProperties:
    """The never-stretched base/cap section of module `segment` (the same at every pressure)."""
    ones = np.ones(CHAMBERS_PER_SEGMENT)
    return _section(spec, segment, "passive", ones, ones, 1.0, model)


def part_sections(
    spec: ArmSpec, stretches: np.ndarray, model: SectionModel | None = None
) -> dict[str, SectionProperties]:
    """Section of every piece of the arm (`kinematics.PARTS`) for chamber stretches (6,) [-].

    Active arcs take their chambers' stretches and `spec.modulus_scale`; base and cap sections are never stretched;
    the connector is a straight piece `connector_stiffness_factor` times stiffer than module 1's solid section,
    carrying the connector's mass uniformly along its length.
    """
    model = model or SectionModel()
    lam = np.asarray(stretches, dtype=float).reshape(-1)
    scale = np.asarray(spec.modulus_scale, dtype=float)
    out: dict[str, SectionProperties] = {}
    for j in range(len(spec.segments)):
        k = slice(CHAMBERS_PER_SEGMENT * j, CHAMBERS_PER_SEGMENT * (j + 1))
        arc = module_arc_stretch(spec, j, lam[k])
        out[f"arc_{j + 1}"] = _section(spec, j, "active", lam[k], scale[k], arc, model)
        out[f"base_{j + 1}"] = out[f"cap_{j + 1}"] = _passive_section(spec, j, model)
    solid = out["base_1"]
    f = model.connector_stiffness_factor
    length = spec.connector.length
    mass = spec.connector.mass if model.connector_mass else 0.0
    out["connector"] = SectionProperties(
        area=solid.area,
        mass_per_length=mass / length if length > 0 else 0.0,
        axial_stiffness=f * solid.EA,
        shear_stiffness=f * solid.GA,
        bending_stiffness=f * solid.EI,
        torsional_stiffness=f * solid.GJ,
        second_moment=solid.second_moment,
        tangent_modulus=f * solid.tangent_modulus,
    )
    return out


def section_area(spec: ArmSpec, segment: int, part: str) -> float:
    """Material area [m^2] of module `segment`'s "active" (chambered) or "passive" (solid) section at rest."""
    return _segment_geometry(spec.segments[segment], part)[0]


def arm_mass(spec: ArmSpec) -> float:
    """Physical mass of the arm [kg]: silicone of both modules (active and passive sections) and the connector."""
    total = spec.connector.mass
    for j, seg in enumerate(spec.segments):
        active, passive = section_area(spec, j, "active"), section_area(spec, j, "passive")
        total += spec.material.density * (active * seg.active_length + passive * seg.passive_length)
    return total
