"""Cross-section properties of the modules, from the wall geometry and the material's tangent modulus.

The chamber law `p A_c = mu A_w (lambda - lambda^-3)` has the axial tangent modulus `mu (1 + 3 lambda^-4)`, i.e. 4 mu
at rest (not the 3 mu of a free uniaxial Neo-Hookean bar: the fibres hold the circumferential stretch at 1). The same
modulus is used for the bending and axial stiffness of the wall, so the FE model's small-strain bending response is
consistent with the actuation law; the shear modulus is mu.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .spec import ArmSpec

SHEAR_CORRECTION = 0.9  # [-] Cowper's factor 6(1+nu)/(7+6 nu) of a solid circle at nu = 0.5 (incompressible)


@dataclass(frozen=True)
class SectionProperties:
    """Stiffness and inertia of one beam cross-section (isotropic in bending for three chambers at 120 deg)."""

    area: float  # [m^2] load-carrying material area (wall, without chambers)
    mass_per_length: float  # [kg/m] rho * area (the air in the chambers is massless)
    axial_stiffness: float  # [N] EA
    shear_stiffness: float  # [N] k G A
    bending_stiffness: float  # [N m^2] EI about any transverse axis
    torsional_stiffness: float  # [N m^2] G J, with J the polar moment of the wall section
    second_moment: float  # [m^4] I of the wall section about a transverse axis through the centre
    tangent_modulus: float  # [Pa] axial tangent modulus used for EA and EI

    @property
    def EA(self) -> float:  # noqa: N802 (the symbol readers know)
        return self.axial_stiffness

    @property
    def GA(self) -> float:  # noqa: N802
        return self.shear_stiffness

    @property
    def EI(self) -> float:  # noqa: N802
        return self.bending_stiffness

    @property
    def GJ(self) -> float:  # noqa: N802
        return self.torsional_stiffness


def chamber_area(spec: ArmSpec, segment: int) -> float:
    """Nominal chamber cross-section A_c [m^2] of one module (before per-chamber deviations)."""
    return math.pi * spec.segments[segment].chamber_radius ** 2


def wall_area_per_chamber(spec: ArmSpec, segment: int) -> float:
    """Wall area A_w [m^2] carried by one chamber: the solid part of the section shared equally by the 3 chambers."""
    seg = spec.segments[segment]
    return (math.pi * seg.outer_radius**2 - 3.0 * math.pi * seg.chamber_radius**2) / 3.0


def tangent_modulus(spec: ArmSpec, stretch: float = 1.0) -> float:
    """Axial tangent modulus [Pa] of the fibre-constrained Neo-Hookean wall at axial stretch `stretch`."""
    # d/d lambda [mu (lambda - lambda^-3)] = mu (1 + 3 lambda^-4)
    return spec.material.shear_modulus * (1.0 + 3.0 * stretch**-4)


def section_properties(spec: ArmSpec, segment: int, part: str = "active", stretch: float = 1.0) -> SectionProperties:
    """Section properties of module `segment` (0 or 1).

    Args:
        spec: the arm.
        segment: module index, 0 at the base.
        part: "active" (the chambered section: an annulus with three circular holes at radius b) or "passive"
            (the solid base/cap sections).
        stretch: axial stretch [-] at which to take the tangent modulus (1.0: small strain, 4 mu).
    """
    if part not in ("active", "passive"):
        raise ValueError(f"part must be 'active' or 'passive', got {part!r}")
    if not (0 <= segment < len(spec.segments)):
        raise ValueError(f"segment index {segment} is outside [0, {len(spec.segments) - 1}]")
    if not (stretch > 0 and math.isfinite(stretch)):
        raise ValueError(f"stretch {stretch} must be a positive finite number")
    seg = spec.segments[segment]
    R, r, b = seg.outer_radius, seg.chamber_radius, seg.chamber_offset
    if part == "active":
        area = math.pi * R**2 - 3.0 * math.pi * r**2
        # I = pi R^4/4 - sum_i [pi r^4/4 + pi r^2 (b sin a_i)^2]; sum of sin^2 over 3 chambers at 120 deg = 3/2
        # (for other layouts, the mean of the two principal values keeps the section isotropic on average)
        sin2 = sum(math.sin(a) ** 2 for a in seg.chamber_angles)
        cos2 = sum(math.cos(a) ** 2 for a in seg.chamber_angles)
        hole = 3.0 * math.pi * r**4 / 4.0 + math.pi * r**2 * b**2 * 0.5 * (sin2 + cos2)
        inertia = math.pi * R**4 / 4.0 - hole
    else:
        area = math.pi * R**2
        inertia = math.pi * R**4 / 4.0
    e_t = tangent_modulus(spec, stretch)
    g = spec.material.shear_modulus
    return SectionProperties(
        area=area,
        mass_per_length=spec.material.density * area,
        axial_stiffness=e_t * area,
        shear_stiffness=SHEAR_CORRECTION * g * area,
        bending_stiffness=e_t * inertia,
        torsional_stiffness=g * 2.0 * inertia,
        second_moment=inertia,
        tangent_modulus=e_t,
    )
