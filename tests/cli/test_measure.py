"""`softarm measure` through the entry point: the file it writes, its JSON record, and its refusals of bad flags."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from softarm_fem import default_arm
from validation.cli import main
from validation.studies.measurements.format import read_measurements


def one_line_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run `softarm argv`; assert exit status 2 and exactly one line on stderr; return that line."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        sys.exit(main(argv))
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert info.value.code == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith(f"softarm {argv[0]}: error: "), lines[0]
    return lines[0]


def test_measure_writes_a_file_that_reads_back_and_a_json_record(tmp_path, capsys):
    out, record = tmp_path / "data.csv", tmp_path / "measure.json"
    argv = ["measure", "--samples", "3", "--noise-mm", "0.5", "--seed", "2", "--payloads", "0,250"]
    assert main([*argv, "--out", str(out), "--workers", "1", "--json", str(record)]) == 0
    stdout = [line for line in capsys.readouterr().out.splitlines() if line.strip()]
    assert len(stdout) == 1 and f"wrote 3 measurements at payloads 0,250 g, noise 0.5 mm, seed 2 to {out}" in stdout[0]
    m = read_measurements(out, spec=default_arm())
    assert len(m) == 3
    assert m.payloads.tolist() == [0.0, 0.25, 0.0]
    comments = [line for line in out.read_text().splitlines() if line.startswith("#")]
    for expected in (
        f"# arm hash: {default_arm().spec_hash}",
        "# arm file: the embedded default arm",
        "# samples: 3",
        "# noise [mm]: 0.5",
        "# seed: 2",
    ):
        assert expected in comments
    assert any(line.startswith("# softarm version: ") for line in comments)
    data = json.loads(record.read_text())
    assert set(data) == {"rows", "step_responses", "payloads_g", "noise_mm", "seed", "spec_hash", "csv", "wall_s"}
    assert data["step_responses"] == 0
    assert data["rows"] == 3 and data["payloads_g"] == [0.0, 250.0] and data["noise_mm"] == 0.5 and data["seed"] == 2
    assert data["spec_hash"] == default_arm().spec_hash and data["csv"] == str(out) and data["wall_s"] > 0.0


def test_step_responses_are_written_as_sample_id_series(tmp_path, capsys):
    out, record = tmp_path / "steps.csv", tmp_path / "measure.json"
    argv = ["measure", "--samples", "2", "--noise-mm", "0.1", "--steps", "1", "--duration", "0.1", "--rate", "20"]
    assert main([*argv, "--out", str(out), "--workers", "1", "--json", str(record)]) == 0
    stdout = capsys.readouterr().out
    assert "wrote 5 measurements (of them 2 in 1 step responses)" in stdout
    m = read_measurements(out, spec=default_arm())
    assert m.sample_ids is not None and m.sample_ids.tolist() == [0, 1, 2, 2, 2]
    assert "# step responses: 1 of 0.1 s at 20 Hz" in out.read_text().splitlines()
    assert json.loads(record.read_text())["step_responses"] == 1


def test_an_arm_file_is_recorded_and_bounds_the_design(tmp_path, capsys):
    arm = tmp_path / "arm.toml"
    arm.write_text('name = "low-pressure"\npressure_max = [50e3, 50e3, 50e3, 50e3, 50e3, 50e3]\n')
    out = tmp_path / "low.csv"
    argv = ["measure", "--samples", "1", "--noise-mm", "0", "--out", str(out), "--arm", str(arm), "--workers", "1"]
    assert main(argv) == 0
    assert f"# arm file: {arm}" in out.read_text()
    m = read_measurements(out)
    assert m.pressures.max() <= 50e3


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        (["--samples", "0", "--noise-mm", "1", "--out", "x.csv"], "argument --samples: 0 must be an integer >= 1"),
        (["--samples", "2", "--noise-mm", "-0.1", "--out", "x.csv"], "--noise-mm -0.1 must be a finite number >= 0 mm"),
        (["--samples", "2", "--noise-mm", "nan", "--out", "x.csv"], "--noise-mm nan must be a finite number >= 0 mm"),
        (["--samples", "2", "--noise-mm", "abc", "--out", "x.csv"], "argument --noise-mm: invalid float value: 'abc'"),
        (
            ["--samples", "2", "--noise-mm", "1", "--payloads", "0,6000", "--out", "x.csv"],
            "--payloads 6000 g is outside the plausible range [0, 5000] g for a soft arm",
        ),
        (["--samples", "2", "--noise-mm", "1", "--payloads", "-100", "--out", "x.csv"], "--payloads -100 g is outside"),
        (["--samples", "2", "--noise-mm", "1", "--payloads", "a", "--out", "x.csv"], "must be comma-separated numbers"),
        (
            ["--samples", "2", "--noise-mm", "1", "--steps", "-1", "--out", "x.csv"],
            "--steps -1 must be an integer >= 0",
        ),
        (["--samples", "2", "--noise-mm", "1"], "the following arguments are required: --out"),
        (["--noise-mm", "1", "--out", "x.csv"], "the following arguments are required: --samples"),
        (["--samples", "2", "--noise-mm", "1", "--out", "x.csv", "--workers", "0"], "argument --workers: 0 must be"),
        (
            ["--samples", "2", "--noise-mm", "1", "--out", "x.csv", "--scheduler", "localhost"],
            "--scheduler 'localhost' is not an address like tcp://host:8786",
        ),
    ],
)
def test_bad_flags_are_one_line_and_exit_2(flags, expected, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert expected in one_line_error(["measure", *flags], capsys)
    assert not Path("x.csv").exists()


def test_out_pointing_at_a_directory_is_refused(tmp_path, capsys):
    line = one_line_error(["measure", "--samples", "1", "--noise-mm", "0", "--out", str(tmp_path)], capsys)
    assert "is a directory; give a file name such as" in line
