"""The pipeline's pages from a small synthetic run: report.md written again from the run's files is byte for byte what
the pipeline wrote, docs/results.md puts each number of the summary in its row and column, a summary without a
section gives a page that says so, and a stage file of another run is refused."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import write_json
from validation.cli import main
from validation.pipeline.report import write_report
from validation.pipeline.results import EfficiencySummary, MethodEfficiency, PipelineSummary, SeedEfficiency
from validation.pipeline.results_findings import ladder_findings
from validation.pipeline.results_page import (
    README_BEGIN,
    README_END,
    load_run,
    readme_block,
    results_markdown,
    rewrite_report,
    splice_readme,
    write_results,
)
from validation.studies.calibration.static import CalibrationSummary, HoldoutRow, TrajectoryRow
from validation.studies.evaluation.static.run import GapRow, TrackingRow
from validation.studies.fidelity.run import BudgetRow, ErrorRow
from validation.studies.verification.cases import CaseResult
from validation.studies.verification.model_form import ModelFormRow
from validation.studies.verification.report import VerificationReport

PAYLOADS = (0.0, 300.0)  # [g]
RRL_CIRCLE_300 = 3.1416  # [mm] one cell to find again: RRL on the FE, circle, 300 g
LADDER_IN_TIME = 17.3  # [mm] RRL trained in time, on the FE in time, Viviani, 0 g
HOLDOUT = 0.0421  # [mm] the reduced model's pooled held-out MAE (summary and calibration.json agree)


def _tracking(controller: str, plant: str, trajectory: str, payload: float) -> TrackingRow:
    special = (controller, plant, trajectory, payload) == ("rrl", "fem", "circle", 300.0)
    mae = RRL_CIRCLE_300 if special else 50.0 + 0.01 * payload / 100.0 + (0.5 if plant == "reduced" else 0.0)
    return TrackingRow(trajectory, payload, controller, plant, mae, mae + 1.0, mae + 2.0, 0.0)


def _ladder(level: str | None, randomised: bool, policy: str, plant: str, trajectory: str, payload: float) -> dict:
    key = (level, randomised, policy, plant, trajectory, payload)
    mae = LADDER_IN_TIME if key == ("reduced_time", False, "rrl", "fem_time", "viviani", 0.0) else 40.0 + payload / 100
    return {
        "train_level": level,
        "randomised": randomised,
        "policy": policy,
        "prior": None if level is None else {"rrl": "pcc_ik", "rl": "none"}.get(policy, policy),
        "observation": None if level is None else ("preview" if level == "reduced_time" else "paper"),
        "eval_plant": plant,
        "trajectory": trajectory,
        "payload_g": payload,
        "mae_mm": mae,
    }


def _summary() -> PipelineSummary:
    controllers = ("ik_open_loop", "jacobian_closed_loop", "rrl", "rl")
    table1 = [
        _tracking(c, p, t, g)
        for t in ("circle", "viviani")
        for g in PAYLOADS
        for c in controllers
        for p in ("reduced", "fem")
    ]
    seed = SeedEfficiency(0, 4.0, 1000, 12.0, {"10": 400, "5": 800}, {"10": 500, "5": None}, 6.0, {"5": [700, 800]})
    slow = dataclasses.replace(seed, steps_to_mm_reduced={"10": 900, "5": None}, steps_to_mm_interval_reduced={})
    groups = [(None, False, "ik_open_loop"), ("reduced", False, "rrl"), ("reduced_time", False, "rrl")]
    ladder = [
        _ladder(*k, p, t, g)
        for k in groups
        for p in ("fem_static", "fem_time")
        for t in ("circle", "viviani")
        for g in PAYLOADS
    ]
    return PipelineSummary(
        table1=table1,
        gap=[GapRow("rrl", t, g, 0.002) for t in ("circle", "viviani") for g in PAYLOADS],
        efficiency=EfficiencySummary(MethodEfficiency([seed]), MethodEfficiency([slow]), None),
        verify_passed=True,
        calibration_holdout_mae_mm=HOLDOUT,
        validation=[
            ErrorRow("pcc", "circle", g, m, 45.0, 46.0, 8) for g in PAYLOADS for m in ("forward", "ik_open_loop")
        ],
        budget=[BudgetRow("circle", g, e, 10.0) for g in PAYLOADS for e in ("none", "payload")],
        spec_hash="0123456789abcdef",
        config={"quick": True},
        reused_stages=[],
        wall_s=90.0,
        versions={"softarm": "0.1.0"},
        ladder=ladder,
        gap_time_mm=[],
    )


def _verify() -> VerificationReport:
    case = CaseResult("bend45_tip_x", "tip x [m]", 1.0, 1.0 + 1e-4, 1e-4, 1e-4, 1e-3, True)
    rows = [ModelFormRow("no_shear", 300.0, 1.2, 2.7, 16, "shear is physical")]
    return VerificationReport([case], None, True, 3.0, "0123456789abcdef", rows)


def _calibration() -> CalibrationSummary:
    return CalibrationSummary(
        artifact="reduced",
        samples=64,
        train_samples=80,
        failed_samples=0,
        failed_by_dataset={},
        holdout=[HoldoutRow(g, HOLDOUT, 0.1, 0.4, 90.0, 16) for g in PAYLOADS],
        pcc_holdout_mae_mm=90.0,
        physics_holdout_mae_mm=0.4,
        reduced_holdout_mae_mm=HOLDOUT,
        trajectories=[TrajectoryRow("circle", 0.0, 0.02, 0.05, 47.0, 8)],
        fit={},
        fit_seconds=1.0,
        fe_seconds=2.0,
        fe_solved_samples=96,
        total_seconds=3.0,
    )


def _run_folder(tmp_path: Path, summary: dict | None = None) -> Path:
    """A pipeline output folder as the pipeline leaves it: summary.json, verify.json, calibration.json."""
    write_json(tmp_path / "summary.json", _summary().to_json() if summary is None else summary)
    write_json(tmp_path / "verify.json", {**_verify().to_dict(), "stage_key": "k"})
    write_json(tmp_path / "calibration.json", {**_calibration().to_json(), "stage_key": "k"})
    return tmp_path / "summary.json"


def _cell(page: str, table_after: str, row_label: str, column: str) -> str:
    """The cell of `column` in the row starting with `row_label`, in the first table after the line `table_after`."""
    lines = page.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(table_after))
    top = next(i for i in range(start + 1, len(lines)) if lines[i].startswith("|"))
    header = [c.strip() for c in lines[top].strip("|").split("|")]
    for line in lines[top + 2 :]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[0] == row_label:
            return cells[header.index(column)]
    raise AssertionError(f"no row {row_label!r} in the table after {table_after!r}")


def test_report_md_written_again_from_the_run_files_is_what_the_pipeline_wrote(tmp_path):
    first = write_report(tmp_path / "pipeline_report.md", _summary(), _verify(), _calibration()).read_bytes()
    again = rewrite_report(_run_folder(tmp_path), tmp_path / "again.md").read_bytes()
    assert again == first


def test_each_number_lands_in_its_row_and_column(tmp_path):
    page = results_markdown(load_run(_run_folder(tmp_path)), tmp_path / "results.md")
    assert _cell(page, "**circle**", "300", "rrl on fem") == f"{RRL_CIRCLE_300:.2f}"
    glance = "## At a glance"
    assert _cell(page, glance, "RRL, trained in time", "moving, FE in time: viviani") == f"{LADDER_IN_TIME:.1f}–43.0"
    assert _cell(page, glance, "RRL, trained on the reduced model", "Table 1 task, FE: circle") == "3.1–50.0"
    assert _cell(page, glance, "RRL, trained in time", "Table 1 task, FE: circle") == "—"
    assert _cell(page, "## 6. The calibrated reduced model", "300", "reduced MAE [mm]") == f"{HOLDOUT:.3f}"
    assert "passes 1 of 1 verification cases" in page
    assert "From [`summary.json`](summary.json) of a **`--quick` run**" in page


def test_a_summary_without_a_section_says_so_instead_of_failing(tmp_path):
    document = _summary().to_json()
    for section in ("table1", "time_evaluation", "ladder", "efficiency"):
        del document[section]
    path = _run_folder(tmp_path, document)
    (tmp_path / "verify.json").unlink()
    page = results_markdown(load_run(path), tmp_path / "results.md")
    assert "summary.json has no `table1`, `efficiency`: those sections say so." in page
    assert "Not in this run's files: Table 1 needs `table1` and `validation`." in page
    assert "Not in this run's files: the verification needs verify.json." in page
    assert "Not in this run's files: training efficiency needs `efficiency`." in page
    assert "## 3. Controllers in time" in page and "Not run." in page
    assert "Stage files read beside it: calibration.json. Not found there: verify.json" in page
    block = readme_block(load_run(path), tmp_path / "README.md")
    assert "the table needs `table1` or `ladder`" in block and "- none in this summary" in block
    with pytest.raises(SoftarmInputError, match="verify.json"):
        rewrite_report(path, tmp_path / "report.md")


def test_a_stage_file_of_another_run_is_refused(tmp_path):
    path = _run_folder(tmp_path)
    other = {**_calibration().to_json(), "reduced_holdout_mae_mm": 2 * HOLDOUT}
    write_json(tmp_path / "calibration.json", other)
    with pytest.raises(SoftarmInputError, match="calibration.json is of another run"):
        load_run(path)
    write_json(tmp_path / "calibration.json", _calibration().to_json())
    write_json(tmp_path / "verify.json", {**_verify().to_dict(), "quick": False})
    with pytest.raises(SoftarmInputError, match="verify.json is of another run"):
        load_run(path)


def test_the_readme_headline_is_replaced_between_its_markers_only(tmp_path):
    path = _run_folder(tmp_path)
    readme = tmp_path / "README.md"
    readme.write_text(f"# arm\n\nbefore\n\n{README_BEGIN}\nstale\n{README_END}\n\nafter\n")
    write_results(path, tmp_path / "docs" / "results.md", readme)
    text = readme.read_text()
    assert text.startswith("# arm\n\nbefore\n\n") and text.endswith("\n\nafter\n") and "stale" not in text
    assert _cell(text, README_BEGIN, "RRL, trained on the reduced model", "Table 1 task, FE: circle") == "3.1–50.0"
    assert text == splice_readme(text, readme_block(load_run(path), readme), readme)  # a second run changes nothing
    with pytest.raises(SoftarmInputError, match="no headline markers"):
        splice_readme("# no markers\n", "block", readme)


def test_the_command_writes_the_page_and_check_finds_a_stale_one(tmp_path, capsys):
    path = _run_folder(tmp_path)
    page = tmp_path / "results.md"
    assert main(["results", str(path), "--out", str(page)]) == 0
    assert main(["results", str(path), "--out", str(page), "--check"]) == 0
    page.write_text(page.read_text().replace(f"{RRL_CIRCLE_300:.2f}", "9.99"))
    assert main(["results", str(path), "--out", str(page), "--check"]) == 1
    assert main(["results", str(tmp_path / "missing.json")]) == 2
    assert "missing.json: no such file" in capsys.readouterr().err


def test_the_ladder_findings_rank_the_model_based_controllers_against_rrl_in_time():
    summary = _summary()  # RRL trained in time: worst 43.0 mm on the FE in time; the PCC IK: 40.0-43.0 mm
    line = next(s for s in ladder_findings(summary) if "best model-based" in s)
    assert "the PCC IK open loop (40.0–43.0 mm): not below the worst case of RRL trained in time (43.0 mm)" in line
    tuned = [
        {**_ladder(None, False, "ff_integral", p, t, g), "mae_mm": 2.5 + g / 1000}
        for p in ("fem_static", "fem_time")
        for t in ("circle", "viviani")
        for g in PAYLOADS
    ]
    summary = dataclasses.replace(summary, ladder=summary.ladder + tuned)
    line = next(s for s in ladder_findings(summary) if "best model-based" in s)
    assert "is ff_integral (2.5–2.8 mm): below the worst case of RRL trained in time (43.0 mm)" in line
