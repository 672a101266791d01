"""The verification families as one table (`FAMILIES`): what each verifies, the function that yields its cases, and
whether it is in the quick subset. `run_verification` runs the rows in order; adding a family is adding a row.

A family's name is the prefix of its cases' names (the names `softarm verify --json` promises) and the word
`softarm verify --only` takes. Its function gets the arm, whether the run is the quick one (where some families
run at a reduced size: fewer loads, poses or meshes) and the progress callback, and returns a `FamilyRun`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from softarm_fem.errors import SoftarmInputError
from softarm_fem.fe_model import FESettings
from softarm_fem.spec import ArmSpec
from validation.studies.verification.arm import element_crosscheck_cases, pcc_limit_cases
from validation.studies.verification.bend45 import bend45_cases
from validation.studies.verification.cases import CaseResult
from validation.studies.verification.chamber_time import actuation_cases, creep_law_cases, creep_long_time_case
from validation.studies.verification.dynamics import arm_mode_cases, cantilever_energy_cases, damping_cases
from validation.studies.verification.elastica import (
    elastica_reference_cases,
    extensible_cantilever_cases,
    mattiasson_cases,
    rollup_cases,
)
from validation.studies.verification.linear import eigenfrequency_cases, small_deflection_cases
from validation.studies.verification.mesh import MeshConvergence, mesh_convergence, mesh_convergence_cases
from validation.studies.verification.model_form import ModelFormRow, model_form_table
from validation.studies.verification.objectivity import arm_objectivity_cases, objectivity_cases
from validation.studies.verification.physics_consistency import chamber_law_consistency_cases, mass_conservation_cases
from validation.studies.verification.rod_reference import rod_reference_cases
from validation.studies.verification.timestep import timestep_cases

Progress = Callable[[str], None]
"""Called with a line of progress (the family's name before it runs, and what long families report)."""


@dataclass(frozen=True)
class FamilyRun:
    """What one family yields: its cases, and the studies a `VerificationReport` carries beside them."""

    cases: list[CaseResult]  # in the order the report lists them
    mesh_convergence: MeshConvergence | None = None  # the mesh study (the `mesh_convergence` family only)
    model_form: list[ModelFormRow] = field(default_factory=list)  # the model-form spread (`model_form` only)


@dataclass(frozen=True)
class Family:
    """One row of `FAMILIES`."""

    name: str  # [-] the prefix of its cases' names, and the word `--only` takes
    verifies: str  # [-] what it verifies, one line
    run: Callable[[ArmSpec, bool, Progress], FamilyRun]  # (arm, quick, progress) -> its cases
    quick: bool = True  # [-] in the quick subset (`run` then gets quick=True and may run at a reduced size)


def _mattiasson(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    if quick:
        return FamilyRun(
            elastica_reference_cases()[:3]
            + mattiasson_cases("ge_beam", (1, 2, 5, 10))
            + mattiasson_cases("ancf_cable", (10,))
        )
    return FamilyRun(
        elastica_reference_cases()
        + mattiasson_cases("ge_beam", tuple(range(1, 11)))
        + mattiasson_cases("ancf_cable", tuple(range(1, 11)))
    )


def _rollup(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun(rollup_cases())


def _bend45(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun(bend45_cases(richardson=not quick))


def _small_deflection(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun(small_deflection_cases())


def _eigenfrequency(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun(eigenfrequency_cases())


def _objectivity(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun(objectivity_cases() + arm_objectivity_cases(spec))


def _pcc_limit(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun(pcc_limit_cases(spec, samples=5 if quick else 20))


def _element_crosscheck(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun(element_crosscheck_cases(spec))


def _mass_conservation(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun(mass_conservation_cases(spec))


def _chamber_law_consistency(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun(chamber_law_consistency_cases(spec))


def _elastica_extensible(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun(extensible_cantilever_cases())


def _dynamics_energy(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun(cantilever_energy_cases() + arm_mode_cases(spec))


def _dynamics_damping(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun(damping_cases(spec))


def _dynamics_timestep(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun(timestep_cases(spec))


def _creep(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun([*creep_law_cases(spec), creep_long_time_case(spec)])


def _actuation(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    return FamilyRun(actuation_cases(spec))


def _rod_reference(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    if quick:
        return FamilyRun(rod_reference_cases(spec, poses=2, payloads_g=(0.0, 300.0), progress=say))
    return FamilyRun(rod_reference_cases(spec, progress=say))


def _mesh_convergence(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    default = FESettings().elements_per_segment
    coarse = (default // 4, default // 2, default)
    meshes = coarse if quick else (*coarse, 2 * default, 4 * default)
    mc = mesh_convergence(spec, meshes, default=default, random_poses=0 if quick else 8)
    return FamilyRun(mesh_convergence_cases(mc), mesh_convergence=mc)


def _model_form(spec: ArmSpec, quick: bool, say: Progress) -> FamilyRun:
    if quick:
        return FamilyRun([], model_form=model_form_table(spec, payloads_g=(0.0, 300.0), poses=4, progress=say))
    return FamilyRun([], model_form=model_form_table(spec, progress=say))


FAMILIES: tuple[Family, ...] = (
    Family(
        "mattiasson",
        "tip-loaded elastica cantilever, k = P L^2 / EI = 1..10 (quick: 1, 2, 5, 10; ANCF 10), GE beam and ANCF "
        "cable, against Mattiasson (1981) and our shooting solution",
        _mattiasson,
    ),
    Family("rollup", "end moment M = f 2 pi EI / L against the exact circular arcs (GE beam)", _rollup),
    Family(
        "bend45",
        "Bathe-Bolourchi 45 degree bend against Simo & Vu-Quoc and the exact rod (full: Richardson extrapolation)",
        _bend45,
    ),
    Family("small_deflection", "Timoshenko cantilever under a tip load and under a uniform load", _small_deflection),
    Family("eigenfrequency", "first three bending frequencies of a cantilever against beam theory", _eigenfrequency),
    Family(
        "objectivity",
        "a rigidly rotated problem gives the rigidly rotated answer (curved beam, whole arm)",
        _objectivity,
    ),
    Family("pcc_limit", "the arm with gravity and payload off reproduces the PCC tip (quick: 5 poses)", _pcc_limit),
    Family("element_crosscheck", "GE beam vs ANCF cable on the arm, planar and out-of-plane", _element_crosscheck),
    Family(
        "mass_conservation",
        "the assembled gravity load is the arm's mass times g at every pressure",
        _mass_conservation,
    ),
    Family(
        "chamber_law_consistency",
        "axial and bending compliance of the actuated arm against the chamber law's linearisation",
        _chamber_law_consistency,
    ),
    Family("elastica_extensible", "extensible, shearable cantilever against the exact rod", _elastica_extensible),
    Family(
        "dynamics_energy",
        "free vibration: cantilever period and energy, the arm's first bending pair against its eigenfrequencies",
        _dynamics_energy,
    ),
    Family("dynamics_damping", "the arm's first-mode damping ratio from its simulated free decay", _dynamics_damping),
    Family("dynamics_timestep", "time-step convergence of the FE plant in time: observed order", _dynamics_timestep),
    Family(
        "creep",
        "the chamber's creep law against independent solutions, and its long-time limit against the statics",
        _creep,
    ),
    Family("actuation", "the valve and tube's lag against its closed form and ODE", _actuation),
    Family(
        "rod_reference",
        "the whole arm against the independent Cosserat rod (quick: 2 poses at 0 and 300 g)",
        _rod_reference,
    ),
    Family(
        "mesh_convergence",
        "mesh convergence of the arm's tip under gravity + 300 g: observed order, GCI (quick: 3 meshes)",
        _mesh_convergence,
    ),
    Family(
        "model_form",
        "the ground truth's model-form spread between defensible modelling choices (a table, no cases)",
        _model_form,
    ),
)
"""Every verification family, in the order a run lists its cases."""


def family_names() -> tuple[str, ...]:
    """The names of `FAMILIES`, in order."""
    return tuple(f.name for f in FAMILIES)


def check_families(names: Sequence[str]) -> tuple[str, ...]:
    """`names` as a tuple, each checked to be a family's.

    Raises:
        SoftarmInputError: an unknown name, naming the valid ones; or no name at all.
    """
    valid = family_names()
    if not names:
        raise SoftarmInputError(f"no verification family given; choose among {', '.join(valid)}")
    unknown = [n for n in names if n not in valid]
    if unknown:
        raise SoftarmInputError(
            f"unknown verification family {', '.join(map(repr, unknown))}; valid: {', '.join(valid)}"
        )
    return tuple(names)


def select_families(quick: bool, only: Sequence[str] | None = None) -> tuple[Family, ...]:
    """The rows a run executes, in table order: the quick subset if `quick`, restricted to `only` if given.

    Raises:
        SoftarmInputError: `only` names an unknown family, or (with `quick`) one outside the quick subset.
    """
    if only is None:
        return tuple(f for f in FAMILIES if f.quick or not quick)
    wanted = set(check_families(only))
    slow = [f.name for f in FAMILIES if f.name in wanted and quick and not f.quick]
    if slow:
        raise SoftarmInputError(
            f"verification family {', '.join(slow)} is not in the quick subset; run it without quick"
        )
    return tuple(f for f in FAMILIES if f.name in wanted)


__all__ = ["FAMILIES", "Family", "FamilyRun", "Progress", "check_families", "family_names", "select_families"]
