"""Calibrating the dynamic reduced model on FE transients and eigen-analyses, and scoring it on held-out transients.

1. FE (on any `concurrent.futures` executor, `fidelity_levels.sweep.make_executor`): the training and held-out
   transients of `ReducedTimeFitConfig` (every effect but sensing), and eigen-analyses at Sobol poses plus the
   training transients' start and end poses.
2. The eigen regression (`ModalLaw.fit_eigen`), then L-BFGS on the law's transient parameters (frequency shifts and
   damping times) through the differentiable batched model, minimising the mean squared tip error of the training
   transients at the control instants.
3. The score: tip-trajectory MAE over time (the N + 1 control instants from rest) on the held-out transients, per
   payload, for the model and for the quasi-static reduced model (inertia off) as the baseline.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from softarm_fem.spec import NUM_CHAMBERS, ArmSpec

from ..reduced import ReducedModel
from .config import ReducedTimeFitConfig
from .model import ReducedTimeModel
from .modes import ModalLaw, bending_matrix
from .transients import (
    TRANSIENT_EFFECTS,
    Transient,
    design_transients,
    run_tasks,
    simulate_transient,
    sobol,
    solve_eigen,
)


@dataclass(frozen=True)
class TransientData:
    """FE transients with their tips: starts (B, 6) [Pa], commands (B, N, 6) [Pa], payload (B,) [kg], kinds (B,),
    tips (N + 1, B, 3) [m] at the control instants from rest, the FE wall time [s], and the transients' names (B,)
    and effective pressures (N + 1, B, 6) [Pa] where recorded."""

    starts: np.ndarray
    commands: np.ndarray
    payload: np.ndarray
    kinds: tuple[str, ...]
    tips: np.ndarray
    fe_seconds: float
    names: tuple[str, ...] = ()
    effective: np.ndarray | None = None

    @classmethod
    def from_runs(cls, transients: list[Transient], runs: list[dict[str, np.ndarray]]) -> TransientData:
        return cls(
            starts=np.stack([t.start for t in transients]),
            commands=np.stack([t.commands for t in transients]),
            payload=np.array([t.payload for t in transients]),
            kinds=tuple(t.kind for t in transients),
            tips=np.stack([r["tip"] for r in runs], 1),
            fe_seconds=float(sum(float(r["seconds"][0]) for r in runs)),
            names=tuple(t.name for t in transients),
            effective=np.stack([r["effective"] for r in runs], 1),
        )


@dataclass(frozen=True)
class ReducedTimeReport:
    """What the calibration measured (errors in m, SI inside; mm and g only where printed)."""

    heldout_mae: dict[float, float]  # payload [kg] -> tip-trajectory MAE over time [m]
    heldout_max: float  # [m] largest tip error at any held-out instant
    quasi_static_mae: dict[float, float]  # payload [kg] -> MAE of the quasi-static reduced model (inertia off) [m]
    train_mae: float  # [m] on the training transients after the fit
    eigen_fit_error: float  # [-] mean relative error of the eigenfrequency regression on its samples
    fe_transients: int  # [-] training + held-out transients simulated
    eigen_poses: int  # [-] FE eigen-analyses
    fe_seconds: float  # [s] wall time of the FE work (transients and eigen-analyses)
    fit_seconds: float  # [s]
    law: dict[str, Any] = field(default_factory=dict)  # the fitted modal law, as stored


def run_fe(
    spec: ArmSpec, config: ReducedTimeFitConfig, executor: Executor, log: Callable[[str], None] | None = None
) -> tuple[TransientData, TransientData, np.ndarray, np.ndarray, np.ndarray]:
    """The FE work of a calibration: (train, held-out, eigen pressures (n, 6), eigen payloads (n,), eigen
    frequencies (n, 2) [Hz])."""
    period = spec.control.period if config.model.control_period is None else config.model.control_period
    train = design_transients(spec, config.train, period)
    held = design_transients(spec, config.holdout, period)
    lower, upper = spec.pressure_bounds
    u = sobol(NUM_CHAMBERS + 1, config.eigen_poses, config.seed + 100)
    lo, hi = config.train.payload_range
    eig_p = np.concatenate(
        [lower + u[:, :6] * (upper - lower), [t.start for t in train], [t.commands[-1] for t in train]]
    )
    eig_m = np.concatenate([lo + u[:, 6] * (hi - lo), [t.payload for t in train], [t.payload for t in train]])
    t0 = time.perf_counter()
    step = config.eigen_per_task
    if log:
        log(f"FE: {len(train)} training and {len(held)} held-out transients, {len(eig_p)} eigen-analyses")
    # submit everything before waiting, so the pool never idles between the three kinds of task
    futures_t = [executor.submit(simulate_transient, spec, t) for t in train]
    futures_h = [executor.submit(simulate_transient, spec, t) for t in held]
    chunks = [(spec, eig_p[i : i + step], eig_m[i : i + step]) for i in range(0, len(eig_p), step)]
    eig = np.concatenate(run_tasks(executor, solve_eigen, chunks, log))
    runs_t = [f.result() for f in futures_t]
    runs_h = [f.result() for f in futures_h]
    wall = time.perf_counter() - t0
    tr, ho = TransientData.from_runs(train, runs_t), TransientData.from_runs(held, runs_h)
    return dataclasses.replace(tr, fe_seconds=wall), ho, eig_p, eig_m, eig


def rollout(model: ReducedTimeModel, data: TransientData, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """True tips (N + 1, B, 3) [m] of `model` (its effects as configured) along the transients of `data`."""
    start = torch.as_tensor(data.starts, dtype=dtype)
    commands = torch.as_tensor(data.commands, dtype=dtype)
    model.reset(start, torch.as_tensor(data.payload, dtype=dtype))
    tips = [model.tip]
    for k in range(commands.shape[1]):
        tips.append(model.step(commands[:, k])[1])
    return torch.stack(tips)


def trajectory_errors(pred: np.ndarray, data: TransientData) -> dict[float, float]:
    """Tip-trajectory MAE over time [m] per payload [kg] of predicted tips (N + 1, B, 3)."""
    err = np.linalg.norm(pred - data.tips, axis=-1)  # (N + 1, B)
    levels = sorted({round(float(m), 9) for m in data.payload})
    return {m: float(err[:, np.isclose(data.payload, m)].mean()) for m in levels}


def fit_law(
    static: ReducedModel,
    train: TransientData,
    eig_p: np.ndarray,
    eig_m: np.ndarray,
    eig: np.ndarray,
    config: ReducedTimeFitConfig,
    log: Callable[[str], None] | None = None,
) -> tuple[ReducedTimeModel, float, float]:
    """Fit the modal law: eigen regression, then L-BFGS on the training transients.

    Returns:
        (model with the configured effects, eigen regression's mean relative error [-], training MAE [m]).
    """
    spec = static.spec
    scale = float(np.max(spec.pressure_bounds[1]))
    law = ModalLaw(scale, config.modes)
    bmat = bending_matrix(spec).numpy()
    rel = law.fit_eigen(eig_p @ bmat.T, eig_m, eig)
    fit_cfg = dataclasses.replace(config.model, effects=TRANSIENT_EFFECTS)
    model = ReducedTimeModel(static, law, fit_cfg)
    target = torch.as_tensor(train.tips)
    params = law.fitted()
    opt = torch.optim.LBFGS(params, max_iter=max(config.iterations, 1), line_search_fn="strong_wolfe")

    def loss_fn() -> torch.Tensor:
        opt.zero_grad()
        # [mm^2]: a well-scaled objective for L-BFGS's tolerances
        loss = ((rollout(model, train) - target) ** 2).sum(-1).mean() * 1e6
        loss.backward()
        return loss

    # gradients only for the law: the static model is frozen during the fit (and given back as it came)
    frozen = [(p, p.requires_grad) for p in static.parameters()]
    try:
        for p, _ in frozen:
            p.requires_grad_(False)
        if config.iterations > 0:
            opt.step(loss_fn)
    finally:
        for p, flag in frozen:
            p.requires_grad_(flag)
    with torch.no_grad():
        pred = rollout(model, train).numpy()
    train_mae = float(np.linalg.norm(pred - train.tips, axis=-1).mean())
    if log:
        log(
            f"modal law: eigen regression {100 * float(np.abs(rel).mean()):.2f} % mean error; training transients "
            f"{1e3 * train_mae:.2f} mm MAE"
        )
    return ReducedTimeModel(static, law, config.model), float(np.abs(rel).mean()), train_mae


def fit_reduced_time(
    spec: ArmSpec,
    static: ReducedModel,
    config: ReducedTimeFitConfig | None = None,
    *,
    executor: Executor | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    log: Callable[[str], None] | None = None,
    threads: int | None = 1,
) -> tuple[ReducedTimeModel, ReducedTimeReport, dict[str, TransientData]]:
    """Calibrate the dynamic reduced model on FE transients of the arm `spec` about the static model `static`.

    Args:
        spec: the arm (must be the static model's).
        static: the calibrated static reduced model.
        config: designs and fit.
        executor: where the FE tasks run; None builds `make_executor(scheduler, workers)`.
        scheduler, workers: as `fidelity_levels.sweep.make_executor`.
        log: progress messages.
        threads: torch threads during the fit (None: leave torch's setting).

    Returns:
        (model, report, {"train": ..., "holdout": ...} FE data).

    Raises:
        ValueError: the static model is for another arm.
    """
    from ..reduced import torch_threads
    from ..sweep import make_executor

    cfg = config or ReducedTimeFitConfig()
    if static.spec.spec_hash != spec.spec_hash:
        raise ValueError(f"the static reduced model is for arm {static.spec.name!r}, not {spec.name!r}")
    if executor is None:
        with make_executor(scheduler, workers) as ex:
            fe = run_fe(spec, cfg, ex, log)
    else:
        fe = run_fe(spec, cfg, executor, log)
    train, held, eig_p, eig_m, eig = fe
    t0 = time.perf_counter()
    with torch_threads(threads):
        model, eig_err, train_mae = fit_law(static, train, eig_p, eig_m, eig, cfg, log)
        with torch.no_grad():
            scored = dataclasses.replace(model.config, effects=TRANSIENT_EFFECTS)
            pred = rollout(ReducedTimeModel(static, model.law, scored), held).numpy()
            quasi = rollout(
                ReducedTimeModel(
                    static,
                    model.law,
                    dataclasses.replace(scored, effects=dataclasses.replace(TRANSIENT_EFFECTS, inertia=False)),
                ),
                held,
            ).numpy()
    fit_seconds = time.perf_counter() - t0
    err = np.linalg.norm(pred - held.tips, axis=-1)
    report = ReducedTimeReport(
        heldout_mae=trajectory_errors(pred, held),
        heldout_max=float(err.max()) if err.size else math.nan,
        quasi_static_mae=trajectory_errors(quasi, held),
        train_mae=train_mae,
        eigen_fit_error=eig_err,
        fe_transients=len(train.payload) + len(held.payload),
        eigen_poses=len(eig_m),
        fe_seconds=train.fe_seconds,
        fit_seconds=fit_seconds,
        law=model.law.to_dict(),
    )
    return model, report, {"train": train, "holdout": held}


__all__ = [
    "ReducedTimeReport",
    "TransientData",
    "fit_law",
    "fit_reduced_time",
    "rollout",
    "run_fe",
    "trajectory_errors",
]
