"""Checkpoints of a training run and the state it resumes from.

After every held-out evaluation `training.runner.train` saves the runner (`OnPolicyRunner.save`'s content) with the
resume state in ``infos`` (iterations done, the environments' state, every random state PPO draws from), atomically,
twice: as ``model_latest.pt`` and as ``model_{it}.pt``, the file rsl-rl itself just wrote for the chunk's last
iteration ``it`` (rewritten with the same weights, the resume state and the next iteration's number). The SHA-256
of each, with the learning curve, is in ``train_state.json``.

`find_resume_point` picks the newest of those that still matches its hash and loads; a damaged one is skipped with a
warning, and the run goes on from the older point: its curve, iteration count and random states are the ones saved
with that checkpoint, and the checkpoints rsl-rl wrote after it are removed (they belong to the discarded branch).
"""

from __future__ import annotations

import json
import random
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import load_tensors, save_tensors, write_json

LATEST = "model_latest.pt"
"""The checkpoint of the last evaluation."""
TRAIN_STATE = "train_state.json"
"""The learning curve so far and the SHA-256 of every resumable checkpoint."""
_NUMBERED = re.compile(r"model_(\d+)\.pt")


def random_states() -> dict[str, Any]:
    """The global random states PPO draws from (torch CPU and CUDA, numpy, Python), as tensors and plain values."""
    legacy = np.random.get_state()  # noqa: NPY002 (the global state libraries use)
    assert isinstance(legacy, tuple)  # the global RandomState is an MT19937: its legacy state is a tuple
    _, keys, pos, has_gauss, gauss = legacy
    out: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": {"keys": torch.as_tensor(keys.astype(np.int64)), "pos": int(pos), "gauss": [int(has_gauss), gauss]},
        "python": random.getstate(),
    }
    if torch.cuda.is_available():
        out["cuda"] = torch.cuda.get_rng_state_all()
    return out


def set_random_states(state: dict[str, Any]) -> None:
    """Restore `random_states`."""
    torch.set_rng_state(state["torch"].cpu())
    n = state["numpy"]
    keys = n["keys"].numpy().astype(np.uint32)
    np.random.set_state(("MT19937", keys, n["pos"], n["gauss"][0], n["gauss"][1]))  # noqa: NPY002
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def save_checkpoint(runner: Any, path: Path, infos: dict[str, Any]) -> str:
    """The runner's checkpoint (`OnPolicyRunner.save`'s content: the algorithm's state dicts, the iteration and
    `infos`), written atomically; returns its SHA-256. rsl-rl's own `save` writes in place, so a kill during the
    write would leave a truncated file."""
    state = runner.alg.save()
    state["iter"] = runner.current_learning_iteration
    state["infos"] = infos
    return save_tensors(path, state)


def restore_checkpoint(runner: Any, state: dict[str, Any]) -> dict[str, Any]:
    """Load a checkpoint's state (as `save_checkpoint` wrote it) into the runner; returns its `infos`."""
    runner.alg.load(state, None, True)
    runner.current_learning_iteration = int(state["iter"])
    return state["infos"]


@dataclass
class RunState:
    """What a run has measured so far, as saved in ``train_state.json``.

    Attributes:
        curve: Learning-curve rows (iteration, env_steps, wall_s, mae_mm, within_5mm), oldest first.
        start_mae_mm: Held-out MAE of the episode start alone [mm].
        initial_mae_mm: Held-out MAE of the untrained policy [mm].
        checkpoints: ``{file name: {"sha256": ..., "iterations_done": ...}}`` of the resumable checkpoints.
    """

    curve: list[dict[str, float]]
    start_mae_mm: float
    initial_mae_mm: float
    checkpoints: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def iterations_done(self) -> int:
        """PPO iterations behind the last curve row."""
        return int(self.curve[-1]["iteration"])

    @property
    def wall_s(self) -> float:
        """Training wall time at the last curve row [s]."""
        return float(self.curve[-1]["wall_s"])


def write_train_state(directory: Path, run: RunState) -> None:
    """Write ``train_state.json`` atomically."""
    write_json(
        directory / TRAIN_STATE,
        {
            "wall_s": run.wall_s,
            "curve": run.curve,
            "start_mae_mm": run.start_mae_mm,
            "initial_mae_mm": run.initial_mae_mm,
            "checkpoints": run.checkpoints,
        },
    )


def save_resume_point(runner: Any, env: Any, directory: Path, run: RunState) -> None:
    """Save the runner and the resume state after an evaluation, and record both files in ``train_state.json``.

    Args:
        runner: The rsl-rl runner, its ``current_learning_iteration`` already the next iteration's number.
        env: The `SoftArmVecEnv` (its `state_dict` is saved).
        directory: The run directory.
        run: The run so far; its last curve row is this evaluation. Its ``checkpoints`` record is updated.
    """
    done = run.iterations_done
    infos = {"iterations_done": done, "env": env.state_dict(), "random": random_states()}
    for name in (f"model_{runner.current_learning_iteration - 1}.pt", LATEST):
        run.checkpoints[name] = {"sha256": save_checkpoint(runner, directory / name, infos), "iterations_done": done}
    write_train_state(directory, run)


@dataclass(frozen=True)
class ResumePoint:
    """A checkpoint to continue from, with the run as it was when that checkpoint was saved.

    Attributes:
        path: The checkpoint file.
        state: Its content (for `restore_checkpoint`).
        run: The run up to that checkpoint (curve truncated to it, checkpoints newer than it dropped).
    """

    path: Path
    state: dict[str, Any]
    run: RunState


def _candidates(saved: dict[str, Any]) -> list[tuple[str, str | None, int | None]]:
    """(file, recorded SHA-256, iterations done) of the recorded checkpoints, newest first, ``model_latest.pt``
    first among equals."""
    if "checkpoints" not in saved:  # a run directory from before per-checkpoint records: its latest only
        return [(LATEST, saved.get("checkpoint_sha256"), None)]
    rows: list[tuple[str, str | None, int]] = [
        (name, rec.get("sha256"), int(rec["iterations_done"])) for name, rec in saved["checkpoints"].items()
    ]
    rows.sort(key=lambda r: (-r[2], r[0] != LATEST))
    return list(rows)  # as the wider row type (the old layout above has no iteration count)


def _check_resumable(state: Any, expected_done: int | None, curve: list[dict[str, Any]]) -> int:
    """Iterations done of a loaded checkpoint; `ValueError` if it is not one that `save_resume_point` wrote for a
    row of `curve`."""
    try:
        done = int(state["infos"]["iterations_done"])
        int(state["iter"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"it holds no resume state ({type(exc).__name__}: {exc})") from exc
    if expected_done is not None and done != expected_done:
        raise ValueError(f"it holds iteration {done}, not the {expected_done} recorded")
    if not any(int(row["iteration"]) == done for row in curve):
        raise ValueError(f"the learning curve has no row for iteration {done}")
    return done


def find_resume_point(directory: Path, device: str) -> ResumePoint | None:
    """The newest valid checkpoint of the run in `directory`, or None if it saved none yet.

    A checkpoint is valid if its bytes match the SHA-256 recorded for it, it loads as tensors only and it holds the
    resume state of a learning-curve row. Newer ones that fail are skipped with a `UserWarning` naming them and the
    one used; the numbered checkpoints after the one used are removed.

    Raises:
        SoftarmInputError: If the run saved checkpoints but none of them is valid (or their record is unreadable).
    """
    state_path = directory / TRAIN_STATE
    if not state_path.exists():
        if (directory / LATEST).exists():
            raise SoftarmInputError(
                f"cannot resume {directory}: it has {LATEST} but no {TRAIN_STATE} recording its hash and learning "
                "curve; start a new run with another --out"
            )
        return None  # the run stopped before its first evaluation: it starts afresh
    try:
        saved = json.loads(state_path.read_text())
        curve = saved["curve"]
        candidates = _candidates(saved)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SoftarmInputError(f"cannot resume {directory}: {TRAIN_STATE} is unreadable ({exc})") from exc
    skipped: dict[str, str] = {}  # file -> why
    for name, sha256, expected_done in candidates:
        path = directory / name
        try:
            state = load_tensors(path, sha256, map_location=device)
            done = _check_resumable(state, expected_done, curve)
        except (FileNotFoundError, ValueError) as exc:
            skipped[name] = str(exc)
            continue
        keep = {
            n: rec
            for n, rec in saved.get("checkpoints", {}).items()
            if n not in skipped and int(rec["iterations_done"]) <= done
        }
        run = RunState(
            curve=[row for row in curve if int(row["iteration"]) <= done],
            start_mae_mm=float(saved["start_mae_mm"]),
            initial_mae_mm=float(saved["initial_mae_mm"]),
            checkpoints=keep,
        )
        if skipped:
            removed = _remove_after(directory, done)
            warnings.warn(
                f"resuming {directory} from {name} (iteration {done}): skipped {_reasons(skipped)}"
                + (f"; removed the later checkpoints {', '.join(removed)}" if removed else ""),
                stacklevel=4,  # the caller of `train`
            )
        return ResumePoint(path=path, state=state, run=run)
    raise SoftarmInputError(
        f"cannot resume {directory}: no valid checkpoint ({_reasons(skipped)}); start a new run with another --out"
    )


def _reasons(skipped: dict[str, str]) -> str:
    return "; ".join(f"{name} ({why})" for name, why in skipped.items())


def _remove_after(directory: Path, iterations_done: int) -> list[str]:
    """Remove ``model_{it}.pt`` for ``it >= iterations_done`` (rsl-rl's files of iterations to be redone)."""
    removed = []
    for path in sorted(directory.glob("model_*.pt")):
        m = _NUMBERED.fullmatch(path.name)
        if m and int(m.group(1)) >= iterations_done:
            path.unlink()
            removed.append(path.name)
    return removed


def checkpoint_env_steps(iteration: int, steps_per_iteration: int) -> int:
    """Env steps of training behind ``model_{iteration}.pt`` [-].

    rsl-rl names a checkpoint by the 0-based index of the last iteration it has done (``OnPolicyRunner.learn``
    saves ``model_{it}.pt`` after the update of iteration ``it``; `training.checkpoint.save_resume_point` rewrites
    that file with ``iterations_done = it + 1``), so ``model_0.pt`` holds one iteration of training, not none.
    """
    return (int(iteration) + 1) * int(steps_per_iteration)
