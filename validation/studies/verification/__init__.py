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
`physics_consistency`, `rod_reference`, `model_form`, `dynamics`, `timestep`, `chamber_time`); `run_verification`
runs them in order and returns a `VerificationReport`.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from softarm_fem.fe_model import FESettings
from softarm_fem.spec import ArmSpec, default_arm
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
from validation.studies.verification.linear import eigenfrequency_cases, small_deflection_cases
from validation.studies.verification.mesh import MeshConvergence, mesh_convergence, mesh_convergence_cases
from validation.studies.verification.model_form import model_form_table
from validation.studies.verification.objectivity import arm_objectivity_cases, objectivity_cases
from validation.studies.verification.physics_consistency import chamber_law_consistency_cases, mass_conservation_cases
from validation.studies.verification.report import VerificationReport
from validation.studies.verification.rod_reference import rod_reference_cases
from validation.studies.verification.timestep import timestep_cases


def run_verification(
    quick: bool = False, spec: ArmSpec | None = None, progress: Callable[[str], None] | None = None
) -> VerificationReport:
    """Run the verification suite.

    Args:
        quick: a subset (< 1 min on 2 cores): Mattiasson k = 1, 2, 5, 10 (GE) and k = 10 (ANCF), roll-up, bend
            at N = 16 vs Simo & Vu-Quoc, small deflection, eigenfrequencies, objectivity, 5 PCC-limit poses,
            the crosscheck, and a 3-mesh convergence study.
        spec: the arm for the arm-level cases; default `default_arm()`.
        progress: called with each family's name before it runs.

    Returns:
        The `VerificationReport`.
    """
    spec = spec or default_arm()
    t0 = time.perf_counter()
    say = progress or (lambda _s: None)
    cases: list[CaseResult] = []
    say("mattiasson")
    if quick:
        cases += elastica_reference_cases()[:3]
        cases += mattiasson_cases("ge_beam", (1, 2, 5, 10))
        cases += mattiasson_cases("ancf_cable", (10,))
    else:
        cases += elastica_reference_cases()
        cases += mattiasson_cases("ge_beam", tuple(range(1, 11)))
        cases += mattiasson_cases("ancf_cable", tuple(range(1, 11)))
    say("rollup")
    cases += rollup_cases()
    say("bend45")
    cases += bend45_cases(richardson=not quick)
    say("small_deflection")
    cases += small_deflection_cases()
    say("eigenfrequency")
    cases += eigenfrequency_cases()
    say("objectivity")
    cases += objectivity_cases()
    cases += arm_objectivity_cases(spec)
    say("pcc_limit")
    cases += pcc_limit_cases(spec, samples=5 if quick else 20)
    say("element_crosscheck")
    cases += element_crosscheck_cases(spec)
    say("mass_conservation")
    cases += mass_conservation_cases(spec)
    say("chamber_law_consistency")
    cases += chamber_law_consistency_cases(spec)
    say("elastica_extensible")
    cases += extensible_cantilever_cases()
    say("dynamics_energy")
    cases += cantilever_energy_cases()
    cases += arm_mode_cases(spec)
    say("dynamics_damping")
    cases += damping_cases(spec)
    say("dynamics_timestep")
    cases += timestep_cases(spec)
    say("creep")
    cases += creep_law_cases(spec)
    cases += [creep_long_time_case(spec)]
    say("actuation")
    cases += actuation_cases(spec)
    say("rod_reference")
    if quick:
        cases += rod_reference_cases(spec, poses=2, payloads_g=(0.0, 300.0), progress=say)
    else:
        cases += rod_reference_cases(spec, progress=say)
    say("mesh_convergence")
    default = FESettings().elements_per_segment
    meshes = (
        (default // 4, default // 2, default)
        if quick
        else (default // 4, default // 2, default, 2 * default, 4 * default)
    )
    mc = mesh_convergence(spec, meshes, default=default, random_poses=0 if quick else 8)
    cases += mesh_convergence_cases(mc)
    say("model_form")
    if quick:
        rows = model_form_table(spec, payloads_g=(0.0, 300.0), poses=4, progress=say)
    else:
        rows = model_form_table(spec, progress=say)
    return VerificationReport(cases, mc, quick, time.perf_counter() - t0, spec.spec_hash, rows)


__all__ = [
    "CaseResult",
    "MeshConvergence",
    "VerificationReport",
    "actuation_cases",
    "arm_mode_cases",
    "arm_objectivity_cases",
    "bend45_cases",
    "bend45_tip",
    "cantilever_energy_cases",
    "creep_law_cases",
    "creep_long_time_case",
    "damping_cases",
    "elastica_cantilever",
    "extensible_cantilever_cases",
    "elastica_reference_cases",
    "element_crosscheck_cases",
    "eigenfrequency_cases",
    "mattiasson_cases",
    "mesh_convergence",
    "mesh_convergence_cases",
    "objectivity_cases",
    "pcc_limit_cases",
    "rollup_cases",
    "run_verification",
    "small_deflection_cases",
    "timestep_cases",
]
