"""`softarm evaluate --time` through the entry point: a tiny run writes its table, JSON and figures; every bad flag
is one line on stderr with exit status 2, before any episode runs."""

from __future__ import annotations

import json
import sys

import pytest

from validation.cli import main
from validation.studies.time_report import ROW_KEYS

TINY = [
    "evaluate", "--time", "--trajectories", "circle", "--payloads", "100", "--points", "1", "--time-budget", "0.3",
    "--control-hz", "10,5", "--lap-times", "circle=0.4", "--budget-payload", "100", "--workers", "1",
]  # fmt: skip


def test_evaluate_time_writes_table_json_and_figures(tmp_path, capsys):
    out = tmp_path / "time.json"
    assert main([*TINY, "--json", str(out), "--plots", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "fixed targets" in text and "moving targets" in text and "effects budget" in text and "[mm]" in text
    data = json.loads(out.read_text())
    rows = data["rows"]
    assert rows and all(set(r) == set(ROW_KEYS) for r in rows)
    assert {r["plant"] for r in rows} == {"fem_static", "fem_time"}
    assert {r["control_hz"] for r in rows} == {10.0, 5.0}
    assert {r["controller"] for r in rows} == {"ik_open_loop", "jacobian_closed_loop"}
    assert {b["effect"] for b in data["effects_budget"]} == {"inertia", "lag", "creep", "sensing", "total"}
    assert data["convergence"] and data["config"]["control_hz"] == [10.0, 5.0]
    assert data["failures"] == [] and data["spec_hash"]
    for name in ("time_tracking_circle.png", "time_convergence.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def one_line_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run `softarm argv`; assert exit status 2 and exactly one line on stderr; return that line."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        sys.exit(main(argv))
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert info.value.code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(("softarm evaluate: error: ", "softarm: error: ")), lines[0]
    return lines[0]


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        (["--controllers", "pid"], "--controllers: unknown 'pid'; valid: ik_open_loop, jacobian_closed_loop, rrl, rl"),
        (["--controllers", "rrl"], "controller 'rrl' needs its policy: pass --policy DIR of an RRL policy"),
        (["--time-budget", "-1"], "argument --time-budget: -1 s must be a finite number > 0 s"),
        (["--time-budget", "nan"], "argument --time-budget: nan s must be a finite number > 0 s"),
        (["--control-hz", "0"], "--control-hz 0 Hz is outside (0, 100] Hz"),
        (["--control-hz", "10,500"], "--control-hz 500 Hz is outside (0, 100] Hz"),
        (["--control-hz", "ten"], "--control-hz 'ten' must be comma-separated numbers [Hz]"),
        (["--control-hz", "2", "--time-budget", "0.3"], "time budget 0.3 s per target is shorter than one control"),
        (["--plants", "fem"], "--plants: unknown 'fem'; valid: fem_static, fem_time"),
        (["--tasks", "square"], "--tasks: unknown 'square'; valid: points, moving"),
        (["--lap-times", "circle=-2"], "--lap-times circle=-2: -2 s must be a finite number > 0 s"),
        (["--lap-times", "square=2"], "--lap-times 'square=2' must be NAME=SECONDS with NAME among circle, viviani"),
        (["--budget-payload", "9000"], "payload 9000 g is outside [0, 5000] g"),
        (["--trajectories", "circle", "--budget-trajectories", "viviani"], "--budget-trajectories: unknown 'viviani'"),
        (["--payloads", "-100"], "payload -100 g is outside [0, 5000] g"),
        (["--reduced", "x.pt"], "--reduced has no use with --time"),
        (["--workers", "0"], "argument --workers: 0 must be an integer >= 1"),
    ],
)
def test_bad_time_flags(flags, expected, capsys):
    assert expected in one_line_error(["evaluate", "--time", *flags], capsys)


def test_time_flags_without_time_are_refused(capsys):
    line = one_line_error(["evaluate", "--control-hz", "10"], capsys)
    assert "--control-hz is an option of the evaluation in time; add --time" in line
