"""`BeamChain`: a clamped Exudyn rod along a stress-free reference curve, its loads, and its solves."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import exudyn as exu
import numpy as np
from exudyn import itemInterface as ei

from . import build, solver, stepping
from .config import FORMULATIONS, BeamSection, Formulation, StaticSolverSettings
from .predictors import (
    deformation_displacement,
    element_strains,
    extrapolate,
    integrate_strains,
    node_deformation,
    pose_displacement,
)
from .results import DynamicResult, SolverNotConvergedError, StaticResult
from .rotations import arc_lengths, close, euler_parameters_batch, minimal_rotation, rotation_from_euler_parameters


class BeamChain:
    """A clamped chain of beam elements along a stress-free reference curve, built in Exudyn.

    Node 0 is clamped at its reference pose. Loads and masses are added before the first solve (the system is
    assembled lazily); afterwards only load vectors, sections and the reference curve may change.

    Args:
        positions: reference node positions, shape (N+1, 3) [m], N >= 1 elements.
        rotations: reference node frames, shape (N+1, 3, 3); column 0 (local x) is the curve tangent.
        sections: one `BeamSection` for all elements or one per element (length N).
        formulation: "ge_beam" (default) or "ancf_cable".
        gravity: gravitational acceleration acting on the distributed mass and point masses, shape (3,) [m/s^2].
        lengths: element lengths, shape (N,) [m]; default `arc_lengths(positions, rotations)`.
        settings: static solver settings.
        clamp_rotation: optional rotation (3, 3) of the clamp about node 0's reference position: node 0 is held
            at that rotated pose while the stress-free reference stays where it is (an objectivity test: a
            rigidly rotated clamp must rotate the answer rigidly). Cold solves start from the rotated reference.
    """

    def __init__(
        self,
        positions: np.ndarray,
        rotations: np.ndarray,
        sections: BeamSection | Sequence[BeamSection],
        formulation: Formulation = "ge_beam",
        gravity: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        lengths: np.ndarray | None = None,
        settings: StaticSolverSettings | None = None,
        clamp_rotation: np.ndarray | None = None,
    ) -> None:
        if formulation not in FORMULATIONS:
            raise ValueError(f"formulation {formulation!r} is not one of {FORMULATIONS}")
        positions = np.asarray(positions, dtype=float)
        rotations = np.asarray(rotations, dtype=float)
        if positions.ndim != 2 or positions.shape[1] != 3 or positions.shape[0] < 2:
            raise ValueError(f"positions must have shape (N+1, 3) with N >= 1, got {positions.shape}")
        if rotations.shape != (positions.shape[0], 3, 3):
            raise ValueError(f"rotations must have shape {(positions.shape[0], 3, 3)}, got {rotations.shape}")
        self.n_elements = positions.shape[0] - 1
        self.sections = self._section_list(sections)
        g = np.asarray(gravity, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ValueError(f"gravity must be a finite vector of shape (3,) [m/s^2], got {g}")
        q = np.eye(3) if clamp_rotation is None else np.asarray(clamp_rotation, dtype=float)
        if q.shape != (3, 3) or not np.allclose(q @ q.T, np.eye(3), atol=1e-10) or np.linalg.det(q) < 0:
            raise ValueError("clamp_rotation must be a proper rotation matrix of shape (3, 3)")
        self.formulation: Formulation = formulation
        self.gravity = g
        self.settings = settings or StaticSolverSettings()
        self._ref_pos = positions.copy()
        self._ref_rot = rotations.copy()
        self._lengths = arc_lengths(positions, rotations) if lengths is None else np.asarray(lengths, dtype=float)
        self._ref_coords = self.reference_coordinates(positions, rotations)
        self._clamp_rotation = q

        self._sc = exu.SystemContainer()
        self.mbs = self._sc.AddSystem()
        self._nodes: list = []
        self._elements: list = []
        self._dampers: list = []
        self._loads: list = []  # load indices, by handle
        self._has_moments = False  # moments on Euler-parameter nodes depend on the configuration, forces do not
        self._assembled = False
        self._last_good_ode2: np.ndarray | None = None
        self._last_good_ae: np.ndarray | None = None
        self._history: list[tuple[np.ndarray, np.ndarray]] = []  # (reference, deformation) of the last 3 solves
        self._static_solver: exu.MainSolverStatic | None = None  # kept: re-initialising it costs time
        self._build()

    # ----------------------------------------------------------------------------------------------- building
    def _section_list(self, sections: BeamSection | Sequence[BeamSection]) -> list[BeamSection]:
        if isinstance(sections, BeamSection):
            sections = [sections] * self.n_elements
        sections = list(sections)
        if len(sections) != self.n_elements:
            raise ValueError(f"need one section per element ({self.n_elements}), got {len(sections)}")
        return sections

    def reference_coordinates(self, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """`build.node_coordinates` of this chain's formulation (leading axes: a batch of references)."""
        return build.node_coordinates(pos, rot, self.formulation)

    def _build(self) -> None:
        mbs, form = self.mbs, self.formulation
        for i in range(self.n_elements + 1):
            self._nodes.append(build.add_node(mbs, [float(v) for v in self._ref_coords[i]], form))
        for k, sec in enumerate(self.sections):
            nodes = [self._nodes[k], self._nodes[k + 1]]
            element = build.add_element(mbs, nodes, float(self._lengths[k]), sec, form)
            self._elements.append(element)
            if np.any(self.gravity != 0.0):  # also at zero mass: `set_sections` may give the element mass later
                build.add_gravity(mbs, element, self.gravity)
        build.add_clamp(mbs, self._nodes[0], form, self._ref_rot[0], self._rotated_reference_displacement()[0])
        if form == "ge_beam" and any(sec.damping_time > 0 for sec in self.sections):
            for k in range(self.n_elements):
                nodes = [self._nodes[k], self._nodes[k + 1]]
                self._dampers.append(build.add_damper(mbs, nodes, self._damper_matrix(k)))

    def _damper_matrix(self, k: int) -> np.ndarray:
        return build.damper_matrix(self.sections[k], float(self._lengths[k]))

    def _rotated_reference_displacement(self) -> np.ndarray:
        """Displacement coordinates (N+1, 7 or 6) that carry the reference rigidly by `clamp_rotation` about node 0
        (zero without a clamp rotation)."""
        q, ref = self._clamp_rotation, self._ref_coords
        if np.allclose(q, np.eye(3)):
            return np.zeros_like(ref)
        p0 = self._ref_pos[0]
        pos = (self._ref_pos - p0) @ q.T + p0
        if self.formulation == "ge_beam":
            ep = euler_parameters_batch(np.einsum("ij,kjl->kil", q, self._ref_rot))
            ep[np.einsum("ij,ij->i", ep, ref[:, 3:]) < 0] *= -1.0
            return np.concatenate([pos, ep], axis=1) - ref
        return np.concatenate([pos, ref[:, 3:] @ q.T], axis=1) - ref

    def _cold_start(self, n2: int) -> np.ndarray:
        q = np.zeros(n2)
        if not np.allclose(self._clamp_rotation, np.eye(3)):
            q = self._scatter(q, self._rotated_reference_displacement())
        return q

    def _check_node(self, node: int) -> int:
        if not (-self.n_elements - 1 <= node <= self.n_elements):
            raise ValueError(f"node index {node} is outside [0, {self.n_elements}]")
        return node % (self.n_elements + 1)

    def _require_unassembled(self) -> None:
        if self._assembled:
            raise RuntimeError("loads and masses must be added before the first solve")

    def add_force(self, node: int, force: Sequence[float] | np.ndarray) -> int:
        """Add a point force at a node, in the world frame [N]; returns a handle for `set_load`."""
        self._require_unassembled()
        node = self._check_node(node)
        marker = self.mbs.AddMarker(ei.MarkerNodePosition(nodeNumber=self._nodes[node]))
        load = self.mbs.AddLoad(ei.LoadForceVector(markerNumber=marker, loadVector=[float(f) for f in force]))
        self._loads.append(load)
        return len(self._loads) - 1

    def add_moment(self, node: int, moment: Sequence[float] | np.ndarray, local: bool = False) -> int:
        """Add a point moment at a node [N m], world frame (or the node frame if `local`); GE beam only."""
        self._require_unassembled()
        if self.formulation != "ge_beam":
            raise ValueError("point moments need rotational nodes: formulation 'ge_beam' only")
        node = self._check_node(node)
        marker = self.mbs.AddMarker(ei.MarkerNodeRigid(nodeNumber=self._nodes[node]))
        load = self.mbs.AddLoad(
            ei.LoadTorqueVector(markerNumber=marker, loadVector=[float(m) for m in moment], bodyFixed=local)
        )
        self._loads.append(load)
        self._has_moments = True
        return len(self._loads) - 1

    def set_load(self, handle: int, vector: Sequence[float] | np.ndarray) -> None:
        """Change the vector of a force or moment added earlier (world frame unless added as local) [N or N m]."""
        self.mbs.SetLoadParameter(self._loads[handle], "loadVector", [float(v) for v in vector])

    def add_point_mass(self, node: int, mass: float) -> None:
        """Attach a point mass [kg] at a node: inertia in dynamics and weight `mass * gravity` in all solves.

        GE beam: a rigid body (point mass with a negligible rotary inertia) sharing the node; ANCF cable: a mass
        point on the node's position coordinates.
        """
        self._require_unassembled()
        node = self._check_node(node)
        if not (math.isfinite(mass) and mass >= 0):
            raise ValueError(f"point mass {mass} kg must be finite and >= 0")
        if mass == 0:
            return
        body = build.add_point_mass(self.mbs, self._nodes[node], mass, self.formulation)
        if np.any(self.gravity != 0.0):
            build.add_gravity(self.mbs, body, self.gravity)

    def set_sections(self, sections: BeamSection | Sequence[BeamSection]) -> None:
        """Change the element sections in place: stiffness, damping, mass per length (Exudyn evaluates the gravity
        load from the element's current mass per length and length at every residual, so both may change).

        Args:
            sections: one section for all elements or one per element (length N).
        """
        sections = self._section_list(sections)
        built: dict[BeamSection, exu.BeamSection] = {}  # a chain has only a few distinct sections
        for e, old, sec in zip(self._elements, self.sections, sections, strict=True):
            if sec != old:
                build.set_element_section(self.mbs, e, sec, self.formulation, built)
        self.sections = sections
        for k, d in enumerate(self._dampers):
            self.mbs.SetObjectParameter(d, "damping", self._damper_matrix(k))

    # ------------------------------------------------------------------------------------------- state access
    def _absolute_tolerance(self) -> float:
        stiff = max(max(sec.EA, sec.GA) for sec in self.sections)
        return max(self.settings.absolute_tolerance, self.settings.stiffness_residual_floor * stiff)

    def assemble(self) -> None:
        """Assemble the Exudyn system (once; every solve does it first): no load or mass can be added afterwards."""
        if self._assembled:
            return
        self.mbs.Assemble()
        self._coord_index = np.array([self.mbs.GetNodeODE2Index(n) for n in self._nodes], dtype=int)
        self._assembled = True

    def _node_index(self, per: int) -> np.ndarray:
        """Indices (N+1, per) of the nodes' first `per` coordinates in the ODE2 vector."""
        return self._coord_index[:, None] + np.arange(per)[None, :]

    def _scatter(self, q: np.ndarray, node_values: np.ndarray) -> np.ndarray:
        """A copy of the ODE2 coordinates `q` with the node coordinates replaced by `node_values` (N+1, per)."""
        q = q.copy()
        q[self._node_index(node_values.shape[1])] = node_values
        return q

    def simulation_settings(self, load_steps: int = 1, adaptive: bool = False, **newton) -> exu.SimulationSettings:
        """Fresh Exudyn settings of a solve of this chain (`solver.simulation_settings` with its tolerances): the base
        of its static, dynamic and modal solves."""
        return solver.simulation_settings(
            self.settings, self._absolute_tolerance(), self._has_moments, load_steps, adaptive, **newton
        )

    def gravity_load(self) -> np.ndarray:
        """Total external load [N] on the chain as Exudyn assembles it, shape (3,): the sum over every node of the
        translational load entries, evaluated in the stress-free reference (where the internal forces vanish).

        With gravity and point masses only (no point forces set), this is the total weight m g of the model, so a
        mass-conservation check compares it with the physical mass. The chain's state is left as it was.
        """
        self.assemble()
        n2 = len(self.mbs.systemData.GetODE2Coordinates(configuration=exu.ConfigurationType.Current))
        rhs = solver.ode2_rhs(self.mbs, self.simulation_settings(1, False), self._cold_start(n2))
        return np.array([rhs[self._coord_index + k].sum() for k in range(3)])

    def node_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Current node positions (N+1, 3) [m] and frames (N+1, 3, 3) of the last converged state."""
        self.assemble()
        q = np.asarray(self.mbs.systemData.GetODE2Coordinates(configuration=exu.ConfigurationType.Current))
        total = self._ref_coords + q[self._node_index(self._ref_coords.shape[1])]
        pos = total[:, :3]
        if self.formulation == "ge_beam":
            rot = rotation_from_euler_parameters(total[:, 3:7])
        else:
            slope = total[:, 3:6]
            tangent = slope / np.linalg.norm(slope, axis=1, keepdims=True)
            ref_t = self._ref_rot[:, :, 0]
            rot = np.einsum("kij,kjl->kil", minimal_rotation(ref_t, tangent), self._ref_rot)
        return pos, rot

    def node_position(self, node: int) -> np.ndarray:
        """Current position (3,) [m] of one node (cheaper than `node_state` for a tip read in a time loop)."""
        self.assemble()
        k = self._check_node(node)
        q = self.mbs.systemData.GetODE2Coordinates(configuration=exu.ConfigurationType.Current)
        i = int(self._coord_index[k])
        return self._ref_coords[k, :3] + np.asarray(q[i : i + 3])

    # ------------------------------------------------------------------------------ moving reference, warm start
    def set_reference(
        self,
        positions: np.ndarray,
        rotations: np.ndarray,
        lengths: np.ndarray | None = None,
        keep_configuration: bool = False,
        states: tuple[exu.ConfigurationType, ...] = (exu.ConfigurationType.Current, exu.ConfigurationType.Initial),
        coordinates: np.ndarray | None = None,
    ) -> None:
        """Move the stress-free reference curve in place (no rebuild, no re-assembly).

        Args:
            positions: new reference node positions, shape (N+1, 3) [m]; node 0 must keep its clamp pose.
            rotations: new reference frames, shape (N+1, 3, 3).
            lengths: new element lengths, shape (N,) [m]; default `arc_lengths`.
            keep_configuration: if False (statics), start the next solve from the warm predictor
                (`StaticSolverSettings.warm_predictor`), or keep the displacement relative to the reference if it
                has too few solves to extrapolate; if True (dynamics), adjust the displacement so that the physical
                configuration stays where it is (the rod then moves towards its new stress-free shape).
            states: with `keep_configuration`, the Exudyn states whose coordinates are adjusted (a running time
                integration also needs its start-of-step state, `stepping.TimeStepper`).
            coordinates: `reference_coordinates(positions, rotations)`, if the caller computed it already (for a
                batch of references at once).
        """
        positions = np.asarray(positions, dtype=float)
        rotations = np.asarray(rotations, dtype=float)
        if positions.shape != self._ref_pos.shape or rotations.shape != self._ref_rot.shape:
            raise ValueError(f"new reference must have shapes {self._ref_pos.shape} and {self._ref_rot.shape}")
        if not (close(positions[0], self._ref_pos[0], 1e-12) and close(rotations[0], self._ref_rot[0], 1e-10)):
            raise ValueError("the clamped node 0 must keep its reference pose")
        self.assemble()
        old = self._ref_coords
        lengths = arc_lengths(positions, rotations) if lengths is None else np.asarray(lengths, dtype=float)
        # a copy of given coordinates: the quaternion flip below writes into it
        new = self.reference_coordinates(positions, rotations) if coordinates is None else np.array(coordinates)
        if self.formulation == "ge_beam":
            # keep the quaternion sign continuous, otherwise ref + displacement jumps to the antipode
            flip = np.einsum("ij,ij->i", old[:, 3:], new[:, 3:]) < 0
            new[flip, 3:] *= -1.0
        self._ref_pos = positions.copy()
        self._ref_rot = rotations.copy()
        self._lengths = lengths
        self._ref_coords = new
        for n, coords in zip(self._nodes, new.tolist(), strict=True):
            self.mbs.SetNodeParameter(n, "referenceCoordinates", coords)
        for e, length in zip(self._elements, lengths.tolist(), strict=True):
            self.mbs.SetObjectParameter(e, "length", length)
        if keep_configuration:
            self._history.clear()
            for cfg in states:
                q = np.array(self.mbs.systemData.GetODE2Coordinates(configuration=cfg))
                q[self._node_index(new.shape[1])] += old - new
                self.mbs.systemData.SetODE2Coordinates(q.tolist(), configuration=cfg)
        elif self._last_good_ode2 is not None:
            predicted = self._predict(new)
            if predicted is not None:
                self._last_good_ode2 = predicted

    @property
    def _strain_predictor(self) -> bool:
        return self.formulation == "ge_beam" and self.settings.warm_predictor == "strain"

    def _remember(self, pos: np.ndarray, rot: np.ndarray) -> None:
        """Store the converged state, nodes (N+1, 3) [m] and frames (N+1, 3, 3), for the predictor (last three)."""
        assert self._last_good_ode2 is not None
        if self._strain_predictor:
            d = element_strains(self._ref_pos, self._ref_rot, pos, rot, self._lengths)
        else:
            disp = self._last_good_ode2[self._node_index(self._ref_coords.shape[1])]
            d = node_deformation(self._ref_coords, disp, self.formulation)
        self._history = [*self._history[-2:], (self._ref_coords.copy(), d)]

    def _predict(self, new: np.ndarray) -> np.ndarray | None:
        """Predicted ODE2 coordinates for the new reference coordinates `new` (already set): the stored deformations
        extrapolated along the reference path (`predictors.extrapolate`). "strain": element strains of up to the
        last three solves, integrated from the clamp; "secant": node deformations of the last two, D1 + a (D1 - D0).
        None without history (for "secant": without two solves)."""
        strain = self._strain_predictor
        history = self._history if strain else self._history[-2:]
        if self._last_good_ode2 is None or len(history) < (1 if strain else 2):
            return None
        d = extrapolate(history, new)
        if not strain:
            return self._scatter(self._last_good_ode2, deformation_displacement(new, d, self.formulation))
        base = (self._ref_pos[0], self._clamp_rotation @ self._ref_rot[0])  # the clamp pose of node 0
        pos, rot = integrate_strains(self._ref_pos, self._ref_rot, d, self._lengths, *base)
        return self._scatter(self._last_good_ode2, pose_displacement(new, pos, rot))

    @property
    def has_solution(self) -> bool:
        """Whether a converged state exists to warm-start from."""
        return self._last_good_ode2 is not None

    def forget_solution(self) -> None:
        """Drop the converged state, so that the next static solve is a cold one."""
        self._last_good_ode2 = None
        self._last_good_ae = None
        self._history.clear()

    # ------------------------------------------------------------------------------------------------ statics
    def solve_static(self, warm: bool | None = None, cold: bool = True) -> StaticResult:
        """Solve the static equilibrium under the current loads and reference curve.

        Warm attempts (one load step from the predicted displacement, see `set_reference`) come first when a
        previous solution exists: with the analytic Jacobian (`warm_analytic_jacobian`), then with the numerical one;
        then cold attempts from the stress-free reference with `load_steps`, 4x more on each failure, up to
        `max_refinements` times. All attempts stop at the same residual tolerance.

        Args:
            warm: override `settings.warm_start`.
            cold: allow the cold attempts (False: warm attempt only, for callers that continue otherwise).

        Returns:
            The converged `StaticResult`.

        Raises:
            SolverNotConvergedError: no attempt converged; the state is reset to the last converged one.
        """
        self.assemble()
        warm = self.settings.warm_start if warm is None else warm
        t0 = time.perf_counter()
        sd = self.mbs.systemData
        n2 = len(sd.GetODE2Coordinates(configuration=exu.ConfigurationType.Current))
        nae = len(sd.GetAECoordinates(configuration=exu.ConfigurationType.Current))
        start: tuple[np.ndarray, np.ndarray] | None = None
        if warm and self._last_good_ode2 is not None:
            assert self._last_good_ae is not None  # the two are set and cleared together
            start = (self._last_good_ode2, self._last_good_ae)
        attempts = solver.plan_attempts(self.settings, self.formulation, start, self._cold_start(n2), nae, cold)
        if self._static_solver is None:
            self._static_solver = exu.MainSolverStatic()
        total_it = 0
        residual = float("nan")
        for a in attempts:
            ss = self.simulation_settings(
                a.load_steps, a.adaptive, modified=a.modified, max_iterations=a.max_iterations, numerical=a.numerical
            )
            ok, it, residual = solver.run_attempt(self.mbs, self._static_solver, a, ss)
            total_it += it
            if ok:
                return self._accept(a, total_it, residual, t0)
        # restore the last converged state so that a later warm start does not start from garbage
        if self._last_good_ode2 is not None:
            sd.SetODE2Coordinates(self._last_good_ode2.tolist(), configuration=exu.ConfigurationType.Current)
        raise SolverNotConvergedError(
            "static beam solve did not converge", residual=residual, iterations=total_it, attempts=len(attempts)
        )

    def _accept(self, a: solver.StaticAttempt, iterations: int, residual: float, t0: float) -> StaticResult:
        """Keep the state an attempt converged to (for warm starts) and report it."""
        sd = self.mbs.systemData
        self._last_good_ode2 = np.asarray(sd.GetODE2Coordinates(configuration=exu.ConfigurationType.Current))
        self._last_good_ae = np.asarray(sd.GetAECoordinates(configuration=exu.ConfigurationType.Current))
        pos, rot = self.node_state()
        self._remember(pos, rot)
        assert self._static_solver is not None  # set by the attempt that just converged
        return StaticResult(
            positions=pos,
            rotations=rot,
            iterations=iterations,
            residual=residual,
            time_s=time.perf_counter() - t0,
            warm=a.warm,
            load_steps=a.load_steps,
            analytic=not a.numerical,
            force_residual=solver.equilibrium_residual(
                self.mbs, self._static_solver, self.simulation_settings(1, False)
            ),
        )

    # ----------------------------------------------------------------------------------------------- dynamics
    def run_dynamic(
        self,
        duration: float,
        step_size: float,
        record_nodes: Sequence[int] = (-1,),
        spectral_radius: float = 0.8,
        from_rest: bool = False,
    ) -> DynamicResult:
        """Integrate in time with Exudyn's implicit generalized-alpha solver, continuing from the current state (a new
        solver per call: `stepping.TimeStepper` keeps one alive for many short intervals).

        Args:
            duration: simulated time [s].
            step_size: time step [s] (Exudyn halves it only where Newton fails).
            record_nodes: node indices whose positions are recorded every step.
            spectral_radius: generalized-alpha high-frequency spectral radius [-] (numerical damping).
            from_rest: start with zero velocities instead of the current ones.

        Returns `DynamicResult`: times (T,) from 0, positions (T, K, 3) [m]; raises `SolverNotConvergedError` if the
        implicit integrator's Newton failed.
        """
        if not (duration > 0 and step_size > 0 and math.isfinite(duration) and math.isfinite(step_size)):
            raise ValueError(f"duration {duration} s and step size {step_size} s must be positive and finite")
        nodes = [self._check_node(n) for n in record_nodes]
        ss = stepping.start_time_integration(self, duration, step_size, spectral_radius, from_rest)
        return solver.integrate_implicit(self.mbs, ss, lambda: self.node_state()[0][nodes])

    # -------------------------------------------------------------------------------------------- eigenvalues
    def eigenfrequencies(self, count: int = 3) -> np.ndarray:
        """Undamped eigenfrequencies [Hz] of the chain linearised at its current state, lowest first, shape (count,)
        (Exudyn's `ComputeODE2Eigenvalues`, the constraints projected out)."""
        return self.mode_displacements(count)[0]

    def mode_displacements(self, count: int = 2, node: int = -1) -> tuple[np.ndarray, np.ndarray]:
        """Undamped eigenfrequencies [Hz] (count,) and the translation of `node` in each mode as world-frame unit
        vectors (count, 3) [-] (a mode's sign is arbitrary) at the current state, lowest first."""
        self.assemble()
        freqs, vectors = solver.eigenmodes(self.mbs, self.simulation_settings(1, False), count)
        moves = vectors[int(self._coord_index[self._check_node(node)]) + np.arange(3)].T
        return freqs, moves / np.maximum(np.linalg.norm(moves, axis=1, keepdims=True), 1e-300)

    def damped_modes(self, count: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Damped frequencies [Hz] and damping ratios [-] of the lowest `count` modes at the current state."""
        self.assemble()
        return solver.damped_modes(self.mbs, self.simulation_settings(1, False), count)


__all__ = ["BeamChain"]
