"""The FE ground truth of the arm: an Exudyn beam model built from the arm description.

Modelling choices (each one moves the answer; they are explicit here and switchable in `FESettings`):

- Actuation is the stress-free reference: the chamber law and the PCC geometry give each module's actuated arc
  (`softarm_fem.kinematics.backbone`), the nodes are placed on it, so with gravity and payload off the FE model
  reproduces the PCC tip exactly (verification case `pcc_limit`). Gravity and payload then deform it.
- Chain, base to tip: base_1, arc_1, cap_1, connector, base_2, arc_2, cap_2. Each piece's section comes from
  `softarm_fem.sections.part_sections` (docs/modelling.md): active arcs the chambered section, base/cap sections the
  solid one, the connector a straight element `connector_stiffness_factor` times stiffer than the solid section,
  carrying the connector mass uniformly (its compliance share is ~ L_c / (factor * L) ~ 6e-5 of the arm's at the
  default factor 1e3, i.e. micrometres).
- Stiffness consistent with the chamber law: the rod may stretch and shear (GE beam: EA, GA, EI, GJ). With
  ``tangent_modulus="actuated"`` (default) EA and EI carry lambda E_t(lambda) per chamber wall share, the law's
  linearisation about the actuated state referred to the actuated length; ``"rest"`` uses 4 mu everywhere. Shear and
  torsion use mu with the Saint-Venant constants of the holed section.
- Mass is conserved: a stretched module's mass per actuated length is rho A / lambda_s, so the arm weighs the same
  at every pressure (verification case `mass_conservation`).
- The payload (plus the spec's `tip_mass`) hangs at the tip: a dead force m g along the spec's gravity.
- Damping for dynamic runs: Kelvin-Voigt on the bending/torsion rates, m = tau (EI, GJ) kappa_dot, with
  tau = 2 zeta / omega_1 so that the first bending mode of the unloaded straight arm has the spec's damping ratio
  zeta (stiffness-proportional: higher modes are damped more). Exudyn's GE beam ignores a section damping
  matrix, so `BeamChain` adds a rotational damper per element (see `beam.build.add_damper`).
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from .beam import BeamChain, BeamSection, DynamicResult, SolverNotConvergedError, StaticResult, arc_lengths
from .beam.stepping import TimeStepper
from .chamber import chamber_stretches
from .fe_settings import FESettings
from .kinematics import PARTS, backbone
from .sections import SectionProperties, arm_mass, part_sections
from .spec import CHAMBERS_PER_SEGMENT, ArmSpec, validate_payload

MAX_DYNAMIC_STEP = 0.04  # [s] largest implicit step of `step_response`: the largest at which the implicit Newton
# (analytic Jacobian once per step) was measured to converge on the default arm under a 150 kPa step with 300 g
# (docs/benchmarks.md); accuracy at a given step is the time-step study's business, not this bound's

# element frames: the GE beam's axis is its local x, the PCC frames' tangent is their local z; the cyclic
# permutation (x, y, z)_beam = (z, x, y)_pcc is a proper rotation, so R_beam = R_pcc @ _PCC_TO_BEAM
_PCC_TO_BEAM = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


@dataclass
class FESolution:
    """One converged static solution of the arm.

    Attributes:
        tip: tip position, world frame, shape (3,) [m].
        positions: backbone node positions, shape (N, 3) [m], base to tip.
        rotations: node frames, shape (N, 3, 3); column 2 (local z) is the backbone tangent, as in `kinematics`.
        part: (N,) index into `kinematics.PARTS` of the piece each node ends.
        iterations: Newton iterations [-].
        residual: Exudyn's Newton error measure at the accepted iteration [-] (not a force: see force_residual).
        force_residual: the equilibrium residual at the solution relative to the load scale, max |r| / (m_arm +
            m_payload) |g| [-] (r the generalised forces of the ODE2 equations [N, N m]).
        tolerance: the Newton relative tolerance the solve was checked against (on Exudyn's error measure) [-].
        time_s: wall time of the solve [s].
        warm: whether the warm (one-step) re-solve was accepted.
        cached: whether this is the kept solution of an exact repeat of a recent input (`FESettings.memo_size`):
            no solve ran (iterations 0, time_s the look-up), the other fields are those of the original solve.
    """

    tip: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    part: np.ndarray
    iterations: int
    residual: float
    time_s: float
    warm: bool
    cached: bool = False
    force_residual: float = float("nan")
    tolerance: float = float("nan")


class ArmFEModel:
    """Exudyn beam model of the two-module arm, kept alive between solves for fast warm re-solves.

    Args:
        spec: the arm.
        settings: model settings; default `FESettings()`.
    """

    def __init__(self, spec: ArmSpec, settings: FESettings | None = None) -> None:
        self.spec = spec
        self.settings = settings or FESettings()
        self._gravity = np.asarray(spec.mounting.gravity, dtype=float)
        zero = np.zeros(2 * CHAMBERS_PER_SEGMENT)
        self._part = self._parts_of(zero)
        pos, rot, _ = self._reference(zero)
        self._element_part = self._part[1:]
        self._last_input: tuple[np.ndarray, float] | None = None  # (pressures, payload) of the last solution
        self._memo: OrderedDict[tuple[bytes, float], FESolution] = OrderedDict()  # recent inputs, oldest first
        self.chain, self._payload_handle = self._new_chain(pos, rot, self._sections(zero), tip_mass=0.0)

    # -------------------------------------------------------------------------------------------- geometry
    def _reference(self, pressures: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        pos, rot, _ = self.references(pressures[None, :])
        return pos[0], rot[0], self._part

    def _parts_of(self, pressures: np.ndarray) -> np.ndarray:
        s = self.settings
        return np.asarray(backbone(pressures[None, :], self.spec, s.elements_per_segment, s.elements_per_passive).part)

    def references(self, pressures: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stress-free reference of a batch: node positions (B, N, 3) [m], beam frames (B, N, 3, 3) (local x =
        tangent) and chamber stretches (B, 6) [-]. Batched, so a sweep pays the PCC geometry once."""
        s = self.settings
        p = np.asarray(pressures, dtype=float)
        bb = backbone(p, self.spec, s.elements_per_segment, s.elements_per_passive)
        pos = np.asarray(bb.positions, dtype=float)
        rot = np.asarray(bb.rotations, dtype=float) @ _PCC_TO_BEAM
        stretch = np.asarray(chamber_stretches(p, self.spec), dtype=float)
        return pos, rot, stretch

    def _sections(
        self, pressures: np.ndarray, damping_time: float = 0.0, stretch: np.ndarray | None = None
    ) -> list[BeamSection]:
        """One `BeamSection` per element for a pressure set (6,) [Pa] (or its chamber stretches (6,) [-])."""
        if stretch is None:
            stretch = np.asarray(chamber_stretches(pressures[None, :], self.spec), dtype=float)[0]
        per_part = {
            name: _beam_section(props, damping_time)
            for name, props in part_sections(self.spec, stretch, self.settings.section_model()).items()
        }
        return [per_part[PARTS[p]] for p in self._element_part]

    def sections(
        self, pressures: np.ndarray, damping_time: float = 0.0, stretch: np.ndarray | None = None
    ) -> list[BeamSection]:
        """The element sections of the arm at gauge pressures (6,) [Pa], base to tip.

        Args:
            pressures: gauge chamber pressures (6,) [Pa], within the spec's bounds.
            damping_time: Kelvin-Voigt time constant of the bending and torsion rates [s] (0: no damping).
            stretch: the chamber stretches (6,) [-] of `pressures` if already computed (`references`).
        """
        p = self.spec.validate_pressures(np.asarray(pressures, dtype=float).reshape(1, -1))[0]
        return self._sections(p, damping_time, stretch)

    def weight(self, pressures: np.ndarray) -> np.ndarray:
        """Total gravity load [N], shape (3,), of the arm (silicone and connector, no payload) at gauge pressures
        (6,) [Pa], as Exudyn assembles it on a fresh chain of this model (the model's own state is untouched)."""
        p = self.spec.validate_pressures(np.asarray(pressures, dtype=float).reshape(1, -1))[0]
        pos, rot, _ = self._reference(p)
        return self._new_chain(pos, rot, self._sections(p), tip_mass=0.0)[0].gravity_load()

    def build_chain(self, pressures: np.ndarray, payload: float = 0.0, damping_time: float = 0.0) -> BeamChain:
        """A new, unsolved chain of the arm on the stress-free reference of gauge pressures (6,) [Pa], as the model
        builds its own: the element sections at those pressures (Kelvin-Voigt damped with `damping_time` [s]),
        gravity, and the payload [kg] plus the spec's tip mass as a point mass at the tip (when `settings.payload`).
        For dynamics and eigen-analyses; the model's own chain is untouched.

        Raises:
            SoftarmInputError: pressures out of bounds / NaN, or payload negative / NaN / above `max_payload`.
        """
        p, m = self._check(pressures, payload)
        pos, rot, _ = self._reference(p)
        tip_mass = (m + self.spec.tip_mass) if self.settings.payload else 0.0
        return self._new_chain(pos, rot, self._sections(p, damping_time), tip_mass=tip_mass)[0]

    def _new_chain(
        self, pos: np.ndarray, rot: np.ndarray, sections: list[BeamSection], tip_mass: float
    ) -> tuple[BeamChain, int]:
        """A chain on the reference nodes (N, 3) [m] and frames (N, 3, 3) with the payload force (set per solve) and a
        tip point mass [kg], and the handle of that force; damping, if any, comes with the sections."""
        s = self.settings
        chain = BeamChain(
            pos,
            rot,
            sections,
            formulation=s.formulation,
            gravity=self._gravity if s.gravity else np.zeros(3),
            settings=s.static_solver(),
        )
        handle = chain.add_force(-1, [0.0, 0.0, 0.0])
        if tip_mass > 0:
            chain.add_point_mass(-1, tip_mass)
        return chain, handle

    # --------------------------------------------------------------------------------------------- statics
    def _check(self, pressures: np.ndarray, payload: float) -> tuple[np.ndarray, float]:
        p = self.spec.validate_pressures(np.asarray(pressures, dtype=float).reshape(1, -1))[0]
        m = float(validate_payload(np.array([payload], dtype=float), 1, self.settings.max_payload)[0])
        return p, m

    def solve(self, pressures: np.ndarray, payload: float = 0.0) -> FESolution:
        """Static equilibrium for one pressure set.

        Args:
            pressures: gauge chamber pressures, shape (6,) [Pa], within the spec's bounds.
            payload: mass at the tip [kg] (ignored when `settings.payload` is False).

        Returns:
            The converged `FESolution`.

        Raises:
            ValueError: pressure out of bounds / NaN, or payload negative / NaN / above `max_payload`.
            SolverNotConvergedError: no attempt converged (carries the residual reached).
        """
        p, m = self._check(pressures, payload)
        t0 = time.perf_counter()
        pos, rot, stretch = self.references(p[None, :])
        return self._solve_prepared(p, m, pos[0], rot[0], stretch[0], t0)

    def _solve_prepared(
        self, p: np.ndarray, m: float, pos: np.ndarray, rot: np.ndarray, stretch: np.ndarray, t0: float
    ) -> FESolution:
        """Solve for checked inputs whose reference (from `references`) is already computed.

        Order of attempts: a warm re-solve from the previous solution; if that fails, a continuation that walks
        the pressures and payload from the previous solution to the new one in `continuation_steps` warm steps
        (cheaper than a cold solve for a large jump); then the cold path with adaptive load stepping.
        """
        chain, s = self.chain, self.settings
        kept = self._memo.get((p.tobytes(), m))
        if kept is not None:
            self._memo.move_to_end((p.tobytes(), m))
            return _copy(kept, iterations=0, time_s=time.perf_counter() - t0, cached=True)
        iterations = 0
        if s.warm_start and chain.has_solution and self._last_input is not None:
            try:
                result = self._set_and_solve(p, m, pos, rot, stretch, cold=False)
                return self._solution(result, result.iterations, t0, p, m)
            except SolverNotConvergedError as err:
                iterations += err.iterations
            if s.continuation_steps > 1:
                try:
                    result, spent = self._continue(p, m, pos, rot, stretch)
                    return self._solution(result, iterations + spent, t0, p, m, warm=True)
                except SolverNotConvergedError as err:
                    iterations += err.iterations
        chain.forget_solution()
        try:
            result = self._set_and_solve(p, m, pos, rot, stretch, cold=True)
        except SolverNotConvergedError as err:
            err.iterations += iterations
            raise
        return self._solution(result, iterations + result.iterations, t0, p, m)

    def _continue(
        self, p: np.ndarray, m: float, pos: np.ndarray, rot: np.ndarray, stretch: np.ndarray
    ) -> tuple[StaticResult, int]:
        """Walk from the last solved input to (p, m) in `continuation_steps` warm solves; returns the last result
        and the Newton iterations of the walk (a failed step raises with the iterations of the walk so far)."""
        assert self._last_input is not None
        p_last, m_last = self._last_input
        n = self.settings.continuation_steps
        frac = np.arange(1, n + 1) / n
        path = p_last[None, :] + frac[:, None] * (p - p_last)[None, :]
        path[-1] = p
        pos_k, rot_k, stretch_k = self.references(path)
        pos_k[-1], rot_k[-1], stretch_k[-1] = pos, rot, stretch
        spent = 0
        for j in range(n):
            mj = m_last + frac[j] * (m - m_last)
            try:
                result = self._set_and_solve(path[j], mj, pos_k[j], rot_k[j], stretch_k[j], cold=False)
            except SolverNotConvergedError as err:
                err.iterations += spent
                raise
            spent += result.iterations
        return result, spent

    def _set_and_solve(
        self, p: np.ndarray, m: float, pos: np.ndarray, rot: np.ndarray, stretch: np.ndarray, cold: bool
    ) -> StaticResult:
        chain = self.chain
        chain.set_reference(pos, rot, arc_lengths(pos, rot))
        chain.set_sections(self._sections(p, stretch=stretch))
        total = (m + self.spec.tip_mass) if self.settings.payload else 0.0
        chain.set_load(self._payload_handle, total * self._gravity)
        return chain.solve_static(warm=not cold, cold=cold)

    def _load_scale(self, payload: float) -> float:
        """(arm mass + payload + tip mass) |g| [N], the force scale a residual is measured against (1 N if zero)."""
        g = float(np.linalg.norm(self._gravity))
        total = arm_mass(self.spec) + ((payload + self.spec.tip_mass) if self.settings.payload else 0.0)
        return max(total * g, 1.0) if self.settings.gravity or self.settings.payload else 1.0

    def _solution(
        self, result: StaticResult, iterations: int, t0: float, p: np.ndarray, m: float, warm: bool | None = None
    ) -> FESolution:
        self._last_input = (p.copy(), float(m))
        solution = FESolution(
            tip=result.positions[-1].copy(),
            positions=result.positions,
            rotations=result.rotations @ _PCC_TO_BEAM.T,
            part=self._part,
            iterations=iterations,
            residual=result.residual,
            force_residual=result.force_residual / self._load_scale(m),
            tolerance=self.settings.relative_tolerance,
            time_s=time.perf_counter() - t0,
            warm=result.warm if warm is None else warm,
        )
        if self.settings.memo_size > 0:
            self._memo[(p.tobytes(), float(m))] = _copy(solution)
            if len(self._memo) > self.settings.memo_size:
                self._memo.popitem(last=False)
        return solution

    def solve_sequence(self, pressures: np.ndarray, payload: np.ndarray) -> list[FESolution | SolverNotConvergedError]:
        """Solve a batch in the given order (each warm-started from the one before), never raising for a sample.

        Args:
            pressures: (B, 6) [Pa], within bounds.
            payload: (B,) [kg].

        Returns:
            One entry per sample: its `FESolution`, or the `SolverNotConvergedError` it raised.

        Raises:
            ValueError: if any input is out of range (checked for the whole batch before solving).
        """
        p = self.spec.validate_pressures(pressures)
        m = validate_payload(payload, p.shape[0], self.settings.max_payload)
        pos, rot, stretch = self.references(p)
        out: list[FESolution | SolverNotConvergedError] = []
        for k in range(p.shape[0]):
            try:
                out.append(self._solve_prepared(p[k], float(m[k]), pos[k], rot[k], stretch[k], time.perf_counter()))
            except SolverNotConvergedError as err:
                out.append(err)
        return out

    def reset(self) -> None:
        """Forget the previous solution and the kept ones, so that the next solve is a cold one (for timing)."""
        self.chain.forget_solution()
        self._last_input = None
        self._memo.clear()

    # -------------------------------------------------------------------------------------------- dynamics
    def damping_time(self) -> float:
        """Kelvin-Voigt time constant tau [s] that gives the straight, unloaded, gravity-free arm's first bending mode
        the spec's damping ratio zeta (with its tip mass, without a payload).

        The dampers act on the bending and torsion rates only, so tau = 2 zeta / omega_1 leaves the shear share of
        mode 1's strain energy undamped (measured: zeta_1 = 0.0472 for 0.05). The modal damping is linear in tau, so
        one damped eigen-analysis at tau_0 = 2 zeta / omega_1 gives tau = tau_0 zeta / zeta_1(tau_0). (Hanging under
        gravity part of the restoring stiffness is the undamped pendulum stiffness: mode 1 then has zeta ~0.75x.)
        """
        zeta = self.spec.material.damping_ratio
        if zeta == 0.0:
            return 0.0
        zero = np.zeros(2 * CHAMBERS_PER_SEGMENT)
        pos, rot, _ = self._reference(zero)
        # the arm as built: its tip mass (the end-effector mount, part of every dynamic run) is on, the payload off
        tip_mass = self.spec.tip_mass if self.settings.payload else 0.0

        def chain(tau: float) -> BeamChain:
            c = BeamChain(
                pos, rot, self._sections(zero, tau), formulation="ge_beam", settings=self.settings.static_solver()
            )
            if tip_mass > 0:
                c.add_point_mass(-1, tip_mass)
            return c

        tau0 = 2.0 * zeta / (2.0 * math.pi * float(chain(0.0).eigenfrequencies(1)[0]))
        zeta0 = float(chain(tau0).damped_modes(1)[1][0])
        return tau0 * zeta / zeta0

    def step_response(
        self,
        schedule: Sequence[tuple[float, np.ndarray]],
        payload: float,
        duration: float,
        step_size: float = 2e-3,
    ) -> DynamicResult:
        """Tip trajectory for a piecewise-constant pressure schedule, starting from static equilibrium.

        GE beam only. The payload (plus tip mass) is a point mass at the tip (its weight included).

        Args:
            schedule: (start time [s], pressures (6,) [Pa]) pairs, the first at t = 0, times increasing.
            payload: tip mass [kg].
            duration: total simulated time [s].
            step_size: implicit time step [s].

        Returns:
            `DynamicResult`: time (T,) [s] and tip positions (T, 1, 3) [m].
        """
        if self.settings.formulation != "ge_beam":
            raise ValueError("dynamic runs use the GE beam (formulation 'ge_beam')")
        if not (0.0 < step_size <= MAX_DYNAMIC_STEP):
            raise ValueError(
                f"step size {step_size * 1e3:g} ms is outside (0, {MAX_DYNAMIC_STEP * 1e3:g}] ms: the implicit Newton "
                "was not found to converge at larger steps on this arm"
            )
        if not schedule or schedule[0][0] != 0.0:
            raise ValueError("the pressure schedule must start at t = 0 s")
        times = [float(t) for t, _ in schedule] + [float(duration)]
        if any(b <= a for a, b in zip(times[:-1], times[1:], strict=True)):
            raise ValueError(f"schedule times {times[:-1]} s must increase and stay below duration {duration} s")
        checked = [self._check(p, payload) for _, p in schedule]
        tau = self.damping_time()
        chain = self.build_chain(checked[0][0], checked[0][1], tau)
        chain.solve_static()
        stepper = TimeStepper(chain, step_size)
        all_t, all_x = [0.0], [chain.node_position(-1)]
        for k, (p, _) in enumerate(checked):
            if k > 0:
                pos, rot, _ = self._reference(p)
                stepper.set_reference(pos, rot)
                chain.set_sections(self._sections(p, tau))
            n = max(int(round((times[k + 1] - times[k]) / step_size)), 1)
            for j in range(1, n + 1):
                stepper.advance(times[k] + (times[k + 1] - times[k]) * j / n - stepper.time)
                all_t.append(stepper.time)
                all_x.append(chain.node_position(-1))
        return DynamicResult(time=np.asarray(all_t), positions=np.asarray(all_x)[:, None, :])

    def eigenfrequencies(self, pressures: np.ndarray, payload: float = 0.0, count: int = 3) -> np.ndarray:
        """Eigenfrequencies [Hz] of the arm linearised about its static equilibrium, shape (count,).

        The payload (plus tip mass) is a point mass at the tip. Bending modes of the symmetric section come in
        near-degenerate pairs; all values are returned, lowest first.
        """
        chain = self.build_chain(pressures, payload)
        chain.solve_static()
        return chain.eigenfrequencies(count)

    def modes(
        self, pressures: np.ndarray, payload: float = 0.0, count: int = 2, damping_time: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The `count` lowest modes about one static equilibrium, lowest first: undamped eigenfrequencies [Hz]
        (count,) (as `eigenfrequencies`: the dampers act on rates only, so the stiffness and the equilibrium are the
        same), damped natural frequencies [Hz] and damping ratios [-] (count,) each of the underdamped modes (the
        complex eigenvalues with the arm's Kelvin-Voigt damping, `damping_time`, or the given one [s]), and the tip's
        direction of motion in each undamped mode, unit vectors in the world frame (count, 3) [-]."""
        tau = self.damping_time() if damping_time is None else damping_time
        chain = self.build_chain(pressures, payload, tau)
        chain.solve_static()
        freqs, tip_moves = chain.mode_displacements(count, -1)
        return (freqs, *chain.damped_modes(count), tip_moves)


def _copy(solution: FESolution, **changes) -> FESolution:
    """A copy of a solution with its own arrays (the kept solutions must not change with the caller's)."""
    arrays = {k: getattr(solution, k).copy() for k in ("tip", "positions", "rotations")}
    return replace(solution, **{**arrays, **changes})


def _beam_section(props: SectionProperties, damping_time: float) -> BeamSection:
    """`BeamSection` of one piece from its `sections.SectionProperties`."""
    return BeamSection(
        EA=props.EA,
        GA=props.GA,
        EI=props.EI,
        GJ=props.GJ,
        mass_per_length=props.mass_per_length,
        rotary_inertia_per_length=props.rotary_inertia_per_length,
        damping_time=damping_time,
    )


__all__ = ["ArmFEModel", "FESettings", "FESolution"]
