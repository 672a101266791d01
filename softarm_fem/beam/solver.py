"""Exudyn's solvers as the beam chain uses them: settings, one static attempt, implicit time integration, modes.

The functions work on an assembled Exudyn `MainSystem`; `BeamChain` decides what to solve and in which order.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import exudyn as exu
import numpy as np

from .config import Formulation, StaticSolverSettings
from .results import DynamicResult, SolverNotConvergedError

# the failures of one Exudyn solve: a singular Jacobian, a diverged Newton
SOLVER_FAILURES = (exu.SolverError, exu.ExudynError, RuntimeError, ValueError)


class StaticAttempt(NamedTuple):
    """One static solve attempt of `BeamChain.solve_static`."""

    load_steps: int  # [-]
    adaptive: bool  # let Exudyn shrink a failing load step
    q0: np.ndarray  # start displacement (ODE2 coordinates)
    ae0: np.ndarray  # start multipliers (AE coordinates)
    numerical: bool  # numerical Jacobian (else Exudyn's analytic one)
    modified: bool = False  # modified Newton (Jacobian reused while Newton contracts)
    max_iterations: int | None = None  # [-] Newton iterations per load step; None: `max_iterations` of the settings
    warm: bool = False  # a one-step re-solve from the predicted state (else cold, from the reference)


def simulation_settings(
    settings: StaticSolverSettings,
    absolute_tolerance: float,
    loads_jacobian: bool,
    load_steps: int,
    adaptive: bool,
    modified: bool = False,
    max_iterations: int | None = None,
    numerical: bool | None = None,
) -> exu.SimulationSettings:
    """Exudyn settings of a static solve (also the base of the dynamic and modal ones).

    Args:
        settings: the chain's solver settings.
        absolute_tolerance: Newton absolute tolerance [N].
        loads_jacobian: differentiate the loads (needed for moments on Euler-parameter nodes only).
        load_steps: load steps [-].
        adaptive: let Exudyn shrink a failing load step.
        modified: modified Newton.
        max_iterations: Newton iterations per load step [-]; None: `settings.max_iterations`.
        numerical: numerical Jacobian; None: `settings.numerical_jacobian`.
    """
    s = settings
    ss = exu.SimulationSettings()
    ss.solution.file.write = False
    ss.linearSolver.solverType = exu.LinearSolverType.EigenSparse
    ss.linearSolver.reuseAnalyzedPattern = True  # the sparsity pattern never changes between solves
    ss.staticSolver.newton.useModifiedNewton = bool(modified)
    ss.staticSolver.verboseMode = 0
    ss.staticSolver.newton.relativeTolerance = s.relative_tolerance
    ss.staticSolver.newton.absoluteTolerance = absolute_tolerance
    ss.staticSolver.newton.maxIterations = s.max_iterations if max_iterations is None else max_iterations
    numerical = s.numerical_jacobian if numerical is None else numerical
    ss.staticSolver.newton.numericalDifferentiation.forODE2 = numerical
    ss.staticSolver.numberOfLoadSteps = int(load_steps)
    ss.staticSolver.adaptiveStep = bool(adaptive)
    ss.staticSolver.minimumStepSize = 1e-3  # at most ~1000 sub-steps: fail instead of crawling forever
    # gravity and world-frame forces do not depend on the configuration, so Exudyn's default numerical
    # differentiation of the loads is wasted on them (docs/benchmarks.md)
    ss.staticSolver.computeLoadsJacobian = bool(loads_jacobian)  # a bool option for the static solver
    return ss


def plan_attempts(
    settings: StaticSolverSettings,
    formulation: Formulation,
    warm_start: tuple[np.ndarray, np.ndarray] | None,
    cold_start: np.ndarray,
    n_ae: int,
    cold: bool,
) -> list[StaticAttempt]:
    """The attempts of a static solve, in order: warm ones from `warm_start` (ODE2, AE coordinates) if given,
    with the analytic Jacobian first (`warm_analytic_jacobian`, GE beam), then cold ones from `cold_start` (ODE2
    coordinates; `n_ae` AE coordinates start at zero) with 4x more load steps each (if `cold`)."""
    s = settings
    attempts: list[StaticAttempt] = []
    if warm_start is not None:
        q0, ae0 = warm_start
        cap = min(s.warm_max_iterations, s.max_iterations)
        if s.warm_analytic_jacobian and s.numerical_jacobian and formulation == "ge_beam":
            analytic_cap = min(s.warm_analytic_max_iterations, s.max_iterations)
            attempts.append(StaticAttempt(1, False, q0, ae0, False, True, analytic_cap, warm=True))
        attempts.append(StaticAttempt(1, False, q0, ae0, s.numerical_jacobian, False, cap, warm=True))
    steps = max(int(s.load_steps), 1)
    for _ in range(int(s.max_refinements) + 1 if cold else 0):
        attempts.append(StaticAttempt(steps, s.adaptive_step, cold_start, np.zeros(n_ae), s.numerical_jacobian))
        steps *= 4
    return attempts


def run_attempt(
    mbs: exu.MainSystem, solver: exu.MainSolverStatic, attempt: StaticAttempt, ss: exu.SimulationSettings
) -> tuple[bool, int, float]:
    """Run one static attempt from its start coordinates; returns (converged, Newton iterations, residual)."""
    sd = mbs.systemData
    sd.SetODE2Coordinates(attempt.q0.tolist(), configuration=exu.ConfigurationType.Initial)
    if attempt.ae0.size:
        sd.SetAECoordinates(attempt.ae0.tolist(), configuration=exu.ConfigurationType.Initial)
    try:
        # exudyn's stub declares the solver methods without `self`: the call reads as one argument too many
        ok = bool(solver.SolveSystem(mbs, ss))  # type: ignore[call-arg, misc]
    except SOLVER_FAILURES:
        ok = False
    iterations = int(solver.it.newtonStepsCount)
    residual = float(solver.conv.residual)
    if ok:
        q = np.asarray(sd.GetODE2Coordinates(configuration=exu.ConfigurationType.Current))
        if not np.all(np.isfinite(q)) or not math.isfinite(residual):
            ok = False
    return ok, iterations, residual


def equilibrium_residual(mbs: exu.MainSystem, solver: exu.MainSolverStatic, ss: exu.SimulationSettings) -> float:
    """Max |residual| [N, N m] of the ODE2 equations at the current state (~0.15 ms on the arm)."""
    # exudyn's stub declares the solver methods without `self`: every call here reads as one argument too many
    solver.ComputeNewtonResidual(mbs, ss)  # type: ignore[call-arg, misc]
    residual = np.asarray(solver.GetSystemResidual())  # type: ignore[misc]
    return float(np.max(np.abs(residual[: solver.GetODE2size()])))  # type: ignore[misc]


def ode2_rhs(mbs: exu.MainSystem, ss: exu.SimulationSettings, coordinates: np.ndarray) -> np.ndarray:
    """Right-hand side of the ODE2 equations (external minus internal forces) at the ODE2 coordinates given, shape
    (n_ode2,) [N, N m]; the system's state is left as it was."""
    sd = mbs.systemData
    kept = {
        cfg: sd.GetSystemState(configuration=cfg)
        for cfg in (exu.ConfigurationType.Current, exu.ConfigurationType.Initial)
    }
    solver = exu.MainSolverStatic()
    try:
        # exudyn's stub declares the solver methods without `self`: every call here reads as one argument too many
        solver.InitializeSolver(mbs, ss)  # type: ignore[call-arg, misc]
        n2 = solver.GetODE2size()  # type: ignore[misc]
        sd.SetODE2Coordinates(coordinates.tolist(), configuration=exu.ConfigurationType.Current)
        solver.ComputeODE2RHS(mbs)  # type: ignore[call-arg, misc]
        return np.asarray(solver.GetSystemResidual())[:n2]  # type: ignore[misc]
    finally:
        for cfg, state in kept.items():
            sd.SetSystemState(systemStateList=state, configuration=cfg)


def dynamic_settings(ss: exu.SimulationSettings, duration: float, step_size: float, spectral_radius: float) -> None:
    """Complete static settings `ss` (in place) for Exudyn's generalized-alpha integration over `duration` [s] in
    steps of `step_size` [s], with the static Newton tolerances (relative at least 1e-8) and Jacobian choice."""
    n_steps = max(int(round(duration / step_size)), 1)
    ss.timeIntegration.numberOfSteps = n_steps
    ss.timeIntegration.endTime = n_steps * step_size
    ss.timeIntegration.verboseMode = 0
    newton = ss.staticSolver.newton
    ss.timeIntegration.newton.relativeTolerance = max(newton.relativeTolerance, 1e-8)
    ss.timeIntegration.newton.absoluteTolerance = newton.absoluteTolerance
    ss.timeIntegration.newton.numericalDifferentiation.forODE2 = newton.numericalDifferentiation.forODE2
    # Exudyn's default modified Newton keeps the Jacobian across steps and diverges on the arm above 2.5 ms steps;
    # one Jacobian per step converges like the full Newton (measured up to 40 ms) at half its cost
    ss.timeIntegration.newton.useModifiedNewton = True
    ss.timeIntegration.newton.modifiedNewtonJacUpdatePerStep = True
    # loads Jacobian only where the static solve needs one (moments on Euler-parameter nodes); dead loads have none
    ss.timeIntegration.computeLoadsJacobian = int(bool(ss.staticSolver.computeLoadsJacobian))
    ss.timeIntegration.generalizedAlpha.spectralRadius = spectral_radius
    ss.timeIntegration.generalizedAlpha.computeInitialAccelerations = True
    ss.timeIntegration.adaptiveStep = True


def integrate_implicit(
    mbs: exu.MainSystem, ss: exu.SimulationSettings, sample: Callable[[], np.ndarray]
) -> DynamicResult:
    """Integrate from the initial state with Exudyn's implicit second-order solver, recording `sample()` (positions
    (K, 3) [m]) at t = 0 and after each accepted step.

    Raises:
        SolverNotConvergedError: the integrator's Newton failed.
    """
    samples: list[np.ndarray] = []
    times: list[float] = []

    def post_step(mbs: exu.MainSystem, t: float) -> bool:
        # Exudyn calls the post-step function for the initial state (t = 0) and after each accepted step
        samples.append(sample())
        times.append(t)
        return True

    solver = exu.MainSolverImplicitSecondOrder()
    mbs.SetPostStepUserFunction(post_step)
    try:
        # exudyn's stub declares the solver methods without `self`: the call reads as one argument too many
        ok = bool(solver.SolveSystem(mbs, ss))  # type: ignore[call-arg, misc]
    except SOLVER_FAILURES:
        ok = False
    finally:
        # 0 erases the user function (Exudyn's documented way); the stub only admits a callable
        mbs.SetPostStepUserFunction(0)  # type: ignore[arg-type]
    if not ok:
        raise SolverNotConvergedError(
            "dynamic beam run did not converge",
            residual=float(solver.conv.residual),
            iterations=int(solver.it.newtonStepsCount),
            attempts=1,
        )
    return DynamicResult(time=np.asarray(times), positions=np.asarray(samples))


def _initial_from_current(mbs: exu.MainSystem) -> None:
    sd = mbs.systemData
    state = sd.GetSystemState(configuration=exu.ConfigurationType.Current)
    sd.SetSystemState(systemStateList=state, configuration=exu.ConfigurationType.Initial)


def _modal_settings(ss: exu.SimulationSettings) -> exu.SimulationSettings:
    # the analytic Jacobian: the numerical one (the static solver's cold-start choice) splits the symmetric arm's
    # bending pair (1.4334 / 1.4343 Hz instead of 1.43458 twice) and errs by 0.2 % under load, where the analytic
    # one matches a central-difference linearisation to 1e-8 (docs/verification.md, verification in time)
    ss.staticSolver.newton.numericalDifferentiation.forODE2 = False
    return ss


def eigenmodes(mbs: exu.MainSystem, ss: exu.SimulationSettings, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Undamped eigenfrequencies [Hz] (count,) and mode shapes (ODE2 coordinates, count) linearised at the current
    state, lowest first."""
    _initial_from_current(mbs)
    values, vectors = exu.solver.ComputeODE2Eigenvalues(
        mbs, _modal_settings(ss), useSparseSolver=False, convert2Frequencies=False
    )
    # the constraints (clamp, Euler-parameter norms) are projected out by Exudyn's SVD nullspace, so no
    # spurious zero eigenvalues remain; abs() guards round-off of the lowest values
    values = np.abs(np.asarray(values, dtype=float))
    order = np.argsort(values)[:count]
    if len(order) < count:
        raise RuntimeError(f"only {len(values)} eigenvalues available, {count} requested")
    return np.sqrt(values[order]) / (2.0 * math.pi), np.asarray(vectors, dtype=float)[:, order]


def damped_modes(mbs: exu.MainSystem, ss: exu.SimulationSettings, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Damped natural frequencies [Hz] and damping ratios [-] of the lowest `count` underdamped modes, linearised
    at the current state with the damping terms (complex eigenvalues lambda = -zeta w_n +- i w_n sqrt(1 - zeta^2))."""
    _initial_from_current(mbs)
    values, _ = exu.solver.ComputeODE2Eigenvalues(
        mbs, _modal_settings(ss), useSparseSolver=False, computeComplexEigenvalues=True, useAbsoluteValues=False
    )
    lam = np.asarray(values, dtype=complex)
    lam = lam[lam.imag > 1e-9]  # one of each conjugate pair; overdamped (real) modes dropped
    lam = lam[np.argsort(np.abs(lam))][:count]
    if len(lam) < count:
        raise RuntimeError(f"only {len(lam)} underdamped modes available, {count} requested")
    return lam.imag / (2.0 * math.pi), -lam.real / np.abs(lam)


__all__ = [
    "StaticAttempt",
    "dynamic_settings",
    "damped_modes",
    "eigenmodes",
    "equilibrium_residual",
    "integrate_implicit",
    "ode2_rhs",
    "plan_attempts",
    "run_attempt",
    "simulation_settings",
]
