"""The dynamic reduced model scored as a model, on FE transients its fit never saw, and its error split by cause.

Held-out FE transients (every effect but sensing, from rest), each driven open loop, with the model run on the same
commands at the same control rate:

- the calibration's held-out steps and ramps (each pressure pair at 0, 100, 200, 300 g) at the fit's rate, and
  again at every rate of `other_rates_hz`;
- chirps between two poses, 0.2 -> 2 Hz across the first modes, at every payload and rate;
- the paper's trajectories (one lap of the circle and of Viviani's curve, the evaluation's lap times) driven by the
  reduced model's feedforward (its inverse at the stated payload of the target the arm's lag ahead), at every
  payload and rate.

Rows: MAE and max over time per transient; the MAE over the first 0.5, 1, 2 and 5 s (the horizon table); the
modes table at Sobol workspace poses x payloads (the FE's lowest eigenfrequency beside the model's; the damping
ratio of a small free swing, the same estimator on the FE's tips and the model's).

The error by cause (on the fit-rate held-out steps and ramps): each part of the model beside the FE's own value of
it, and the held-out MAE once that part is the FE's: the effective pressures (actuation and creep), the static map
at equilibrium and at the swinging pose, the eigen regression, the first mode's frequency and damping as the free
swing shows them; the error against the swing's amplitude (the same pressure pairs at 10 % and 30 % of their step:
geometric nonlinearity) and its direction (in the bending plane, across it, vertical).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from concurrent.futures import Executor, Future
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from fidelity_levels.reduced import ReducedModel, torch_threads
from fidelity_levels.reduced_time import ReducedTimeModel, TransientData, rollout, simulate_transient
from fidelity_levels.reduced_time.config import ReducedTimeFitConfig
from fidelity_levels.reduced_time.modes import bending_matrix
from fidelity_levels.reduced_time.scoring import (
    HeldoutRow,
    heldout_rows,
    horizon_errors,
    tip_errors,
)
from fidelity_levels.reduced_time.transients import (
    TRANSIENT_EFFECTS,
    Transient,
    TransientDesign,
    design_transients,
    sobol,
    solve_modes,
)
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import NUM_CHAMBERS, ArmSpec
from validation.studies.calibration.model_causes import error_by_cause, model_trace, static_solves

PAYLOADS = (0.0, 0.1, 0.2, 0.3)  # [kg] the evaluation's payloads


@dataclass(frozen=True)
class ModelScoreConfig:
    """What the model score simulates on the FE besides the calibration's held-out transients.

    Raises:
        SoftarmInputError: a field outside its range (the message names it, its unit and the range).
    """

    other_rates_hz: tuple[float, ...] = (5.0,)  # [Hz] control rates besides the fit's
    chirps: int = 2  # [-] pressure pairs of chirps, each at every payload and rate
    trajectories: tuple[str, ...] = ("circle", "viviani")
    mode_poses: int = 6  # [-] Sobol workspace poses of the modes table, each at every payload
    mode_step: float = 0.1  # [-] the free swing's step: this share of the way to another Sobol pose
    scales: tuple[float, ...] = (0.1, 0.3)  # [-] the held-out steps and ramps again at these shares of their step
    swing_skip_s: float = 1.2  # [s] a free swing is fitted from here on (after the input has settled)
    seed: int = 2  # [-] Sobol scramble of the chirps and the workspace poses

    def __post_init__(self) -> None:
        for hz in self.other_rates_hz:
            if not (isinstance(hz, int | float) and 0.1 <= hz <= 1000.0):
                raise SoftarmInputError(f"ModelScoreConfig.other_rates_hz item {hz!r} Hz must be in [0.1, 1000] Hz")
        for name in ("chirps", "mode_poses", "seed"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 0):
                raise SoftarmInputError(f"ModelScoreConfig.{name} = {value!r} [-] must be an integer >= 0")
        for s in (self.mode_step, *self.scales):
            if not 0.0 < s <= 1.0:
                raise SoftarmInputError(f"ModelScoreConfig step share {s!r} [-] must be in (0, 1]")


DEFAULT_SCORE = ModelScoreConfig()


@dataclass
class ModelScore:
    """What the score measured (SI; `to_json` converts to mm, g and %)."""

    heldout: list[HeldoutRow]
    horizon: dict[float, float]  # [s] -> [m]
    modes: list[dict[str, float]]  # SI: payload, fe_hz, model_hz, fe_zeta, model_zeta, swing amplitude
    causes: list[dict[str, Any]]  # already in mm / % (each row says its units)
    fe_seconds: float
    wall_seconds: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    def worst(self, key: str) -> float:
        """The worst per-payload mean of `mae` or the largest `max` over every held-out row [m]."""
        if key == "max":
            return max(r.max for r in self.heldout)
        by: dict[float, list[float]] = {}
        for r in self.heldout:
            by.setdefault(round(r.payload, 9), []).append(r.mae)
        return max(float(np.mean(v)) for v in by.values())

    def to_json(self) -> dict[str, Any]:
        modes = [
            {
                "payload_g": round(1e3 * m["payload"], 6),
                "fe_hz": m["fe_hz"],
                "model_hz": m["model_hz"],
                "fe_zeta": m["fe_zeta"],
                "model_zeta": m["model_zeta"],
            }
            for m in self.modes
        ]
        return {
            "heldout": [r.to_json() for r in self.heldout],
            "horizon": [{"horizon_s": h, "mae_mm": 1e3 * v} for h, v in self.horizon.items()],
            "modes": modes,
            "causes": self.causes,
            "fe_s": self.fe_seconds,
            "wall_s": self.wall_seconds,
            **self.extra,
        }


def _model_at(model: ReducedTimeModel, hz: float) -> ReducedTimeModel:
    cfg = dataclasses.replace(model.config, control_period=1.0 / hz, effects=TRANSIENT_EFFECTS)
    return ReducedTimeModel(model.static, model.law, cfg)


def trajectory_transient(spec: ArmSpec, static: ReducedModel, name: str, payload: float, hz: float) -> Transient:
    """One lap of trajectory `name` at `payload` [kg] and `hz`, its commands from the reduced model's feedforward
    (open loop: the inverse at the stated payload of the target the arm's lag ahead, warm-started along the lap),
    from rest at the first command; task function."""
    from controllers import ControllerStart, Observation, preview_window
    from controllers.feedforward import Feedforward
    from controllers.inverse import LevelInverse
    from validation.studies.evaluation.in_time.run import FINE_POINTS, LAP_TIMES, LOOKAHEAD, moving_targets
    from validation.trajectories import resolve_trajectory

    laps = dict(LAP_TIMES)
    if name not in laps:
        raise SoftarmInputError(f"trajectory '{name}' has no lap time; valid: {', '.join(laps)}")
    period = 1.0 / hz
    n = max(1, round(laps[name] * hz))
    reference = moving_targets(resolve_trajectory(name, FINE_POINTS), np.arange(n + 1 + LOOKAHEAD) / hz / laps[name])
    with torch_threads(1):
        ff = Feedforward("ff_reduced", LevelInverse(static, continuation=True), spec, period)
        first = ff.inverse.solve(reference[:1], payload)[0]
        ff.reset(ControllerStart(period, n, first.copy(), payload))
        commands = [first]
        for k in range(n):
            obs = Observation(
                step=k,
                time=k * period,
                measured=np.zeros(3),
                preview=preview_window(reference, k, ff.preview),
                payload=payload,
                commands=np.array(commands),
                prior=np.zeros(NUM_CHAMBERS),
            )
            commands.append(np.asarray(ff.decide(obs), dtype=float))
    cmd = np.array(commands)
    return Transient(cmd[0].copy(), cmd[1:].copy(), float(payload), "trajectory", name, period)


def _scaled(transients: list[Transient], share: float) -> list[Transient]:
    """The same transients with their start moved to `share` of the way back from the end (a smaller step)."""
    out = []
    for t in transients:
        start = t.commands[-1] + share * (t.start - t.commands[-1])
        commands = t.commands[-1] + share * (t.commands - t.commands[-1])
        out.append(Transient(start, commands, t.payload, t.kind, f"{t.name} x{share:g}", t.period))
    return out


def _submit(executor: Executor, spec: ArmSpec, transients: list[Transient]) -> list[Future[Any]]:
    return [executor.submit(simulate_transient, spec, t) for t in transients]


def _collect(transients: list[Transient], futures: list[Future[Any]]) -> TransientData:
    return TransientData.from_runs(transients, [f.result() for f in futures])


def score_model(
    spec: ArmSpec,
    model: ReducedTimeModel,
    held: TransientData,
    fit_config: ReducedTimeFitConfig,
    executor: Executor,
    config: ModelScoreConfig | None = None,
    log: Callable[[str], None] | None = None,
) -> ModelScore:
    """Score `model` (fitted at the arm's control rate) on held-out FE transients; `held` are the calibration's own
    held-out transients (at the fit's rate), `fit_config` their design.

    Raises:
        SoftarmInputError: a bad `config`.
    """
    cfg = config or ModelScoreConfig()
    t_start = time.perf_counter()
    fit_hz = 1.0 / (spec.control.period if model.config.control_period is None else model.config.control_period)
    rates = (fit_hz, *(hz for hz in cfg.other_rates_hz if not math.isclose(hz, fit_hz)))
    duration = fit_config.holdout.duration
    chirp_design = TransientDesign(
        n=max(cfg.chirps, 1),
        duration=duration,
        payload_levels=PAYLOADS,
        ramp_share=0.0,
        chirp_share=1.0,
        seed=cfg.seed,
    )
    # (what, rate [Hz] or step share, trajectory) -> transients of one length
    sets: dict[tuple[str, float, str], list[Transient]] = {}
    for hz in rates:
        if hz != fit_hz:
            sets[("held", hz, "")] = design_transients(spec, fit_config.holdout, 1.0 / hz)
        if cfg.chirps:
            sets[("chirp", hz, "")] = design_transients(spec, chirp_design, 1.0 / hz)
    base = [
        Transient(held.starts[b], held.commands[b], float(held.payload[b]), held.kinds[b], name, 1.0 / fit_hz)
        for b, name in enumerate(held.names or tuple(f"{k} {i}" for i, k in enumerate(held.kinds)))
    ]
    for s in cfg.scales:
        sets[("scaled", s, "")] = _scaled(base, s)
    poses = _mode_poses(spec, cfg)
    t0 = time.perf_counter()
    # the trajectories' feedforward first (its FE runs need its commands), then the FE work that needs no model
    ff_futures = {
        ("trajectory", hz, name): [
            executor.submit(trajectory_transient, spec, model.static, name, m, hz) for m in PAYLOADS
        ]
        for hz in rates
        for name in cfg.trajectories
    }
    futures = {key: _submit(executor, spec, ts) for key, ts in sets.items()}
    where_p = np.array([p for p, _ in poses] + [t.commands[-1] for t in base])
    where_m = np.array([m for _, m in poses] + [t.payload for t in base])
    chunks = [(where_p[i : i + 8], where_m[i : i + 8]) for i in range(0, len(where_m), 8)]
    mode_futures = [executor.submit(solve_modes, spec, p, m) for p, m in chunks]
    for key, fut in ff_futures.items():
        sets[key] = [f.result() for f in fut]
        futures[key] = _submit(executor, spec, sets[key])
    if log:
        log(f"model score: {sum(len(v) for v in sets.values())} FE transients, {len(where_m)} eigen-analyses")
    model_fit = _model_at(model, fit_hz)
    with torch.no_grad():
        trace = model_trace(model_fit, held)
    pred = trace["tip"]
    statics = static_solves(spec, held, trace, executor)
    data = {key: _collect(sets[key], fut) for key, fut in futures.items()}
    fe_modes = np.concatenate([f.result() for f in mode_futures])  # (n, mode, [Hz, damped Hz, zeta, tip x, y, z])
    eig, damped, axes = fe_modes[:, :, 0], fe_modes[:, :, 1:3], fe_modes[:, :, 3:]
    fe_seconds = time.perf_counter() - t0

    rows = heldout_rows(pred, held, fit_hz)
    fit_rate = [(held, pred)]
    with torch.no_grad():
        for (what, hz, _), d in data.items():
            if what in ("held", "chirp", "trajectory"):
                p = rollout(_model_at(model, hz), d).numpy()
                rows += heldout_rows(p, d, hz)
                if hz == fit_hz:
                    fit_rate.append((d, p))
    horizon = horizon_errors([tip_errors(p, d) for d, p in fit_rate], 1.0 / fit_hz)
    n = len(poses)
    modes = _modes(model_fit, poses, eig[:n], damped[:n]) if poses else []
    causes = error_by_cause(model_fit, held, trace, statics, eig[n:], damped[n:], axes[n:], data, cfg)
    score = ModelScore(rows, horizon, modes, causes, fe_seconds)
    score.wall_seconds = time.perf_counter() - t_start
    return score


def _mode_poses(spec: ArmSpec, cfg: ModelScoreConfig) -> list[tuple[np.ndarray, float]]:
    """Sobol workspace poses x the evaluation's payloads: where the modes table compares the modal parameters."""
    lower, upper = spec.pressure_bounds
    u = sobol(NUM_CHAMBERS, cfg.mode_poses, cfg.seed + 1) if cfg.mode_poses else np.zeros((0, NUM_CHAMBERS))
    return [(lower + row * (upper - lower), m) for row in u for m in PAYLOADS]


def _modes(
    model: ReducedTimeModel, poses: list[tuple[np.ndarray, float]], eig: np.ndarray, damped: np.ndarray
) -> list[dict[str, float]]:
    """Per workspace pose x payload: the first (lowest) mode of the FE's eigen-analysis, undamped frequency [Hz] and
    damping ratio (damped eigen-analysis), beside the model's lowest-frequency first mode at the same pose."""
    p = torch.as_tensor(np.stack([q for q, _ in poses]))
    m = torch.as_tensor(np.array([mm for _, mm in poses]))
    with torch.no_grad():
        omega, zeta = model.law(p @ bending_matrix(model.spec).T, m)
    rows = []
    for i, (_, mm) in enumerate(poses):
        low = int(torch.argmin(omega[i, :, 0]))
        fe_low = int(np.argmin(eig[i]))
        rows.append(
            {
                "payload": float(mm),
                "fe_hz": float(eig[i, fe_low]),
                "model_hz": float(omega[i, low, 0]) / (2.0 * math.pi),
                "fe_zeta": float(damped[i, fe_low, 1]),
                "model_zeta": float(zeta[i, low, 0]),
            }
        )
    return rows


__all__ = ["DEFAULT_SCORE", "PAYLOADS", "ModelScore", "ModelScoreConfig", "score_model", "trajectory_transient"]
