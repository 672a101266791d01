"""A lab's own target paths: a trajectory named by a CSV target file (`--targets`), wherever a built-in curve can
be named — its rows as they are, its closed polyline as the moving target, its lap time from the circle's speed,
and the command-line flags that name it."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from softarm_fem import default_arm
from softarm_fem.errors import SoftarmInputError
from validation.cli import build_parser, main
from validation.cli._common import tasks_from_args
from validation.studies.evaluation.in_time.run import (
    DEFAULT_SPEED,
    FINE_POINTS,
    TimeEvaluationConfig,
    config_dict,
    moving_targets,
    plan_episodes,
)
from validation.studies.evaluation.static.run import EvaluationConfig
from validation.studies.fidelity.run import ValidationConfig
from validation.trajectories import (
    check_trajectory,
    circle,
    closed_polyline_length,
    is_target_file,
    resolve_trajectory,
    trajectory,
    trajectory_stem,
)

SQUARE_MM = np.array([[40.0, 40.0, -360.0], [-40.0, 40.0, -360.0], [-40.0, -40.0, -360.0], [40.0, -40.0, -360.0]])
"""docs/measurements.md's example: a square of 80 mm side, 360 mm below the mount (320 mm around)."""


def write_targets(path, points_mm: np.ndarray) -> str:
    rows = "\n".join(",".join(f"{v:.12g}" for v in p) for p in points_mm)
    path.write_text(f"# test targets\nx_mm,y_mm,z_mm\n{rows}\n")
    return str(path)


@pytest.fixture
def square(tmp_path) -> str:
    return write_targets(tmp_path / "square.csv", SQUARE_MM)


def test_a_target_file_is_its_rows_whatever_the_point_count(square):
    assert is_target_file(square) and is_target_file("LAB/Path.CSV") and not is_target_file("circle")
    for n in (1, 50, 1000):
        np.testing.assert_allclose(trajectory(square, n), SQUARE_MM * 1e-3, rtol=1e-15)
    assert trajectory("circle", 7).shape == (7, 3)  # n still sizes a built-in curve
    assert closed_polyline_length(trajectory(square)) == pytest.approx(0.320, rel=1e-14)
    assert trajectory_stem(square) == "square" and trajectory_stem("viviani") == "viviani"


def test_a_resolved_target_file_is_its_rows_read_once(square, monkeypatch):
    import validation.trajectories as trajectories

    reads: list[str] = []
    real = trajectories.load_targets
    monkeypatch.setattr(trajectories, "load_targets", lambda path: reads.append(str(path)) or real(path))
    rec = resolve_trajectory(square, 3)
    assert reads == [square]
    assert (rec.name, rec.stem, rec.from_file) == (square, "square", True)
    np.testing.assert_array_equal(rec.points, real(square))  # the same numbers as the file read directly
    np.testing.assert_array_equal(rec.points, trajectory(square, 3))
    assert rec.resampled(1000) is rec  # a file's rows whatever the point count


def test_an_evaluation_in_time_reads_each_target_file_once(square, monkeypatch):
    import validation.trajectories as trajectories

    reads: list[str] = []
    real = trajectories.load_targets
    monkeypatch.setattr(trajectories, "load_targets", lambda path: reads.append(str(path)) or real(path))
    config = TimeEvaluationConfig(
        trajectories=("circle", square), payloads=(0.1,), controllers=("ik_open_loop",), plants=("fem_static",),
        control_hz=(10.0, 5.0), budget_trajectories=(square,),
    )  # fmt: skip
    episodes = plan_episodes(default_arm(), {}, config)  # the points and the moving task, the budget: no FE work
    config_dict(config, default_arm())
    assert reads == [square]
    assert {(e.task, e.trajectory) for e in episodes} == {
        (t, n) for t in ("points", "moving") for n in ("circle", square)
    }


def test_check_trajectory_refuses_an_unknown_name_and_a_malformed_file(tmp_path):
    with pytest.raises(SoftarmInputError, match="unknown trajectory 'square'; valid trajectories: circle, viviani, or"):
        check_trajectory("square")
    bad = tmp_path / "bad.csv"
    bad.write_text("x_mm,y_mm,z_mm\n1,2,abc\n")
    with pytest.raises(SoftarmInputError, match=r"bad\.csv.*line 2.*z_mm.*'abc' is not a number \[mm\]"):
        check_trajectory(str(bad))
    with pytest.raises(SoftarmInputError, match=r"target file .*missing\.csv does not exist"):
        check_trajectory(str(tmp_path / "missing.csv"))
    for config in (ValidationConfig, EvaluationConfig, TimeEvaluationConfig):  # every study checks on construction
        with pytest.raises(SoftarmInputError, match=r"bad\.csv"):
            config(trajectories=(str(bad),))


def test_a_files_moving_target_runs_along_its_closed_polyline(square):
    # 320 mm around from (40, 40): phase 1/8 is 40 mm along the first edge, its middle; 0.9 is 288 mm, 48 mm up the
    # closing edge from (40, -40) back to the start
    got = moving_targets(resolve_trajectory(square), np.array([0.0, 0.125, 0.375, 0.625, 0.9, 1.0, -0.875]))
    expected_mm = [[40, 40, -360], [0, 40, -360], [-40, 0, -360], [0, -40, -360], [40, 8, -360], [40, 40, -360],
                   [0, 40, -360]]  # fmt: skip
    np.testing.assert_allclose(got, np.array(expected_mm) * 1e-3, rtol=0, atol=1e-15)


def test_builtin_moving_targets_are_linear_between_the_fine_points():
    phase = np.random.default_rng(0).uniform(-1.0, 2.0, 500)
    for name in ("circle", "viviani"):
        pts = trajectory(name, FINE_POINTS)
        s = np.mod(phase, 1.0) * FINE_POINTS
        i = np.floor(s).astype(int)
        direct = pts[i] + (s - i)[:, None] * (pts[(i + 1) % FINE_POINTS] - pts[i])
        np.testing.assert_allclose(moving_targets(resolve_trajectory(name), phase), direct, rtol=0, atol=1e-15)


def test_a_files_lap_time_is_its_length_at_the_circles_speed(square):
    circle_lap = closed_polyline_length(trajectory("circle", FINE_POINTS)) / DEFAULT_SPEED
    assert circle_lap == pytest.approx(10.0, rel=1e-14) and DEFAULT_SPEED == pytest.approx(0.0628, rel=1e-3)
    config = TimeEvaluationConfig(
        trajectories=(square,), payloads=(0.1,), controllers=("ik_open_loop",), plants=("fem_static",),
        control_hz=(10.0,), effects_budget=False,
    )  # fmt: skip
    lap = 0.320 / DEFAULT_SPEED  # 5.09 s
    assert config.lap_time(square) == pytest.approx(lap, rel=1e-12)
    assert config_dict(config, default_arm())["lap_times"][square] == pytest.approx(lap, rel=1e-12)
    assert dataclasses.replace(config, lap_times=((square, 3.0),)).lap_time(square) == 3.0
    episodes = plan_episodes(default_arm(), {}, config)  # the PCC IK of every target: no FE work
    points = [e for e in episodes if e.task == "points"]
    assert [e.point for e in points] == [0, 1, 2, 3]  # every row a fixed target, whatever config.points is
    np.testing.assert_allclose([e.targets[0] for e in points], SQUARE_MM * 1e-3, rtol=1e-15)
    (moving,) = (e for e in episodes if e.task == "moving")
    assert len(moving.targets) == round(lap * 10.0) + 1


def test_a_file_of_one_point_has_no_lap_time_of_its_own(tmp_path):
    one = write_targets(tmp_path / "one.csv", SQUARE_MM[:1])
    with pytest.raises(SoftarmInputError, match=r"lap time of '.*one\.csv' 0.0 s is outside .* give its lap time"):
        TimeEvaluationConfig(trajectories=(one,))
    TimeEvaluationConfig(trajectories=(one,), tasks=("points",))  # a fixed target needs no lap
    held = TimeEvaluationConfig(trajectories=(one,), lap_times=((one, 2.0),))
    assert held.lap_time(one) == 2.0
    np.testing.assert_allclose(
        moving_targets(resolve_trajectory(one), np.array([0.0, 0.5])), SQUARE_MM[[0, 0]] * 1e-3, rtol=1e-15
    )


def tasks(argv: list[str]) -> tuple[str, ...]:
    return tasks_from_args(build_parser().parse_args(["validate", *argv]))[0]


def test_targets_flag_appends_files_and_trajectories_none_keeps_only_them(square):
    assert tasks([]) == ("circle", "viviani")
    assert tasks(["--targets", square]) == ("circle", "viviani", square)
    assert tasks(["--trajectories", "viviani", "--targets", f"{square},{square}"]) == ("viviani", square)
    assert tasks(["--trajectories", "none", "--targets", square]) == (square,)
    with pytest.raises(SoftarmInputError, match="--trajectories none leaves nothing to run; give target files"):
        tasks(["--trajectories", "none"])
    with pytest.raises(SoftarmInputError, match="--targets 'lab.txt' is not a CSV file"):
        tasks(["--targets", "lab.txt"])


def test_a_missing_target_file_is_refused_with_its_name_before_any_work(tmp_path, capsys):
    missing = str(tmp_path / "lab_path.csv")
    for argv in (["validate"], ["evaluate"], ["evaluate", "--time"]):
        assert main([*argv, "--targets", missing]) == 2
        err = capsys.readouterr().err
        assert f"target file {missing} does not exist" in err and "Traceback" not in err


def test_evaluate_time_names_a_target_file_in_the_budget_and_the_lap_times(square):
    from validation.cli._evaluate_time import time_config_from_args

    def config(*flags: str) -> TimeEvaluationConfig:
        return time_config_from_args(build_parser().parse_args(["evaluate", "--time", "--targets", square, *flags]))

    assert config("--budget-trajectories", square).budget_trajectories == (square,)
    assert config("--lap-times", f"{square}=7").lap_time(square) == 7.0
    with pytest.raises(SoftarmInputError, match="--budget-trajectories: unknown 'other.csv'"):
        config("--budget-trajectories", "other.csv")


def test_validate_runs_a_three_point_target_file_end_to_end(tmp_path):
    path = write_targets(tmp_path / "lab.csv", circle()[[0, 10, 25]] * 1e3)  # three points of the reachable circle
    out = tmp_path / "v.json"
    argv = ["validate", "--trajectories", "none", "--targets", path, "--payloads", "100", "--no-budget"]
    assert main([*argv, "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert {(r["trajectory"], r["metric"]) for r in rows} == {(path, "forward"), (path, "ik_open_loop")}
    assert all(r["n"] == 3 and r["failed"] == 0 for r in rows)
    assert np.isfinite([r["mae_mm"] for r in rows]).all()
