"""One least-squares stage of `identify` (fit module docstring): the identifiability screen at the start arm, the
fit, the identifiability analysis at the optimum and the refit of the identifiable subset (`fit_stage`), and the
propagation of the identified statics' uncertainty into the parameters of the arm in time
(`propagate_static_uncertainty`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from softarm_fem.spec import ArmSpec
from validation.units import to_mm

from .evaluator import Evaluator, Series
from .identifiability import Statistics, Verdict, select, statistics
from .parameters import Parameter
from .result import ParameterEstimate, rms

if TYPE_CHECKING:
    import concurrent.futures as cf


@dataclass(frozen=True)
class StageOptions:
    """How a stage fits its parameters and judges them: `IdentifyConfig`'s, with the noise resolved."""

    noise: float  # [m] residual scale per coordinate (the measurement noise)
    loss: str  # [-] a loss of `scipy.optimize.least_squares` (`fit.LOSSES`)
    max_nfev: int  # [-] residual evaluations per least-squares fit
    se_threshold: float  # [-] `identifiability.SE_THRESHOLD`
    null_ratio: float  # [-] `identifiability.NULL_RATIO`
    screen: bool  # [-] leave out what the start arm's Jacobian already shows unidentifiable


@dataclass(frozen=True)
class Stage:
    """One least-squares stage: its parameters' estimates, the arm it ends at, and its statistics."""

    spec: ArmSpec
    estimates: tuple[ParameterEstimate, ...]
    final: Statistics | None  # of the identified parameters at the optimum (None: none identifiable)
    overall: Statistics  # of every parameter of the stage, at the optimum
    fit_rms: float  # [m]
    work: float  # FE solves (static) or simulated seconds (dynamic)
    jacobians: int  # [-] Jacobians taken
    message: str  # the last least-squares fit's message
    converged: bool  # [-] every least-squares fit of the stage converged
    dynamic: bool  # [-] fitted to step responses (the parameters of the arm in time)
    identified: tuple[Parameter, ...]  # the parameters of `final`, in its order
    tips: np.ndarray  # FE tips of the observations at the optimum, (N, 3) [m]
    jacobian: np.ndarray | None  # d residual / dx of `identified` at the optimum, (m, k) [m per unit of x]


@dataclass(frozen=True)
class _Optimum:
    """Where the fit and refit loop ended: x of every parameter, the still active ones and their statistics."""

    x: np.ndarray  # (n,) [-] least-squares variables of every parameter of the stage
    active: list[int]  # indices of the identified parameters (empty: none)
    final: Statistics | None  # of `active` at `x` (None: none identifiable)
    message: str
    converged: bool


def fit_stage(ev: Evaluator, options: StageOptions) -> Stage:
    """Screen, fit, and refit without the parameters found unidentifiable at the optimum (fit module docstring).

    Args:
        ev: the evaluator of the stage's parameters on its fit observations (its `log` gets the progress).
        options: the stage's fit and identifiability settings.

    Returns:
        The `Stage`; a parameter found unidentifiable keeps its start value, with the reason in its estimate.
    """
    params = ev.params
    n = len(params)
    reasons: dict[str, str] = {}  # name -> why the parameter is unidentifiable
    active = list(range(n))
    if options.screen:
        active = _screen(ev, active, options, reasons)
    opt = _fit_identifiable(ev, active, options, reasons)
    x, active = opt.x, opt.active
    overall = statistics(ev.jacobian(x, range(n)), ev.residual(x), [p.name for p in params])
    estimates = _estimates(ev, x, active, opt.final, reasons)
    return Stage(
        spec=ev.spec(x),
        estimates=estimates,
        final=opt.final,
        overall=overall,
        fit_rms=rms(ev.residual(x).reshape(-1, 3)),
        work=ev.work,
        jacobians=ev.jacobians,
        message=opt.message,
        converged=opt.converged,
        dynamic=isinstance(ev.obs, Series),
        identified=tuple(params[i] for i in active) if opt.final is not None else (),
        tips=ev.tips([x])[0],
        jacobian=ev.jacobian(x, active) if opt.final is not None else None,
    )


def _screen(ev: Evaluator, active: list[int], options: StageOptions, reasons: dict[str, str]) -> list[int]:
    """The identifiability analysis before the fit: the `active` parameters that the start arm's Jacobian, with the
    declared noise, does not already show unidentifiable."""
    noise = options.noise
    x0 = ev.start_x(np.zeros(len(ev.params)), active)
    keep, removed = select(
        ev.jacobian(x0, active),
        ev.residual(x0),
        ev.params,
        ev.values(x0),
        options.se_threshold,
        options.null_ratio,
        noise**2,
    )
    why = f" (predicted at the start arm for {to_mm(noise):g} mm noise)"
    return _drop(active, keep, removed, reasons, ev, why)


def _fit_identifiable(ev: Evaluator, active: list[int], options: StageOptions, reasons: dict[str, str]) -> _Optimum:
    """Fit the `active` parameters; while the identifiability analysis at the optimum (noise estimated from the
    residual) finds some unidentifiable, put them back to their start values and refit the identifiable subset."""
    params = ev.params
    x = np.zeros(len(params))
    final: Statistics | None = None
    message, converged = "", True
    while active:
        x, message, converged = ev.fit(x, active, options.loss, options.max_nfev)
        jac, resid = ev.jacobian(x, active), ev.residual(x)
        fitted = [params[i] for i in active]
        keep, removed = select(jac, resid, fitted, ev.values(x)[active], options.se_threshold, options.null_ratio)
        if not removed:
            final = statistics(jac, resid, [p.name for p in fitted])
            break
        x[[i for k, i in enumerate(active) if k not in keep]] = 0.0
        active = _drop(active, keep, removed, reasons, ev, "")
        if active:
            ev.log(f"refitting the {len(active)} identifiable parameters")
    return _Optimum(x, active, final, message, converged)


def _estimates(
    ev: Evaluator, x: np.ndarray, active: Sequence[int], final: Statistics | None, reasons: dict[str, str]
) -> tuple[ParameterEstimate, ...]:
    """Every parameter's estimate at x: value, and standard error where identified (`final`, in `active`'s order)."""
    params = ev.params
    values = ev.values(x)
    std: dict[int, float | None] = dict.fromkeys(range(len(params)))
    if final is not None:
        for k, i in enumerate(active):
            std[i] = params[i].std_error(values[i], float(final.std_x[k]))
    return tuple(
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


def propagate_static_uncertainty(
    static: Stage, dynamic: Stage, series: Series, pool: cf.Executor, noise: float, log: Callable[[str], object]
) -> tuple[Stage, dict[str, float]]:
    """The dynamic stage with standard errors that include the identified statics' uncertainty, and the conditional
    ones it had (name -> [unit]).

    The dynamic optimum x_d* moves with the statics x_s as dx_d*/dx_s = -(J_dd^T J_dd)^-1 J_dd^T J_ds (the
    linearised least squares of the series, J_ds = d series residual / dx_s at the identified arm), so to first
    order cov(x_d) = cov(x_d | x_s) + S cov(x_s) S^T with S = dx_d*/dx_s. J_ds costs one replay of the fitted
    series per identified static parameter.

    Args:
        static: the static stage, with identified parameters (`final` not None).
        dynamic: the dynamic stage, with identified parameters (`final` and `jacobian` not None).
        series: the fitted step responses (the dynamic stage's observations).
        pool: the executor of the replays.
        noise: [m] residual scale per coordinate.
        log: called with a line of progress per Jacobian.
    """
    assert static.final is not None and dynamic.final is not None and dynamic.jacobian is not None
    log(f"  propagating the uncertainty of {len(static.identified)} identified static parameters into the dynamics")
    ev = Evaluator(dynamic.spec, static.identified, series, pool, noise, log)
    x0 = np.zeros(len(static.identified))  # the identified arm itself, whose replays the dynamic fit ended on
    ev.know(x0, dynamic.tips)
    j_ds = ev.jacobian(x0, range(len(static.identified)))
    sensitivity = -np.linalg.lstsq(dynamic.jacobian, j_ds, rcond=None)[0]  # (k_d, k_s)
    cov_s = static.final.correlation * np.outer(static.final.std_x, static.final.std_x)
    cov_d = dynamic.final.correlation * np.outer(dynamic.final.std_x, dynamic.final.std_x)
    std_x = np.sqrt(np.diag(cov_d + sensitivity @ cov_s @ sensitivity.T))
    total = {p.name: float(v) for p, v in zip(dynamic.identified, std_x, strict=True)}
    conditional: dict[str, float] = {}
    estimates = []
    for e in dynamic.estimates:
        if e.name in total and e.std_error is not None:
            p = next(q for q in dynamic.identified if q.name == e.name)
            conditional[e.name] = e.std_error
            e = dataclasses.replace(e, std_error=p.std_error(e.value, total[e.name]))
        estimates.append(e)
    return dataclasses.replace(dynamic, estimates=tuple(estimates), work=dynamic.work + ev.work), conditional


def _drop(
    active: list[int],
    keep: Sequence[int],
    removed: Sequence[Verdict],
    reasons: dict[str, str],
    ev: Evaluator,
    suffix: str,
) -> list[int]:
    """The `active` parameters at positions `keep`; records (and logs) why the others were removed."""
    for verdict in removed:
        reasons[verdict.name] = verdict.reason + suffix
        ev.log(f"unidentifiable: {verdict.name}: {verdict.reason}{suffix}; kept at its start value")
    return [active[k] for k in keep]


__all__ = ["Stage", "StageOptions", "fit_stage", "propagate_static_uncertainty"]
