"""Code and solution verification of the FE ground truth (ASME V&V 10 order; Roache's GCI for the mesh).

Every case solves a real Exudyn model and compares with a published or analytic reference; each tolerance is set
from the reference's precision and the discretisation's a-priori error, in the comment beside it, never from what
the code printed. Cases (their names start with the family names that `softarm verify --json` promises):

- ``mattiasson_*``: tip-loaded cantilever, k = P L^2 / EI = 1..10, GE beam and ANCF cable. Mattiasson (1981)
  tabulates k = 1, 2, 5, 10; k = 3, 4, 6, 7, 8, 9 come from our own elastica solution (scipy shooting
  on EI theta'' + P cos theta = 0), which `mattiasson_elastica_*` checks against the published four first.
- ``rollup_*``: end moment M = f 2 pi EI / L, exact circular arcs (GE beam).
- ``bend45_*``: Bathe-Bolourchi 45 degree bend, against Simo & Vu-Quoc's 8-element values and against our own
  Richardson-extrapolated converged answer.
- ``small_deflection_*``: Timoshenko cantilever under a tip load and under a uniform load.
- ``eigenfrequency_*``: first three bending frequencies of a cantilever.
- ``objectivity_*``: rigidly rotated clamp and loads give a rigidly rotated answer (GE beam; the ANCF cable's
  failure is reported, as a documented limitation, with no pass/fail tolerance).
- ``pcc_limit_*``: arm with gravity and payload off reproduces the PCC tip.
- ``element_crosscheck_*``: GE beam vs ANCF cable on the arm, planar and out-of-plane poses.
- mesh convergence of the arm's tip under gravity + 300 g: observed order, GCI at the default mesh.
- ``dynamics_energy_*``, ``dynamics_damping_*``: free vibration of a cantilever (period, energy) and of the arm
  (its first bending pair, its damping ratio); ``dynamics_timestep_*``: time-step convergence of the plant in time.
- ``creep_*``, ``actuation_*``: the chamber's laws in time against independent solutions, and the creep's
  long-time limit against the static FE.

Each family lives in its own module (`elastica`, `bend45`, `linear`, `objectivity`, `arm`, `mesh`,
`physics_consistency`, `rod_reference` with its `cosserat_rod` solver, `model_form`, `dynamics`, `timestep`,
`chamber_time`); `families.FAMILIES` is their table (name, what it verifies, the function that yields its cases,
whether it is in the quick subset), and `run_verification` (`run`) runs its rows in order and returns a
`VerificationReport`.
"""

from __future__ import annotations

from validation.studies.verification.arm import element_crosscheck_cases, pcc_limit_cases
from validation.studies.verification.bend45 import bend45_cases, bend45_tip
from validation.studies.verification.cases import CaseResult
from validation.studies.verification.chamber_time import actuation_cases, creep_law_cases, creep_long_time_case
from validation.studies.verification.dynamics import arm_mode_cases, cantilever_energy_cases, damping_cases
from validation.studies.verification.elastica import (
    elastica_cantilever,
    elastica_reference_cases,
    extensible_cantilever_cases,
    mattiasson_cases,
    rollup_cases,
)
from validation.studies.verification.families import (
    FAMILIES,
    Family,
    FamilyRun,
    check_families,
    family_names,
    select_families,
)
from validation.studies.verification.linear import eigenfrequency_cases, small_deflection_cases
from validation.studies.verification.mesh import MeshConvergence, mesh_convergence, mesh_convergence_cases
from validation.studies.verification.objectivity import arm_objectivity_cases, objectivity_cases
from validation.studies.verification.report import VerificationReport
from validation.studies.verification.run import run_verification
from validation.studies.verification.timestep import timestep_cases

__all__ = [
    "FAMILIES",
    "CaseResult",
    "Family",
    "FamilyRun",
    "MeshConvergence",
    "VerificationReport",
    "actuation_cases",
    "arm_mode_cases",
    "arm_objectivity_cases",
    "bend45_cases",
    "bend45_tip",
    "cantilever_energy_cases",
    "check_families",
    "creep_law_cases",
    "creep_long_time_case",
    "damping_cases",
    "elastica_cantilever",
    "extensible_cantilever_cases",
    "elastica_reference_cases",
    "element_crosscheck_cases",
    "eigenfrequency_cases",
    "family_names",
    "mattiasson_cases",
    "mesh_convergence",
    "mesh_convergence_cases",
    "objectivity_cases",
    "pcc_limit_cases",
    "rollup_cases",
    "select_families",
    "run_verification",
    "small_deflection_cases",
    "timestep_cases",
]
