"""Training efficiency on the FE arm in time: how many env steps a policy trained in time needs to reach a precision.

A policy trained in time (``softarm train --level reduced_time``: `training.time_env`) is scored by its held-out MAE
on the FE arm in time (`fidelity_levels.time_fe.TimeFEBatch`, every effect on: inertia, pneumatic lag, creep and
the sensor, at the policy's control period), the lab's plant, not on the reduced model it was trained on. Each saved
checkpoint ``model_{it}.pt`` of the run costs one batch of FE episodes in time, so the env steps to a threshold are
resolved only as an interval between two adjacent checkpoints, found by bisection: about log2(#checkpoints) + 1 of
them are simulated instead of all.

The held-out set is the training's own (`training.evaluation.held_out_tasks`, seed ``eval_seed``) drawn on the
static FE model, so every target is a static FE tip and reachable on the arm, with the policy's prior's start
pressures; each episode starts with its arm at rest at those pressures. A policy trained with moving targets is
scored on fixed targets (the start of each path), as the static FE curve of `validation.pipeline` scores it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from softarm_fem.errors import SoftarmInputError
from softarm_fem.fe_settings import FESettings
from softarm_fem.spec import ArmSpec
from training.checkpoint import checkpoint_env_steps

if TYPE_CHECKING:
    from fidelity_levels.reduced_time import ReducedTimeModel
    from training.mdp import ReachMDP, Tasks
    from training.policy import TrainedPolicy

DEFAULT_THRESHOLD_MM = 5.0  # [mm] the precision whose env steps are measured


@dataclass(frozen=True)
class CheckpointTimeMAE:
    """Held-out MAE of one saved checkpoint on the FE arm in time."""

    iteration: int  # [-] rsl-rl iteration of model_{iteration}.pt (0-based: its weights are after iteration + 1)
    env_steps: int  # [-] env steps of training behind those weights: (iteration + 1) * steps per iteration
    mae_mm: float  # [mm] mean final true-tip error


@dataclass(frozen=True)
class TimeCrossing:
    """Where a run's held-out MAE on the FE arm in time first reaches `threshold_mm`.

    Attributes:
        threshold_mm: The precision [mm] (reached: MAE at or below it).
        interval: ``[lo, hi]`` env steps: ``hi`` those of the checkpoint found at or below the threshold, ``lo``
            those of the checkpoint before it, which is above (``lo == hi``: the first checkpoint is already at or
            below it); None: the last checkpoint is above it.
        evaluated: Every checkpoint simulated, sorted by iteration.
        targets: Held-out episodes per checkpoint [-].
    """

    threshold_mm: float
    interval: list[int] | None
    evaluated: list[CheckpointTimeMAE]
    targets: int

    def to_json(self) -> dict[str, Any]:
        return {
            "threshold_mm": self.threshold_mm,
            "interval": None if self.interval is None else [int(s) for s in self.interval],
            "evaluated": [dataclasses.asdict(c) for c in self.evaluated],
            "targets": self.targets,
        }

    @staticmethod
    def from_json(data: dict[str, Any]) -> TimeCrossing:
        interval = data["interval"]
        return TimeCrossing(
            threshold_mm=float(data["threshold_mm"]),
            interval=None if interval is None else [int(s) for s in interval],
            evaluated=[CheckpointTimeMAE(**c) for c in data["evaluated"]],
            targets=int(data["targets"]),
        )


def bisect_crossing(
    steps: Sequence[int], mae_of: Callable[[int], float], threshold_mm: float
) -> tuple[list[int] | None, dict[int, float]]:
    """The interval of env steps in which a curve sampled at `steps` reaches `threshold_mm`, by bisection.

    The last point is evaluated first: above the threshold, the curve never reaches it (None). Else the first: at or
    below it, it is reached from the start (``[steps[0], steps[0]]``). Else the bracket (first above, last at or
    below) is halved until its ends are adjacent. This assumes the curve crosses the threshold once; on a
    non-monotone curve the interval is *a* crossing between two adjacent points, not necessarily the first. A NaN
    MAE counts as above the threshold.

    Args:
        steps: Env steps of the points, strictly increasing [-].
        mae_of: ``mae_of(env_steps) -> MAE [mm]`` of the point at those steps; called at most once per point.
        threshold_mm: The precision [mm].

    Returns:
        ``([lo, hi] or None, {env steps: MAE [mm]} of every point evaluated)``.

    Raises:
        ValueError: no points, or steps not strictly increasing.
    """
    points = [int(s) for s in steps]
    if not points:
        raise ValueError("bisect_crossing needs at least one point")
    if any(b <= a for a, b in zip(points, points[1:], strict=False)):
        raise ValueError(f"steps must be strictly increasing, got {points}")
    maes: dict[int, float] = {}

    def reached(i: int) -> bool:
        if points[i] not in maes:
            maes[points[i]] = float(mae_of(points[i]))
        return maes[points[i]] <= threshold_mm  # False for NaN

    last = len(points) - 1
    if not reached(last):
        return None, maes
    if reached(0):
        return [points[0], points[0]], maes
    lo, hi = 0, last  # lo above, hi at or below
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if reached(mid):
            hi = mid
        else:
            lo = mid
    return [points[lo], points[hi]], maes


class _NoStaticMap:
    """The plant of the MDP the loop in time runs: the FE arm is stepped by the loop, never through this map."""

    def tip_position(self, pressures: np.ndarray, payload: np.ndarray) -> np.ndarray:
        raise RuntimeError("the FE loop in time has no static forward map (fixed targets only)")


class FEPlantInTime:
    """The FE arm in time (`fidelity_levels.time_fe.TimeFEBatch`, every effect on) as the batch of arms that
    `training.time_env.TimeEpisodes` steps: the training's own loop then runs on the lab's plant.

    Args:
        spec: the arm.
        fe_settings: FE settings of every arm.
        control_period: [s].
        seed: sensor noise seed of the first arm (arm i: ``seed + i``).
        dtype: what the tips are returned in (the MDP's state dtype); the FE computes in float64.
    """

    def __init__(
        self, spec: ArmSpec, fe_settings: FESettings | None, control_period: float, seed: int, dtype: torch.dtype
    ) -> None:
        from fidelity_levels.time_fe import Effects, TimeFEBatch

        self.control_period = float(control_period)
        self.batch = TimeFEBatch(spec, fe_settings, Effects(), control_period=self.control_period)
        self.seed, self.dtype = int(seed), dtype
        self.tip = torch.zeros(0, 3, dtype=torch.float64)
        self.true = np.zeros((0, 3))  # [m] the FE's true tips in float64

    def _tensor(self, x: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(x, dtype=torch.float64).to(self.dtype)

    def reset(self, pressures: torch.Tensor, payload: torch.Tensor, **_: Any) -> torch.Tensor:
        """Every arm at rest at `pressures` (B, 6) [Pa] with `payload` (B,) [kg]; the measured tips (B, 3) [m]."""
        p = pressures.double().cpu().numpy()
        measured = self.batch.reset(p, payload.double().cpu().numpy(), self.seed + np.arange(len(p)))
        self.true = np.stack([plant.last.tip for plant in self.batch.plants])
        self.tip = self._tensor(self.true)
        return self._tensor(measured)

    def step(self, commands: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One control period: (measured tips, true tips) (B, 3) [m]."""
        measured, self.true = self.batch.step(commands.double().cpu().numpy())
        self.tip = self._tensor(self.true)
        return self._tensor(measured), self.tip


def trained_period(policy: TrainedPolicy) -> float:
    """The control period [s] the policy was trained at.

    Raises:
        SoftarmInputError: a policy trained statically (``config.env.control_period`` None).
    """
    period = policy.config.env.control_period
    if period is None:
        raise SoftarmInputError(
            f"policy {policy.directory} was trained statically (no control period): the efficiency on the FE arm "
            "in time needs a policy trained in time (softarm train --level reduced_time)"
        )
    return float(period)


def fe_time_mae(
    policy: TrainedPolicy,
    actor_state: dict[str, torch.Tensor],
    spec: ArmSpec,
    tasks: Tasks,
    steps: int | None = None,
    fe_settings: FESettings | None = None,
    seed: int = 0,
    level: ReducedTimeModel | None = None,
) -> float:
    """Mean final true-tip error [mm] of the policy with these actor weights over one episode per task on the FE
    arm in time.

    The loop is the training's own (`training.time_env.TimeEpisodes`) with the FE arm in time as its plant
    (`FEPlantInTime`: every effect on, at the policy's control period): each arm starts at rest at its task's start
    pressures, the policy sees what it saw in training (the *measured* tip, the pressures it *commanded*, and for
    the observations in time its previous applied action, the measured tip's motion, the time in the episode or the
    reference ahead; a fixed target's reference holds), its deterministic action goes through the MDP's action law
    (with a model-based prior, as a residual on that prior's command), and the error is that of the *true* tip.

    Args:
        policy: A `training.policy.TrainedPolicy` trained in time (its config and directory; its actor is unused).
        actor_state: The actor's weights (an rsl-rl checkpoint's ``actor_state_dict``).
        spec: The arm.
        tasks: `training.mdp.Tasks`: targets [m], payloads [kg], start pressures [Pa].
        steps: Control steps; default the policy's episode length (0: the error at the start pressures).
        fe_settings: FE settings of every arm; default `FESettings()`.
        seed: Sensor noise seed of the first arm [-] (arm i: ``seed + i``).
        level: The dynamic reduced model the policy was trained on: needed for a model-based prior (its static map
            is what the prior inverts).

    Raises:
        SoftarmInputError: a policy trained statically, a negative `steps`, or a model-based prior without `level`.
        SolverNotConvergedError: an FE solve failed.
    """
    from training.policy import actor_fn, build_actor
    from training.time_env import TimeEpisodes

    period = trained_period(policy)
    steps = policy.config.env.episode_length if steps is None else int(steps)
    if steps < 0:
        raise SoftarmInputError(f"steps {steps} must be >= 0")
    mdp = policy_time_mdp(policy, spec, level)
    actor = build_actor(policy.config)
    actor.load_state_dict(actor_state)
    act = actor_fn(actor.eval())
    plant = FEPlantInTime(spec, fe_settings, period, seed, mdp.dtype)
    episodes = TimeEpisodes(plant, mdp, randomise=False)  # type: ignore[arg-type]
    generator = torch.Generator().manual_seed(int(seed))
    with torch.inference_mode():
        episodes.start(tasks, generator, generator)
        for _ in range(steps):
            episodes.step(act(episodes.observe()))
    # the error in float64 from the FE's own tips (the targets as the MDP holds them)
    errors = np.linalg.norm(episodes.targets.double().cpu().numpy() - plant.true, axis=-1)  # [m]
    return float(errors.mean()) * 1e3


def policy_time_mdp(policy: TrainedPolicy, spec: ArmSpec, level: ReducedTimeModel | None = None) -> ReachMDP:
    """The policy's MDP in time for a loop on another plant: without a forward map (fixed targets), or, for a
    model-based prior, on `level` (whose static map that prior inverts).

    Raises:
        SoftarmInputError: a model-based prior without `level`.
    """
    env = policy.config.env
    period = trained_period(policy)
    mdp = policy.mdp(_NoStaticMap(), spec, control_period=period)  # checks the arm and the loop
    if not env.residual_prior:
        return mdp
    if level is None:
        raise SoftarmInputError(
            f"policy {policy.directory} is a residual on {env.prior_label!r}, which inverts the dynamic reduced "
            "model it was trained on: give that model (--reduced-time)"
        )
    from training.time_env import time_mdp

    return time_mdp(level, env, spec, None, "cpu", None)


def _iteration(path: Path) -> int:
    """rsl-rl iteration of ``model_{it}.pt``; -1 for any other checkpoint (model_final.pt, model_latest.pt)."""
    stem = path.stem.removeprefix("model_")
    return int(stem) if stem.isdigit() else -1


def time_crossing(
    directory: str | Path,
    spec: ArmSpec,
    threshold_mm: float = DEFAULT_THRESHOLD_MM,
    targets_per_payload: int = 2,
    fe_settings: FESettings | None = None,
    log: Callable[[str], None] | None = None,
    steps: int | None = None,
    seed: int = 0,
    level: ReducedTimeModel | None = None,
) -> TimeCrossing:
    """The env steps at which a run trained in time first reaches `threshold_mm` on the FE arm in time
    (`time_crossings` for one threshold)."""
    return time_crossings(directory, spec, (threshold_mm,), targets_per_payload, fe_settings, log, steps, seed, level)[
        0
    ]


def time_crossings(
    directory: str | Path,
    spec: ArmSpec,
    thresholds_mm: Sequence[float] = (DEFAULT_THRESHOLD_MM,),
    targets_per_payload: int = 2,
    fe_settings: FESettings | None = None,
    log: Callable[[str], None] | None = None,
    steps: int | None = None,
    seed: int = 0,
    level: ReducedTimeModel | None = None,
) -> list[TimeCrossing]:
    """The env steps at which a run trained in time first reaches each of `thresholds_mm` on the FE arm in time.

    Bisection (`bisect_crossing`) over the run's saved checkpoints ``model_{it}.pt`` (it >= 0, sorted by iteration;
    ``model_final.pt`` and ``model_latest.pt`` are not iterations), each scored by `fe_time_mae` on the same
    held-out tasks (drawn once for every threshold); a checkpoint one threshold's search simulated is not simulated
    again for the next. This assumes the FE MAE crosses a threshold once: on a non-monotone curve the interval is
    *a* crossing between two adjacent checkpoints, not necessarily the first.

    Args:
        directory: The policy directory of a finished run trained in time (`training.runner.train`).
        spec: The arm it was trained for.
        thresholds_mm: The precisions [mm] (reached: MAE at or below it).
        targets_per_payload: Held-out targets at each of the config's ``eval_payloads`` [-].
        fe_settings: FE settings of the held-out targets' static solves and of the arms in time.
        log: Called with one line per checkpoint simulated.
        steps: Control steps per episode; default the policy's episode length.
        seed: Sensor noise seed (see `fe_time_mae`).
        level: The dynamic reduced model the run trained on (needed for a model-based prior; see `fe_time_mae`).

    Returns:
        one `TimeCrossing` per threshold, in the order given.

    Raises:
        SoftarmInputError: not a policy directory of this arm, a policy trained statically, no saved checkpoint,
            no threshold or one that is not a finite number > 0 mm, or fewer than one target per payload.
        SolverNotConvergedError: an FE solve failed.
    """
    from fidelity_levels.fem import TaskwiseFE
    from softarm_fem.provenance import load_tensors
    from training.evaluation import held_out_tasks
    from training.mdp import Tasks
    from training.policy import load_policy

    if not len(thresholds_mm):
        raise SoftarmInputError("no threshold given; give at least one precision [mm]")
    for threshold_mm in thresholds_mm:
        if isinstance(threshold_mm, bool) or not (
            isinstance(threshold_mm, int | float) and math.isfinite(threshold_mm) and threshold_mm > 0
        ):
            raise SoftarmInputError(f"threshold {threshold_mm!r} mm must be a finite number > 0 mm")
    if isinstance(targets_per_payload, bool) or not isinstance(targets_per_payload, int) or targets_per_payload < 1:
        raise SoftarmInputError(f"targets_per_payload {targets_per_payload!r} must be an integer >= 1")
    directory = Path(directory)
    policy = load_policy(directory, spec)
    period = trained_period(policy)
    saved = sorted((it, path) for path in directory.glob("model_*.pt") if (it := _iteration(path)) >= 0)
    if not saved:
        raise SoftarmInputError(f"{directory} holds no saved checkpoint model_{{it}}.pt")
    cfg = dataclasses.replace(policy.config, eval_targets_per_payload=targets_per_payload)
    start = policy_time_mdp(policy, spec, level).prior  # the episodes' start: the prior's (None for RL)
    held_out = held_out_tasks(policy.mdp(TaskwiseFE(spec, fe_settings), spec, start, control_period=period), cfg)
    tasks = Tasks(held_out.targets, held_out.payloads, held_out.start_pressures)  # fixed targets
    by_steps = {checkpoint_env_steps(it, policy.config.steps_per_iteration): (it, path) for it, path in saved}
    known: dict[int, float] = {}

    def mae_of(env_steps: int) -> float:
        if env_steps in known:
            return known[env_steps]
        it, path = by_steps[env_steps]
        state = load_tensors(path)["actor_state_dict"]  # tensors only: rsl-rl's own files
        mae = fe_time_mae(policy, state, spec, tasks, steps, fe_settings, seed, level)
        if log is not None:
            log(f"  {directory.name}: checkpoint {it} ({env_steps} env steps) on the FE arm in time: {mae:.2f} mm")
        known[env_steps] = mae
        return mae

    out = []
    for threshold_mm in thresholds_mm:
        interval, maes = bisect_crossing(sorted(by_steps), mae_of, float(threshold_mm))
        evaluated = [CheckpointTimeMAE(by_steps[s][0], s, maes[s]) for s in sorted(maes)]
        out.append(TimeCrossing(float(threshold_mm), interval, evaluated, len(tasks)))
    return out


__all__ = [
    "DEFAULT_THRESHOLD_MM",
    "CheckpointTimeMAE",
    "FEPlantInTime",
    "TimeCrossing",
    "bisect_crossing",
    "fe_time_mae",
    "policy_time_mdp",
    "time_crossing",
    "time_crossings",
    "trained_period",
]
