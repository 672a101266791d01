"""One episode of the evaluation in time: its description (a picklable task), and the loop that runs it.

An episode is one controller on one time plant (`fidelity_levels.time_fe.TimeFEPlant`) from rest at its start
pressures, for N control periods. At each control instant t_k = k T (k = 0..N-1) the controller reads the sensor
(the measured tip at t_k), takes the target of that instant, and commands pressures that the plant holds until
t_{k+1}; the error recorded at t_{k+1} is the true tip's distance to the target of t_{k+1}. The controller never
sees the true tip; the error is never measured through the sensor.

`run_episode` is the task function the executors run (`fidelity_levels.sweep.make_executor`): module-level, with
picklable arguments (the arm, the `Episode`); it builds a fresh plant per episode, so an episode's result depends
on the episode alone, whichever worker ran it and whatever it ran before.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from controllers import ControllerStart, Observation, preview_window
from fidelity_levels.time_fe import Effects, TimeFEPlant
from softarm_fem import ArmSpec
from softarm_fem.fe_dynamics import DEFAULT_TIME_STEP
from softarm_fem.fe_settings import FESettings
from training.config import EnvConfig
from validation.studies.evaluation.in_time.controllers import time_controller
from validation.studies.evaluation.in_time.models import ControllerModels

TIME_TASKS = ("points", "moving")
"""`points`: each trajectory point a fixed target for a time budget; `moving`: the whole curve traversed in time."""
TIME_PLANTS = ("fem_static", "fem_time")
"""`fem_static`: the time plant with every effect off (a static FE solve per step); `fem_time`: every effect on."""


def plant_effects(plant: str) -> Effects:
    """The effects of a named time plant."""
    return Effects.none() if plant == "fem_static" else Effects()


@dataclass(frozen=True)
class Episode:
    """One controller on one time plant for one task (all in SI; the arrays are per control instant).

    Attributes:
        task: "points" or "moving".
        trajectory: name of the trajectory the targets come from.
        point: index of the target among the task's points (-1 for a moving target).
        payload: tip payload [kg].
        controller: one of `validation.studies.evaluation.in_time.controllers.TIME_CONTROLLERS`.
        plant: "fem_static" or "fem_time" (the name of the row; `effects` says what it simulates).
        effects: the plant's effects.
        control_hz: control rate [Hz]; the control period is its inverse.
        targets: target at each control instant t_k = k / control_hz, k = 0..N. Shape: (N + 1, 3) [m].
        ik: PCC IK pressures of each of those targets. Shape: (N + 1, 6) [Pa].
        start: pressures the arm rests at, and the controller's first commanded pressures. Shape: (6,) [Pa].
        seed: seed of the sensor's noise sequence.
        policy_dir: the policy directory (controllers `rrl`, `rl`), else None.
        env: the MDP settings of the action law.
        fe_settings: FE settings of the plant.
        step_size: largest integrator step of the plant [s].
        lookahead: the reference after the episode's end, at t_{N+1}, t_{N+2}, .. (a closed curve goes on round;
            empty: the last target holds), for the preview of the last decisions. Shape: (P, 3) [m].
        models: the calibrated models and the tuning of the model-based controllers.
        payload_told: whether the controller is told the payload (False: it sees None, as a lab with an unknown
            load; the plant carries `payload` all the same).
    """

    task: str
    trajectory: str
    point: int
    payload: float
    controller: str
    plant: str
    effects: Effects
    control_hz: float
    targets: np.ndarray
    ik: np.ndarray
    start: np.ndarray
    seed: int
    policy_dir: str | None = None
    env: EnvConfig = field(default_factory=EnvConfig)
    fe_settings: FESettings = field(default_factory=FESettings)
    step_size: float = DEFAULT_TIME_STEP
    lookahead: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    models: ControllerModels = field(default_factory=ControllerModels)
    payload_told: bool = True

    @property
    def steps(self) -> int:
        """Control steps N."""
        return len(self.targets) - 1

    @property
    def simulated_s(self) -> float:
        """Simulated time of the episode [s]."""
        return self.steps / self.control_hz

    @property
    def key(self) -> tuple[str, str, int, float, str, str, str, float, bool]:
        """(task, trajectory, point, payload [g], controller, plant, effects label, control rate [Hz], payload
        told)."""
        return (
            self.task,
            self.trajectory,
            self.point,
            round(self.payload * 1e3, 9),
            self.controller,
            self.plant,
            self.effects.label,
            self.control_hz,
            self.payload_told,
        )


@dataclass(frozen=True)
class EpisodeResult:
    """What an episode produced (row 0: the start, at rest; row k: control instant t_k).

    Attributes:
        times: control instants. Shape: (N + 1,) [s].
        errors: true-tip error |target - tip| at each instant. Shape: (N + 1,) [m].
        tips: true tip. Shape: (N + 1, 3) [m].
        measured: tip as the sensor reported it to the controller. Shape: (N + 1, 3) [m].
        commands: row 0 the start pressures, row k + 1 the command decided at t_k and held until t_{k+1}.
            Shape: (N + 1, 6) [Pa].
        failure: None, or the message of the solver failure that ended the episode (the arrays are then NaN
            from the failed step on: a solver that did not converge returns no tip).
        wall_s: wall time of the episode [s].
        cpu_s: CPU time of the episode's process over it [s] (the wall time less any wait for a busy core).
        stats: what the controller counted (its `stats()`, where it has one: the MPC's decisions and fallbacks).
    """

    times: np.ndarray
    errors: np.ndarray
    tips: np.ndarray
    measured: np.ndarray
    commands: np.ndarray
    failure: str | None
    wall_s: float
    cpu_s: float
    stats: dict[str, float] = field(default_factory=dict)


def run_episode(spec: ArmSpec, episode: Episode) -> EpisodeResult:
    """Run one episode on a new time plant (the task function of the executors).

    Raises:
        SoftarmInputError: a bad episode (pressures or payload out of range, an unknown controller).
    """
    from softarm_fem.beam import SolverNotConvergedError

    t0, c0 = time.perf_counter(), time.process_time()
    ep = episode
    n = ep.steps
    period = 1.0 / ep.control_hz
    # with every effect off the command acts at once and nothing evolves within a period: one static solve per period
    # gives the tips that `step_size` substeps would (each the same solve), for a third of the cost (measured)
    step_size = period if ep.effects == Effects.none() else ep.step_size
    plant = TimeFEPlant(spec, ep.fe_settings, ep.effects, step_size, period)
    controller, dtype = time_controller(
        ep.controller, spec, ep.env, ep.policy_dir, control_period=period, models=ep.models
    )
    reference = np.concatenate([ep.targets, ep.lookahead]) if len(ep.lookahead) else ep.targets
    times = np.arange(n + 1) / ep.control_hz
    tips = np.full((n + 1, 3), np.nan)
    measured = np.full((n + 1, 3), np.nan)
    commands = np.full((n + 1, 6), np.nan)
    # the controller holds its pressures in its own dtype (a policy's float32 MDP state), so does the plant
    command = torch.as_tensor(np.asarray(ep.start, dtype=float), dtype=dtype).double().numpy()
    failure = None
    try:
        measured[0] = plant.reset(command, ep.payload, seed=ep.seed)
        tips[0] = plant.last.tip
        commands[0] = command
        stated = ep.payload if ep.payload_told else None
        controller.reset(ControllerStart(period, n, commands[0].copy(), stated))
        for k in range(n):
            obs = Observation(
                step=k,
                time=float(times[k]),
                measured=measured[k].copy(),
                preview=preview_window(reference, k, controller.preview),
                payload=stated,
                commands=commands[: k + 1].copy(),
                prior=ep.ik[k].copy(),
            )
            command = np.asarray(controller.decide(obs), dtype=float)
            step = plant.step(command)
            commands[k + 1], tips[k + 1], measured[k + 1] = command, step.tip, step.measured
    except SolverNotConvergedError as exc:
        failure = f"{ep.controller} on {ep.plant} ({ep.effects.label}), {ep.task} {ep.trajectory} #{ep.point}: {exc}"
    errors = np.linalg.norm(tips - ep.targets, axis=1)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    counted = getattr(controller, "stats", None)
    stats = {k: float(v) for k, v in counted().items()} if callable(counted) else {}
    return EpisodeResult(times, errors, tips, measured, commands, failure, wall, cpu, stats)


__all__ = ["TIME_PLANTS", "TIME_TASKS", "Episode", "EpisodeResult", "plant_effects", "run_episode"]
