"""Model-predictive control in time: a condensed QP over the horizon on the linear arm, solved by OSQP each period.

At control instant t_k, with the targets t_{k+1} .. t_{k+N} from the preview (its last row repeated where it is
shorter), N = ceil(horizon / T):

1. Reference points: the static model's inverse kinematics of each target at the stated payload, q_ref_j, its tip
   tip_ref_j (the target where it is reachable) and Jacobian J_j, through a `controllers.inverse.InverseModel`,
   cached per distinct target: a fixed target is solved once; a sliding preview adds one target per step, whose IK
   is warm-started from its neighbour's point. With no stated payload, the linear model's payload is used and the
   disturbance state absorbs the rest.
2. Estimation: `TipKalmanFilter` update with the measured tip, the output map linearised at the current target's
   point; the filter's tip disturbance d makes the controller offset-free.
3. Prediction over the horizon (j = 1 .. N, u_{k+i} the unknown commands)::

       q_{k+j}   = u0 + C (A^j x + sum_{i<j} A^{j-1-i} B (u_{k+i} - u0))
       tip_{k+j} = tip_ref_j + J_j (q_{k+j} - q_ref_j) + d

4. The QP in the N x 6 future commands (in kPa inside, for conditioning)::

       min  sum_j w_tip |tip_{k+j} - t_{k+j}|^2 + sum_i w_move |u_{k+i} - u_{k+i-1}|^2
            + sum_i w_ff |P_{i+1} (u_{k+i} - q_ref_{i+1})|^2
       s.t. lower <= u_{k+i} <= upper,  |u_{k+i} - u_{k+i-1}| <= rate T   (u_{k-1}: the command held now)

   P_j = I - J_j^+ J_j projects onto the null space of J_j: the pull towards the feedforward only resolves the
   redundancy (six pressures, three tip coordinates) and never fights the tip error, so a constant disturbance
   leaves no offset. OSQP is set up once; each step updates q, l, u (and the Hessian's values only when a J_j
   changed), warm-started from the last solution shifted by one step.
5. The first command is applied (clipped to the exact bounds and rate box, which removes the solver's tolerance),
   and the filter predicts with it. Only OSQP's status "solved" is accepted; any other (solved inaccurate, maximum
   iterations, infeasible) falls back to the feedforward, q_ref of t_{k+1} clipped to the bounds and the rate box,
   and counts in `fallbacks`.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
import osqp
import scipy.sparse as sp

from fidelity_levels.protocol import TorchLevel
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import ArmSpec

from .inverse import InverseModel, LevelInverse
from .kalman import KalmanConfig, TipKalmanFilter
from .linear_model import LinearArm
from .protocol import ControllerStart, Observation, check_range

PRESSURE_SCALE = 1.0e3  # [Pa] unit of the QP's variables (kPa): the default weights give O(1) Hessian entries
MAX_STEPS = 100  # [-] largest horizon in control steps (the dense QP has 6 N variables)


@dataclass(frozen=True)
class MPCConfig:
    """Horizon, weights and solver settings of `ModelPredictiveController`."""

    horizon: float = 1.0  # [s] prediction horizon, >= one bending period of a 1.2-1.8 Hz arm; N = ceil(horizon / T)
    tip_weight: float = 1.0e6  # [1/m^2] on each predicted tip error squared (1 mm costs 1)
    move_weight: float = 1.0e-9  # [1/Pa^2] on each command move squared (1 kPa costs 1e-3)
    feedforward_weight: float = 1.0e-10  # [1/Pa^2] on the command's offset from q_ref in J's null space squared
    rate_limit: float | None = None  # [Pa/s] largest command move per second; None: spec.actuation.max_rate
    eps_abs: float = 1.0e-6  # [kPa] OSQP absolute tolerance (the QP's variables are in kPa)
    eps_rel: float = 1.0e-6  # [-] OSQP relative tolerance
    max_iter: int = 4000  # [-] OSQP iterations per solve
    # [-] OSQP's polishing (an active-set refinement); off by default: osqp 1.1.3 prints a line to stdout from C
    # whenever it finds no active constraint, and the tolerances above already give ~1e-3 Pa
    polish: bool = False
    kalman: KalmanConfig = field(default_factory=KalmanConfig)  # the estimator's noise model
    cache_size: int = 4096  # [-] reference points (IK + Jacobian per target and payload) kept, least recent dropped

    def __post_init__(self) -> None:
        check_range("MPCConfig.horizon", self.horizon, "[s]", 1e-6, 10.0)
        check_range("MPCConfig.tip_weight", self.tip_weight, "[1/m^2]", 1e-6, 1e12)
        check_range("MPCConfig.move_weight", self.move_weight, "[1/Pa^2]", 0.0, 1.0)
        check_range("MPCConfig.feedforward_weight", self.feedforward_weight, "[1/Pa^2]", 0.0, 1.0)
        if self.rate_limit is not None:
            check_range("MPCConfig.rate_limit", self.rate_limit, "[Pa/s]", 1e-3, 1e12)
        check_range("MPCConfig.eps_abs", self.eps_abs, "[kPa]", 1e-12, 1.0)
        check_range("MPCConfig.eps_rel", self.eps_rel, "[-]", 0.0, 1.0)
        for name, least, most in (("max_iter", 1, 10**7), ("cache_size", 1, 10**7)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or not least <= value <= most:
                raise SoftarmInputError(f"MPCConfig.{name} {value!r} [-] must be an integer in [{least}, {most}] [-]")
        if not isinstance(self.kalman, KalmanConfig):
            raise SoftarmInputError(f"MPCConfig.kalman {self.kalman!r} must be a KalmanConfig")


@dataclass(frozen=True)
class CondensedQP:
    """The last QP, dense, in the scaled variables z = U / scale (U the (N, 6) commands flattened, [Pa]).

    Attributes:
        hessian: P (full, symmetric) of 1/2 z^T P z + g^T z. Shape: (6N, 6N) [1/kPa^2].
        gradient: g. Shape: (6N,) [1/kPa].
        constraints: A of lower <= A z <= upper (bounds, then moves). Shape: (12N, 6N) [-].
        lower, upper: Shape: (12N,) [kPa].
        scale: [Pa] per unit of z.
    """

    hessian: np.ndarray
    gradient: np.ndarray
    constraints: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    scale: float


class ModelPredictiveController:
    """MPC in time on a `LinearArm`, with the static model's IK as reference and a Kalman disturbance estimate.

    Attributes:
        name: its registry name.
        preview: N, the control instants ahead that it reads [-].
        steps: N [-].
        rate_limit: the command's largest move per second [Pa/s].
        fallbacks: decisions of this episode that fell back to the feedforward [-].
        filter: the `TipKalmanFilter`.
    """

    def __init__(
        self,
        name: str,
        spec: ArmSpec,
        model: TorchLevel | None,
        linear: LinearArm,
        config: MPCConfig | None = None,
        inverse: InverseModel | None = None,
    ) -> None:
        """Build the controller.

        Args:
            name: its registry name.
            spec: the arm (bounds, rate limit, sensor noise).
            model: the static reduced model whose IK gives the reference (None only with `inverse`).
            linear: the linear model in time; its period is the control period the controller runs at.
            config: horizon, weights, solver (default `MPCConfig()`).
            inverse: the IK and linearisation to use instead of `LevelInverse(model)` (e.g. a faster one).
        """
        self.name = name
        self.spec = spec
        self.linear = linear
        self.config = config or MPCConfig()
        cfg = self.config
        if inverse is None:
            if model is None:
                raise SoftarmInputError("ModelPredictiveController needs a static model or an inverse model")
            inverse = LevelInverse(model)
        self.inverse = inverse
        period = float(linear.period)
        n_steps = math.ceil(cfg.horizon / period - 1e-9)
        if n_steps > MAX_STEPS:
            raise SoftarmInputError(
                f"MPC horizon {cfg.horizon:g} s at period {period:g} s is {n_steps} steps; it must be in [1, "
                f"{MAX_STEPS}] steps (shorten the horizon)"
            )
        self.steps = self.preview = n_steps
        rate = spec.actuation.max_rate if cfg.rate_limit is None else cfg.rate_limit
        self.rate_limit = float(rate)
        self.filter = TipKalmanFilter(linear, spec, cfg.kalman)
        self._lower, self._upper = spec.pressure_bounds
        self._u0 = np.asarray(linear.u0, dtype=float)
        self._cache: OrderedDict[tuple[bytes, float], tuple[np.ndarray, ...]] = OrderedDict()
        self._build_prediction()
        self._solver: osqp.OSQP | None = None
        self._hessian_key: bytes | None = None
        self._plan: np.ndarray | None = None
        self._qp: CondensedQP | None = None
        self._period = period
        self.fallbacks = 0
        self._times: list[float] = []
        self._decide_times: list[float] = []

    # ------------------------------------------------------------------------------------------------------------
    def _build_prediction(self) -> None:
        """Phi = [C A^j] (6N, n), Gamma = [C A^{j-1-i} B] (6N, 6N) block lower-triangular, the move operator D."""
        a, b, c = (np.asarray(m, dtype=float) for m in (self.linear.a, self.linear.b, self.linear.c))
        n_steps, n = self.steps, self.linear.order
        phi = np.zeros((6 * n_steps, n))
        markov = []  # C A^k B, k = 0 .. N - 1
        power = np.eye(n)
        for j in range(n_steps):
            markov.append(c @ power @ b)
            power = a @ power
            phi[6 * j : 6 * j + 6] = c @ power
        gamma = np.zeros((6 * n_steps, 6 * n_steps))
        for j in range(n_steps):  # row block j predicts q_{k+j+1}
            for i in range(j + 1):
                gamma[6 * j : 6 * j + 6, 6 * i : 6 * i + 6] = markov[j - i]
        self._phi, self._gamma = phi, gamma
        nu = 6 * n_steps
        self._move = np.eye(nu) - np.eye(nu, k=-6)
        self._constraints = np.vstack([np.eye(nu), self._move])
        cols = np.concatenate([np.full(j + 1, j) for j in range(nu)])
        rows = np.concatenate([np.arange(j + 1) for j in range(nu)])
        self._triu = (rows, cols)  # the dense upper triangle, column by column (CSC order)
        self._triu_indptr = np.concatenate([[0], np.cumsum(np.arange(1, nu + 1))])

    def reference_points(
        self, targets: np.ndarray, payload: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q_ref (K, 6) [Pa], tip_ref (K, 3) [m], J (K, 3, 6) [m/Pa], null-space projector (K, 6, 6)) per target,
        from the cache or, for the targets not in it, one batched IK + linearisation."""
        keys = [(np.ascontiguousarray(t, dtype=float).tobytes(), payload) for t in targets]
        missing = [i for i, k in enumerate(keys) if k not in self._cache and k not in keys[:i]]
        if missing:
            tg = targets[missing]
            # a sliding preview adds its new target next to the last row's: warm-start the IK from its point
            before = [keys[i - 1] if i > 0 else None for i in missing]
            initial = None
            if all(k is not None and k in self._cache for k in before):
                initial = np.stack([self._cache[k][0] for k in before if k is not None])
            q = np.asarray(self.inverse.solve(tg, payload, initial), dtype=float).reshape(len(missing), 6)
            tip, jac = self.inverse.jacobian(q, payload)
            tip = np.asarray(tip, dtype=float).reshape(len(missing), 3)
            jac = np.asarray(jac, dtype=float).reshape(len(missing), 3, 6)
            proj = np.eye(6)[None] - np.linalg.pinv(jac) @ jac
            for i, idx in enumerate(missing):
                self._cache[keys[idx]] = (q[i], tip[i], jac[i], proj[i])
        for key in keys:
            self._cache.move_to_end(key)
        while len(self._cache) > self.config.cache_size:
            self._cache.popitem(last=False)
        entries = [self._cache[k] for k in keys]
        return tuple(np.stack([e[i] for e in entries]) for i in range(4))  # type: ignore[return-value]

    # ------------------------------------------------------------------------------------------------------------
    def reset(self, start: ControllerStart) -> None:
        """Start an episode: the estimate at rest at the start pressures, counters and warm start cleared.

        Raises:
            SoftarmInputError: if the episode's control period is not the linear model's.
        """
        if not math.isclose(start.control_period, self._period, rel_tol=1e-9):
            raise SoftarmInputError(
                f"control period {start.control_period!r} s differs from the linear model's {self._period:g} s; "
                "identify the linear arm at the episode's period"
            )
        self.filter.reset(self.filter.rest_state(np.asarray(start.start, dtype=float)))
        self.fallbacks = 0
        self._times, self._decide_times = [], []
        self._plan = None

    def decide(self, observation: Observation) -> np.ndarray:
        """The command for the next period.

        With `observation.payload` None the linear model's payload is used for the IK, and the Kalman disturbance
        state absorbs the static offset of the actual payload.

        Returns:
            Chamber pressures within the bounds and within rate_limit T of the command held now. Shape: (6,) [Pa].
        """
        t_start = time.perf_counter()
        n_steps, s = self.steps, PRESSURE_SCALE
        preview = np.asarray(observation.preview, dtype=float).reshape(-1, 3)
        targets = preview[np.minimum(np.arange(n_steps + 1), len(preview) - 1)]
        payload = float(self.linear.payload if observation.payload is None else observation.payload)
        q_ref, tip_ref, jac, proj = self.reference_points(targets, payload)
        self.filter.update(observation.measured, q_ref[0], tip_ref[0], jac[0])
        u_prev = np.asarray(observation.commanded, dtype=float)
        step = self.rate_limit * self._period
        box_lo, box_hi = np.maximum(self._lower, u_prev - step), np.minimum(self._upper, u_prev + step)
        if np.any(box_lo > box_hi):  # the held command is outside the bounds by more than one move: bounds win
            box_lo, box_hi = self._lower.copy(), self._upper.copy()

        qp = self._condense(targets, q_ref, tip_ref, jac, proj, u_prev)
        self._qp = qp
        t_solve = time.perf_counter()
        z = self._solve(qp)
        self._times.append(time.perf_counter() - t_solve)
        if z is None:
            self.fallbacks += 1
            command = np.clip(q_ref[1], box_lo, box_hi)
            self._plan = None
        else:
            self._plan = (z * s).reshape(n_steps, 6)
            command = np.clip(self._plan[0], box_lo, box_hi)
        self.filter.predict(command)
        self._decide_times.append(time.perf_counter() - t_start)
        return command

    def _condense(
        self,
        targets: np.ndarray,
        q_ref: np.ndarray,
        tip_ref: np.ndarray,
        jac: np.ndarray,
        proj: np.ndarray,
        u_prev: np.ndarray,
    ) -> CondensedQP:
        """The QP of this step in z = U / scale (see the module doc)."""
        cfg, s, n_steps = self.config, PRESSURE_SCALE, self.steps
        nu = 6 * n_steps
        x, d = self.filter.state, self.filter.disturbance
        u0s = np.tile(self._u0, n_steps)
        # e = G dU + r0, dU = U - u0 (stacked), rows j = 1 .. N
        g_mat = np.einsum("jab,jbc->jac", jac[1:], self._gamma.reshape(n_steps, 6, nu)).reshape(3 * n_steps, nu)
        f = (self._u0 - q_ref[1:]).ravel() + self._phi @ x
        r0 = np.einsum("jab,jb->ja", jac[1:], f.reshape(n_steps, 6)) + tip_ref[1:] - targets[1:] + d
        r0 = r0.ravel() - g_mat @ u0s  # e = G U + r0
        e0 = np.zeros(nu)
        e0[:6] = u_prev
        ff = np.zeros((nu, nu))
        for i in range(n_steps):
            ff[6 * i : 6 * i + 6, 6 * i : 6 * i + 6] = proj[i + 1]
        hess = 2.0 * (cfg.tip_weight * g_mat.T @ g_mat + cfg.move_weight * self._move.T @ self._move)
        hess += 2.0 * cfg.feedforward_weight * ff
        grad = 2.0 * (
            cfg.tip_weight * g_mat.T @ r0
            - cfg.move_weight * self._move.T @ e0
            - cfg.feedforward_weight * ff @ q_ref[1:].ravel()
        )
        step = self.rate_limit * self._period
        lower = np.concatenate([np.tile(self._lower, n_steps), u_prev - step, np.full(nu - 6, -step)])
        upper = np.concatenate([np.tile(self._upper, n_steps), u_prev + step, np.full(nu - 6, step)])
        return CondensedQP(
            hessian=0.5 * (hess + hess.T) * s * s,
            gradient=grad * s,
            constraints=self._constraints,
            lower=lower / s,
            upper=upper / s,
            scale=s,
        )

    def _solve(self, qp: CondensedQP) -> np.ndarray | None:
        """OSQP on the QP (set up on first use, then updated); z (6N,) if the status is "solved", else None."""
        cfg = self.config
        px = qp.hessian[self._triu]
        key = px.tobytes()
        if self._solver is None:
            nu = len(qp.gradient)
            hess = sp.csc_matrix((px, self._triu[0], self._triu_indptr), shape=(nu, nu))
            self._solver = osqp.OSQP()
            self._solver.setup(
                hess,
                qp.gradient,
                sp.csc_matrix(qp.constraints),
                qp.lower,
                qp.upper,
                eps_abs=cfg.eps_abs,
                eps_rel=cfg.eps_rel,
                max_iter=cfg.max_iter,
                polishing=cfg.polish,
                warm_starting=True,
                verbose=False,
            )
        else:
            if key != self._hessian_key:
                self._solver.update(Px=px)
            self._solver.update(q=qp.gradient, l=qp.lower, u=qp.upper)
            if self._plan is not None:  # the last plan shifted by one step, its last command repeated
                z = self._plan.ravel() / qp.scale
                self._solver.warm_start(x=np.concatenate([z[6:], z[-6:]]))
        self._hessian_key = key
        res = self._solver.solve(raise_error=False)
        if res.info.status_val != osqp.SolverStatus.OSQP_SOLVED or not np.all(np.isfinite(res.x)):
            return None
        return np.array(res.x, dtype=float)

    # ------------------------------------------------------------------------------------------------------------
    @property
    def last_plan(self) -> np.ndarray | None:
        """The commands the last solved QP planned, before clipping (None after a fallback). Shape: (N, 6) [Pa]."""
        return None if self._plan is None else self._plan.copy()

    @property
    def last_qp(self) -> CondensedQP | None:
        """The QP of the last decision (None before the first)."""
        return self._qp

    def stats(self) -> dict[str, float | int]:
        """This episode's counters: fallbacks, decisions, QP solve time and whole decision time (mean, max) [ms]."""
        solve = np.asarray(self._times) * 1e3
        whole = np.asarray(self._decide_times) * 1e3
        return {
            "fallbacks": int(self.fallbacks),
            "decisions": len(self._times),
            "solve_ms_mean": float(solve.mean()) if len(solve) else 0.0,
            "solve_ms_max": float(solve.max()) if len(solve) else 0.0,
            "decide_ms_mean": float(whole.mean()) if len(whole) else 0.0,
            "decide_ms_max": float(whole.max()) if len(whole) else 0.0,
        }


__all__ = ["MAX_STEPS", "PRESSURE_SCALE", "CondensedQP", "MPCConfig", "ModelPredictiveController"]
