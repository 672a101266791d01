"""The evaluation in time: what of each controller's precision survives on the lab's arm.

Every controller (`validation.studies.evaluation.in_time.controllers`) runs in closed loop on the time plant
(`fidelity_levels.time_fe.TimeFEPlant`), deciding once per control period from the measured tip, on two plants
through the same loop: `fem_static` (every effect off: a static FE solve per step, today's ground truth) and
`fem_time` (inertia, pneumatic lag, creep and the sensor). Tasks:

- `points`: each of `points` trajectory points (of a target file: each of its rows) is a fixed target for `budget`
  seconds, from rest at the controller's start pressures (IK for the baselines and RRL, the MDP's seeded random
  guess for RL, as `validation.studies.evaluation.static.run`); `final_mm` is the true-tip error at the end, `mae_mm`
  its mean over the last `settle_window` seconds (over the whole episode if it is shorter), both averaged over the
  points;
- `moving`: the closed curve traversed once in its lap time (circle 10 s, Viviani 20 s; a target file's closed
  polyline at the circle's speed, `DEFAULT_SPEED`, unless `lap_times` gives it one), the target moving along it
  uniformly in arc length, from rest at the start point's IK pressures; `mae_mm` is the mean true-tip error over
  the control instants after the start, `final_mm` the error at the end.

Every payload and control rate is run; for the effects budget (the moving targets of `budget_trajectories`, by
default the first trajectory, at `budget_payload` and the arm's own control rate) also with each effect switched
off in turn: the budget of an effect is the MAE with every effect on minus the MAE with that one off, and `total`
is the MAE with all on minus all off (the effects interact, so the budgets need not add up to it). The convergence
curves are the points task's error after each control step, averaged over the points. Episodes are independent
and run on the project's executors.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from controllers.inverse import LevelInverse
from fidelity_levels import PCCModel
from fidelity_levels.sweep import make_executor
from fidelity_levels.time_fe import EFFECT_NAMES, Effects
from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError
from softarm_fem.fe_dynamics import DEFAULT_TIME_STEP
from softarm_fem.fe_settings import FESettings
from validation.paper import PAYLOADS_KG
from validation.studies.evaluation.in_time.controllers import BASELINES, TIME_CONTROLLERS, policy_mdp
from validation.studies.evaluation.in_time.episodes import (
    TIME_PLANTS,
    TIME_TASKS,
    Episode,
    EpisodeResult,
    plant_effects,
    run_episode,
)
from validation.studies.evaluation.in_time.models import ControllerModels, reduced_model
from validation.studies.evaluation.in_time.results import TimeReport, summarise
from validation.studies.evaluation.registry import CONTROLLERS, check_controllers
from validation.studies.evaluation.static.run import shared_env
from validation.trajectories import (
    MAX_POINTS,
    ResolvedTrajectory,
    closed_polyline_length,
    resolve_trajectories,
    trajectory,
)
from validation.units import to_g

if TYPE_CHECKING:
    from training.policy import TrainedPolicy

MAX_CONTROL_HZ = 100.0  # [Hz] above it the control period is shorter than the plant's integrator step
LAP_TIMES: tuple[tuple[str, float], ...] = (("circle", 10.0), ("viviani", 20.0))
"""[s] time of one traversal of each closed curve in the moving task (both are 630 mm long: 63 and 32 mm/s)."""
MAX_EPISODE_S = 600.0  # [s] the longest time budget per fixed target, and the longest lap of a moving target
MAX_SIMULATED_S = 100_000.0  # [s] the most FE time one evaluation may simulate (the default runs 7,640 s)
LOOKAHEAD = 100  # [-] control instants of a moving target's reference given past the episode's end (the preview)
FINE_POINTS = 1000  # [-] points of the polyline a moving target runs along (chord error 0.5 um on the circle)
DEFAULT_SPEED = closed_polyline_length(trajectory("circle", FINE_POINTS)) / dict(LAP_TIMES)["circle"]
"""[m/s] speed of the moving target of a target file without a lap time: the circle's (628 mm in 10 s, 62.8 mm/s)."""


@dataclass(frozen=True)
class TimeEvaluationConfig:
    """What `evaluate_in_time` runs (the default size is docs/evaluation_in_time.md's: ~3 min on 2 cores)."""

    trajectories: tuple[str, ...] = ("circle", "viviani")
    payloads: tuple[float, ...] = PAYLOADS_KG  # [kg]
    controllers: tuple[str, ...] | None = None  # None: the baselines and every policy given
    plants: tuple[str, ...] = TIME_PLANTS
    tasks: tuple[str, ...] = TIME_TASKS
    control_hz: tuple[float, ...] | None = None  # [Hz] None: the arm's rate (1 / control.period) and half of it
    points: int = 2  # [-] targets per built-in trajectory in the points task, uniformly spaced (50: the paper's)
    budget: float = 4.0  # [s] time per target in the points task (the static FE's Jacobian loop settles in ~1 s)
    settle_window: float = 1.0  # [s] the points task's mae_mm is the mean error over the last settle_window
    lap_times: tuple[tuple[str, float], ...] = LAP_TIMES  # [s] (trajectory, lap time) of the moving task (`lap_time`)
    effects_budget: bool = True  # also run moving targets with each effect off (needs the moving task)
    budget_trajectories: tuple[str, ...] | None = None  # moving targets of the effects budget; None: the first one
    budget_payload: float = 0.2  # [kg] payload of the effects budget
    seed: int = 12345  # [-] seed of the RL policy's random start guesses (as validation.studies.evaluation.static.run)
    sensor_seed: int | None = None  # [-] noise seed of the points' sensor (+ point index); None: the arm's seed
    fe_settings: FESettings = field(default_factory=FESettings)
    step_size: float = DEFAULT_TIME_STEP  # [s] largest integrator step of the time plant
    models: ControllerModels = field(default_factory=ControllerModels)  # what the model-based controllers plan with
    payload_unknown: bool = False  # also run each controller that inverts at the stated payload without being told it

    def __post_init__(self) -> None:
        check_controllers(self.controllers or (), TIME_CONTROLLERS)
        _check_names("plant", self.plants, TIME_PLANTS)
        _check_names("task", self.tasks, TIME_TASKS)
        for hz in self.control_hz or ():
            if not (isinstance(hz, int | float) and math.isfinite(hz) and 0.0 < hz <= MAX_CONTROL_HZ):
                raise SoftarmInputError(f"control rate {hz!r} Hz is outside (0, {MAX_CONTROL_HZ:g}] Hz")
        if isinstance(self.points, bool) or not isinstance(self.points, int) or not 1 <= self.points <= MAX_POINTS:
            raise SoftarmInputError(f"points {self.points!r} must be an integer in [1, {MAX_POINTS}]")
        for name, unit in (("budget", "s"), ("settle_window", "s"), ("step_size", "s")):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise SoftarmInputError(f"{name} {v!r} {unit} must be a finite number > 0 {unit}")
        if self.budget > MAX_EPISODE_S:
            raise SoftarmInputError(f"time budget {self.budget:g} s per target is outside (0, {MAX_EPISODE_S:g}] s")
        _ = self.resolved  # every trajectory checked (each target file read) on construction, and kept
        if "moving" in self.tasks:
            for t in self.trajectories:
                self.lap_time(t)
        for m in (*self.payloads, self.budget_payload):
            if not (math.isfinite(m) and 0.0 <= m <= self.fe_settings.max_payload):
                raise SoftarmInputError(
                    f"payload {to_g(m):g} g is outside [0, {to_g(self.fe_settings.max_payload):g}] g"
                )

    @cached_property
    def resolved(self) -> dict[str, ResolvedTrajectory]:
        """Each trajectory (and budget trajectory) resolved once, at `points` points (a target file read once):
        name -> record."""
        return resolve_trajectories((*self.trajectories, *(self.budget_trajectories or ())), self.points)

    def rates(self, spec: ArmSpec) -> tuple[float, ...]:
        """The control rates [Hz], the first one the budget's; each checked against the episode lengths."""
        rates = self.control_hz or (1.0 / spec.control.period, 0.5 / spec.control.period)
        for hz in rates:
            if not 0.0 < hz <= MAX_CONTROL_HZ:
                raise SoftarmInputError(f"control rate {hz:g} Hz is outside (0, {MAX_CONTROL_HZ:g}] Hz")
            if "points" in self.tasks and self.budget * hz < 1.0 - 1e-9:
                raise SoftarmInputError(
                    f"time budget {self.budget:g} s per target is shorter than one control period at {hz:g} Hz "
                    f"({1 / hz:g} s)"
                )
        return tuple(float(hz) for hz in rates)

    def lap_time(self, name: str) -> float:
        """Lap time [s] of trajectory `name` in the moving task: its `lap_times` entry; a target file of this
        evaluation without one runs along its closed polyline (its rows in order, the last back to the first) at
        `DEFAULT_SPEED`.

        Raises:
            SoftarmInputError: the lap time is missing (a built-in without an entry), not a finite number > 0 s, or
                zero because a target file's closed path has no length (give its lap time).
        """
        laps = dict(self.lap_times)
        lap, how = laps.get(name), ""
        traj = self.resolved.get(name)
        if name not in laps and traj is not None and traj.from_file:
            lap = closed_polyline_length(traj.points) / DEFAULT_SPEED
            how = f" (its closed path at {DEFAULT_SPEED * 1e3:.1f} mm/s; give its lap time in lap_times)"
        if not (isinstance(lap, int | float) and math.isfinite(lap) and 0.0 < lap <= MAX_EPISODE_S):
            raise SoftarmInputError(f"lap time of '{name}' {lap!r} s is outside (0, {MAX_EPISODE_S:g}] s{how}")
        return float(lap)


def _check_names(what: str, names: tuple[str, ...], valid: tuple[str, ...]) -> None:
    for n in names:
        if n not in valid:
            raise SoftarmInputError(f"unknown {what} '{n}'; valid: {', '.join(valid)}")


def moving_targets(traj: ResolvedTrajectory, phase: np.ndarray) -> np.ndarray:
    """Targets (K, 3) [m] of trajectory `traj` at `phase` (K,) in laps (0: the start point; 1: back at it), uniform
    in arc length.

    Linear along the closed polyline (the last point back to the first) of `traj.resampled(FINE_POINTS)`: a built-in
    curve's `FINE_POINTS` points, uniformly spaced in its own arc length, are reached at phases i / FINE_POINTS; a
    target file's rows at their fraction of the polyline's length.
    """
    pts = traj.resampled(FINE_POINTS).points
    closed = np.vstack([pts, pts[:1]])
    if traj.from_file:
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
        if s[-1] == 0.0:  # every row the same point: the target stands still
            return np.repeat(pts[:1], np.size(phase), axis=0)
        s /= s[-1]
    else:
        s = np.arange(len(closed)) / len(pts)
    x = np.mod(np.asarray(phase, dtype=float), 1.0)
    return np.stack([np.interp(x, s, closed[:, k]) for k in range(3)], axis=1)


def _ik(pcc: PCCModel, targets: np.ndarray, what: str) -> np.ndarray:
    res = pcc.inverse(targets, np.zeros(len(targets)))
    if not res.success.all():
        raise SoftarmInputError(f"{int((~res.success).sum())} targets of {what} are outside this arm's PCC workspace")
    return np.asarray(res.pressures, dtype=float)


def controllers_to_run(config: TimeEvaluationConfig, policies: Mapping[str, TrainedPolicy]) -> tuple[str, ...]:
    """The controllers of `config` (default: the baselines and every policy), each learned one's policy given, in
    the order of `TIME_CONTROLLERS`."""
    if config.controllers is not None:
        names = config.controllers
    else:  # the baselines whose models were given, and every policy
        given = {k for k in ("reduced", "reduced_time", "tuning") if getattr(config.models, k) is not None}
        names = (*(b for b in BASELINES if set(CONTROLLERS[b].needs) <= given), *policies)
    for n in names:
        if CONTROLLERS[n].learned and n not in policies:
            raise SoftarmInputError(f"controller '{n}' needs its policy: pass --policy DIR of an {n.upper()} policy")
    return tuple(n for n in TIME_CONTROLLERS if n in names)


class _StartPressures:
    """Where each controller's episodes start at rest (`ControllerInfo.start`): the PCC IK of the first target, the
    reduced model's IK at the stated payload (a model-based controller's own first command), or the static study's
    seeded random guess (RL: one draw per trajectory's points, a moving target from the PCC IK as today)."""

    def __init__(
        self,
        spec: ArmSpec,
        config: TimeEvaluationConfig,
        controllers: tuple[str, ...],
        policies: Mapping[str, TrainedPolicy],
    ) -> None:
        self.spec, self.config, self.policies = spec, config, policies
        self._reduced: LevelInverse | None = None
        if any(CONTROLLERS[c].start == "reduced" for c in controllers):
            owner = next(c for c in controllers if CONTROLLERS[c].start == "reduced")
            self._reduced = LevelInverse(reduced_model(config.models.need("reduced", owner), spec))
        self._cache: dict[tuple[str, str, float], np.ndarray] = {}

    def _reduced_ik(self, targets: np.ndarray, payload: float) -> np.ndarray:
        assert self._reduced is not None  # built when a controller starts there
        return self._reduced.solve(targets, payload)

    def points(self, c: str, traj: str, targets: np.ndarray, ik: np.ndarray, payload: float) -> np.ndarray:
        """Start pressures (P, 6) [Pa] of controller `c` at each of a trajectory's points."""
        how = CONTROLLERS[c].start
        if how == "pcc":
            return ik
        key = (how, traj, payload if how == "reduced" else 0.0)
        if key not in self._cache:
            if how == "reduced":
                self._cache[key] = self._reduced_ik(targets, payload)
            else:  # the static study's RL starts: one seeded draw for the trajectory's points
                gen = torch.Generator().manual_seed(self.config.seed)
                rl_env = self.policies[c].config.env
                mdp = policy_mdp(self.policies[c], self.spec, rl_env.control_period or self.spec.control.period)
                tt = torch.tensor(targets)  # a copy: the record is shared
                self._cache[key] = mdp.start_pressures(tt, torch.zeros(len(tt), dtype=tt.dtype), gen).double().numpy()
        return self._cache[key]

    def moving(self, c: str, first: np.ndarray, ik: np.ndarray, payload: float) -> np.ndarray:
        """Start pressures (6,) [Pa] of controller `c` for a moving target starting at `first` (3,) [m]."""
        return self._reduced_ik(first[None], payload)[0] if CONTROLLERS[c].start == "reduced" else ik


def _told(config: TimeEvaluationConfig, controller: str) -> tuple[bool, ...]:
    """Whether controller's episodes are told the payload: (True,), or (True, False) with `payload_unknown` for a
    controller that inverts the reduced model at the stated payload."""
    uses = CONTROLLERS[controller].start == "reduced"
    return (True, False) if config.payload_unknown and uses else (True,)


def plan_episodes(spec: ArmSpec, policies: Mapping[str, TrainedPolicy], config: TimeEvaluationConfig) -> list[Episode]:
    """Every episode of the evaluation, each once (a budget run that is also a main run is not repeated).

    Args:
        spec: the arm.
        policies: learned controller name -> its policy (either may be missing; `load_policies`).
        config: what to run.
    """
    env = shared_env(policies)
    controllers = controllers_to_run(config, policies)
    rates = config.rates(spec)
    for name, policy in policies.items():  # before any FE work: a policy trained in time runs at its own rate only
        if name in controllers:
            for hz in rates:
                policy.check_loop(1.0 / hz)
    pcc = PCCModel(spec)
    sensor_seed = spec.sensing.seed if config.sensor_seed is None else int(config.sensor_seed)
    common: dict[str, Any] = {
        "env": env,
        "fe_settings": config.fe_settings,
        "step_size": config.step_size,
        "models": config.models,
    }
    dirs = {name: str(pol.directory) for name, pol in policies.items()}
    episodes: dict[tuple, Episode] = {}

    def add(**kw: Any) -> None:
        ep = Episode(**kw, policy_dir=dirs.get(kw["controller"]), **common)
        episodes.setdefault(ep.key, ep)

    plants = [(p, plant_effects(p)) for p in config.plants]
    budget_trajectories = config.budget_trajectories or config.trajectories[:1]
    starts = _StartPressures(spec, config, controllers, policies)
    for traj in config.trajectories:
        resolved = config.resolved[traj]
        if "points" in config.tasks:
            targets = resolved.points
            ik = _ik(pcc, targets, f"'{traj}'")
            for hz in rates:
                n = max(1, round(config.budget * hz))
                for i in range(len(targets)):
                    for m in config.payloads:
                        for c in controllers:
                            for plant, effects in plants:
                                for told in _told(config, c):
                                    add(
                                        task="points", trajectory=traj, point=i, payload=m, controller=c, plant=plant,
                                        effects=effects, control_hz=hz,
                                        targets=np.repeat(targets[i : i + 1], n + 1, 0),
                                        ik=np.repeat(ik[i : i + 1], n + 1, 0),
                                        start=starts.points(c, traj, targets, ik, m if told else 0.0)[i],
                                        seed=sensor_seed + i, payload_told=told,
                                    )  # fmt: skip
        if "moving" not in config.tasks:
            continue
        lap = config.lap_time(traj)
        fine = resolved.resampled(FINE_POINTS)
        for hz in rates:
            n = max(1, round(lap * hz))
            targets = moving_targets(fine, np.arange(n + 1) / hz / lap)
            lookahead = moving_targets(fine, np.arange(n + 1, n + 1 + LOOKAHEAD) / hz / lap)
            ik = _ik(pcc, targets, f"the moving '{traj}' target")
            variants = [(m, c, p, e) for m in config.payloads for c in controllers for p, e in plants]
            if config.effects_budget and hz == rates[0] and traj in budget_trajectories:
                variants += [(config.budget_payload, c, "fem_static", Effects.none()) for c in controllers]
                variants += [(config.budget_payload, c, "fem_time", Effects()) for c in controllers]
                variants += [
                    (config.budget_payload, c, "fem_time", Effects().without(e))
                    for c in controllers
                    for e in EFFECT_NAMES
                ]
            told_variants = [(m, c, p, e, True) for m, c, p, e in variants]
            told_variants += [
                (m, c, p, e, False)
                for m in config.payloads
                for c in controllers
                for p, e in plants
                if False in _told(config, c)
            ]
            for m, c, plant, effects, told in told_variants:
                add(
                    task="moving", trajectory=traj, point=-1, payload=m, controller=c, plant=plant, effects=effects,
                    control_hz=hz, targets=targets, ik=ik,
                    start=starts.moving(c, targets[0], ik[0], m if told else 0.0), seed=sensor_seed,
                    lookahead=lookahead, payload_told=told,
                )  # fmt: skip
    out = list(episodes.values())
    simulated = sum(e.simulated_s for e in out)
    if simulated > MAX_SIMULATED_S:
        raise SoftarmInputError(
            f"this evaluation would simulate {simulated:,.0f} s of the FE in {len(out):,} episodes; at most "
            f"{MAX_SIMULATED_S:,.0f} s: fewer points, payloads, rates or controllers, or a shorter budget or lap"
        )
    return out


def evaluate_in_time(
    spec: ArmSpec,
    policies: Mapping[str, TrainedPolicy],
    config: TimeEvaluationConfig = TimeEvaluationConfig(),
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Callable[[int, int, float], None] | None = None,
    episodes: list[Episode] | None = None,
) -> TimeReport:
    """Every controller on both time plants, every task, payload and control rate, and the effects budget.

    Args:
        spec: the arm.
        policies: learned controller name -> its policy (either may be missing; `load_policies`); the
            workers load them again from their directories.
        config: what to run.
        scheduler: a Dask scheduler address; None for local worker processes.
        workers: local worker processes (default one per core; 1: in this process).
        progress: called after each episode with (done, total, simulated seconds done).
        episodes: `plan_episodes(spec, policies, config)` if the caller has it already.
    """
    episodes = plan_episodes(spec, policies, config) if episodes is None else episodes
    # longest first, so that no long episode starts last and keeps one worker busy alone
    order = sorted(range(len(episodes)), key=lambda i: -_cost(episodes[i]))
    results: dict[int, EpisodeResult] = {}
    simulated = 0.0
    with make_executor(scheduler, workers) as pool:
        futures = {pool.submit(run_episode, spec, episodes[i]): i for i in order}
        for fut in cf.as_completed(futures):
            i = futures[fut]
            results[i] = fut.result()
            simulated += episodes[i].simulated_s
            if progress:
                progress(len(results), len(episodes), simulated)
    return summarise(spec, episodes, [results[i] for i in range(len(episodes))], config.settle_window)


def _cost(ep: Episode) -> float:
    """Relative wall cost of an episode: simulated time, ~5x cheaper with every effect off (measured)."""
    dynamic = ep.effects.inertia or ep.effects.lag or ep.effects.creep
    return ep.simulated_s * (1.0 if dynamic else 0.2)


def config_dict(config: TimeEvaluationConfig, spec: ArmSpec) -> dict[str, Any]:
    """The config as JSON-able values, with the rates it resolved to for `spec`."""
    d = dataclasses.asdict(config)
    d["control_hz"] = list(config.rates(spec))
    d["lap_times"] = dict(config.lap_times)
    if "moving" in config.tasks:  # with each target file's own
        d["lap_times"].update({t: config.lap_time(t) for t in config.trajectories})
    return d


__all__ = [
    "DEFAULT_SPEED",
    "LAP_TIMES",
    "MAX_CONTROL_HZ",
    "MAX_EPISODE_S",
    "MAX_SIMULATED_S",
    "TimeEvaluationConfig",
    "config_dict",
    "controllers_to_run",
    "evaluate_in_time",
    "moving_targets",
    "plan_episodes",
]
