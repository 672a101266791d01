"""`identify`: the FE ground truth's physical parameters fitted to measured tips by nonlinear least squares.

The residual is r(x) = (tips_measured - tips_FE(x)) / noise over the fit split, stacked (3 N numbers), in the
dimensionless variables x of `parameters.Parameter` (0 at the start arm). `scipy.optimize.least_squares` (trust
region reflective, with the parameters' bounds) minimises it with our own Jacobian: forward differences in x with
step `Parameter.fd_step` (`FD_STEP` for the statics), whose FE evaluations (one task per parameter vector: a fresh
FE model solving every fit sample, warm-started along `fidelity_levels.fem.warm_start_order`, so that a task's tips
depend on its spec alone) run in parallel on `fidelity_levels.sweep.make_executor`. The trial point least_squares
evaluated last is kept, so a Jacobian at an accepted point costs n tasks, not n + 1.

Which parameters the data determine is decided twice with `identifiability.select`. Before the fit (`screen`), from
the start arm's Jacobian and the declared noise: a parameter that is hopeless already there is left out, because a
fit along a direction the data do not see only creeps (on the scale symmetry of single-payload data, 29 Jacobians
for nothing, where the fit of the rest needs 5-8). Then at the optimum, with the noise estimated from the residual:
a parameter found unidentifiable is put back to its start value and the rest refitted, until every fitted parameter
is identifiable. A trial point at which an FE solve
does not converge counts as a very bad fit (`PENALTY`), so the trust region shrinks away from it; the start point
and every Jacobian must converge, or `SolverNotConvergedError` is raised.

Step responses (series of two or more rows, `Measurements.series_rows`) add a second stage: the parameters of the
arm in time (`Parameter.dynamic`: the damping ratio, the actuation time constant, the dead time), which the statics
do not see, fitted the same way to the series' rows after the first, each series replayed on the time-domain FE
plant (`fidelity_levels.time_fe.replay`, one task per series) with the statics identified in the first stage. A
series' first row is a static pose (the arm rests under its pressures) and joins the first stage. The stages are
sequential because the statics do not depend on the dynamic parameters at all; the dynamic standard errors are
then conditional on the identified statics. Static poses and step responses are each split into fit and held-out
with the same fraction and seed.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from fidelity_levels.fem import FESettings
from fidelity_levels.sweep import make_executor
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import ArmSpec, validate_payload
from validation.units import to_g, to_mm

from .evaluator import PENALTY, ROBUST_SCALE, Evaluator, Poses, Series
from .identifiability import NULL_RATIO, SE_THRESHOLD, Statistics, Verdict, select, statistics
from .parameters import (
    DEFAULT_DYNAMIC_PARAMETERS,
    DEFAULT_PARAMETERS,
    FD_STEP,
    Parameter,
    resolve_parameters,
)
from .result import IdentificationResult, ParameterEstimate, SeriesFit, payload_residuals, rms, summary_line

if TYPE_CHECKING:
    import concurrent.futures as cf

    from validation.studies.measurements.format import Measurements

LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")
"""The least-squares losses of `scipy.optimize.least_squares`."""

MAX_HOLDOUT = 0.9
"""[-] largest held-out fraction: at least a tenth of the data stays for the fit."""


def identify(
    start_spec: ArmSpec,
    data: Measurements,
    parameters: Sequence[str | Parameter] | str | None = None,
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
        data: the measurements: static poses (rows without `sample_ids`, or series of one row) and, optionally, step
            responses (series of two or more rows, each at one payload); pressures within the start arm's bounds.
        parameters: names (`parameters.PARAMETERS`, or a group of `parameters.GROUPS`), `Parameter`s, or one
            comma-separated string; default `DEFAULT_PARAMETERS`, plus `DEFAULT_DYNAMIC_PARAMETERS` when the data
            hold step responses.
        holdout_fraction: share of the static poses, and of the step responses, held out to check the identified
            arm, in (0, 0.9].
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
        SoftarmInputError: an unknown parameter, a holdout outside (0, 0.9], an unknown loss, bad data, a dynamic
            parameter without step responses, or fewer fit residuals than parameters.
        SolverNotConvergedError: the FE model of the start arm, or of a Jacobian's perturbed arm, did not converge.
    """
    t0 = time.perf_counter()
    say = log or (lambda _: None)
    series_in_data = bool(data.series_rows())
    if parameters is None:
        parameters = (*DEFAULT_PARAMETERS, *(DEFAULT_DYNAMIC_PARAMETERS if series_in_data else ()))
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
    static_params = tuple(p for p in params if not p.dynamic)
    dynamic_params = tuple(p for p in params if p.dynamic)
    if dynamic_params and not series_in_data:
        raise SoftarmInputError(
            f"{', '.join(p.name for p in dynamic_params)} act on the arm in time only: the data hold no step response "
            "(a sample_id series of two or more rows); give step responses or leave them out of the parameters"
        )
    held_mask = _heldout_mask(data, holdout_fraction, seed)
    series = data.series_rows()
    fit_series = [r for r in series if not held_mask[r[0]]]
    held_series = [r for r in series if held_mask[r[0]]]
    poses = data.static_rows()
    fit_poses, held_poses = poses[~held_mask[poses]], poses[held_mask[poses]]
    n = len(static_params)
    if static_params and 3 * len(fit_poses) <= n:
        raise SoftarmInputError(
            f"{len(fit_poses)} fit samples ({3 * len(fit_poses)} coordinates) cannot determine {n} parameters and the "
            f"noise; give more than {n // 3 + 1} samples to the fit or fit fewer parameters"
        )
    say(
        f"identifying {len(params)} parameters on {len(fit_poses)} fit samples ({len(held_poses)} held out)"
        + (f" and {len(fit_series)} step responses ({len(held_series)} held out)" if dynamic_params else "")
        + f", loss {loss}"
    )
    cfg = _StageConfig(noise, loss, max_nfev, se_threshold, null_ratio, screen, say)
    with make_executor(scheduler, workers) as pool:
        spec, stages = start_spec, []
        if static_params:
            stage = _fit_stage(Evaluator(spec, static_params, Poses(data, fit_poses, settings), pool, noise, say), cfg)
            spec = stage.spec
            stages.append(stage)
        series_fit = None
        if dynamic_params:
            say(f"identifying {len(dynamic_params)} parameters of the arm in time on {len(fit_series)} step responses")
            fit_obs = Series(data, fit_series, settings)
            ev = Evaluator(spec, dynamic_params, fit_obs, pool, noise, say)
            stage = _fit_stage(ev, cfg)
            conditional: dict[str, float] = {}
            if stages and stages[0].final is not None and stage.final is not None:
                stage, conditional = _with_static_uncertainty(stages[0], stage, fit_obs, pool, noise, say)
            spec = stage.spec
            stages.append(stage)
            held_obs = Series(data, held_series, settings)
            held_res = held_obs.measured - held_obs.collect(held_obs.submit(pool, spec))
            series_fit = SeriesFit(
                n_fit=len(fit_series),
                n_heldout=len(held_series),
                fit_rms=stage.fit_rms,
                heldout_rms=rms(held_res[np.isfinite(held_res).all(axis=1)]),
                singular_values=stage.overall.singular_values,
                simulated_s=stage.work,  # the fit and the propagation of the statics' uncertainty
                conditional_std_errors=conditional,
            )
        held_obs_static = Poses(data, held_poses, settings)
        held_tips = held_obs_static.collect(held_obs_static.submit(pool, spec))
    by_name = {e.name: e for stage in stages for e in stage.estimates}
    estimates = tuple(by_name[p.name] for p in params)
    static = next((st for st in stages if not st.dynamic), None)
    held_res = data.tips[held_poses] - held_tips
    ok = np.isfinite(held_res).all(axis=1)
    result = IdentificationResult(
        spec=spec,
        start_spec=start_spec,
        estimates=estimates,
        fit_rms=static.fit_rms if static else float("nan"),
        heldout_rms=rms(held_res[ok]),
        heldout_by_payload=payload_residuals(held_res, data.payloads[held_poses]),
        heldout_residuals=held_res,
        heldout_payloads=np.asarray(data.payloads[held_poses], dtype=float),
        singular_values=static.overall.singular_values if static else np.zeros(0),
        correlation=static.final.correlation if static and static.final else np.zeros((0, 0)),
        correlation_names=static.final.names if static and static.final else (),
        noise=noise,
        loss=loss,
        n_fit=len(fit_poses),
        n_heldout=len(held_poses),
        fe_solves=int(sum(st.work for st in stages if not st.dynamic)) + len(held_poses),
        jacobians=int(sum(st.jacobians for st in stages)),
        wall_s=time.perf_counter() - t0,
        message="; ".join(st.message for st in stages if st.message),
        converged=all(st.converged for st in stages),
        series=series_fit,
    )
    say(f"identified {len(result.identifiable)} of {len(params)} parameters: {summary_line(result)}")
    return result


@dataclass(frozen=True)
class _StageConfig:
    noise: float
    loss: str
    max_nfev: int
    se_threshold: float
    null_ratio: float
    screen: bool
    say: Callable[[str], Any]


@dataclass(frozen=True)
class _Stage:
    """One least-squares stage: its parameters' estimates, the arm it ends at, and its statistics."""

    spec: ArmSpec
    estimates: tuple[ParameterEstimate, ...]
    final: Statistics | None  # of the identified parameters at the optimum (None: none identifiable)
    overall: Statistics  # of every parameter of the stage, at the optimum
    fit_rms: float  # [m]
    work: float  # FE solves (static) or simulated seconds (dynamic)
    jacobians: int
    message: str
    converged: bool
    dynamic: bool
    identified: tuple[Parameter, ...]  # the parameters of `final`, in its order
    tips: np.ndarray  # FE tips of the observations at the optimum, (N, 3) [m]
    jacobian: np.ndarray | None  # d residual / dx of `identified` at the optimum, (m, k) [m per unit of x]


def _with_static_uncertainty(
    static: _Stage, dynamic: _Stage, series: Series, pool: cf.Executor, noise: float, say: Callable[[str], Any]
) -> tuple[_Stage, dict[str, float]]:
    """The dynamic stage with standard errors that include the identified statics' uncertainty, and the conditional
    ones it had (name -> [unit]).

    The dynamic optimum x_d* moves with the statics x_s as dx_d*/dx_s = -(J_dd^T J_dd)^-1 J_dd^T J_ds (the
    linearised least squares of the series, J_ds = d series residual / dx_s at the identified arm), so to first
    order cov(x_d) = cov(x_d | x_s) + S cov(x_s) S^T with S = dx_d*/dx_s. J_ds costs one replay of the fitted
    series per identified static parameter.
    """
    assert static.final is not None and dynamic.final is not None and dynamic.jacobian is not None
    say(f"  propagating the uncertainty of {len(static.identified)} identified static parameters into the dynamics")
    ev = Evaluator(dynamic.spec, static.identified, series, pool, noise, say)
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


def _fit_stage(ev: Evaluator, cfg: _StageConfig) -> _Stage:
    """Screen, fit, and refit without the parameters found unidentifiable at the optimum (module docstring)."""
    params, say, noise = ev.params, cfg.say, cfg.noise
    n = len(params)
    reasons: dict[str, str] = {}
    x = np.zeros(n)
    active = list(range(n))
    if cfg.screen:
        x0 = ev.start_x(x, active)
        keep, removed = select(
            ev.jacobian(x0, active), ev.residual(x0), params, ev.values(x0), cfg.se_threshold, cfg.null_ratio, noise**2
        )
        why = f" (predicted at the start arm for {to_mm(noise):g} mm noise)"
        active = _drop(active, keep, removed, reasons, say, why)
    final: Statistics | None = None
    message, converged = "", True
    while active:
        x, message, converged = ev.fit(x, active, cfg.loss, cfg.max_nfev)
        jac, resid = ev.jacobian(x, active), ev.residual(x)
        fitted = [params[i] for i in active]
        keep, removed = select(jac, resid, fitted, ev.values(x)[active], cfg.se_threshold, cfg.null_ratio)
        if not removed:
            final = statistics(jac, resid, [p.name for p in fitted])
            break
        x[[i for k, i in enumerate(active) if k not in keep]] = 0.0
        active = _drop(active, keep, removed, reasons, say, "")
        if active:
            say(f"refitting the {len(active)} identifiable parameters")
    overall = statistics(ev.jacobian(x, range(n)), ev.residual(x), [p.name for p in params])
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
    return _Stage(
        spec=ev.spec(x),
        estimates=estimates,
        final=final,
        overall=overall,
        fit_rms=rms(ev.residual(x).reshape(-1, 3)),
        work=ev.work,
        jacobians=ev.jacobians,
        message=message,
        converged=converged,
        dynamic=isinstance(ev.obs, Series),
        identified=tuple(params[i] for i in active) if final is not None else (),
        tips=ev.tips([x])[0],
        jacobian=ev.jacobian(x, active) if final is not None else None,
    )


def _heldout_mask(data: Measurements, fraction: float, seed: int) -> np.ndarray:
    """(N,) bool: the held-out rows; the static poses (rows without ids, series of one row) and the step responses
    are each split with `Measurements.split`'s rule, so each kind keeps its share in the fit."""
    held = np.zeros(len(data), dtype=bool)
    multi = np.zeros(len(data), dtype=bool)
    for r in data.series_rows():
        multi[r] = True
    for rows in (np.flatnonzero(~multi), np.flatnonzero(multi)):
        if len(rows):
            held[rows] = data.subset(rows).heldout_mask(fraction, seed)
    return held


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
    """Refuse measurements the FE model cannot be fitted to, naming the sample and the value."""
    p = np.asarray(data.pressures, dtype=float)
    spec.validate_pressures(p)
    validate_payload(np.asarray(data.payloads, dtype=float), len(p))
    tips = np.asarray(data.tips, dtype=float)
    bad = np.flatnonzero(~np.isfinite(tips).all(axis=1))
    if len(bad):
        raise SoftarmInputError(f"measured tip of sample {bad[0]} is not finite ({tips[bad[0]]} m)")
    for rows in data.series_rows():
        m = data.payloads[rows]
        if not np.all(m == m[0]):
            assert data.sample_ids is not None
            raise SoftarmInputError(
                f"step response sample_id {int(data.sample_ids[rows[0]])} changes its payload from {to_g(m[0]):g} g "
                f"to {to_g(m[np.argmax(m != m[0])]):g} g; a series is one experiment at one payload"
            )


__all__ = ["FD_STEP", "LOSSES", "MAX_HOLDOUT", "PENALTY", "ROBUST_SCALE", "identify"]
