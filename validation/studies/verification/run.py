"""`run_verification`: the rows of `families.FAMILIES` run in order, into one `VerificationReport`."""

from __future__ import annotations

import time
from collections.abc import Sequence

from softarm_fem.spec import ArmSpec, default_arm
from validation.studies.verification.cases import CaseResult
from validation.studies.verification.families import Progress, select_families
from validation.studies.verification.mesh import MeshConvergence
from validation.studies.verification.model_form import ModelFormRow
from validation.studies.verification.report import VerificationReport


def run_verification(
    quick: bool = False,
    spec: ArmSpec | None = None,
    progress: Progress | None = None,
    only: Sequence[str] | None = None,
) -> VerificationReport:
    """Run the verification suite.

    Args:
        quick: the quick subset (< 1 min on 2 cores), some families at a reduced size: Mattiasson k = 1, 2, 5, 10
            (GE) and k = 10 (ANCF), the bend at N = 16 vs Simo & Vu-Quoc only, 5 PCC-limit poses, 2 rod-reference
            poses, a 3-mesh convergence study, the model-form table on 4 poses (`families.FAMILIES`).
        spec: the arm for the arm-level cases; default `default_arm()`.
        progress: called with each family's name before it runs.
        only: family names (`families.family_names()`): run only those, in the table's order; None: every family.

    Returns:
        The `VerificationReport`.

    Raises:
        SoftarmInputError: `only` names an unknown family (before any family runs).
    """
    chosen = select_families(quick, only)
    spec = spec or default_arm()
    t0 = time.perf_counter()
    say = progress or (lambda _s: None)
    cases: list[CaseResult] = []
    mesh: MeshConvergence | None = None
    rows: list[ModelFormRow] = []
    for family in chosen:
        say(family.name)
        out = family.run(spec, quick, say)
        cases += out.cases
        mesh = out.mesh_convergence if out.mesh_convergence is not None else mesh
        rows += out.model_form
    names = None if only is None else tuple(f.name for f in chosen)
    return VerificationReport(cases, mesh, quick, time.perf_counter() - t0, spec.spec_hash, rows, only=names)


__all__ = ["run_verification"]
