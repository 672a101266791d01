"""The paper's test trajectories (§3.2, §4.2): a circle of radius 100 mm in a horizontal plane and a Viviani curve,
50 uniformly spaced points each, placed where the default arm reaches them.

Placement (default arm, hanging from the origin along -z, rest length 340 mm): at 100 mm off axis the PCC tip can be
anywhere between z = -384 mm and -310 mm, and on the axis between -387 mm and -340 mm (`softarm workspace`). Gravity
and payload sag the real arm, so the trajectories sit in the lower part of that shell, where the FE arm still reaches
them under 300 g: the circle at z = -360 mm, the Viviani curve between -377 and -353 mm.

Viviani's curve is the intersection of a sphere of radius 2a with a cylinder of radius a through the sphere's centre:
x = a (1 + cos t), y = a sin t, z = 2a sin(t/2), t in [-2 pi, 2 pi). Its xy projection is the circle through the arm
axis with diameter 2a = 100 mm (the circle's radius, so the two curves span the same lateral range). Its full
height (4a = 200 mm) is far more than the 340 mm arm can span at zero offset, so the height is scaled to
2 * 12 mm: z = z0 + h sin(t/2). It keeps its figure-eight, its self-crossing at (2a, 0, z0) and its passes through the
arm axis at two heights (t = +-pi) — the 3D character the paper tests.

A lab's own path: wherever a trajectory is named, a name ending in `.csv` is a target file (`load_targets`,
docs/measurements.md), whose rows are the points as they are, in order.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Protocol

import numpy as np

from softarm_fem.errors import SoftarmInputError
from validation.csv_format import read_csv_table
from validation.paper import TRAJECTORY_POINTS
from validation.studies.measurements.format import TIP_COLUMNS
from validation.units import MM

N_POINTS = TRAJECTORY_POINTS  # paper §3.2: 50 uniformly selected points per trajectory


@dataclass(frozen=True)
class CircleSpec:
    """Horizontal circle about the arm axis."""

    radius: float = 0.100  # [m] paper §3.2
    height: float = -0.360  # [m] world z of the circle's plane (lower half of the reachable shell at 100 mm)
    centre_xy: tuple[float, float] = (0.0, 0.0)  # [m] centre in the world xy-plane (on the arm axis)


@dataclass(frozen=True)
class VivianiSpec:
    """Viviani curve with its height scaled to the arm's reachable shell."""

    a: float = 0.050  # [m] cylinder radius: lateral extent 0..2a = 0..100 mm
    height: float = -0.365  # [m] z0, world z of the self-crossing
    half_height: float = 0.012  # [m] h, z spans z0 +- h
    centre_xy: tuple[float, float] = (0.0, 0.0)  # [m] where the curve meets the arm axis


def circle(spec: CircleSpec = CircleSpec(), n: int = N_POINTS) -> np.ndarray:
    """n points (n, 3) [m] uniformly spaced in angle (= in arc length) on the circle, starting at +x."""
    t = 2.0 * np.pi * np.arange(n) / n
    cx, cy = spec.centre_xy
    return np.stack([cx + spec.radius * np.cos(t), cy + spec.radius * np.sin(t), np.full(n, spec.height)], 1)


def viviani(spec: VivianiSpec = VivianiSpec(), n: int = N_POINTS) -> np.ndarray:
    """n points (n, 3) [m] uniformly spaced in arc length along the (height-scaled) Viviani curve."""
    # arc length is not linear in t: resample a fine polyline at equal arc-length steps
    t_fine = np.linspace(-2.0 * np.pi, 2.0 * np.pi, 20001)
    pts = _viviani_at(spec, t_fine)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    s_target = s[-1] * np.arange(n) / n  # closed curve: the end point equals the start, so it is left out
    t = np.interp(s_target, s, t_fine)
    return _viviani_at(spec, t)


def _viviani_at(spec: VivianiSpec, t: np.ndarray) -> np.ndarray:
    cx, cy = spec.centre_xy
    return np.stack(
        [cx + spec.a * (1.0 + np.cos(t)), cy + spec.a * np.sin(t), spec.height + spec.half_height * np.sin(t / 2.0)],
        1,
    )


class TrajectoryFunction(Protocol):
    """A named test trajectory: its points (n, 3) [m], with its own default shape."""

    def __call__(self, *, n: int = N_POINTS) -> np.ndarray: ...


TRAJECTORIES: dict[str, TrajectoryFunction] = {"circle": circle, "viviani": viviani}
"""The named test trajectories: name -> function returning (50, 3) [m]."""


def is_target_file(name: str) -> bool:
    """Whether trajectory `name` is a lab's target file (a name ending in `.csv`, any case; `load_targets`) rather
    than a built-in curve of `TRAJECTORIES`."""
    return name.lower().endswith(".csv")


@dataclass(frozen=True, eq=False)
class ResolvedTrajectory:
    """A trajectory name resolved once: what it names and its points, passed on to everything that uses them.

    Attributes:
        name: the name as given, a built-in curve's or a target file's path (the key of rows and tables).
        stem: the name as part of a file name: a built-in's name, a target file's stem (`lab/square.csv`: `square`).
        points: the targets, in order: N points of a built-in curve uniformly spaced in its arc length (the end
            point, equal to the start, left out), or a target file's rows as they are. Shape: (N, 3) [m]. Shared by
            every user of the record: never written to.
        from_file: a lab's target file (`load_targets`) rather than a built-in curve of `TRAJECTORIES`.
    """

    name: str
    stem: str
    points: np.ndarray
    from_file: bool

    def resampled(self, n: int) -> ResolvedTrajectory:
        """The same trajectory with n points of its built-in curve; a target file's rows stay as they are."""
        if self.from_file or len(self.points) == n:
            return self
        return replace(self, points=_curve_points(self.name, n))


def resolve_trajectory(name: str, n: int = N_POINTS) -> ResolvedTrajectory:
    """Resolve trajectory `name` once: a built-in curve's n points, or a target file read (its rows, whatever n is).

    Raises:
        SoftarmInputError: an unknown name, listing the valid ones; a target file that `load_targets` refuses,
            naming the file, the line and the column; n < 1 for a built-in curve.
    """
    if is_target_file(name):
        return ResolvedTrajectory(name, Path(name).stem, load_targets(name), from_file=True)
    check_trajectory(name)
    return ResolvedTrajectory(name, name, _curve_points(name, n), from_file=False)


def resolve_trajectories(names: Iterable[str], n: int = N_POINTS) -> dict[str, ResolvedTrajectory]:
    """Each of `names` resolved once (`resolve_trajectory`; a name given twice once), in the order given."""
    return {name: resolve_trajectory(name, n) for name in dict.fromkeys(names)}


def _curve_points(name: str, n: int) -> np.ndarray:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise SoftarmInputError(f"points {n!r} of trajectory '{name}' must be an integer >= 1")
    return TRAJECTORIES[name](n=int(n))


def check_trajectory(name: str) -> None:
    """Refuse a trajectory that is neither a built-in curve nor a readable target file, before any work.

    Raises:
        SoftarmInputError: an unknown name, listing the valid ones; a target file that `load_targets` refuses,
            naming the file, the line and the column.
    """
    if is_target_file(name):
        load_targets(name)
    elif name not in TRAJECTORIES:
        raise SoftarmInputError(
            f"unknown trajectory '{name}'; valid trajectories: {', '.join(TRAJECTORIES)}, or a target file NAME.csv "
            "with the header x_mm,y_mm,z_mm"
        )


def trajectory(name: str, n: int = N_POINTS) -> np.ndarray:
    """Points [m] of trajectory `name` (`resolve_trajectory(name, n).points`): n points (n, 3) of a built-in curve;
    a target file's rows (K, 3) as they are, in order, whatever n is. A clear error lists the valid names."""
    return resolve_trajectory(name, n).points


def trajectory_stem(name: str) -> str:
    """Trajectory `name` as part of a file name: a built-in's name, a target file's stem (`lab/square.csv`:
    `square`)."""
    return Path(name).stem if is_target_file(name) else name


def closed_polyline_length(points: np.ndarray) -> float:
    """Length [m] of the closed polyline through points (K, 3) [m], in order and from the last back to the first."""
    return float(np.linalg.norm(points - np.roll(points, 1, axis=0), axis=1).sum())


def representative_targets() -> np.ndarray:
    """Three targets (3, 3) [m] that span the test trajectories' poses, for backbone figures: a circle point, the
    Viviani curve's self-crossing (both 100 mm off axis) and the Viviani point nearest the arm's axis."""
    viv = viviani()
    nearest_axis = int(np.argmin(np.hypot(viv[:, 0], viv[:, 1])))
    return np.vstack([circle()[[0]], viv[[0]], viv[[nearest_axis]]])


MAX_POINTS = 1_000
"""[-] The most points of a built-in trajectory a study may ask for (the paper's have 50; each is a target of every
controller, payload and plant)."""
MAX_TARGET_ROWS = 10_000
"""[-] The most rows a target file may have (each row is a fixed target of the points task)."""


def load_targets(path: str | Path) -> np.ndarray:
    """Target points (K, 3) [m] from a CSV file with the header `x_mm,y_mm,z_mm` (any column order; `#` lines are
    comments), one point per row, in the world frame of the arm (docs/measurements.md).

    Raises:
        SoftarmInputError: naming the file, the line and the column: the file is missing, empty or has no rows, a
            column is missing, unknown or in another unit (`x_m`), a value is not a finite number, or the file has
            more than `MAX_TARGET_ROWS` rows.
    """
    table = read_csv_table(path, dict.fromkeys(TIP_COLUMNS, "length"), what="target file", max_rows=MAX_TARGET_ROWS)
    return np.stack([table.columns[name] for name in TIP_COLUMNS], axis=1) * MM
