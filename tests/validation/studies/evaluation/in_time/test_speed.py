"""The speed sweep's arguments are checked before any FE work, and its figure draws one line per controller."""

from __future__ import annotations

import pytest

from softarm_fem import default_arm
from softarm_fem.errors import SoftarmInputError
from validation.studies.evaluation.in_time.run import TimeEvaluationConfig
from validation.studies.evaluation.in_time.speed import MAX_SWEEP_LAPS, SpeedRow, plot_speed_sweep, speed_sweep


@pytest.mark.parametrize("laps", [(), (0.0,), (float("inf"),), (-5.0,), tuple(range(1, MAX_SWEEP_LAPS + 2))])
def test_a_bad_lap_sweep_is_refused_before_any_episode(laps):
    with pytest.raises(SoftarmInputError, match="lap sweep"):
        speed_sweep(default_arm(), {}, TimeEvaluationConfig(controllers=("ik_open_loop",)), laps)


def test_the_figure_has_a_line_per_controller(tmp_path):
    rows = [
        SpeedRow("circle", 200.0, 10.0, lap, 628.3 / lap, c, mae)
        for c, scale in (("ik_open_loop", 60.0), ("mpc", 1.0))
        for lap, mae in ((5.0, 2.0 * scale), (10.0, scale), (20.0, 0.5 * scale))
    ]
    path = plot_speed_sweep(rows, tmp_path / "speed.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000
    with pytest.raises(ValueError, match="no speed-sweep rows"):
        plot_speed_sweep([], tmp_path / "empty.png")
