"""The error by cause of the dynamic reduced model (`validation.studies.calibration.model_score`): each part of the
model beside the FE's own value of it, and the held-out MAE once that part is the FE's.

- the effective pressures (actuation and creep): the model's against the FE plant's at every control instant;
- the static map at equilibrium (at the FE's effective pressures) and at the swinging pose (an FE static solve at
  the model's dynamic pose, where it lies within the pressure bounds);
- the eigen regression (the FE's eigenfrequencies at the end pose in its place) and the first bending pair's
  frequency and damping (the FE's damped eigen-analysis in its place), beside the free swing both show;
- the error against the size of the step (the same pressure pairs at smaller shares of their step: a linear
  error keeps its share of the tip's travel, geometric nonlinearity does not) and its direction.
"""

from __future__ import annotations

import math
from concurrent.futures import Executor
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from fidelity_levels.reduced_time import ReducedTimeModel, TransientData, rollout
from fidelity_levels.reduced_time.modes import bending_matrix
from fidelity_levels.reduced_time.scoring import SubstitutedLaw, Swing, swing_fit, tip_errors
from fidelity_levels.reduced_time.transients import solve_static
from softarm_fem.spec import ArmSpec

if TYPE_CHECKING:
    from validation.studies.calibration.model_score import ModelScoreConfig

PAIR_SPLIT = 0.02  # [-] relative split of the first bending pair above which its eigenvectors have defined axes


def model_trace(model: ReducedTimeModel, data: TransientData) -> dict[str, np.ndarray]:
    """The model along `data`'s commands: tips (N + 1, B, 3) [m], dynamic poses as pressures and effective
    pressures (N + 1, B, 6) [Pa]."""
    binv = torch.linalg.inv(bending_matrix(model.spec))
    commands = torch.as_tensor(data.commands)
    model.reset(torch.as_tensor(data.starts), torch.as_tensor(data.payload))
    tips, poses, eff = [model.tip], [model.pose @ binv.T], [model.effective]
    for k in range(commands.shape[1]):
        tips.append(model.step(commands[:, k])[1])
        poses.append(model.pose @ binv.T)
        eff.append(model.effective)
    return {"tip": torch.stack(tips).numpy(), "pose": torch.stack(poses).numpy(), "effective": torch.stack(eff).numpy()}


def static_solves(
    spec: ArmSpec, held: TransientData, trace: dict[str, np.ndarray], executor: Executor, chunk: int = 64
) -> dict[str, np.ndarray]:
    """FE static tips at the FE's effective pressures (`equilibrium`) and at the model's dynamic poses where they
    lie within the pressure bounds (`pose`, NaN outside; `inside` the mask), each (N + 1, B, 3) [m]."""
    assert held.effective is not None
    lower, upper = spec.pressure_bounds
    pose = trace["pose"]
    inside = np.all((pose >= lower) & (pose <= upper), axis=-1)
    m = np.broadcast_to(held.payload, inside.shape)
    pressures = np.concatenate([held.effective.reshape(-1, 6), pose[inside]])
    payloads = np.concatenate([m.ravel(), m[inside]])
    futures = [
        executor.submit(solve_static, spec, pressures[i : i + chunk], payloads[i : i + chunk])
        for i in range(0, len(pressures), chunk)
    ]
    tips = np.concatenate([f.result() for f in futures])
    n = inside.size
    at_pose = np.full(pose.shape[:-1] + (3,), np.nan)
    at_pose[inside] = tips[n:]
    return {"equilibrium": tips[:n].reshape(pose.shape[:-1] + (3,)), "pose": at_pose, "inside": inside}


def quasi_static(model: ReducedTimeModel, data: TransientData) -> np.ndarray:
    """The static reduced map at the FE's effective pressures (N + 1, B, 3) [m]: where a swing is measured from."""
    assert data.effective is not None
    p = torch.as_tensor(data.effective.reshape(-1, 6))
    m = torch.as_tensor(np.broadcast_to(data.payload, data.effective.shape[:2]).ravel().copy())
    return model.static.tip_position_torch(p, m).detach().numpy().reshape(data.tips.shape)


def swings(
    model: ReducedTimeModel, data: TransientData, pred: np.ndarray, cfg: ModelScoreConfig
) -> list[tuple[Swing, Swing]]:
    """(FE swing, model swing) fits of each transient long enough for one, both about the same quasi-static tips."""
    qs = quasi_static(model, data)
    out = []
    for b in range(data.tips.shape[1]):
        try:
            fe = swing_fit(data.tips[:, b] - qs[:, b], model.control_period, cfg.swing_skip_s)
            mo = swing_fit(pred[:, b] - qs[:, b], model.control_period, cfg.swing_skip_s)
        except ValueError:  # too short after the input settles
            continue
        out.append((fe, mo))
    return out


def fe_first_pair(model: ReducedTimeModel, eig: np.ndarray, damped: np.ndarray) -> np.ndarray:
    """The FE's first bending pair as the law's (B, direction, [omega, zeta]): in-plane the higher of the pair,
    out-of-plane the lower (as `ModalLaw`), omega from the undamped eigen-analysis, zeta from the damped one."""
    order = np.argsort(eig, axis=1)[:, ::-1]  # (high, low) = (in-plane, out-of-plane)
    omega = 2.0 * math.pi * np.take_along_axis(eig, order, 1)
    zeta = np.take_along_axis(damped[:, :, 1], order, 1)
    return np.stack([omega, zeta], 2)


def swing_axis_errors(
    model: ReducedTimeModel, pressures: np.ndarray, eig: np.ndarray, axes: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The angle [deg] (n,) between the model's in-plane swing axis (`ReducedTimeModel.swing_axis`) and the tip's
    horizontal direction in the FE's higher mode of the pair (eigenfrequencies `eig` (n, 2) [Hz], the tip's unit
    motion `axes` (n, 2, 3)) at pressures (n, 6) [Pa], and where it is defined (n,): the pair split by at least
    `PAIR_SPLIT` (a near-degenerate pair has no preferred axes) and the mode moving the tip horizontally."""
    with torch.no_grad():
        model_axis = model.swing_axis(torch.as_tensor(pressures, dtype=torch.float64)).numpy()[:, :2]
    high = np.argmax(eig, axis=1)
    horizontal = axes[np.arange(len(eig)), high, :2]
    size = np.linalg.norm(horizontal, axis=1)
    cos = np.abs((horizontal * model_axis).sum(1)) / np.maximum(size, 1e-12)
    split = (eig.max(1) / eig.min(1) - 1.0 >= PAIR_SPLIT) & (size > 0.1)
    return split, np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))


def _mae(err: np.ndarray) -> float:
    return 1e3 * float(np.nanmean(err))


def _row(
    cause: str, part_error: float | None, unit: str | None, mae: float | None, base: float, **extra: float
) -> dict[str, Any]:
    """One cause row: the part, its own error [unit], the held-out MAE with the FE's value in its place [mm] (None:
    measured, not replaced) and the model's MAE over the same instants [mm]."""
    return {"cause": cause, "part_error": part_error, "unit": unit, "mae_mm": mae, "baseline_mm": base, **extra}


def error_by_cause(
    model: ReducedTimeModel,
    held: TransientData,
    trace: dict[str, np.ndarray],
    statics: dict[str, np.ndarray],
    end_eig: np.ndarray,
    end_damped: np.ndarray,
    end_axes: np.ndarray,
    data: dict[tuple[str, float, str], TransientData],
    cfg: ModelScoreConfig,
) -> list[dict[str, Any]]:
    """The error-by-cause rows (mm, %): each part, its own error against the FE's value, and the held-out MAE with
    the FE's value in its place (None where the part is not replaced but measured). `end_eig` (n, 2) [Hz],
    `end_damped` (n, 2, [Hz, -]) and `end_axes` (n, 2, 3) [-] are the FE's eigen-analyses at the transients' end
    poses (`solve_modes`)."""
    pred = trace["tip"]
    err = tip_errors(pred, held)
    base = _mae(err)
    assert held.effective is not None
    dp = float(np.abs(trace["effective"] - held.effective).max())
    qs = np.linalg.norm(quasi_static(model, held) - statics["equilibrium"], axis=-1)
    inside = statics["inside"]
    at_pose = np.linalg.norm(statics["pose"] - held.tips, axis=-1)
    rows = [
        _row("none: the model as calibrated", None, None, base, base),
        _row("actuation and creep (effective pressures)", dp, "Pa (max)", base, base),
        _row("static map at equilibrium (at the FE's effective pressures)", _mae(qs), "mm (mean)", None, base),
        _row(
            "static map at the swinging pose (FE static map at the model's pose)",
            _mae(np.linalg.norm(statics["pose"] - pred, axis=-1)),
            "mm (mean)",
            _mae(at_pose[inside]),
            _mae(err[inside]),
            outside_bounds_pct=100.0 * float(1.0 - inside.mean()),
        ),
    ]
    ends = torch.as_tensor(held.commands[:, -1]) @ bending_matrix(model.spec).T
    pay = torch.as_tensor(held.payload)
    fe_modes = fe_first_pair(model, end_eig, end_damped)
    with torch.no_grad():
        law_f = model.law.eigenfrequencies(ends, pay).numpy()
        omega, zeta = model.law(ends, pay)
        p_eig, p_modes = (
            rollout(ReducedTimeModel(model.static, law, model.config), held).numpy()
            for law in (
                SubstitutedLaw(model.law, frequencies=torch.as_tensor(end_eig)),
                SubstitutedLaw(model.law, first_mode=torch.as_tensor(fe_modes)),
            )
        )
    rel = np.abs(law_f / np.sort(end_eig, axis=1) - 1.0)
    dz = np.abs(zeta[:, :, 0].numpy() / fe_modes[:, :, 1] - 1.0)
    df = np.abs(omega[:, :, 0].numpy() / fe_modes[:, :, 0] - 1.0)
    rows += [
        _row(
            "eigen regression (FE eigenfrequencies at the end pose)",
            100.0 * float(rel.mean()),
            "% (mean)",
            _mae(tip_errors(p_eig, held)),
            base,
        ),
        _row(
            "first pair's frequency and damping (the FE's damped eigen-analysis at the end pose)",
            100.0 * float(dz.mean()),
            "% damping ratio (mean)",
            _mae(tip_errors(p_modes, held)),
            base,
            frequency_pct=100.0 * float(df.mean()),
        ),
    ]
    split, angle = swing_axis_errors(model, held.commands[:, -1], end_eig, end_axes)
    rows.append(
        _row(
            f"first pair's swing axes (the FE's eigenvectors at the end poses where the pair is {100 * PAIR_SPLIT:g} "
            "% or more apart)",
            float(angle[split].mean()) if split.any() else None,
            "deg (mean)",
            None,
            base,
            poses=int(split.sum()),
        )
    )
    fits = swings(model, held, pred, cfg)
    if fits:
        rows.append(
            _row(
                "the free swing after the input settles (FE vs model, the same damped-sine fit)",
                100.0 * float(np.mean([abs(mo.zeta / fe.zeta - 1.0) for fe, mo in fits])),
                "% damping ratio (mean)",
                None,
                base,
                frequency_pct=100.0 * float(np.mean([abs(mo.frequency / fe.frequency - 1.0) for fe, mo in fits])),
            )
        )
    for s in sorted(cfg.scales) + [1.0]:
        d = held if s == 1.0 else data[("scaled", s, "")]
        with torch.no_grad():
            p = pred if s == 1.0 else rollout(model, d).numpy()
        e = tip_errors(p, d)
        travel = np.linalg.norm(d.tips - d.tips[:1], axis=-1).max(0)
        rows.append(
            _row(
                f"large swings: the steps at {100 * s:g} % of their size",
                1e3 * float(travel.mean()),
                "mm (mean largest tip travel)",
                _mae(e),
                base,
                relative_pct=100.0 * float((e.mean(0) / travel).mean()),
            )
        )
    end_tip = held.tips[-1]
    radial = end_tip[:, :2] / np.maximum(np.linalg.norm(end_tip[:, :2], axis=1, keepdims=True), 1e-9)
    e3 = pred - held.tips
    components = {
        "in the bending plane (horizontal)": np.abs((e3[..., :2] * radial).sum(-1)),
        "across the bending plane": np.abs(e3[..., 0] * -radial[:, 1] + e3[..., 1] * radial[:, 0]),
        "vertical": np.abs(e3[..., 2]),
    }
    rows += [
        _row(f"direction: {name}", _mae(c), "mm (mean absolute component)", None, base)
        for name, c in components.items()
    ]
    return rows


__all__ = [
    "PAIR_SPLIT",
    "error_by_cause",
    "fe_first_pair",
    "model_trace",
    "quasi_static",
    "static_solves",
    "swing_axis_errors",
    "swings",
]
