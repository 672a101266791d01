"""An animation of one episode of the evaluation in time: the FE arm moving, the pressures and the error in time.

The FE plant in time is deterministic given its commands (the sensor's noise only changes what the controller
read, and so the commands it chose, which the result holds), so the arm's backbone at each control instant is
reconstructed by replaying the recorded commands on a fresh `fidelity_levels.time_fe.TimeFEPlant` with the
episode's settings, as `run_episode` built it; the replayed tips are checked against the recorded ones.

The animation (`animate_episode`) shows, left, the backbone at time t in 3-D with the current target, the reference
curve (dashed) and the true tip's trace so far; right, the six commanded pressures [kPa] and the tip error [mm]
against time, with a cursor at t. It is written as a GIF (Pillow) or an MP4 (ffmpeg, where installed).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from fidelity_levels.time_fe import Effects, TimeFEPlant
from softarm_fem import ArmSpec
from softarm_fem.beam import SolverNotConvergedError
from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import write_atomic
from validation.plots import pyplot
from validation.studies.evaluation.in_time.episodes import Episode, EpisodeResult
from validation.units import to_g, to_kpa, to_mm

MAX_FRAMES = 200  # [-] frames of an animation by default; a longer episode's control instants are subsampled
MAX_FPS = 30.0  # [1/s] the default frame rate is real time, but no faster than this
MIN_FPS = 1.0  # [1/s] and no slower than this
REPLAY_TOLERANCE = 1e-9  # [m] largest distance of a replayed tip from the recorded one (the plant is deterministic)
ANIMATION_SUFFIXES = (".gif", ".mp4")
"""The file types `animate_episode` writes: `.gif` (Pillow) and `.mp4` (ffmpeg)."""


class ReplayMismatchError(RuntimeError):
    """The replayed tips differ from the recorded ones: the episode's settings do not rebuild its plant."""


def replay_plant(spec: ArmSpec, episode: Episode) -> TimeFEPlant:
    """A fresh time plant with the settings `run_episode` gives the episode's plant (its integrator step rule)."""
    period = 1.0 / episode.control_hz
    # as run_episode: with every effect off one static solve per control period
    step_size = period if episode.effects == Effects.none() else episode.step_size
    return TimeFEPlant(spec, episode.fe_settings, episode.effects, step_size, period)


def _plant_backbone(plant: TimeFEPlant) -> np.ndarray:
    """The plant's FE node positions (M, 3) [m], base to tip, at its current time."""
    return np.asarray(plant.backbone(), dtype=float)


def resample_backbone(nodes: np.ndarray, points: int) -> np.ndarray:
    """`points` points spaced evenly in arc length along a polyline (M, 3) [m], base and tip included.

    Returns:
        Shape: (points, 3) [m].
    """
    seg = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    u = np.linspace(0.0, s[-1], points)
    return np.stack([np.interp(u, s, nodes[:, j]) for j in range(3)], axis=1)


def replay_backbones(spec: ArmSpec, episode: Episode, result: EpisodeResult, points: int | None = None) -> np.ndarray:
    """The FE backbone at each control instant of an episode, from its recorded commands replayed on a new plant.

    Args:
        spec: the arm the episode ran on.
        episode: the episode (its plant's settings, payload and sensor seed).
        result: what `run_episode` recorded for it (its commands).
        points: points per backbone, evenly spaced in arc length from base to tip; None: the FE nodes.

    Returns:
        Backbones, base to tip. Shape: (N + 1, K, 3) [m]; rows from a failed step on are NaN (as the result's).

    Raises:
        SoftarmInputError: `points` not an integer >= 2, or a result whose shape does not fit the episode.
        ReplayMismatchError: a replayed tip more than `REPLAY_TOLERANCE` from the recorded one.
    """
    if points is not None and (isinstance(points, bool) or not isinstance(points, int) or points < 2):
        raise SoftarmInputError(f"points {points!r} per backbone must be an integer >= 2 (or None: the FE nodes)")
    n = episode.steps
    commands = np.asarray(result.commands, dtype=float)
    tips = np.asarray(result.tips, dtype=float)
    if commands.shape != (n + 1, 6) or tips.shape != (n + 1, 3):
        raise SoftarmInputError(
            f"the result has commands {commands.shape} [Pa] and tips {tips.shape} [m]; the episode's {n} steps need "
            f"({n + 1}, 6) and ({n + 1}, 3)"
        )
    plant = replay_plant(spec, episode)
    nodes: list[np.ndarray] = []
    replayed = np.full((n + 1, 3), np.nan)
    try:
        plant.reset(commands[0], episode.payload, seed=episode.seed)
        replayed[0] = plant.last.tip
        nodes.append(_plant_backbone(plant))
        for k in range(n):
            if not (np.isfinite(commands[k + 1]).all() and np.isfinite(tips[k + 1]).all()):
                break  # the recorded episode failed here
            replayed[k + 1] = plant.step(commands[k + 1]).tip
            nodes.append(_plant_backbone(plant))
    except SolverNotConvergedError:
        pass  # where the recorded run failed too, the rows stay NaN (checked below)
    done = len(nodes)
    gap = float(np.max(np.abs(replayed[:done] - tips[:done]))) if done else math.inf
    if done < int(np.isfinite(tips).all(axis=1).sum()) or not gap <= REPLAY_TOLERANCE:
        raise ReplayMismatchError(
            f"replaying {episode.controller} on {episode.plant}: {done} of {n + 1} instants replayed, largest tip "
            f"difference {to_mm(gap):.3g} mm (tolerance {to_mm(REPLAY_TOLERANCE):.1g} mm)"
        )
    count = len(nodes[0]) if points is None else points
    out = np.full((n + 1, count, 3), np.nan)
    for k, x in enumerate(nodes):
        out[k] = x if points is None else resample_backbone(x, points)
    return out


def frame_indices(steps: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """The control instants drawn: every one of 0..steps if they fit in `max_frames`, else `max_frames` of them
    evenly spread, the first and the last included. Shape: (F,)."""
    if isinstance(max_frames, bool) or not isinstance(max_frames, int) or max_frames < 2:
        raise SoftarmInputError(f"max_frames {max_frames!r} must be an integer >= 2")
    if steps + 1 <= max_frames:
        return np.arange(steps + 1)
    return np.unique(np.round(np.linspace(0, steps, max_frames)).astype(int))


def _writer(path: Path, fps: int) -> Any:
    """The matplotlib writer for the file's suffix (checked)."""
    from matplotlib import animation

    suffix = path.suffix.lower()
    if suffix == ".gif":
        return animation.PillowWriter(fps=fps)
    if suffix == ".mp4":
        if not animation.FFMpegWriter.isAvailable():
            raise SoftarmInputError(
                f"writing {path.name}: an .mp4 needs ffmpeg, which is not installed (not found on PATH); write a "
                ".gif instead, or install ffmpeg"
            )
        return animation.FFMpegWriter(fps=fps)
    raise SoftarmInputError(
        f"animation file {path.name!r}: suffix {path.suffix!r} is not one of {', '.join(ANIMATION_SUFFIXES)}"
    )


def _limits(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre (3,) [m] and half width [m] of a cube holding every finite point (N, 3), with a 5 % margin."""
    p = points[np.isfinite(points).all(axis=1)]
    lo, hi = p.min(axis=0), p.max(axis=0)
    return (lo + hi) / 2.0, max(float(np.max(hi - lo)) / 2.0 * 1.05, 1e-3)


def animate_episode(
    spec: ArmSpec,
    episode: Episode,
    result: EpisodeResult,
    path: str | Path,
    *,
    fps: float | None = None,
    backbones: np.ndarray | None = None,
    max_frames: int = MAX_FRAMES,
) -> Path:
    """Write an animation of an episode: the FE arm in 3-D at each drawn instant, the pressures and the error.

    Args:
        spec: the arm the episode ran on.
        episode: the episode.
        result: what `run_episode` recorded for it.
        path: the file to write, `.gif` or `.mp4` (written atomically; its folder is created).
        fps: frames per second [1/s], rounded to a whole number >= 1; default real time (the drawn instants'
            rate), within [1, 30].
        backbones: the backbones from `replay_backbones` (N + 1, K, 3) [m]; default: replayed here.
        max_frames: most frames; a longer episode's control instants are subsampled evenly.

    Returns:
        The path written.

    Raises:
        SoftarmInputError: a suffix other than .gif or .mp4, an .mp4 without ffmpeg, an fps that is not a finite
            number > 0, backbones whose shape does not fit the episode.
        ReplayMismatchError: as `replay_backbones`.
    """
    path = Path(path)
    n = episode.steps
    frames = frame_indices(n, max_frames)
    if fps is None:
        rate = episode.control_hz * (len(frames) - 1) / n if n else MIN_FPS
        fps = min(max(rate, MIN_FPS), MAX_FPS)
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not 0.0 < fps < math.inf:
        raise SoftarmInputError(f"fps {fps!r} 1/s must be a finite number > 0 1/s")
    writer = _writer(path, max(1, round(fps)))  # the suffix is checked before any FE work
    if backbones is None:
        backbones = replay_backbones(spec, episode, result)
    bb = np.asarray(backbones, dtype=float)
    if bb.ndim != 3 or bb.shape[0] != n + 1 or bb.shape[2] != 3:
        raise SoftarmInputError(f"backbones must have shape ({n + 1}, K, 3) [m], got {bb.shape}")
    plt = pyplot()
    from matplotlib.animation import FuncAnimation

    fig, update = _figure(plt, episode, result, bb, frames)
    try:
        animation = FuncAnimation(fig, update, frames=[int(k) for k in frames], blit=False, repeat=False)
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / f"animation{path.suffix.lower()}"
            animation.save(str(out), writer=writer)
            data = out.read_bytes()
    finally:
        plt.close(fig)
    return write_atomic(path, data)


def _title(episode: Episode, t: float) -> str:
    """The figure's title at time t [s]."""
    effects = "" if episode.plant == "fem_time" and episode.effects.label == "all" else f" ({episode.effects.label})"
    return (
        f"{episode.controller} on {episode.plant}{effects}, {episode.trajectory} ({episode.task}), "
        f"{to_g(episode.payload):g} g, {episode.control_hz:g} Hz, t = {t:.2f} s"
    )


def _figure(
    plt: Any, episode: Episode, result: EpisodeResult, bb: np.ndarray, frames: np.ndarray
) -> tuple[Any, Callable[[int], list[Any]]]:
    """The figure drawn at the first frame, and its update to control instant k."""
    from matplotlib.ticker import FuncFormatter

    times = np.asarray(result.times, dtype=float)
    tips = np.asarray(result.tips, dtype=float)
    targets = np.asarray(episode.targets, dtype=float)
    fig = plt.figure(figsize=(11.0, 5.5))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.15, 1.0), hspace=0.35, wspace=0.25)
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    ax_p = fig.add_subplot(grid[0, 1])
    ax_e = fig.add_subplot(grid[1, 1], sharex=ax_p)

    centre, half = _limits(np.concatenate([bb.reshape(-1, 3), targets, tips]))
    for set_lim, c in zip((ax3.set_xlim, ax3.set_ylim, ax3.set_zlim), centre, strict=True):
        set_lim(c - half, c + half)
    ax3.set_box_aspect((1.0, 1.0, 1.0))
    ax3.set_xlabel("x [mm]")
    ax3.set_ylabel("y [mm]")
    ax3.set_zlabel("z [mm]")
    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        axis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{to_mm(v):.0f}"))
    ax3.plot(*targets.T, "--", color="0.5", lw=1.0, label="reference")
    (arm,) = ax3.plot([], [], [], "-o", color="C0", lw=2.5, ms=2.5, label="FE backbone")
    (trace,) = ax3.plot([], [], [], "-", color="C3", lw=1.0, label="true tip")
    (target,) = ax3.plot([], [], [], "*", color="C2", ms=12, label="target")
    ax3.legend(loc="upper left", fontsize=8)

    kpa = to_kpa(np.asarray(result.commands, dtype=float))
    for j in range(6):
        ax_p.step(times, kpa[:, j], where="pre", lw=1.2, label=f"chamber {j + 1}")
    ax_p.set_ylabel("command [kPa]")
    ax_p.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), fontsize=7, ncol=6, frameon=False, handlelength=1.2)
    ax_e.plot(times, to_mm(np.asarray(result.errors, dtype=float)), color="k", lw=1.2)
    ax_e.set_ylabel("tip error [mm]")
    ax_e.set_xlabel("t [s]")
    ax_e.set_xlim(times[0], times[-1] if len(times) > 1 else times[0] + 1.0)
    cursors = [ax.axvline(times[0], color="C3", lw=1.0) for ax in (ax_p, ax_e)]
    title = fig.suptitle(_title(episode, float(times[0])), fontsize=10)

    def update(k: int) -> list[Any]:
        x = bb[k]
        arm.set_data_3d(x[:, 0], x[:, 1], x[:, 2])
        so_far = tips[: k + 1]
        trace.set_data_3d(so_far[:, 0], so_far[:, 1], so_far[:, 2])
        target.set_data_3d(targets[k : k + 1, 0], targets[k : k + 1, 1], targets[k : k + 1, 2])
        for c in cursors:
            c.set_xdata([times[k], times[k]])
        title.set_text(_title(episode, float(times[k])))
        return [arm, trace, target, *cursors, title]

    update(int(frames[0]))
    return fig, update


__all__ = [
    "ANIMATION_SUFFIXES",
    "MAX_FRAMES",
    "REPLAY_TOLERANCE",
    "ReplayMismatchError",
    "animate_episode",
    "frame_indices",
    "replay_backbones",
    "replay_plant",
    "resample_backbone",
]
