"""Training with rsl-rl's `OnPolicyRunner` (PPO) on a fidelity level, with a held-out learning curve.

`train` builds `SoftArmVecEnv` on the level, hands `to_rsl_rl_dict(cfg)` to a real `OnPolicyRunner`, and calls
``runner.learn`` in chunks of ``cfg.eval_interval`` iterations; between chunks it scores the deterministic policy
on a fixed held-out set of targets and payloads on the training level (MAE in mm) and appends that to the learning
curve (env steps, wall seconds, MAE). The directory it writes is described in `training.policy`; its checkpoints
and what a resume continues from, in `training.checkpoint`.

rsl-rl-lib 5.5.1 details this module works around (checked in its source): ``learn`` leaves
``current_learning_iteration`` at the last iteration *done*, so a second ``learn`` (or a resume from its own
``model_{it}.pt``) would repeat that iteration number: it is advanced by one after each chunk, before the
checkpoints are saved. ``learn`` opens a new TensorBoard writer per call and never closes a plain
``SummaryWriter``: it is closed here after each chunk (and when training fails). The runner does not save its
config: `config.json` is written here.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, TypeAlias

import torch

from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import artifact_header, package_versions, sha256_file, with_digest, write_atomic, write_json
from training.checkpoint import (
    ResumePoint,
    RunState,
    find_resume_point,
    restore_checkpoint,
    save_checkpoint,
    save_resume_point,
    set_random_states,
    write_train_state,
)
from training.config import TrainConfig, config_from_dict, to_rsl_rl_dict
from training.efficiency import THRESHOLDS_MM, crossing_intervals, first_crossings, threshold_key
from training.evaluation import held_out_tasks
from training.mdp import Tasks, TorchPrior
from training.policy import POLICY_ARTIFACT, TRAINING_RUN, actor_fn, check_arm, export_onnx, onnx_max_abs_diff
from training.time_env import SoftArmTimeVecEnv
from training.vec_env import SoftArmVecEnv

if TYPE_CHECKING:  # the levels are imported by whoever builds one
    from fidelity_levels.protocol import FidelityLevel
    from fidelity_levels.reduced_time import ReducedTimeModel
    from softarm_fem.spec import ArmSpec

    TrainLevel: TypeAlias = FidelityLevel | ReducedTimeModel
    """What `train` trains on: a static level (a `TorchLevel` in practice), or the reduced model in time."""

TrainEnv = SoftArmVecEnv | SoftArmTimeVecEnv
"""The environments `train` runs: the static MDP, or the MDP in time."""

ONNX_TOLERANCE = 1e-4
"""Largest |ONNX - torch| action difference accepted by the export check [-]."""
WITHIN_M = 5e-3
"""Final tip error [m] counted as a success in the curve's ``within_5mm`` column."""

ProgressFn = Callable[[dict[str, float]], None]
"""Called with each learning-curve row as it is measured."""


@dataclass(frozen=True)
class TrainResult:
    """Summary of a training run (every number measured in this run, or carried over from the resumed one).

    Attributes:
        directory: The policy directory.
        prior: ``"ik"`` or ``"none"``.
        level: Fidelity level name trained (and evaluated) on.
        seed: Training seed.
        env_steps: Env steps spent, summed over environments.
        wall_s: Wall seconds of training, periodic evaluations included (setup and export excluded) [s].
        start_mae_mm: Held-out MAE of the episode start alone (the prior, or the random guess) [mm].
        initial_mae_mm: Held-out MAE of the untrained policy after a full episode [mm].
        final_mae_mm: Held-out MAE of the final policy [mm].
        steps_to_mm: First env step count at which the held-out MAE was <= each threshold (None if never).
        steps_to_mm_interval: [last evaluated step count above, first at or below] each threshold: where the
            crossing lies (None if never).
        wall_s_to_mm: The same in wall seconds [s].
        checkpoint: The final rsl-rl checkpoint.
        onnx: The ONNX export of the final actor.
        onnx_max_abs_diff: Largest |ONNX - torch| action difference on the held-out observations.
        curve: The learning curve rows (iteration, env_steps, wall_s, mae_mm, within_5mm).
        clipping: Fractions of training chamber-steps with a clipped action / pressure.
    """

    directory: Path
    prior: str
    level: str
    seed: int
    env_steps: int
    wall_s: float
    start_mae_mm: float
    initial_mae_mm: float
    final_mae_mm: float
    steps_to_mm: dict[str, int | None]
    steps_to_mm_interval: dict[str, list[int] | None]
    wall_s_to_mm: dict[str, float | None]
    checkpoint: Path
    onnx: Path
    onnx_max_abs_diff: float
    curve: list[dict[str, float]] = field(default_factory=list)
    clipping: dict[str, float] = field(default_factory=dict)

    def summary_json(self) -> dict[str, Any]:
        """The record `softarm train --json` writes (its keys are a documented contract)."""
        return {
            "prior": self.prior,
            "level": self.level,
            "seed": self.seed,
            "env_steps": self.env_steps,
            "wall_s": self.wall_s,
            "final_mae_mm": self.final_mae_mm,
            "steps_to_mm": {threshold_key(t): self.steps_to_mm[threshold_key(t)] for t in THRESHOLDS_MM},
            "steps_to_mm_interval": {
                threshold_key(t): self.steps_to_mm_interval[threshold_key(t)] for t in THRESHOLDS_MM
            },
            "checkpoint": str(self.checkpoint),
            "onnx": str(self.onnx),
        }


def _seed_everything(seed: int) -> None:
    # The network init and PPO's mini-batch shuffling use torch's global generator; nothing here uses numpy's.
    random.seed(seed)
    torch.manual_seed(seed)


def _write_curve(directory: Path, curve: list[dict[str, float]]) -> None:
    cols = ("iteration", "env_steps", "wall_s", "mae_mm", "within_5mm")
    lines = [",".join(cols)] + [",".join(f"{row[c]:.6g}" for c in cols) for row in curve]
    write_atomic(directory / "learning_curve.csv", "\n".join(lines) + "\n")
    write_json(directory / "learning_curve.json", curve)


def _close_writer(runner: Any) -> None:
    writer = runner.logger.writer
    if writer is not None and hasattr(writer, "close"):
        writer.close()


def level_artifact(level: TrainLevel) -> dict[str, Any] | None:
    """What identifies the artifact behind a level (a calibrated reduced model: its metadata digest), or None for a
    level that is fully defined by the arm (pcc)."""
    meta = getattr(level, "metadata", None)
    if not isinstance(meta, dict) or "metadata_sha256" not in meta:
        return None
    return {"kind": str(getattr(level, "name", "?")), "sha256": meta["metadata_sha256"]}


def level_name_of(level: TrainLevel) -> str:
    """The name a level is recorded under (``pcc``, ``reduced``, ``reduced_time``, ...)."""
    return str(getattr(level, "name", type(level).__name__))


def make_env(level: TrainLevel, cfg: TrainConfig, spec: ArmSpec, prior: TorchPrior | None, device: str) -> TrainEnv:
    """The training environments for `level`: in time for a level in time (``cfg.env.control_period`` must then be
    its control period), else static.

    Raises:
        SoftarmInputError: a level in time with the static MDP, or the MDP in time on a static level or on a level
            in time other than the reduced model in time (`SoftArmVecEnv` refuses it).
    """
    from fidelity_levels.protocol import TimePlant
    from fidelity_levels.reduced_time import ReducedTimeModel

    in_time = isinstance(level, TimePlant)
    if in_time != cfg.env.in_time:
        what = "is in time" if in_time else "is static"
        raise SoftarmInputError(
            f"level {level_name_of(level)!r} {what}, but EnvConfig.control_period = {cfg.env.control_period}: "
            "a level in time trains with its control period, a static level with control_period None"
        )
    if isinstance(level, ReducedTimeModel):
        return SoftArmTimeVecEnv(level, cfg.env, spec=spec, prior=prior, device=device, seed=cfg.seed)
    return SoftArmVecEnv(level, cfg.env, spec=spec, prior=prior, device=device, seed=cfg.seed)


def _check_stop_at_mm(stop_at_mm: float | None) -> None:
    if stop_at_mm is not None and not (isinstance(stop_at_mm, (int, float)) and 0 < stop_at_mm < math.inf):
        raise SoftarmInputError(f"stop_at_mm = {stop_at_mm!r} mm must be a finite number > 0 mm (or None: no stop)")


# ------------------------------------------------------------------------------------------------ the directory
def _resolve_resume(
    cfg: TrainConfig, directory: Path, spec: ArmSpec, level_name: str, artifact: dict[str, Any] | None
) -> None:
    """Refuse to continue a run made for another arm, level, level artifact or config (only the budget may grow)."""
    saved = json.loads((directory / "config.json").read_text())
    check_arm(saved, spec, directory, TRAINING_RUN)
    if saved["level"] != level_name:
        raise SoftarmInputError(f"cannot resume {directory}: it trains on level {saved['level']!r}, not {level_name!r}")
    if saved.get("level_artifact") != artifact:
        raise SoftarmInputError(
            f"cannot resume {directory}: it was trained on the {level_name} artifact {saved.get('level_artifact')}, "
            f"not on {artifact}; pass the same --reduced artifact or start a new run"
        )
    old = config_from_dict(saved["train_config"])
    if dataclasses.replace(old, total_env_steps=cfg.total_env_steps) != cfg:
        diff = [k for k, v in cfg.to_dict().items() if old.to_dict()[k] != v and k != "total_env_steps"]
        raise SoftarmInputError(
            f"cannot resume {directory}: its config differs in {diff} (only the step budget may change)"
        )


def _open_run(
    directory: Path, cfg: TrainConfig, spec: ArmSpec, level: TrainLevel, level_name: str, resume: bool, device: str
) -> ResumePoint | None:
    """Check that `directory` may be (re)used and pick the checkpoint to resume from (None: start afresh)."""
    if (directory / "config.json").exists():
        if not resume:
            raise SoftarmInputError(
                f"--out {directory} already holds a training run; pass --resume to continue it, or choose another --out"
            )
        _resolve_resume(cfg, directory, spec, level_name, level_artifact(level))
        point = find_resume_point(directory, str(device))
    elif resume:
        raise SoftarmInputError(f"--resume: {directory} holds no training run to continue (no config.json)")
    else:
        point = None
    directory.mkdir(parents=True, exist_ok=True)
    return point


def _run_record(spec: ArmSpec, level: TrainLevel, level_name: str, cfg: TrainConfig, device: str) -> dict[str, Any]:
    """What produced the run (arm, level and its artifact, prior, seed, device, package versions)."""
    return {
        **artifact_header(spec, POLICY_ARTIFACT),
        "level": level_name,
        "level_artifact": level_artifact(level),
        "prior": cfg.env.prior,
        "seed": cfg.seed,
        "device": str(device),
        "versions": package_versions(),
    }


# ---------------------------------------------------------------------------------------------------- the runner
def _build_runner(env: TrainEnv, cfg: TrainConfig, directory: Path, device: str, log: IO[str]) -> Any:
    """A real rsl-rl `OnPolicyRunner` on `env`, logging to `directory` (its console output goes to `log`)."""
    from rsl_rl.runners import OnPolicyRunner

    with contextlib.redirect_stdout(log):
        runner = OnPolicyRunner(env, to_rsl_rl_dict(cfg), log_dir=str(directory), device=str(device))
        runner.add_git_repo_to_log(__file__)
    return runner


def _shrink_actor_output(runner: Any, scale: float | None) -> None:
    # A residual policy should start as the prior alone: shrink the actor's output layer so the initial action
    # mean is ~0 (the same for prior "none", so RRL and RL differ only in the episode start).
    if scale is None:
        return
    with torch.no_grad():
        last = runner.alg.get_policy().mlp[-1]
        last.weight.mul_(scale)
        last.bias.mul_(scale)


def _evaluate(runner: Any, env: TrainEnv, tasks: Tasks) -> tuple[float, float, float]:
    """Held-out (final MAE [mm], start MAE [mm], fraction within 5 mm) of the runner's deterministic policy."""
    runner.alg.eval_mode()
    result = env.rollout(actor_fn(runner.alg.get_policy()), tasks)
    runner.alg.train_mode()
    within = float((result.final_errors < WITHIN_M).float().mean())
    return result.mae_mm, result.start_mae_mm, within


def _restore(runner: Any, env: TrainEnv, point: ResumePoint) -> RunState:
    """Put the runner, the environments and the random states back as they were at `point`."""
    # the checkpoint was saved after the +1 of `_learn`, so it already holds the next iteration's number
    infos = restore_checkpoint(runner, point.state)
    if "env" in infos:  # the environments and random states as they were: the run continues exactly
        env.load_state_dict(infos["env"])
        set_random_states(infos["random"])
    return point.run


def _start(runner: Any, env: TrainEnv, tasks: Tasks, progress: ProgressFn | None) -> RunState:
    """The run's first curve row: the untrained policy on the held-out set."""
    initial_mae, start_mae, within = _evaluate(runner, env, tasks)
    row = {"iteration": 0, "env_steps": 0, "wall_s": 0.0, "mae_mm": initial_mae, "within_5mm": within}
    if progress is not None:
        progress(row)
    return RunState(curve=[row], start_mae_mm=start_mae, initial_mae_mm=initial_mae)


def _learn(
    runner: Any,
    env: TrainEnv,
    cfg: TrainConfig,
    directory: Path,
    tasks: Tasks,
    run: RunState,
    log: IO[str],
    *,
    first_chunk: bool,
    stop_at_mm: float | None,
    progress: ProgressFn | None,
) -> None:
    """PPO in chunks up to each held-out evaluation (`TrainConfig.next_evaluation`), up to the budget (or
    `stop_at_mm`); after each chunk: a held-out evaluation appended to ``run.curve``, a checkpoint and the curve
    files."""
    t0 = time.perf_counter()
    wall_offset = run.wall_s
    iterations_done = run.iterations_done
    while iterations_done < cfg.num_iterations:
        if stop_at_mm is not None and run.curve[-1]["mae_mm"] <= stop_at_mm:
            break
        chunk = cfg.next_evaluation(iterations_done) - iterations_done
        with contextlib.redirect_stdout(log):
            runner.learn(chunk, init_at_random_ep_len=first_chunk)
        first_chunk = False
        iterations_done += chunk
        mae, _, within = _evaluate(runner, env, tasks)
        row = {
            "iteration": iterations_done,
            "env_steps": iterations_done * cfg.steps_per_iteration,
            "wall_s": wall_offset + time.perf_counter() - t0,
            "mae_mm": mae,
            "within_5mm": within,
        }
        run.curve.append(row)
        if runner.logger.writer is not None:
            runner.logger.writer.add_scalar("Eval/held_out_mae_mm", mae, runner.current_learning_iteration)
            runner.logger.writer.add_scalar("Eval/held_out_within_5mm", within, runner.current_learning_iteration)
        _close_writer(runner)
        runner.current_learning_iteration += 1
        save_resume_point(runner, env, directory, run)
        _write_curve(directory, run.curve)
        if progress is not None:
            progress(row)


# ------------------------------------------------------------------------------------------------ the artifacts
def _export_onnx(actor: torch.nn.Module, env: TrainEnv, directory: Path) -> tuple[Path, float]:
    """Export the actor to ``policy.onnx`` and check it against torch on the environments' current observations."""
    onnx_path = export_onnx(actor, directory / "policy.onnx", env.cfg.obs_dim)
    with torch.inference_mode():
        obs = env.get_observations()["policy"]
    diff = onnx_max_abs_diff(actor, onnx_path, obs)
    if not diff <= ONNX_TOLERANCE:
        raise RuntimeError(f"ONNX export disagrees with the torch policy: max |diff| {diff:.3g} > {ONNX_TOLERANCE:g}")
    return onnx_path, diff


def _write_records(result: TrainResult, record: dict[str, Any], final_sha256: str) -> None:
    """``policy.json`` (what `training.policy.load_policy` reads) and ``summary.json``."""
    final, onnx_path = result.checkpoint, result.onnx
    hashes = {final.name: final_sha256, onnx_path.name: sha256_file(onnx_path)}
    hashes["config.json"] = sha256_file(result.directory / "config.json")
    write_json(
        result.directory / "policy.json",
        with_digest(
            {
                **record,
                "checkpoint": final.name,
                "onnx": onnx_path.name,
                "sha256": hashes,
                "onnx_max_abs_diff": result.onnx_max_abs_diff,
                "env_steps": result.env_steps,
                "final_mae_mm": result.final_mae_mm,
            }
        ),
    )
    write_json(
        result.directory / "summary.json",
        {
            **result.summary_json(),
            "start_mae_mm": result.start_mae_mm,
            "initial_mae_mm": result.initial_mae_mm,
            "wall_s_to_mm": result.wall_s_to_mm,
            "clipping": result.clipping,
        },
    )


def train(
    level: TrainLevel,
    cfg: TrainConfig,
    out_dir: str | Path,
    *,
    spec: ArmSpec | None = None,
    device: str = "cpu",
    resume: bool = False,
    prior: TorchPrior | None = None,
    stop_at_mm: float | None = None,
    progress: ProgressFn | None = None,
) -> TrainResult:
    """Train a reaching policy with rsl-rl PPO on `level` and write a policy directory.

    Args:
        level: The training level: a `fidelity_levels.protocol.TorchLevel` (``pcc``, ``reduced``), or a level in time
            (``reduced_time``: `fidelity_levels.reduced_time.ReducedTimeModel`, with ``cfg.env.control_period`` its
            control period; see `training.time_env`).
        cfg: Training config (not modified).
        out_dir: The policy directory (created; an existing run is continued only with ``resume=True``).
        spec: The arm; defaults to ``level.spec``.
        device: Torch device for the environments, the level and PPO (``"cpu"``, ``"cuda"``).
        resume: Continue the run in `out_dir` from its newest valid checkpoint up to ``cfg.total_env_steps``
            (a damaged newer one is skipped with a warning; see `training.checkpoint.find_resume_point`).
        prior: IK prior override (tests); defaults to PCC IK for ``cfg.env.prior == "ik"``.
        stop_at_mm: Stop early once the held-out MAE is at or below this [mm].
        progress: Called with each learning-curve row as it is measured.

    Returns:
        The run's summary; the same numbers are in the directory's ``summary.json``.

    Raises:
        SoftarmInputError: If `out_dir` holds a run and ``resume`` is False, or ``resume`` is True and `out_dir`
            holds no run.
        SoftarmInputError: If `stop_at_mm` is not a positive number, or when resuming a run made for another arm,
            level or config, or one whose checkpoints are all damaged.
    """
    _check_stop_at_mm(stop_at_mm)
    spec = level.spec if spec is None else spec
    level_name = level_name_of(level)
    directory = Path(out_dir)
    point = _open_run(directory, cfg, spec, level, level_name, resume, device)

    _seed_everything(cfg.seed)
    env = make_env(level, cfg, spec, prior, device)
    eval_tasks = held_out_tasks(env.mdp, cfg)
    rsl_cfg = to_rsl_rl_dict(cfg)
    with contextlib.ExitStack() as stack:
        log = stack.enter_context((directory / "rsl_rl.log").open("a", encoding="utf-8"))
        runner = _build_runner(env, cfg, directory, device, log)
        stack.callback(_close_writer, runner)  # also when learning fails
        if point is None:
            _shrink_actor_output(runner, cfg.actor_output_init_scale)
        record = _run_record(spec, level, level_name, cfg, device)
        write_json(directory / "config.json", {**record, "train_config": cfg.to_dict(), "rsl_rl": rsl_cfg})
        if point is None:
            run = _start(runner, env, eval_tasks, progress)
        else:
            run = _restore(runner, env, point)
            write_train_state(directory, run)  # the record of the point resumed from (older ones when it fell back)
        _learn(
            runner,
            env,
            cfg,
            directory,
            eval_tasks,
            run,
            log,
            first_chunk=point is None,
            stop_at_mm=stop_at_mm,
            progress=progress,
        )
        final = directory / "model_final.pt"
        final_sha256 = save_checkpoint(runner, final, {"iterations_done": run.iterations_done})
        _write_curve(directory, run.curve)

    actor = runner.alg.get_policy()
    onnx_path, diff = _export_onnx(actor, env, directory)
    curve = run.curve
    result = TrainResult(
        directory=directory,
        prior=cfg.env.prior,
        level=level_name,
        seed=cfg.seed,
        env_steps=int(curve[-1]["env_steps"]),
        wall_s=float(curve[-1]["wall_s"]),
        start_mae_mm=run.start_mae_mm,
        initial_mae_mm=run.initial_mae_mm,
        final_mae_mm=float(curve[-1]["mae_mm"]),
        steps_to_mm=first_crossings(curve),
        steps_to_mm_interval=crossing_intervals(curve),
        wall_s_to_mm=first_crossings(curve, column="wall_s"),
        checkpoint=final,
        onnx=onnx_path,
        onnx_max_abs_diff=diff,
        curve=curve,
        clipping=env.clipping_fractions(),
    )
    _write_records(result, record, final_sha256)
    return result
