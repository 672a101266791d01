"""`softarm pipeline --data`: the identification stage (real FE solves, one parameter, a few samples), its reuse,
its section of report.md, and the refusal of a missing data file before any work."""

from __future__ import annotations

import dataclasses

import pytest

from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import default_arm, load_arm
from validation.cli import main
from validation.pipeline.identify import HOLDOUT, IDENTIFY_SUBDIR, SEED, identify_stage
from validation.pipeline.report import identification_section
from validation.studies.identification import IdentifyConfig, identify
from validation.studies.measurements.experiment import simulate_measurements
from validation.studies.measurements.format import read_measurements, write_measurements

NOISE = 1e-4  # [m]


def test_the_stage_identifies_the_arm_writes_its_files_and_is_reused(tmp_path):
    """tip mass 0 -> 50 g from 10 tips at 0 and 200 g (0.1 mm noise): within 3 standard errors; the identified arm
    is the TOML file every later stage reads; a second call with the same file reuses it without an FE solve."""
    start = default_arm()
    true = dataclasses.replace(start, tip_mass=0.05)
    data = write_measurements(
        tmp_path / "data.csv", simulate_measurements(true, 10, NOISE, payloads=(0.0, 0.2), workers=1)
    )
    lines: list[str] = []
    spec, summary = identify_stage(tmp_path, start, data, "default", lines.append, workers=1, parameters=["tip_mass"])
    (est,) = summary["parameters"]
    assert est["name"] == "tip_mass" and abs(est["value"] - 0.05) < 3 * est["std_error"]
    assert spec == load_arm(tmp_path / IDENTIFY_SUBDIR / "identified_arm.toml")
    assert spec.tip_mass == pytest.approx(est["value"], rel=1e-12)
    assert summary["identified_spec_hash"] == spec.spec_hash != start.spec_hash
    assert (tmp_path / IDENTIFY_SUBDIR / "identify.json").is_file()
    assert (tmp_path / IDENTIFY_SUBDIR / "residuals.png").is_file()
    # the stage's split (HOLDOUT, SEED) is `softarm identify`'s default one: the default config gives the same fit
    assert (HOLDOUT, SEED) == (IdentifyConfig().holdout_fraction, IdentifyConfig().seed)
    direct = identify(start, read_measurements(data, start), IdentifyConfig(parameters=("tip_mass",)), workers=1)
    assert direct.estimates[0].value == est["value"] and direct.estimates[0].std_error == est["std_error"]
    assert direct.spec.spec_hash == spec.spec_hash
    again: list[str] = []
    spec2, summary2 = identify_stage(tmp_path, start, data, "default", again.append, workers=1, parameters=["tip_mass"])
    assert spec2 == spec and summary2 == summary and again[0].startswith("[identify] reusing")
    section = "\n".join(identification_section(summary))
    assert "## The arm, identified from measurements" in section and "| tip_mass | kg | 0 |" in section
    assert spec.spec_hash in section


def test_without_data_the_report_has_no_identification_section():
    assert identification_section({}) == []


def test_a_missing_data_file_is_refused_before_any_work(tmp_path, capsys):
    assert main(["pipeline", "--quick", "--out", str(tmp_path / "run"), "--data", str(tmp_path / "no.csv")]) == 2
    assert "--data " + str(tmp_path / "no.csv") + " is not a file" in capsys.readouterr().err
    with pytest.raises(SoftarmInputError, match="is not a file"):
        identify_stage(tmp_path, default_arm(), tmp_path / "no.csv", "default")
