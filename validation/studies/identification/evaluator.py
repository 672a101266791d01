"""The FE side of `identify`'s least squares: the observations (static poses solved on the static FE model, step
responses replayed on the FE in time), and `Evaluator`, which turns a parameter vector into the residual and its
finite-difference Jacobian, caching both, with its evaluations in parallel on an executor (fit module docstring)."""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from fidelity_levels.fem import FESettings
from fidelity_levels.sweep import default_plant_factory, solve_chunk
from softarm_fem.beam import SolverNotConvergedError
from softarm_fem.spec import ArmSpec
from validation.studies.measurements.experiment import replay_series
from validation.units import to_mm

from .identifiability import STEP_SE, gauss_newton_step
from .parameters import Parameter, apply_values
from .result import rms

if TYPE_CHECKING:
    import concurrent.futures as cf

    from validation.studies.measurements.format import Measurements

ROBUST_SCALE = 3.0
"""[noise std] residual at which a robust loss ("soft_l1", ...) turns from quadratic to linear."""

PENALTY = 1.0
"""[m] residual of each coordinate of a sample whose FE solve did not converge at a trial point."""

_OFFSET = 1.0
"""The optimiser's variables are z = x + 1: least_squares starts its trust region at |z_0|, which would be 0 at the
start arm (x = 0); from z_0 = 1 the first step may reach about one plausible deviation of every parameter."""

_MARGIN = 1e-6
"""[-] a fit starts this far (relative) inside a bound its start sits on (the tip mass of an arm described without
one starts at its lower bound 0)."""

_TOLERANCES = {"ftol": 1e-6, "xtol": 1e-6, "gtol": 1e-8}
# scipy's relative tolerances, the fallback of `STEP_SE` (robust losses, a parameter held at a bound): ftol 1e-6 of a
# cost ~ m / 2 stops within ~1 % of a standard error of the optimum; each iteration costs a Jacobian


class Poses:
    """Static poses: rows `rows` of the data, each solved on the static FE model (one task per parameter vector: a
    fresh FE model warm-started along its samples, so the tips depend on the spec alone)."""

    def __init__(self, data: Measurements, rows: np.ndarray, settings: FESettings | None) -> None:
        self.pressures = np.asarray(data.pressures[rows], dtype=float)
        self.payloads = np.asarray(data.payloads[rows], dtype=float)
        self.measured = np.asarray(data.tips[rows], dtype=float)
        self.settings = settings
        self.work = len(rows)  # FE solves per evaluation

    def submit(self, pool: cf.Executor, spec: ArmSpec) -> list[cf.Future]:
        if not len(self.pressures):
            return []
        return [pool.submit(solve_chunk, spec, self.settings, default_plant_factory, self.pressures, self.payloads)]

    def collect(self, futures: Sequence[cf.Future]) -> np.ndarray:
        """FE tips (N, 3) [m], NaN rows where not converged."""
        if not futures:
            return np.zeros((0, 3))
        return np.asarray(futures[0].result()["tip"], dtype=float)


class Series:
    """Step responses: each series (row indices `series`) replayed on the time-domain FE plant, one task each; the
    observations are its rows after the first (the first, a static pose, belongs to the static stage)."""

    def __init__(self, data: Measurements, series: Sequence[np.ndarray], settings: FESettings | None) -> None:
        assert data.times is not None
        self.series = [(data.pressures[r], data.times[r], float(data.payloads[r[0]])) for r in series]
        self.measured = (
            np.concatenate([data.tips[r[1:]] for r in series]) if len(series) else np.zeros((0, 3))
        ).astype(float)
        self.settings = settings
        self.work = float(sum(t[-1] - t[0] for _, t, _ in self.series))  # simulated seconds per evaluation

    def submit(self, pool: cf.Executor, spec: ArmSpec) -> list[cf.Future]:
        return [pool.submit(replay_series, spec, self.settings, p, t, m) for p, t, m in self.series]

    def collect(self, futures: Sequence[cf.Future]) -> np.ndarray:
        """FE tips (N, 3) [m] of the rows after each series' first; NaN throughout a series that did not converge."""
        if not futures:
            return np.zeros((0, 3))
        return np.concatenate([np.asarray(f.result(), dtype=float)[1:] for f in futures])


class Evaluator:
    """FE tips of parameter vectors on the fit observations (`Poses` or `Series`): the residual, the
    finite-difference Jacobian and their count.

    Tips are cached by the exact x, and Jacobian columns by the x they were taken at (least_squares asks for the
    Jacobian at the point it just evaluated; a refit with fewer parameters reuses the columns it has).
    """

    CACHE = 256  # parameter vectors kept

    def __init__(
        self,
        start: ArmSpec,
        params: Sequence[Parameter],
        obs: Poses | Series,
        pool: cf.Executor,
        noise: float,
        log: Callable[[str], object],
    ) -> None:
        self.start, self.params, self.obs, self.pool = start, tuple(params), obs, pool
        self.noise, self.log = noise, log
        self.tips_measured = obs.measured
        self.starts = np.array([p.get(start, start) for p in self.params])
        bounds = [p.bounds(s) for p, s in zip(self.params, self.starts, strict=True)]
        self.lower = np.array([p.to_x(b[0], s) for p, b, s in zip(self.params, bounds, self.starts, strict=True)])
        self.upper = np.array([p.to_x(b[1], s) for p, b, s in zip(self.params, bounds, self.starts, strict=True)])
        self.cache: OrderedDict[bytes, np.ndarray] = OrderedDict()
        self.columns: dict[int, np.ndarray] = {}  # parameter index -> d(measured - FE)/dx at `columns_at`
        self.columns_at = b""
        self.work: float = 0  # FE solves (static poses) or simulated seconds (step responses) spent
        self.jacobians = 0
        self.t0 = time.perf_counter()
        self._base = np.zeros(len(self.params))
        self._active: list[int] = []
        self._first = False

    # ------------------------------------------------------------------------------------------- parameters
    def values(self, x: np.ndarray) -> np.ndarray:
        """Parameter values [unit] of x, (n,)."""
        return np.array([p.from_x(float(xi), s) for p, xi, s in zip(self.params, x, self.starts, strict=True)])

    def spec(self, x: np.ndarray) -> ArmSpec:
        """The arm of x (x = 0: the start arm itself)."""
        return apply_values(self.start, self.params, self.values(x))

    # ------------------------------------------------------------------------------------------------- tips
    def tips(self, xs: Sequence[np.ndarray]) -> list[np.ndarray]:
        """FE tips (N, 3) [m] of the observations for each x, the uncached ones' tasks all submitted at once."""
        keys = [np.asarray(x, dtype=float).tobytes() for x in xs]
        todo = {k: x for k, x in zip(keys, xs, strict=True) if k not in self.cache}
        futures = {k: self.obs.submit(self.pool, self.spec(x)) for k, x in todo.items()}
        for k, futs in futures.items():
            self.cache[k] = self.obs.collect(futs)
            self.work += self.obs.work
        out = [self.cache[k] for k in keys]
        for k in keys:
            self.cache.move_to_end(k)
        while len(self.cache) > self.CACHE:
            self.cache.popitem(last=False)
        return out

    def know(self, x: np.ndarray, tips: np.ndarray) -> None:
        """Take `tips` (N, 3) [m] as the FE tips of x without solving (another evaluator's, for the same arm)."""
        self.cache[np.asarray(x, dtype=float).tobytes()] = np.asarray(tips, dtype=float)

    def residual(self, x: np.ndarray) -> np.ndarray:
        """measured - FE tips on the fit samples, stacked (3 N,) [m]; `PENALTY` where an FE solve failed."""
        r = (self.tips_measured - self.tips([x])[0]).reshape(-1)
        return np.where(np.isfinite(r), r, PENALTY)

    def jacobian(self, x: np.ndarray, active: Sequence[int]) -> np.ndarray:
        """d(measured - FE)/dx of the `active` parameters at x, (3 N, k) [m per unit of x], forward differences
        (backward where the forward step would leave the bounds); the missing columns' FE tasks run in parallel."""
        if x.tobytes() != self.columns_at:
            self.columns, self.columns_at = {}, x.tobytes()
        todo = [i for i in active if i not in self.columns]
        if todo:
            points, steps = [x], []
            for i in todo:
                step = self.params[i].fd_step
                h = step if x[i] + step <= self.upper[i] else -step
                xi = x.copy()
                xi[i] += h
                points.append(xi)
                steps.append(h)
            tips = self.tips(points)
            base = tips[0]
            for i, h, t in zip(todo, steps, tips[1:], strict=True):
                if not np.isfinite(t).all():
                    failed = int((~np.isfinite(t).all(axis=1)).sum())
                    raise SolverNotConvergedError(
                        f"FE did not converge for {failed} fit samples with {self.params[i].name} perturbed by "
                        f"{h:+g} (in units of its plausible deviation; finite-difference Jacobian)",
                        residual=float("nan"),
                    )
                self.columns[i] = -(t - base).reshape(-1) / h
            self.jacobians += 1
            self.log(
                f"  Jacobian {self.jacobians}: fit RMS {to_mm(rms(self.tips_measured - base)):.4f} mm, "
                f"{len(todo)} columns, {self.work:g} {self._unit}, {time.perf_counter() - self.t0:.0f} s"
            )
        return np.stack([self.columns[i] for i in active], axis=1)

    @property
    def _unit(self) -> str:
        return "simulated s" if isinstance(self.obs, Series) else "FE solves"

    # ---------------------------------------------------------------------------------------------- the fit
    def start_x(self, x: np.ndarray, active: Sequence[int]) -> np.ndarray:
        """x with the `active` parameters as a fit from x starts: `_OFFSET` added and removed, and moved `_MARGIN`
        inside a bound they sit on (least_squares would move them itself, to a point not in the cache)."""
        return self._full(self._z0(x, active), x, active)

    def _z0(self, x: np.ndarray, active: Sequence[int]) -> np.ndarray:
        idx = list(active)
        lo, hi = self.lower[idx] + _OFFSET, self.upper[idx] + _OFFSET
        margin = _MARGIN * np.maximum(1.0, np.abs(np.concatenate([lo, hi]))).reshape(2, -1)
        return np.minimum(np.maximum(x[idx] + _OFFSET, lo + margin[0]), hi - margin[1])

    @staticmethod
    def _full(z: np.ndarray, base: np.ndarray, active: Sequence[int]) -> np.ndarray:
        """x of every parameter from the optimiser's variables z = x_active + `_OFFSET`, the others from `base`."""
        x = base.copy()
        x[list(active)] = z - _OFFSET
        return x

    def _fun(self, z: np.ndarray) -> np.ndarray:
        x = self._full(z, self._base, self._active)
        tips = self.tips([x])[0]
        if self._first:
            self._first = False
            bad = ~np.isfinite(tips).all(axis=1)
            if bad.any():
                raise SolverNotConvergedError(
                    f"the FE model of the fit's start arm did not converge for {int(bad.sum())} of {len(bad)} fit "
                    f"samples (first: sample {int(np.argmax(bad))})",
                    residual=float("nan"),
                )
        return self.residual(x) / self.noise

    def _jac(self, z: np.ndarray) -> np.ndarray:
        return self.jacobian(self._full(z, self._base, self._active), self._active) / self.noise

    def fit(self, x: np.ndarray, active: Sequence[int], loss: str, max_nfev: int) -> tuple[np.ndarray, str, bool]:
        """Least squares over the `active` parameters from x (the others held); returns (x*, message, converged).

        The method is scipy's "dogbox" (rectangular trust regions): on the 300-sample identification of
        docs/measurements.md "trf" took steps of about a third of the Gauss-Newton step (its Coleman-Li scaling damps
        a step towards a bound, and every parameter here has plausibility bounds) and 11 Jacobians where dogbox took
        5, to the same optimum. With the "linear" loss the fit also stops, converged, at the first accepted point (the
        start included) whose Gauss-Newton step is below `STEP_SE` standard errors in every parameter
        (`gauss_newton_step`, with the declared noise as the standard errors' ceiling, from the Jacobian least_squares
        asked for there: no extra FE work); scipy's relative tolerances stop it otherwise. A robust loss reweights
        the residuals, so the plain Gauss-Newton step says nothing of its optimum: there only scipy's tolerances
        apply.
        """
        from scipy.optimize import least_squares

        self._base, self._active, self._first = x.copy(), list(active), True
        z0 = self._z0(x, self._active)
        lo, hi = self.lower[self._active] + _OFFSET, self.upper[self._active] + _OFFSET
        stopped: list[float] = []

        def small_step(z: np.ndarray) -> bool:
            xz = self._full(z, self._base, self._active)
            stopped[:] = [gauss_newton_step(self.jacobian(xz, self._active), self.residual(xz), self.noise**2)]
            self.log(f"  Gauss-Newton step: {stopped[0]:.3g} standard errors at most (converged below {STEP_SE:g})")
            return stopped[0] < STEP_SE

        def callback(intermediate_result: Any) -> None:
            if small_step(intermediate_result.x):
                raise StopIteration

        self._fun(z0)  # the start point's check of convergence (`_first`) before its Jacobian is taken
        if loss == "linear" and small_step(z0):
            return self._full(z0, self._base, self._active), self._stop_message(stopped[0], 0), True
        res = least_squares(
            self._fun,
            z0,
            jac=self._jac,
            bounds=(lo, hi),
            method="dogbox",
            loss=loss,
            f_scale=ROBUST_SCALE,
            x_scale=1.0,
            max_nfev=max_nfev,
            callback=callback if loss == "linear" else None,
            **_TOLERANCES,
        )
        x_opt = self._full(res.x, self._base, self._active)
        if res.status == -2:
            return x_opt, self._stop_message(stopped[0], int(res.nfev)), True
        if res.status <= 0:
            self.log(f"  least squares stopped before converging: {res.message}")
        return x_opt, str(res.message), bool(res.status > 0)

    def _stop_message(self, ratio: float, nfev: int) -> str:
        message = (
            f"converged: the Gauss-Newton step is {ratio:.3f} standard errors at most (< {STEP_SE:g}) after "
            f"{nfev} residual evaluations"
        )
        self.log(f"  {message}")
        return message


__all__ = ["PENALTY", "ROBUST_SCALE", "Evaluator", "Poses", "Series"]
