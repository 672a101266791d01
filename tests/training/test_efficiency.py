"""First threshold crossings of a learning curve and the RRL / RL step ratio."""

from __future__ import annotations

import pytest

from training.config import TrainConfig
from training.efficiency import (
    THRESHOLDS_MM,
    crossing_intervals,
    first_crossings,
    ratio_interval,
    steps_ratio_rrl_over_rl,
)

CURVE = [
    {"env_steps": 0, "wall_s": 0.0, "mae_mm": 40.0},
    {"env_steps": 10, "wall_s": 1.0, "mae_mm": 9.0},
    {"env_steps": 20, "wall_s": 2.0, "mae_mm": 11.0},
    {"env_steps": 30, "wall_s": 3.0, "mae_mm": 4.0},
]


def test_the_first_row_at_or_below_each_threshold_counts_not_a_later_one():
    assert first_crossings(CURVE) == {"10": 10, "5": 30}  # 9 mm at 10 steps, though 11 mm again at 20
    assert first_crossings(CURVE, column="wall_s") == {"10": 1.0, "5": 3.0}
    assert first_crossings(CURVE, (9.0,)) == {"9": 10}  # at the threshold counts as reached
    assert set(first_crossings(CURVE)) == {f"{t:g}" for t in THRESHOLDS_MM}


def test_a_threshold_never_reached_is_none():
    assert first_crossings(CURVE[:2]) == {"10": 10, "5": None}
    assert first_crossings([], (5.0,)) == {"5": None}


def test_a_curve_without_wall_time_works_for_steps():
    # checkpoints scored on the FE model: (iteration, env_steps, mae_mm) rows only
    fe = [{"iteration": 0, "env_steps": 0, "mae_mm": 12.0}, {"iteration": 4, "env_steps": 400, "mae_mm": 6.0}]
    assert first_crossings(fe) == {"10": 400, "5": None}


def test_the_ratio_is_rrl_over_rl():
    # RRL needs 100 steps on average, RL 400: RRL takes a quarter of RL's steps
    assert steps_ratio_rrl_over_rl([50, 150], [300, 500]) == pytest.approx(0.25)


@pytest.mark.parametrize(
    "rrl, rl",
    [([100, None], [400, 400]), ([100], [400, None]), ([], [400]), ([100], []), ([0], [0])],
)
def test_the_ratio_is_none_unless_every_run_of_both_got_there(rrl, rl):
    assert steps_ratio_rrl_over_rl(rrl, rl) is None


def test_a_crossing_lies_between_the_last_evaluation_above_and_the_first_below():
    assert crossing_intervals(CURVE) == {"10": [0, 10], "5": [20, 30]}
    assert crossing_intervals(CURVE[:2]) == {"10": [0, 10], "5": None}
    assert crossing_intervals([{"env_steps": 0, "mae_mm": 1.0}]) == {"10": [0, 0], "5": [0, 0]}  # already there


def test_the_ratio_interval_spans_what_the_crossing_intervals_allow():
    # RRL crossed in [10, 20] and [20, 30] (means 15, 25), RL in [100, 200] (means 100, 200)
    lo, hi = ratio_interval([[10, 20], [20, 30]], [[100, 200]])
    assert lo == pytest.approx(15 / 200) and hi == pytest.approx(25 / 100)
    assert ratio_interval([[10, 20], None], [[100, 200]]) is None  # a run that never got there: no ratio
    assert ratio_interval([[10, 20]], [[0, 0]]) is None


@pytest.mark.parametrize("ratio", [1.1, 1.5])
def test_geometric_evaluations_bracket_every_step_count_within_the_ratio(ratio):
    cfg = TrainConfig(total_env_steps=512 * 24 * 200, eval_interval=20, eval_ratio=ratio)
    done, evals = 0, [0]
    while done < cfg.num_iterations:
        done = cfg.next_evaluation(done)
        evals.append(done)
    assert evals[-1] == cfg.num_iterations and evals[1:4] == [1, 2, 3]  # every iteration early on
    gaps = [b - a for a, b in zip(evals, evals[1:], strict=False)]
    assert max(gaps) <= 20  # never further apart than eval_interval
    # each evaluation after a is at most max(a + 1, ceil(a * ratio)): a crossing is bracketed within the ratio
    assert all(b <= max(a + 1, a * ratio + 1) for a, b in zip(evals, evals[1:], strict=False))
    assert len(evals) < 0.5 * cfg.num_iterations  # and far fewer evaluations than iterations
    uniform = TrainConfig(total_env_steps=512 * 24 * 20, eval_interval=5)
    assert [uniform.next_evaluation(d) for d in (0, 5, 15, 19)] == [5, 10, 20, 20]
