"""Tests of `validation/cli/identify.py`: `softarm identify` on a simulated measurement file writes an arm that
`load_arm` reads, a report with exactly the documented keys and a figure; bad flags are one line, exit 2."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import pytest

from softarm_fem.spec import default_arm, load_arm
from validation.cli import main
from validation.studies.measurements.experiment import simulate_measurements
from validation.studies.measurements.format import write_measurements

REPORT_KEYS = {
    "parameters", "residual_rms_mm", "heldout_rms_mm", "heldout_by_payload", "identifiable", "unidentifiable",
    "singular_values", "fe_solves", "wall_s", "series", "residual_verdict", "jacobians", "stopping",
}  # fmt: skip


@pytest.fixture(scope="module")
def data_csv(tmp_path_factory) -> Path:
    """16 FE tips of the default arm with a 40 g tip mount, at 0 and 200 g, 0.1 mm noise."""
    true = dataclasses.replace(default_arm(), tip_mass=0.04)
    m = simulate_measurements(true, 16, 1e-4, seed=2, payloads=(0.0, 0.2), workers=1)
    return write_measurements(tmp_path_factory.mktemp("data") / "data.csv", m, ["test data: tip mass 40 g"])


def test_identify_writes_the_arm_the_report_and_the_figure(data_csv, tmp_path, capsys):
    out, extra = tmp_path / "out", tmp_path / "j.json"
    argv = ["identify", "--data", str(data_csv), "--out", str(out), "--parameters", "shear_modulus,tip_mass"]
    argv += ["--holdout", "0.25", "--workers", "1", "--noise-mm", "0.1", "--json", str(extra)]
    assert main(argv) == 0
    report = json.loads((out / "identify.json").read_text())
    assert set(report) == REPORT_KEYS
    assert json.loads(extra.read_text()) == report
    assert [p["name"] for p in report["parameters"]] == ["shear_modulus", "tip_mass"]
    assert set(report["parameters"][0]) == {"name", "value", "std_error", "start", "unit"}
    assert report["identifiable"] == ["shear_modulus", "tip_mass"] and report["unidentifiable"] == []
    arm = load_arm(out / "identified_arm.toml")
    tip = report["parameters"][1]
    assert arm.tip_mass == tip["value"] and abs(tip["value"] - 0.04) < 3 * tip["std_error"]
    assert arm.material.shear_modulus == report["parameters"][0]["value"]
    text = (out / "identified_arm.toml").read_text()
    assert f"data: {data_csv} (sha256 " in text and "fitted: shear_modulus, tip_mass" in text
    assert (out / "residuals.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    printed = capsys.readouterr().out
    assert "std error" in printed and "2 of 2 parameters identified" in printed


def test_a_fit_that_does_not_explain_its_data_exits_1_and_says_why(data_csv, tmp_path, capsys):
    """The same tips 60 mm off in x (another frame: in reach, so the file is read): no tip mass explains them."""
    lines = data_csv.read_text().splitlines()
    header = next(line for line in lines if not line.startswith("#")).split(",")
    k = header.index("x_mm")
    shifted = [line if line.startswith("#") or line == lines[lines.index(",".join(header))] else
               ",".join(f"{float(c) + 60:.6g}" if i == k else c for i, c in enumerate(line.split(",")))
               for line in lines]  # fmt: skip
    moved = tmp_path / "moved.csv"
    moved.write_text("\n".join(shifted) + "\n")
    argv = ["identify", "--data", str(moved), "--out", str(tmp_path / "out"), "--parameters", "tip_mass"]
    assert main([*argv, "--holdout", "0.25", "--workers", "1", "--noise-mm", "0.1"]) == 1
    printed = " ".join(capsys.readouterr().out.split())
    assert "the model does not explain these measurements" in printed and "--accept-residual accepts it" in printed
    assert "NOT A RESULT TO TRUST" in (tmp_path / "out" / "identified_arm.toml").read_text()


def _one_line_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        sys.exit(main(argv))
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert info.value.code == 2 and len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        (["--parameters", "stiffness"], "unknown parameter 'stiffness'; valid: shear_modulus, density, tip_mass"),
        (["--parameters", "tip_mass,tip_mass"], "parameter 'tip_mass' is named twice"),
        (["--holdout", "0"], "--holdout 0 must be in (0, 0.9]"),
        (["--holdout", "0.95"], "--holdout 0.95 must be in (0, 0.9]"),
        (["--holdout", "nan"], "--holdout nan must be in (0, 0.9]"),
        (["--loss", "l1"], "argument --loss: invalid choice: 'l1'"),
        (["--noise-mm", "-1"], "argument --noise-mm: -1 mm must be a finite number > 0 mm"),
        (["--workers", "0"], "argument --workers: 0 must be an integer >= 1"),
    ],
)
def test_bad_flags_are_one_line_and_exit_2(flags, expected, data_csv, tmp_path, capsys):
    line = _one_line_error(["identify", "--data", str(data_csv), "--out", str(tmp_path / "o"), *flags], capsys)
    assert expected in line
    assert not (tmp_path / "o").exists()  # nothing written


def test_a_missing_data_file_or_a_file_as_out_is_one_line(tmp_path, data_csv, capsys):
    line = _one_line_error(["identify", "--data", str(tmp_path / "none.csv"), "--out", str(tmp_path / "o")], capsys)
    assert line == f"softarm identify: error: measurement file {tmp_path / 'none.csv'} does not exist"
    line = _one_line_error(["identify", "--data", str(data_csv), "--out", str(data_csv)], capsys)
    assert "is a file; give a folder" in line


def test_the_flag_defaults_are_the_configs():
    """Without --holdout, --seed, --loss, --noise-mm, --parameters the command fits with `IdentifyConfig()`."""
    from validation.cli import build_parser
    from validation.studies.identification import IdentifyConfig

    args = build_parser().parse_args(["identify", "--data", "d.csv", "--out", "o"])
    d = IdentifyConfig()
    assert (args.holdout, args.seed, args.loss) == (d.holdout_fraction, d.seed, d.loss)
    assert args.noise_mm is None and d.noise is None and args.parameters is None and d.parameters is None
