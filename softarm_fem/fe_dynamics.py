"""The FE ground truth in time: the arm's Exudyn model integrated under a time-varying actuation.

Actuation is the stress-free reference, as in statics (`fe_model`): a pressure set gives each module's actuated arc.
In time the reference follows the chambers' *effective* pressures (the pressures after the valve/tube dynamics and
the creep of the silicone, `softarm_fem.actuation`, `softarm_fem.creep`), piecewise constant over each integrator
step (the value at the step's end), and the rod, with its inertia, the payload as a point mass at the tip and
Kelvin-Voigt damping on the bending and torsion rates (`ArmFEModel.damping_time`), moves towards it. The
integrator is Exudyn's implicit generalized-alpha, kept alive between steps (`beam.stepping.TimeStepper`); its step
comes from the convergence study in docs/benchmarks.md.
"""

from __future__ import annotations

import math

import numpy as np

from .beam import BeamChain, SolverNotConvergedError
from .beam.rotations import arc_lengths
from .beam.stepping import TimeStepper
from .fe_model import ArmFEModel
from .fe_settings import FESettings
from .spec import ArmSpec

DEFAULT_TIME_STEP = 0.01  # [s] integrator step of the time-domain plant (docs/benchmarks.md: convergence study)
SECTION_STRETCH_TOLERANCE = 1e-3  # [-] the sections are re-set when a chamber stretch moved by more than this
# (relative); setting them costs ~0.5 ms, more than moving the reference (docs/benchmarks.md)
DEFAULT_SPECTRAL_RADIUS = 0.8  # [-] generalized-alpha: damps the unresolved axial/shear modes, keeps the bending ones


class ArmDynamics:
    """The arm's FE model in time, one arm, holding its dynamic state between calls.

    Args:
        spec: the arm.
        settings: FE model settings (GE beam only); default `FESettings()`.
        step_size: integrator step [s].
        spectral_radius: generalized-alpha spectral radius [-] (1: no numerical damping).
        damping: Kelvin-Voigt damping with the spec's damping ratio (False: undamped, for verification).
    """

    def __init__(
        self,
        spec: ArmSpec,
        settings: FESettings | None = None,
        step_size: float = DEFAULT_TIME_STEP,
        spectral_radius: float = DEFAULT_SPECTRAL_RADIUS,
        damping: bool = True,
    ) -> None:
        self.model = ArmFEModel(spec, settings)
        if self.model.settings.formulation != "ge_beam":
            raise ValueError("the arm in time uses the GE beam (formulation 'ge_beam')")
        if not (step_size > 0 and math.isfinite(step_size)):
            raise ValueError(f"time step {step_size} s must be positive and finite")
        self.spec = spec
        self.step_size = float(step_size)
        self.spectral_radius = float(spectral_radius)
        self.tau = _damping_time(self.model) if damping else 0.0
        self._chain: BeamChain | None = None
        self._stepper: TimeStepper | None = None
        self._pressures: np.ndarray | None = None
        self._section_stretch = np.ones(6)

    @property
    def time(self) -> float:
        """Simulated time since the last `reset` [s]."""
        return 0.0 if self._stepper is None else self._stepper.time

    @property
    def started(self) -> bool:
        return self._stepper is not None

    def reset(self, pressures: np.ndarray, payload: float) -> np.ndarray:
        """Start at rest in static equilibrium under (effective) pressures (6,) [Pa] with a payload [kg]; returns the
        tip (3,) [m].

        Raises:
            SoftarmInputError: pressures out of bounds, payload out of range.
            SolverNotConvergedError: the static equilibrium did not converge.
        """
        m = self.model
        p = self.spec.validate_pressures(np.asarray(pressures, dtype=float).reshape(1, -1))[0]
        chain = m.build_chain(p, payload, self.tau)
        chain.solve_static()
        self._chain = chain
        self._stepper = TimeStepper(chain, self.step_size, self.spectral_radius, from_rest=True)
        self._pressures = p
        self._section_stretch = m.references(p[None, :])[2][0]
        return self.tip()

    def step(self, pressures: np.ndarray, duration: float) -> np.ndarray:
        """Hold the reference of (effective) pressures (6,) [Pa] for `duration` [s]; returns the tip (3,) [m] at its
        end (`advance` with one interval)."""
        return self.advance(np.asarray(pressures, dtype=float).reshape(1, -1), np.array([self.time + duration]))[0]

    def advance(self, pressures: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Step through effective pressures (K, 6) [Pa], each one's reference held from the previous time until its
        own time (K,) [s] (increasing, after the current time); returns the tips (K, 3) [m] at those times.

        The reference (the actuated arcs) changes at every interval; the section properties (tangent stiffness, mass
        per length), which cost more to set, follow the chamber stretches to `SECTION_STRETCH_TOLERANCE`: they are
        set again at an interval whose stretches differ from those they were last set at by more than that.

        Raises:
            RuntimeError: before `reset`.
            SoftarmInputError: pressures out of bounds.
            SolverNotConvergedError: the implicit integrator failed.
        """
        if self._stepper is None or self._chain is None:
            raise RuntimeError("call reset() before step() or advance()")
        p = self.spec.validate_pressures(np.asarray(pressures, dtype=float))
        t = np.asarray(times, dtype=float).reshape(-1)
        if p.shape[0] != t.shape[0]:
            raise ValueError(f"need one pressure set per time: pressures {p.shape}, times {t.shape}")
        m, stepper = self.model, self._stepper
        pos, rot, stretch = m.references(p)
        lengths = arc_lengths(pos, rot)  # every interval's at once: the per-step Python work is what a step costs
        coords = self._chain.reference_coordinates(pos, rot)
        tips = np.empty((t.shape[0], 3))
        for k in range(t.shape[0]):
            if self._pressures is None or not np.array_equal(p[k], self._pressures):
                stepper.set_reference(pos[k], rot[k], lengths[k], coords[k])
                self._pressures = p[k]
                if np.max(np.abs(stretch[k] / self._section_stretch - 1.0)) > SECTION_STRETCH_TOLERANCE:
                    self._chain.set_sections(m.sections(p[k], self.tau, stretch=stretch[k]))
                    self._section_stretch = stretch[k]
            stepper.advance(float(t[k]) - stepper.time)
            tips[k] = self.tip()
        return tips

    def backbone(self) -> np.ndarray:
        """Current node positions (N + 1, 3) [m], base to tip.

        Raises:
            RuntimeError: before `reset`.
        """
        if self._chain is None:
            raise RuntimeError("call reset() before backbone()")
        return self._chain.node_state()[0]

    def tip(self) -> np.ndarray:
        """Current tip position (3,) [m]."""
        assert self._chain is not None
        return self._chain.node_position(-1)


_DAMPING_TIMES: dict[tuple[ArmSpec, FESettings], float] = {}  # (arm, settings) -> tau [s]: an eigen-analysis each


def _damping_time(model: ArmFEModel) -> float:
    """`ArmFEModel.damping_time`, computed once per arm and settings in this process (two eigen-analyses, ~0.2 s:
    an evaluation builds a plant per episode)."""
    key = (model.spec, model.settings)
    if key not in _DAMPING_TIMES:
        _DAMPING_TIMES[key] = model.damping_time()
    return _DAMPING_TIMES[key]


__all__ = ["DEFAULT_TIME_STEP", "ArmDynamics", "SolverNotConvergedError"]
