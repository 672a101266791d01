"""`identify`: the FE ground truth's physical parameters fitted to measured tips by nonlinear least squares.

The residual is r(x) = (tips_measured - tips_FE(x)) / noise over the fit split, stacked (3 N numbers), in the
dimensionless variables x of `parameters.Parameter` (0 at the start arm). `scipy.optimize.least_squares` (trust
region reflective, with the parameters' bounds) minimises it with our own Jacobian: forward differences in x with
step `FD_STEP`, whose FE evaluations (one task per parameter vector: a fresh FE model solving every fit sample,
warm-started along `fidelity_levels.fem.warm_start_order`, so that a task's tips depend on its spec alone) run in
parallel on `fidelity_levels.sweep.make_executor`. The trial point least_squares evaluated last is kept, so a
Jacobian at an accepted point costs n tasks, not n + 1.

Which parameters the data determine is decided twice with `identifiability.select`. Before the fit (`screen`), from
the start arm's Jacobian and the declared noise: a parameter that is hopeless already there is left out, because a
fit along a direction the data do not see only creeps (on the scale symmetry of single-payload data, 29 Jacobians
for nothing, where the fit of the rest needs 5-8). Then at the optimum, with the noise estimated from the residual:
a parameter found unidentifiable is put back to its start value and the rest refitted, until every fitted parameter
is identifiable. A trial point at which an FE solve
does not converge counts as a very bad fit (`PENALTY`), so the trust region shrinks away from it; the start point
and every Jacobian must converge, or `SolverNotConvergedError` is raised.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from fidelity_levels.fem import FESettings
from fidelity_levels.sweep import default_plant_factory, make_executor, solve_chunk
from softarm_fem.beam import SolverNotConvergedError
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import ArmSpec, validate_payload
from validation.units import to_mm

from .identifiability import NULL_RATIO, SE_THRESHOLD, Statistics, Verdict, select, statistics
from .parameters import DEFAULT_PARAMETERS, Parameter, apply_values, resolve_parameters
from .result import IdentificationResult, ParameterEstimate, payload_residuals, rms

if TYPE_CHECKING:
    import concurrent.futures as cf

    from validation.studies.measurements import Measurements

LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")
"""The least-squares losses of `scipy.optimize.least_squares`."""

MAX_HOLDOUT = 0.9
"""[-] largest held-out fraction: at least a tenth of the data stays for the fit."""

FD_STEP = 1e-3
"""[-] forward-difference step in x: 0.02 % of a modulus or scale, 0.1 g of tip mass, 5e-5 rad, 10 um. The tips
then move by ~5-20 um, far above the FE's path-dependent round-off (~3e-10 m, fidelity_levels.sweep.workers), and
the truncation error is ~FD_STEP relative: it changes the steps, not the optimum."""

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
# ftol 1e-6 of a cost ~ m / 2 stops within ~1 % of a standard error of the optimum; each iteration costs a Jacobian


def identify(
    start_spec: ArmSpec,
    data: Measurements,
    parameters: Sequence[str | Parameter] | str = DEFAULT_PARAMETERS,
    holdout_fraction: float = 0.2,
    seed: int = 0,
    loss: str = "linear",
    noise: float | None = None,
    settings: FESettings | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    log: Callable[[str], Any] | None = None,
    max_nfev: int = 30,
    se_threshold: float = SE_THRESHOLD,
    null_ratio: float = NULL_RATIO,
    screen: bool = True,
) -> IdentificationResult:
    """Fit the FE model's parameters to measured tips and report how well the data determine each.

    Args:
        start_spec: the arm description to start from (the lab's TOML); parameters not fitted keep its values.
        data: the measurements (static tips: rows without `sample_ids`); pressures within the start arm's bounds.
        parameters: names (`parameters.PARAMETERS`, or a group of `parameters.GROUPS`), `Parameter`s, or one
            comma-separated string.
        holdout_fraction: share of the samples held out to check the identified arm, in (0, 0.9].
        seed: seed of the fit / held-out split (`Measurements.split`).
        loss: "linear" (least squares) or a robust loss of `scipy.optimize.least_squares` ("soft_l1", ...).
        noise: residual scale [m], the measurement noise per coordinate; default the start arm's `sensing.noise`.
            It does not move a "linear" fit; for a robust loss it sets where outliers start (`ROBUST_SCALE`).
        settings: FE settings (default `FESettings()`).
        workers: local FE worker processes (default one per core; 1 runs in this process).
        scheduler: Dask scheduler address, or None for the local pool.
        log: called with a line of progress per Jacobian.
        max_nfev: residual evaluations per least-squares fit (each accepted step also costs a Jacobian).
        se_threshold: `identifiability.SE_THRESHOLD`.
        null_ratio: `identifiability.NULL_RATIO`.
        screen: first leave out the parameters that the start arm's Jacobian, with the declared `noise`, already
            shows unidentifiable (module docstring).

    Returns:
        `IdentificationResult`.

    Raises:
        SoftarmInputError: an unknown parameter, a holdout outside (0, 0.9], an unknown loss, bad data, or fewer
            fit residuals than parameters.
        SolverNotConvergedError: the FE model of the start arm, or of a Jacobian's perturbed arm, did not converge.
    """
    t0 = time.perf_counter()
    say = log or (lambda _: None)
    params = resolve_parameters(parameters)
    if loss not in LOSSES:
        raise SoftarmInputError(f"loss {loss!r} is not one of {', '.join(LOSSES)}")
    if not (isinstance(holdout_fraction, int | float) and 0.0 < holdout_fraction <= MAX_HOLDOUT):
        raise SoftarmInputError(f"holdout fraction {holdout_fraction!r} must be in (0, {MAX_HOLDOUT:g}]")
    noise = float(start_spec.sensing.noise if noise is None else noise)
    if not (math.isfinite(noise) and noise > 0.0):
        raise SoftarmInputError(
            f"noise {to_mm(noise):g} mm must be a finite number > 0 mm (the start arm's sensing.noise is used when "
            "none is given)"
        )
    _check_data(start_spec, data)
    fit_data, held = data.split(holdout_fraction, seed)
    n = len(params)
    if 3 * len(fit_data) <= n:
        raise SoftarmInputError(
            f"{len(fit_data)} fit samples ({3 * len(fit_data)} coordinates) cannot determine {n} parameters and the "
            f"noise; give more than {n // 3 + 1} samples to the fit or fit fewer parameters"
        )
    say(f"identifying {n} parameters on {len(fit_data)} fit samples ({len(held)} held out), loss {loss}")
    names = [p.name for p in params]
    reasons: dict[str, str] = {}
    with make_executor(scheduler, workers) as pool:
        ev = _Evaluator(start_spec, params, fit_data, settings, pool, noise, say)
        x = np.zeros(n)
        active = list(range(n))
        if screen:
            x0 = ev.start_x(x, active)
            keep, removed = select(
                ev.jacobian(x0, active), ev.residual(x0), params, ev.values(x0), se_threshold, null_ratio, noise**2
            )
            why = f" (predicted at the start arm for {to_mm(noise):g} mm noise)"
            active = _drop(active, keep, removed, reasons, say, why)
        final: Statistics | None = None
        message, converged = "", True
        while active:
            x, message, converged = ev.fit(x, active, loss, max_nfev)
            jac, resid = ev.jacobian(x, active), ev.residual(x)
            fitted = [params[i] for i in active]
            keep, removed = select(jac, resid, fitted, ev.values(x)[active], se_threshold, null_ratio)
            if not removed:
                final = statistics(jac, resid, [p.name for p in fitted])
                break
            x[[i for k, i in enumerate(active) if k not in keep]] = 0.0
            active = _drop(active, keep, removed, reasons, say, "")
            if active:
                say(f"refitting the {len(active)} identifiable parameters")
        spec = ev.spec(x)
        overall = statistics(ev.jacobian(x, range(n)), ev.residual(x), names)  # every parameter, at the result
        fit_rms = rms(ev.residual(x).reshape(-1, 3))
        held_tips = ev.solve(spec, held.pressures, held.payloads)
    values = ev.values(x)
    std: dict[int, float | None] = dict.fromkeys(range(n))
    if final is not None:
        for k, i in enumerate(active):
            std[i] = params[i].std_error(values[i], float(final.std_x[k]))
    estimates = tuple(
        ParameterEstimate(
            name=p.name,
            unit=p.unit,
            start=float(ev.starts[i]),
            value=float(values[i]),
            std_error=std[i],
            identifiable=p.name not in reasons,
            reason=reasons.get(p.name, ""),
        )
        for i, p in enumerate(params)
    )
    held_res = held.tips - held_tips
    ok = np.isfinite(held_res).all(axis=1)
    result = IdentificationResult(
        spec=spec,
        start_spec=start_spec,
        estimates=estimates,
        fit_rms=fit_rms,
        heldout_rms=rms(held_res[ok]),
        heldout_by_payload=payload_residuals(held_res, held.payloads),
        heldout_residuals=held_res,
        heldout_payloads=np.asarray(held.payloads, dtype=float),
        singular_values=overall.singular_values,
        correlation=final.correlation if final is not None else np.zeros((0, 0)),
        correlation_names=final.names if final is not None else (),
        noise=noise,
        loss=loss,
        n_fit=len(fit_data),
        n_heldout=len(held),
        fe_solves=ev.fe_solves,
        jacobians=ev.jacobians,
        wall_s=time.perf_counter() - t0,
        message=message,
        converged=converged,
    )
    say(
        f"identified {len(result.identifiable)} of {n} parameters: fit RMS {to_mm(fit_rms):.3f} mm, held-out RMS "
        f"{to_mm(result.heldout_rms):.3f} mm, {ev.fe_solves} FE solves, {result.wall_s:.0f} s"
    )
    return result


def _drop(
    active: list[int],
    keep: Sequence[int],
    removed: Sequence[Verdict],
    reasons: dict[str, str],
    say: Callable[[str], Any],
    suffix: str,
) -> list[int]:
    """The `active` parameters at positions `keep`; records (and logs) why the others were removed."""
    for verdict in removed:
        reasons[verdict.name] = verdict.reason + suffix
        say(f"unidentifiable: {verdict.name}: {verdict.reason}{suffix}; kept at its start value")
    return [active[k] for k in keep]


def _check_data(spec: ArmSpec, data: Measurements) -> None:
    """Refuse measurements the static FE model cannot be fitted to, naming the sample and the value."""
    if getattr(data, "sample_ids", None) is not None:
        raise SoftarmInputError(
            f"{data.source or 'the measurements'} hold step responses (sample_id series); identify fits the static "
            "FE model to static tips: give one row per static pose"
        )
    p = np.asarray(data.pressures, dtype=float)
    spec.validate_pressures(p)
    validate_payload(np.asarray(data.payloads, dtype=float), len(p))
    tips = np.asarray(data.tips, dtype=float)
    bad = np.flatnonzero(~np.isfinite(tips).all(axis=1))
    if len(bad):
        raise SoftarmInputError(f"measured tip of sample {bad[0]} is not finite ({tips[bad[0]]} m)")


class _Evaluator:
    """FE tips of parameter vectors on the fit samples: the residual, the finite-difference Jacobian and their count.

    Tips are cached by the exact x, and Jacobian columns by the x they were taken at (least_squares asks for the
    Jacobian at the point it just evaluated; a refit with fewer parameters reuses the columns it has).
    """

    CACHE = 256  # parameter vectors kept

    def __init__(
        self,
        start: ArmSpec,
        params: Sequence[Parameter],
        data: Measurements,
        settings: FESettings | None,
        pool: cf.Executor,
        noise: float,
        log: Callable[[str], Any],
    ) -> None:
        self.start, self.params, self.settings, self.pool = start, tuple(params), settings, pool
        self.noise, self.log = noise, log
        self.pressures = np.asarray(data.pressures, dtype=float)
        self.payloads = np.asarray(data.payloads, dtype=float)
        self.tips_measured = np.asarray(data.tips, dtype=float)
        self.starts = np.array([p.get(start, start) for p in self.params])
        bounds = [p.bounds(s) for p, s in zip(self.params, self.starts, strict=True)]
        self.lower = np.array([p.to_x(b[0], s) for p, b, s in zip(self.params, bounds, self.starts, strict=True)])
        self.upper = np.array([p.to_x(b[1], s) for p, b, s in zip(self.params, bounds, self.starts, strict=True)])
        self.cache: OrderedDict[bytes, np.ndarray] = OrderedDict()
        self.columns: dict[int, np.ndarray] = {}  # parameter index -> d(measured - FE)/dx at `columns_at`
        self.columns_at = b""
        self.fe_solves = 0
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
    def solve(self, spec: ArmSpec, pressures: np.ndarray, payloads: np.ndarray) -> np.ndarray:
        """FE tips (N, 3) [m] of `spec` (NaN rows where not converged), in one task."""
        out = self.pool.submit(solve_chunk, spec, self.settings, default_plant_factory, pressures, payloads).result()
        self.fe_solves += len(pressures)
        return np.asarray(out["tip"], dtype=float)

    def tips(self, xs: Sequence[np.ndarray]) -> list[np.ndarray]:
        """FE tips (N, 3) [m] on the fit samples for each x, the uncached ones solved in parallel (one task each)."""
        keys = [np.asarray(x, dtype=float).tobytes() for x in xs]
        todo = {k: x for k, x in zip(keys, xs, strict=True) if k not in self.cache}
        futures = {
            k: self.pool.submit(
                solve_chunk, self.spec(x), self.settings, default_plant_factory, self.pressures, self.payloads
            )
            for k, x in todo.items()
        }
        for k, fut in futures.items():
            self.cache[k] = np.asarray(fut.result()["tip"], dtype=float)
            self.fe_solves += len(self.pressures)
        out = [self.cache[k] for k in keys]
        for k in keys:
            self.cache.move_to_end(k)
        while len(self.cache) > self.CACHE:
            self.cache.popitem(last=False)
        return out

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
                h = FD_STEP if x[i] + FD_STEP <= self.upper[i] else -FD_STEP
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
                f"{len(todo)} columns, {self.fe_solves} FE solves, {time.perf_counter() - self.t0:.0f} s"
            )
        return np.stack([self.columns[i] for i in active], axis=1)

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
        """Least squares over the `active` parameters from x (the others held); returns (x*, message, converged)."""
        from scipy.optimize import least_squares

        self._base, self._active, self._first = x.copy(), list(active), True
        lo, hi = self.lower[self._active] + _OFFSET, self.upper[self._active] + _OFFSET
        res = least_squares(
            self._fun,
            self._z0(x, self._active),
            jac=self._jac,
            bounds=(lo, hi),
            method="trf",
            loss=loss,
            f_scale=ROBUST_SCALE,
            x_scale=1.0,
            max_nfev=max_nfev,
            **_TOLERANCES,
        )
        if res.status <= 0:
            self.log(f"  least squares stopped before converging: {res.message}")
        return self._full(res.x, self._base, self._active), str(res.message), bool(res.status > 0)


__all__ = ["FD_STEP", "LOSSES", "MAX_HOLDOUT", "PENALTY", "ROBUST_SCALE", "identify"]
