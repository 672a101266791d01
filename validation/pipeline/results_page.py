"""docs/results.md and the README's headline table, written from a pipeline run's summary.json.

`softarm results SUMMARY_JSON --out docs/results.md --readme README.md` writes both: no number on either page is typed
by hand. The page is report.md's tables (`validation.pipeline.report_tables`) with what they show
(`validation.pipeline.results_findings`); what needs the verification report or the calibration summary is read from
the run's verify.json and calibration.json beside summary.json, and the page says where a file or a section is
missing instead of failing. The README's table sits between `README_BEGIN` and `README_END`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import write_atomic
from validation.pipeline.report_ladder import ladder_section, time_targets
from validation.pipeline.report_tables import (
    abstract,
    calibration_section,
    efficiency_section,
    gap_section,
    identification_section,
    ladder_and_table1_section,
    pcc_section,
    target_lines,
    time_section,
    verification_appendix,
    verification_summary_section,
)
from validation.pipeline.results import PipelineSummary
from validation.pipeline.results_findings import (
    calibration_time_table,
    gap_findings,
    glance_table,
    ladder_findings,
    static_findings,
    time_findings,
)
from validation.studies.calibration.static import CalibrationSummary
from validation.studies.verification.report import VerificationReport

README_BEGIN = "<!-- BEGIN headline: written by `softarm results` from the summary it names; do not edit by hand -->"
README_END = "<!-- END headline -->"

SECTION_DEFAULTS: dict[str, Any] = {
    "table1": [],
    "gap_mm": [],
    "efficiency": {"rrl": {"seeds": []}, "rl": {"seeds": []}, "steps_ratio_5mm": None},
    "verify_passed": False,
    "calibration_holdout_mae_mm": float("nan"),
    "validation": [],
    "budget": [],
    "spec_hash": "not recorded",
    "config": {},
    "reused_stages": [],
    "wall_s": float("nan"),
    "versions": {},
}
"""What stands in for a section summary.json lacks (the page then says it is missing)."""

REPRODUCIBILITY = (
    "PPO amplifies tiny differences in what it is fed: runs of code whose models differ only within solver "
    "tolerances (FE answers in round-off, the IK's stopping point within its tolerance) train visibly different "
    "policies, while the model-based rows (the PCC IK, the Jacobian loop) and the reduced model's errors involve no "
    "training. Read a learned row's digits with PPO's spread in mind; the FE datasets themselves are "
    "byte-identical serial and pooled, interrupted and resumed, and on Dask (`bash run.sh test`)."
)


@dataclass(frozen=True)
class PipelineRun:
    """One pipeline run as its files hold it: summary.json and the stage files beside it."""

    summary: PipelineSummary
    missing: tuple[str, ...]  # summary.json sections it lacks (their defaults stand in)
    verify: VerificationReport | None  # verify.json beside it, None if absent
    calibration: CalibrationSummary | None  # calibration.json beside it, None if absent
    path: Path  # the summary.json


def load_run(summary_json: str | Path) -> PipelineRun:
    """The run of `summary_json`, with verify.json and calibration.json beside it where they are.

    Raises:
        SoftarmInputError: the file is missing or not a summary, or a stage file beside it is of another run.
    """
    path = Path(summary_json)
    data = _read_json(path, "a pipeline summary.json (`softarm pipeline` writes it in its --out folder)")
    missing = tuple(k for k in SECTION_DEFAULTS if k not in data)
    try:
        summary = PipelineSummary.from_json({**SECTION_DEFAULTS, **data})
    except (KeyError, TypeError) as exc:
        raise SoftarmInputError(f"{path}: not a pipeline summary.json (a section is malformed: {exc})") from None
    verify = calibration = None
    verify_path, cal_path = path.parent / "verify.json", path.parent / "calibration.json"
    if verify_path.is_file():
        verify = VerificationReport.from_dict(_read_json(verify_path, "a verify.json of the same run"))
        theirs = (verify.spec_hash, verify.quick, verify.passed)
        ours = (summary.spec_hash, summary.config.get("quick"), summary.verify_passed)
        if theirs != ours:
            raise SoftarmInputError(
                f"{verify_path} is of another run than {path}: (arm, quick, passed) = {theirs}, not {ours}; copy the "
                "run's own verify.json beside its summary.json, or remove it"
            )
    if cal_path.is_file():
        calibration = CalibrationSummary.from_json(_read_json(cal_path, "a calibration.json of the same run"))
        if calibration.reduced_holdout_mae_mm != summary.calibration_holdout_mae_mm:
            raise SoftarmInputError(
                f"{cal_path} is of another run than {path}: its held-out MAE {calibration.reduced_holdout_mae_mm} mm "
                f"is not the summary's {summary.calibration_holdout_mae_mm} mm; copy the run's own calibration.json "
                "beside its summary.json, or remove it"
            )
    return PipelineRun(summary, missing, verify, calibration, path)


def _read_json(path: Path, what: str) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise SoftarmInputError(f"{path}: no such file; give {what}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SoftarmInputError(f"{path}: not JSON ({exc}); give {what}") from None
    if not isinstance(data, dict):
        raise SoftarmInputError(f"{path}: a JSON {type(data).__name__}, not an object; give {what}")
    return data


def _relative(target: Path, page: Path) -> str:
    return Path(os.path.relpath(target.absolute(), page.absolute().parent)).as_posix()


def provenance(run: PipelineRun, page: Path) -> list[str]:
    """Which run the page is from: its size, the arm, the versions, the wall time, and the files read."""
    s = run.summary
    quick = s.config.get("quick")
    kind = (
        "a **`--quick` run** (a smoke-size study: few samples, one seed, short training): its numbers show the "
        "pipeline working end to end, they are not the study's; `bash run.sh pipeline` without `--quick` gives those"
        if quick
        else "a full `softarm pipeline` run"
        if quick is False
        else "a run whose size summary.json does not record"
    )
    versions = ", ".join(f"{k} {v}" for k, v in s.versions.items() if v is not None) or "versions not recorded"
    wall = f"wall time {s.wall_s / 60:.1f} min" if s.wall_s == s.wall_s else "wall time not recorded"
    read = [name for name, x in (("verify.json", run.verify), ("calibration.json", run.calibration)) if x is not None]
    absent = [name for name, x in (("verify.json", run.verify), ("calibration.json", run.calibration)) if x is None]
    lines = [
        f"From [`{run.path.name}`]({_relative(run.path, page)}) of {kind}. Arm `{s.spec_hash}`; {versions}; {wall}"
        + (f" (reused: {', '.join(s.reused_stages)})" if s.reused_stages else "")
        + ".",
        "",
        "Stage files read beside it: "
        + (", ".join(read) or "none")
        + "."
        + (f" Not found there: {', '.join(absent)} (the sections that need them say so)." if absent else ""),
        "",
    ]
    if run.missing:
        lines += [f"summary.json has no {', '.join(f'`{k}`' for k in run.missing)}: those sections say so.", ""]
    return lines


def _not_in(what: str, source: str) -> list[str]:
    return [f"Not in this run's files: {what} needs {source}.", ""]


def results_markdown(run: PipelineRun, page: Path) -> str:
    """docs/results.md of `run`, written at `page` (relative links are relative to it)."""
    s, missing = run.summary, set(run.missing)
    lines = [
        "# Results",
        "",
        f"<!-- Written by `softarm results` from {run.path.name}; do not edit by hand: the text is in "
        "validation/pipeline/results_page.py and results_findings.py, the numbers in the summary. -->",
        "",
        *provenance(run, page),
        "## At a glance",
        "",
        *(glance_table(s) if "table1" not in missing or s.ladder else _not_in("the table", "`table1` or `ladder`")),
        "",
    ]
    lines += identification_section(s.identification)
    lines += ["## Headline", ""]
    if run.verify is not None and run.calibration is not None and not missing & {"table1", "gap_mm", "efficiency"}:
        lines += [abstract(s, run.verify, run.calibration), ""]
    else:
        lines += _not_in(
            "the abstract", "summary.json's `table1`, `gap_mm`, `efficiency`, verify.json, calibration.json"
        )
    if missing & {"table1", "gap_mm", "efficiency", "verify_passed"}:
        lines += _not_in("the static targets", "`table1`, `gap_mm`, `efficiency` and `verify_passed`")
    else:
        lines += [*target_lines(s), ""]
    lines += ladder_section(s)
    lines += _bullets(ladder_findings(s))
    if missing & {"table1", "validation"}:
        lines += ["## 1. The fidelity ladder and Table 1", "", *_not_in("Table 1", "`table1` and `validation`")]
    else:
        lines += ladder_and_table1_section(s, run.calibration)
        lines += _bullets(static_findings(s))
    if "gap_mm" in missing:
        lines += ["## 2. Sim-to-sim gap", "", *_not_in("the gap", "`gap_mm`")]
    else:
        model_form = run.verify.model_form if run.verify is not None else []
        lines += gap_section(s, model_form)
        if run.verify is None:
            lines += _not_in("the model-form table", "verify.json")
        lines += _bullets(gap_findings(s, model_form if run.verify is not None else None))
    lines += time_section(s)
    if s.time_evaluation:
        lines += ["![tip vs time on a moving target, static FE and FE in time](figures/time_tracking.png)", ""]
    lines += _bullets(time_findings(s))
    if "efficiency" in missing:
        lines += ["## 4. Training efficiency", "", *_not_in("training efficiency", "`efficiency`")]
    else:
        lines += efficiency_section(s.efficiency)
    if missing & {"validation", "budget"}:
        lines += ["## 5. The PCC prior", "", *_not_in("the PCC error budget", "`validation` and `budget`")]
    else:
        lines += pcc_section(s)
    lines += calibration_section(run.calibration) if run.calibration else _calibration_missing()
    lines += ["### The dynamic reduced model (the model in time)", "", *calibration_time_table(s.calibration_time), ""]
    if run.verify is not None:
        lines += verification_summary_section(run.verify)
        lines += ["What each case is, its reference and its tolerance: [verification.md](verification.md).", ""]
    else:
        lines += ["## 7. Verification of the FE ground truth", "", *_not_in("the verification", "verify.json")]
    lines += ["## How reproducible the policies are", "", REPRODUCIBILITY, ""]
    if run.verify is not None:
        lines += verification_appendix(run.verify)
    return "\n".join(lines).rstrip("\n") + "\n"


def _calibration_missing() -> list[str]:
    return ["## 6. The calibrated reduced model", "", *_not_in("the calibration", "calibration.json")]


def _bullets(lines: list[str]) -> list[str]:
    return ["What it shows:", "", *lines, ""] if lines else []


def readme_block(run: PipelineRun, readme: Path) -> str:
    """The README's headline: the glance table and the targets, each met or missed, between the markers."""
    s = run.summary
    static = not set(run.missing) & {"table1", "gap_mm", "efficiency", "verify_passed"}
    targets = (target_lines(s) if static else []) + (time_targets(s) if s.ladder else [])
    table = glance_table(s) if "table1" not in run.missing or s.ladder else _not_in("the table", "`table1` or `ladder`")
    quick = " (a `--quick` run: smoke-size numbers, not the study's)" if s.config.get("quick") else ""
    lines = [
        README_BEGIN,
        "",
        f"From [`{_relative(run.path, readme)}`]({_relative(run.path, readme)}){quick}, arm `{s.spec_hash}`:",
        "",
        *table,
        "",
        "Targets:",
        "",
        *(targets or ["- none in this summary"]),
        "",
        README_END,
    ]
    return "\n".join(lines)


def splice_readme(text: str, block: str, readme: Path) -> str:
    """`text` with what lies between the markers (the markers included) replaced by `block`.

    Raises:
        SoftarmInputError: the README lacks a marker, or has them out of order.
    """
    begin, end = text.find(README_BEGIN), text.find(README_END)
    if begin < 0 or end < begin:
        raise SoftarmInputError(
            f"{readme}: has no headline markers ({README_BEGIN!r} then {README_END!r} on lines of their own); "
            "add them where the headline table goes"
        )
    return text[:begin] + block + text[end + len(README_END) :]


def rewrite_report(summary_json: str | Path, out: str | Path) -> Path:
    """report.md of the run of `summary_json` again, from its summary, verify.json and calibration.json: the page
    `softarm pipeline` wrote (`validation.pipeline.report.write_report`), byte for byte.

    Raises:
        SoftarmInputError: verify.json or calibration.json is not beside the summary (or is of another run).
    """
    from validation.pipeline.report import write_report

    run = load_run(summary_json)
    if run.verify is None or run.calibration is None or run.missing:
        lacking = [n for n, x in (("verify.json", run.verify), ("calibration.json", run.calibration)) if x is None]
        raise SoftarmInputError(
            f"{run.path}: report.md needs the whole summary and verify.json and calibration.json beside it; "
            f"missing: {', '.join([*lacking, *run.missing])}"
        )
    return write_report(Path(out), run.summary, run.verify, run.calibration)


def write_results(summary_json: str | Path, out: str | Path, readme: str | Path | None = None) -> list[Path]:
    """Write results.md at `out` (and the headline into `readme`) from `summary_json`; returns the paths written."""
    run = load_run(summary_json)
    out = Path(out)
    written = [write_atomic(out, results_markdown(run, out))]
    if readme is not None:
        readme = Path(readme)
        try:
            text = readme.read_text()
        except FileNotFoundError:
            raise SoftarmInputError(f"{readme}: no such file; give the README whose headline to replace") from None
        written.append(write_atomic(readme, splice_readme(text, readme_block(run, readme), readme)))
    return written


__all__ = [
    "README_BEGIN",
    "README_END",
    "PipelineRun",
    "load_run",
    "provenance",
    "readme_block",
    "results_markdown",
    "rewrite_report",
    "splice_readme",
    "write_results",
]
