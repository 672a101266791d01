"""`softarm bench` entry of the model-predictive controller: wall time per control decision on one core.

The MPC (`controllers.mpc.ModelPredictiveController`, horizon 1 s at the arm's control period) tracks the moving
circle (one 10 s lap, as `softarm evaluate --time` runs it) with the dynamic reduced model itself as the plant: reset
at rest at the reduced model's IK of the first target with 200 g, stepped with the MPC's commands, the measured
(noisy, late) tip fed back. The linear arm is identified once at that start and used by both runs: the Gauss-Newton
continuation IK per new target (`LevelInverse(..., continuation=True)`, as the evaluation in time runs the MPC) and
the full bounded IK (`LevelInverse`).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from controllers.inverse import InverseModel, LevelInverse
from controllers.linear_model import LinearArm, identify_linear_arm
from controllers.mpc import ModelPredictiveController, MPCConfig
from controllers.protocol import ControllerStart, Observation, preview_window
from fidelity_levels import PCCModel
from fidelity_levels.reduced import ReducedModel
from fidelity_levels.reduced_time import ModalLaw, ReducedTimeConfig, ReducedTimeModel
from softarm_fem.spec import ArmSpec, default_arm
from validation.defaults import REDUCED_TIME_ARTIFACT
from validation.studies.evaluation.in_time.models import reduced_time_model
from validation.studies.evaluation.in_time.run import FINE_POINTS, moving_targets
from validation.trajectories import resolve_trajectory

DEFAULT_REDUCED_TIME = REDUCED_TIME_ARTIFACT
"""Where `softarm calibrate` writes the dynamic reduced model by default (override: SOFTARM_REDUCED_TIME)."""

PAYLOAD = 0.2  # [kg] the payload the arm carries and the MPC is told
HORIZON = 1.0  # [s] the MPC's prediction horizon
LAP_TIME = 10.0  # [s] one lap of the circle (the evaluation's moving task)
DECISIONS = 100  # [-] control decisions timed per run (one lap at 10 Hz)
QUICK_DECISIONS = 20  # [-] the same in quick mode


@dataclass(frozen=True)
class LoopRun:
    """One closed-loop run of the MPC on the dynamic reduced model.

    Attributes:
        decide_ms: wall time of each decision. Shape: (K,) [ms].
        solve_ms: OSQP's solve time of each decision. Shape: (K,) [ms].
        tracking_mae_mm: mean distance of the true tip from the target at the end of each period [mm].
        fallbacks: decisions that fell back to the feedforward [-].
    """

    decide_ms: np.ndarray
    solve_ms: np.ndarray
    tracking_mae_mm: float
    fallbacks: int


def bench_model(spec: ArmSpec) -> tuple[ReducedTimeModel, bool]:
    """The calibrated dynamic reduced model (float64, at the arm's control period) if an artifact is found at
    ``softarm-out/calibrate/reduced_time`` or ``$SOFTARM_REDUCED_TIME``, else a model built here (the nominal static
    map of a fresh `ReducedModel` and a nominal two-mode `ModalLaw`); and whether it is the calibrated one."""
    path = Path(os.environ.get("SOFTARM_REDUCED_TIME", DEFAULT_REDUCED_TIME))
    period = float(spec.control.period)
    if (path / "metadata.json").is_file():
        return reduced_time_model(path, spec, period), True
    static = ReducedModel(spec).double()
    law = ModalLaw(float(spec.pressure_bounds[1].max()), modes=2).double()
    return ReducedTimeModel(static, law, ReducedTimeConfig(control_period=period)), False


def circle_reference(period: float, decisions: int, preview: int) -> np.ndarray:
    """The moving circle's targets at t_0 .. t_{decisions + preview} (10 s lap, uniform in arc length), as the
    evaluation's moving task builds them. Shape: (decisions + preview + 1, 3) [m]."""
    fine = resolve_trajectory("circle").resampled(FINE_POINTS)
    return moving_targets(fine, np.arange(decisions + preview + 1) * period / LAP_TIME)


def run_loop(
    model: ReducedTimeModel,
    linear: LinearArm,
    inverse: InverseModel,
    targets: np.ndarray,
    priors: np.ndarray,
    start: np.ndarray,
    decisions: int,
) -> LoopRun:
    """Close the loop of a fresh MPC on `model` for `decisions` periods.

    Args:
        model: the plant (its state is replaced: it is reset here).
        linear: the MPC's linear arm (its period is the loop's).
        inverse: the MPC's reference IK.
        targets: the reference per control instant, covering the last decision's preview. Shape: (K, 3) [m].
        priors: PCC IK of each target at zero payload (the observation's prior). Shape: (K, 6) [Pa].
        start: the rest pressures. Shape: (6,) [Pa].
        decisions: control decisions [-].
    """
    mpc = ModelPredictiveController("mpc", model.spec, None, linear, MPCConfig(horizon=HORIZON), inverse=inverse)
    mpc.reset(ControllerStart(linear.period, decisions, start, PAYLOAD))
    with torch.no_grad():  # the plant needs no graph (the MPC's IK builds its own)
        measured = model.reset(torch.as_tensor(start[None]), torch.tensor([PAYLOAD], dtype=torch.float64))
    commands = [start]
    decide_ms, solve_total, errors = [], [], []
    for k in range(decisions):
        obs = Observation(
            step=k,
            time=k * linear.period,
            measured=measured[0].double().numpy(),
            preview=preview_window(targets, k, mpc.preview),
            payload=PAYLOAD,
            commands=np.array(commands),
            prior=priors[k],
        )
        t0 = time.perf_counter()
        u = mpc.decide(obs)
        decide_ms.append((time.perf_counter() - t0) * 1e3)
        stats = mpc.stats()  # the running mean of the solve times: their running sum gives each decision's
        solve_total.append(float(stats["solve_ms_mean"]) * int(stats["decisions"]))
        commands.append(u)
        with torch.no_grad():
            measured, true = model.step(torch.as_tensor(u[None], dtype=measured.dtype))
        errors.append(float(np.linalg.norm(true[0].double().numpy() - targets[k + 1])))
    return LoopRun(
        decide_ms=np.asarray(decide_ms),
        solve_ms=np.diff(np.concatenate([[0.0], solve_total])),
        tracking_mae_mm=float(np.mean(errors)) * 1e3,
        fallbacks=int(mpc.fallbacks),
    )


def bench_mpc(quick: bool) -> dict[str, float]:
    """`mpc_decide_ms`: median wall time per decision of the MPC as the evaluation in time runs it (the Gauss-Newton
    continuation IK of each new preview target, `LevelInverse(..., continuation=True)`) past the first (which sets
    OSQP up) [ms], on one torch thread, tracking the moving circle with 200 g at the arm's control period, horizon
    1 s, on the dynamic reduced model as the plant (100 decisions, one lap; quick: 20); `mpc_decide_ms_max` the
    slowest of them; `mpc_solve_ms` their median OSQP solve; `mpc_decide_ms_full_ik` the median with the full
    bounded IK of every new target instead (`LevelInverse(...)`, a one-off solve's default); `mpc_tracking_mae_mm`
    the evaluation's run's mean tip error (information, not a benchmark of the controller's quality: the plant is
    the controller's own model); `mpc_model_is_calibrated` whether the model is the calibrated artifact (1) or the
    nominal one built here (0).
    """
    spec = default_arm()
    decisions = QUICK_DECISIONS if quick else DECISIONS
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        model, calibrated = bench_model(spec)
        period = float(model.control_period)
        preview = math.ceil(HORIZON / period - 1e-9)
        targets = circle_reference(period, decisions, preview)
        pcc = PCCModel(spec)
        priors = np.asarray(pcc.inverse(targets, np.zeros(len(targets))).pressures, dtype=float)
        full = LevelInverse(model.static)
        start = full.solve(targets[:1], PAYLOAD)[0]
        linear = identify_linear_arm(model, start, PAYLOAD)
        evaluated, full_ik = (
            run_loop(model, linear, inverse, targets, priors, start, decisions)
            for inverse in (LevelInverse(model.static, continuation=True), full)
        )
    finally:  # the caller's thread count, also when a run fails
        torch.set_num_threads(threads)
    return {
        "mpc_decide_ms": float(np.median(evaluated.decide_ms[1:])),
        "mpc_decide_ms_max": float(np.max(evaluated.decide_ms[1:])),
        "mpc_solve_ms": float(np.median(evaluated.solve_ms[1:])),
        "mpc_decide_ms_full_ik": float(np.median(full_ik.decide_ms[1:])),
        "mpc_tracking_mae_mm": evaluated.tracking_mae_mm,
        "mpc_model_is_calibrated": float(calibrated),
    }


__all__ = [
    "DEFAULT_REDUCED_TIME",
    "LoopRun",
    "bench_mpc",
    "bench_model",
    "circle_reference",
    "run_loop",
]
