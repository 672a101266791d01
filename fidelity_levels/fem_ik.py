"""Bounded inverse kinematics on the FE ground truth: the pressures that reach a target *with* a load on the FE.

`fem_inverse` refines a start (the reduced model's IK, within a few hundredths of a millimetre of the FE) by
`scipy.optimize.least_squares` (trust-region reflective, the pressures scaled to the unit box and bounded there) on
the FE tip residual. The FE has no analytic pressure Jacobian, so scipy differentiates it by forward differences;
every FE solve is warm-started from the one before (`FEModel` keeps its converged state), so the difference solves
cost a few Newton iterations each. The solve ends as soon as the residual is half the tolerance.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import ArmSpec

from .fem import FEModel
from .ik import IKResult

FE_IK_TOLERANCE = 1e-5
"""[m] FE tip residual below which a target counts as reached (10 um: far above what the FE's Newton tolerance and
the difference step resolve, ~1e-8 m and ~1e-7 m, and far below what a lab's motion capture sees)."""
FE_IK_DIFF_STEP = 1e-6
"""Relative forward-difference step of the FE Jacobian in the unit-box variables [-]."""


class _Reached(Exception):
    """Raised inside the residual once the target is reached, to end the least squares there."""


def fem_inverse(
    spec: ArmSpec,
    target: np.ndarray,
    payload: float,
    start: np.ndarray,
    model: FEModel | None = None,
    tolerance: float = FE_IK_TOLERANCE,
    max_nfev: int = 60,
) -> tuple[IKResult[np.ndarray], int]:
    """The pressures within the bounds that put the FE tip at `target` with `payload`, from `start`.

    Args:
        spec: the arm.
        target: (3,) [m].
        payload: [kg].
        start: (6,) [Pa] start pressures within the bounds (the reduced model's IK for this target and payload; a
            PCC IK start, ~50 mm off under load, can stall on a pressure bound).
        model: the FE level to solve on (default a new `FEModel(spec)`).
        tolerance: [m] the residual below which the target counts as reached.
        max_nfev: the largest number of residual evaluations of the least squares (each one FE solve; the
            Jacobians' six solves each come on top).

    Returns:
        (the result for one target as a batch of one: pressures, FE tip, residual, success; the FE solves spent).
        The closest tip found is returned, with success False, where the target was not reached.

    Raises:
        SoftarmInputError: a target or start of the wrong shape, or a start outside the bounds.
        SolverNotConvergedError: an FE solve failed.
    """
    t = np.asarray(target, dtype=float).reshape(-1)
    p0 = np.asarray(start, dtype=float).reshape(-1)
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise SoftarmInputError(f"target must be 3 finite coordinates [m], got {np.asarray(target)!r}")
    lower, upper = (np.asarray(b, dtype=float) for b in spec.pressure_bounds)
    if p0.shape != (6,) or np.any(p0 < lower - 1e-9) or np.any(p0 > upper + 1e-9):
        raise SoftarmInputError("start pressures must be 6 values within the arm's pressure bounds [Pa]")
    fem = FEModel(spec) if model is None else model
    span = upper - lower
    m = np.array([float(payload)])
    solves = 0

    def tip(x: np.ndarray) -> np.ndarray:
        nonlocal solves
        solves += 1
        return np.asarray(fem.tip_position((lower + np.clip(x, 0.0, 1.0) * span)[None], m))[0]

    x0 = np.clip((p0 - lower) / np.where(span > 0, span, 1.0), 0.0, 1.0)
    best = {"x": x0, "miss": tip(x0) - t}

    def residual(x: np.ndarray) -> np.ndarray:
        r = tip(x) - t
        if np.linalg.norm(r) < np.linalg.norm(best["miss"]):
            best.update(x=np.array(x), miss=r)
        if np.linalg.norm(r) < 0.5 * tolerance:
            raise _Reached  # scipy has no stop on a residual, and an FE solve is too dear to go on past the target
        return r

    if np.linalg.norm(best["miss"]) >= 0.5 * tolerance:
        try:
            least_squares(
                residual, x0, bounds=(0.0, 1.0), method="trf", diff_step=FE_IK_DIFF_STEP,
                xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=max_nfev,
            )  # fmt: skip
        except _Reached:
            pass
    x, miss = best["x"], best["miss"]
    p = lower + np.clip(x, 0.0, 1.0) * span
    distance = float(np.linalg.norm(miss))
    result = IKResult(p[None], (miss + t)[None], np.array([distance]), np.array([distance < tolerance]))
    return result, solves


__all__ = ["FE_IK_DIFF_STEP", "FE_IK_TOLERANCE", "fem_inverse"]
