"""`TimeStepper`: a persistent implicit time integration of a `BeamChain`, advanced interval by interval; and
`start_time_integration`, the start of every time integration of a chain (`BeamChain.run_dynamic` too).

`BeamChain.run_dynamic` builds and initialises an Exudyn solver for every call (~2 ms on the default arm, more than
an implicit step costs). A controller in the loop changes the actuation (the chain's stress-free reference) at
every integrator step, so the time-domain plant keeps one `MainSolverImplicitSecondOrder` alive and calls
`SolveSteps` per interval: `set_reference` moves the reference between steps while the physical configuration
(and velocity) stays where it is, in the solver's current and start-of-step states alike.

Newton inside a step: modified Newton with the analytic Jacobian recomputed once per step. Measured on the default
arm (docs/benchmarks.md): Exudyn's default modified Newton (Jacobian kept across steps) diverges above 2.5 ms
steps, the full Newton with the analytic Jacobian converges up to 40 ms, and a Jacobian per step converges like
the full Newton at half its cost. A step whose Newton fails is halved by Exudyn (adaptive step), and a run that
still fails raises `SolverNotConvergedError`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import exudyn as exu
import numpy as np

from . import solver
from .results import SolverNotConvergedError

if TYPE_CHECKING:
    from .chain import BeamChain

_MAX_STEPS = 10**8  # steps of one stepper (Exudyn counts them in an int32)
_STATES = (exu.ConfigurationType.Current, exu.ConfigurationType.StartOfStep, exu.ConfigurationType.Initial)


def start_time_integration(
    chain: BeamChain, end_time: float, step_size: float, spectral_radius: float = 0.8, from_rest: bool = False
) -> exu.SimulationSettings:
    """Make the chain's current state the initial state of an implicit time integration and return its settings.

    Assembles the chain, copies its current state to Exudyn's initial state (with zero velocities if `from_rest`,
    else the current ones) and completes the chain's settings for generalized-alpha steps of `step_size` [s] up to
    `end_time` [s] with high-frequency spectral radius `spectral_radius` [-] (`solver.dynamic_settings`).
    `BeamChain.run_dynamic` and `TimeStepper` start from it.
    """
    chain.assemble()
    sd = chain.mbs.systemData
    # the stub's list[list[float]]: Exudyn takes arrays for the state vectors too
    state: list[Any] = sd.GetSystemState(configuration=exu.ConfigurationType.Current)
    if from_rest:
        state[1] = np.zeros_like(np.asarray(state[1]))
    sd.SetSystemState(systemStateList=state, configuration=exu.ConfigurationType.Initial)
    ss = chain.simulation_settings()
    solver.dynamic_settings(ss, end_time, step_size, spectral_radius)
    return ss


class TimeStepper:
    """Implicit generalized-alpha integration of a chain, kept alive between intervals.

    Args:
        chain: a GE-beam chain at the state to start from (a converged static solve, say).
        step_size: integrator step [s].
        spectral_radius: generalized-alpha high-frequency spectral radius [-]; 1 conserves the energy of a linear
            system (no numerical damping), lower values damp the unresolved high modes.
        from_rest: start with zero velocities (else the chain's current ones).
        relative_tolerance: Newton relative tolerance per step [-]. Measured on the default arm under a moving
            command: the tip moves by 0.3 um between 1e-8 and 1e-6 (and 11 um at 1e-5), two orders below the
            discretisation error at the default step, for 20 % fewer Newton iterations (docs/benchmarks.md).
    """

    def __init__(
        self,
        chain: BeamChain,
        step_size: float,
        spectral_radius: float = 0.8,
        from_rest: bool = True,
        relative_tolerance: float = 1e-6,
    ) -> None:
        if not (step_size > 0 and math.isfinite(step_size)):
            raise ValueError(f"step size {step_size} s must be positive and finite")
        if not 0.0 <= spectral_radius <= 1.0:
            raise ValueError(f"spectral radius {spectral_radius} is outside [0, 1]")
        if chain.formulation != "ge_beam":
            raise ValueError("time stepping uses the GE beam (formulation 'ge_beam')")
        # the end time is moved per interval; Exudyn takes its step from end time / number of steps (an int32)
        ss = start_time_integration(chain, _MAX_STEPS * step_size, step_size, spectral_radius, from_rest)
        self.chain = chain
        self.step_size = float(step_size)
        ss.timeIntegration.newton.numericalDifferentiation.forODE2 = False  # analytic Jacobian, once per step
        ss.timeIntegration.newton.relativeTolerance = float(relative_tolerance)
        ss.timeIntegration.reuseConstantMassMatrix = False  # the mass per length follows the actuation
        self._ss = ss
        self._solver = exu.MainSolverImplicitSecondOrder()
        # exudyn's stub declares the solver methods without `self`: each call reads as one argument too many
        self._solver.InitializeSolver(chain.mbs, ss)  # type: ignore[call-arg, misc]
        self._time = 0.0

    @property
    def time(self) -> float:
        """Simulated time since the start [s]."""
        return self._time

    def set_reference(
        self,
        positions: np.ndarray,
        rotations: np.ndarray,
        lengths: np.ndarray | None = None,
        coordinates: np.ndarray | None = None,
    ) -> None:
        """Move the stress-free reference (node positions (N+1, 3) [m], frames (N+1, 3, 3); the element lengths and
        node coordinates if already computed, `BeamChain.set_reference`) and keep the physical configuration and
        velocities: the rod then moves towards its new stress-free shape."""
        self.chain.set_reference(
            positions, rotations, lengths, keep_configuration=True, states=_STATES, coordinates=coordinates
        )

    def advance(self, duration: float) -> None:
        """Integrate `duration` [s] further (a whole number of steps; the last one shortened to land on the end).

        Raises:
            SolverNotConvergedError: the implicit Newton failed even at Exudyn's smallest step.
        """
        if not (duration > 0 and math.isfinite(duration)):
            raise ValueError(f"duration {duration} s must be positive and finite")
        s = self._solver
        end = self._time + float(duration)
        s.it.endTime = end
        s.it.currentStepSize = min(self.step_size, float(duration))
        try:
            ok = bool(s.SolveSteps(self.chain.mbs, self._ss))  # type: ignore[call-arg, misc]
        except solver.SOLVER_FAILURES:
            ok = False
        if not ok or abs(float(s.it.currentTime) - end) > 1e-9 * max(1.0, end):
            raise SolverNotConvergedError(
                f"implicit time step did not converge at t = {float(s.it.currentTime):.4f} s",
                residual=float(s.conv.residual),
                iterations=int(s.it.newtonStepsCount),
                attempts=1,
            )
        self._time = end

    @property
    def newton_iterations(self) -> int:
        """Newton iterations since the start [-]."""
        return int(self._solver.it.newtonStepsCount)

    def velocities(self) -> np.ndarray:
        """The ODE2 velocities of the current state (n_ode2,)."""
        return np.asarray(self.chain.mbs.systemData.GetODE2Coordinates_t(configuration=exu.ConfigurationType.Current))


__all__ = ["TimeStepper", "start_time_integration"]
