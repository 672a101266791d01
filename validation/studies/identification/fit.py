"""`identify`: the FE ground truth's physical parameters fitted to measured tips by nonlinear least squares.

The residual is r(x) = (tips_measured - tips_FE(x)) / noise over the fit split, stacked (3 N numbers), in the
dimensionless variables x of `parameters.Parameter` (0 at the start arm). `scipy.optimize.least_squares` (dogbox:
rectangular trust regions within the parameters' bounds) minimises it with our own Jacobian: forward differences in x
with step `Parameter.fd_step` (`FD_STEP` for the statics), whose FE evaluations (one task per parameter vector: a fresh
FE model solving every fit sample, warm-started along `fidelity_levels.fem.warm_start_order`, so that a task's tips
depend on its spec alone) run in parallel on `fidelity_levels.sweep.make_executor`. The trial point least_squares
evaluated last is kept, so a Jacobian at an accepted point costs n tasks, not n + 1. A fit stops at the first point
whose Gauss-Newton step is below `identifiability.STEP_SE` standard errors in every parameter (`Evaluator.fit`).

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

`IdentifyConfig` holds what is fitted and how it is judged; `identify` runs the stages in order (the static least
squares with its identifiability analysis and refits, `stages.fit_stage`; the dynamic stage; the propagation of the
statics' uncertainty into it, `stages.propagate_static_uncertainty`; the held-out checks) and assembles the result.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fidelity_levels.fem import FESettings
from fidelity_levels.sweep import make_executor
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import ArmSpec, validate_payload
from validation.units import to_g, to_mm

from .evaluator import PENALTY, ROBUST_SCALE, Evaluator, Poses, Series
from .identifiability import NULL_RATIO, SE_THRESHOLD
from .parameters import (
    DEFAULT_DYNAMIC_PARAMETERS,
    DEFAULT_PARAMETERS,
    FD_STEP,
    Parameter,
    resolve_parameters,
)
from .result import IdentificationResult, SeriesFit, payload_residuals, rms, summary_line
from .stages import Stage, StageOptions, fit_stage, propagate_static_uncertainty

if TYPE_CHECKING:
    import concurrent.futures as cf

    from validation.studies.measurements.format import Measurements

LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")
"""The least-squares losses of `scipy.optimize.least_squares`."""

MAX_HOLDOUT = 0.9
"""[-] largest held-out fraction: at least a tenth of the data stays for the fit."""


@dataclass(frozen=True)
class IdentifyConfig:
    """What `identify` fits and how it judges the fit; the defaults are `softarm identify`'s.

    Variants are built with `dataclasses.replace(IdentifyConfig(), ...)`; the values are checked by `identify`.
    """

    parameters: tuple[str | Parameter, ...] | str | None = None  # [-] names, `Parameter`s, or "a,b,..."
    """The parameters to fit: names (`parameters.PARAMETERS`, or a group of `parameters.GROUPS`), `Parameter`s, or
    one comma-separated string; None: `DEFAULT_PARAMETERS`, plus `DEFAULT_DYNAMIC_PARAMETERS` when the data hold step
    responses."""

    holdout_fraction: float = 0.2  # [-] in (0, MAX_HOLDOUT]
    """Share of the static poses, and of the step responses, held out to check the identified arm."""

    seed: int = 0  # [-]
    """Seed of the fit / held-out split (`Measurements.split`)."""

    loss: str = "linear"  # [-] one of LOSSES
    """"linear" (least squares) or a robust loss of `scipy.optimize.least_squares` ("soft_l1", ...)."""

    noise: float | None = None  # [m] per coordinate; None: the start arm's sensing.noise
    """Residual scale, the measurement noise per coordinate. It does not move a "linear" fit; for a robust loss it sets
    where outliers start (`ROBUST_SCALE`), and it sets the identifiability screen before the fit."""

    settings: FESettings | None = None  # [-] None: FESettings()
    """FE settings of every solve and replay."""

    max_nfev: int = 30  # [-] residual evaluations
    """Residual evaluations per least-squares fit (each accepted step also costs a Jacobian)."""

    se_threshold: float = SE_THRESHOLD  # [-] standard error in units of the plausible deviation
    """`identifiability.SE_THRESHOLD`: the standard error above which a parameter is unidentifiable."""

    null_ratio: float = NULL_RATIO  # [-] relative singular value
    """`identifiability.NULL_RATIO`: the relative singular value below which a direction is null."""

    screen: bool = True  # [-]
    """First leave out the parameters that the start arm's Jacobian, with the declared `noise`, already shows
    unidentifiable (module docstring)."""


@dataclass(frozen=True)
class _Plan:
    """The checked inputs of an identification: the parameters, the noise and the fit / held-out split."""

    params: tuple[Parameter, ...]  # every fitted parameter, in the order given
    static_params: tuple[Parameter, ...]  # those the statics see (first stage)
    dynamic_params: tuple[Parameter, ...]  # those of the arm in time (second stage)
    noise: float  # [m] residual scale per coordinate
    fit_poses: np.ndarray  # (N_fit,) row indices of the fitted static poses
    held_poses: np.ndarray  # (N_held,) row indices of the held-out static poses
    fit_series: list[np.ndarray]  # row indices of each fitted step response
    held_series: list[np.ndarray]  # row indices of each held-out step response


def identify(
    start_spec: ArmSpec,
    data: Measurements,
    config: IdentifyConfig | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    log: Callable[[str], object] | None = None,
) -> IdentificationResult:
    """Fit the FE model's parameters to measured tips and report how well the data determine each.

    Args:
        start_spec: the arm description to start from (the lab's TOML); parameters not fitted keep its values.
        data: the measurements: static poses (rows without `sample_ids`, or series of one row) and, optionally, step
            responses (series of two or more rows, each at one payload); pressures within the start arm's bounds.
        config: what is fitted and how (default `IdentifyConfig()`).
        workers: local FE worker processes (default one per core; 1 runs in this process).
        scheduler: Dask scheduler address, or None for the local pool.
        log: called with a line of progress per Jacobian.

    Returns:
        `IdentificationResult`.

    Raises:
        SoftarmInputError: an unknown parameter, a holdout outside (0, 0.9], an unknown loss, bad data, a dynamic
            parameter without step responses, or fewer fit residuals than parameters.
        SolverNotConvergedError: the FE model of the start arm, or of a Jacobian's perturbed arm, did not converge.
    """
    t0 = time.perf_counter()
    static: Stage | None
    dynamic: Stage | None
    config = config or IdentifyConfig()
    say = log or (lambda _: None)
    plan = _plan(start_spec, data, config)
    fit, held = len(plan.fit_poses), len(plan.held_poses)
    steps = (
        f" and {len(plan.fit_series)} step responses ({len(plan.held_series)} held out)" if plan.dynamic_params else ""
    )
    say(f"identifying {len(plan.params)} parameters on {fit} fit samples ({held} held out){steps}, loss {config.loss}")
    options = StageOptions(
        plan.noise, config.loss, config.max_nfev, config.se_threshold, config.null_ratio, config.screen
    )
    settings = config.settings
    spec, static, dynamic = start_spec, None, None
    series_fit: SeriesFit | None = None
    with make_executor(scheduler, workers) as pool:
        if plan.static_params:
            static = _static_stage(spec, data, plan, options, settings, pool, say)
            spec = static.spec
        if plan.dynamic_params:
            dynamic, series_fit = _dynamic_stage(spec, data, plan, static, options, settings, pool, say)
            spec = dynamic.spec
        held_obs = Poses(data, plan.held_poses, settings)
        held_tips = held_obs.collect(held_obs.submit(pool, spec))
    stages = [st for st in (static, dynamic) if st is not None]
    result = _result(start_spec, spec, data, plan, config.loss, stages, series_fit, held_tips, time.perf_counter() - t0)
    say(f"identified {len(result.identifiable)} of {len(plan.params)} parameters: {summary_line(result)}")
    return result


def _plan(start_spec: ArmSpec, data: Measurements, config: IdentifyConfig) -> _Plan:
    """Check the configuration and the data against the start arm, and split the data into fit and held-out."""
    series_in_data = bool(data.series_rows())
    parameters = config.parameters
    if parameters is None:
        parameters = (*DEFAULT_PARAMETERS, *(DEFAULT_DYNAMIC_PARAMETERS if series_in_data else ()))
    params = resolve_parameters(parameters)
    if config.loss not in LOSSES:
        raise SoftarmInputError(f"loss {config.loss!r} is not one of {', '.join(LOSSES)}")
    holdout = config.holdout_fraction
    if not (isinstance(holdout, int | float) and 0.0 < holdout <= MAX_HOLDOUT):
        raise SoftarmInputError(f"holdout fraction {holdout!r} must be in (0, {MAX_HOLDOUT:g}]")
    noise = float(start_spec.sensing.noise if config.noise is None else config.noise)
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
    held_mask = _heldout_mask(data, holdout, config.seed)
    series = data.series_rows()
    poses = data.static_rows()
    fit_poses, held_poses = poses[~held_mask[poses]], poses[held_mask[poses]]
    n = len(static_params)
    if static_params and 3 * len(fit_poses) <= n:
        raise SoftarmInputError(
            f"{len(fit_poses)} fit samples ({3 * len(fit_poses)} coordinates) cannot determine {n} parameters and the "
            f"noise; give more than {n // 3 + 1} samples to the fit or fit fewer parameters"
        )
    return _Plan(
        params=params,
        static_params=static_params,
        dynamic_params=dynamic_params,
        noise=noise,
        fit_poses=fit_poses,
        held_poses=held_poses,
        fit_series=[r for r in series if not held_mask[r[0]]],
        held_series=[r for r in series if held_mask[r[0]]],
    )


def _static_stage(
    spec: ArmSpec,
    data: Measurements,
    plan: _Plan,
    options: StageOptions,
    settings: FESettings | None,
    pool: cf.Executor,
    say: Callable[[str], object],
) -> Stage:
    """The static least squares on the fitted static poses, with its identifiability analysis and refits."""
    obs = Poses(data, plan.fit_poses, settings)
    return fit_stage(Evaluator(spec, plan.static_params, obs, pool, plan.noise, say), options)


def _dynamic_stage(
    spec: ArmSpec,
    data: Measurements,
    plan: _Plan,
    static: Stage | None,
    options: StageOptions,
    settings: FESettings | None,
    pool: cf.Executor,
    say: Callable[[str], object],
) -> tuple[Stage, SeriesFit]:
    """The parameters of the arm in time fitted to the step responses on the identified statics `spec`, their
    standard errors widened by the statics' uncertainty (where both stages identified something), and the held-out
    responses' residuals."""
    say(
        f"identifying {len(plan.dynamic_params)} parameters of the arm in time on {len(plan.fit_series)} step responses"
    )
    fit_obs = Series(data, plan.fit_series, settings)
    stage = fit_stage(Evaluator(spec, plan.dynamic_params, fit_obs, pool, plan.noise, say), options)
    conditional: dict[str, float] = {}
    if static is not None and static.final is not None and stage.final is not None:
        stage, conditional = propagate_static_uncertainty(static, stage, fit_obs, pool, plan.noise, say)
    held_obs = Series(data, plan.held_series, settings)
    held_res = held_obs.measured - held_obs.collect(held_obs.submit(pool, stage.spec))
    series_fit = SeriesFit(
        n_fit=len(plan.fit_series),
        n_heldout=len(plan.held_series),
        fit_rms=stage.fit_rms,
        heldout_rms=rms(held_res[np.isfinite(held_res).all(axis=1)]),
        singular_values=stage.overall.singular_values,
        simulated_s=stage.work,  # the fit and the propagation of the statics' uncertainty
        conditional_std_errors=conditional,
    )
    return stage, series_fit


def _result(
    start_spec: ArmSpec,
    spec: ArmSpec,
    data: Measurements,
    plan: _Plan,
    loss: str,
    stages: list[Stage],
    series_fit: SeriesFit | None,
    held_tips: np.ndarray,
    wall_s: float,
) -> IdentificationResult:
    """The `IdentificationResult` of the stages (static first), with the held-out static poses' FE tips (N, 3) [m]."""
    by_name = {e.name: e for stage in stages for e in stage.estimates}
    static = next((st for st in stages if not st.dynamic), None)
    held_res = data.tips[plan.held_poses] - held_tips
    ok = np.isfinite(held_res).all(axis=1)
    return IdentificationResult(
        spec=spec,
        start_spec=start_spec,
        estimates=tuple(by_name[p.name] for p in plan.params),
        fit_rms=static.fit_rms if static else float("nan"),
        heldout_rms=rms(held_res[ok]),
        heldout_by_payload=payload_residuals(held_res, data.payloads[plan.held_poses]),
        heldout_residuals=held_res,
        heldout_payloads=np.asarray(data.payloads[plan.held_poses], dtype=float),
        singular_values=static.overall.singular_values if static else np.zeros(0),
        correlation=static.final.correlation if static and static.final else np.zeros((0, 0)),
        correlation_names=static.final.names if static and static.final else (),
        noise=plan.noise,
        loss=loss,
        n_fit=len(plan.fit_poses),
        n_heldout=len(plan.held_poses),
        fe_solves=int(sum(st.work for st in stages if not st.dynamic)) + len(plan.held_poses),
        jacobians=int(sum(st.jacobians for st in stages)),
        wall_s=wall_s,
        message="; ".join(st.message for st in stages if st.message),
        converged=all(st.converged for st in stages),
        series=series_fit,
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


__all__ = ["FD_STEP", "LOSSES", "MAX_HOLDOUT", "PENALTY", "ROBUST_SCALE", "IdentifyConfig", "identify"]
