"""`softarm results`: docs/results.md and the README's headline table, written from a pipeline run's summary.json."""

from __future__ import annotations

import argparse
from pathlib import Path

from softarm_fem.errors import SoftarmInputError
from validation.cli._common import console, output_file


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "results",
        help="write the findings page (and the README's headline table) from a pipeline run's summary.json",
        description="Every number of the page comes from SUMMARY_JSON and the stage files beside it (verify.json, "
        "calibration.json); sections whose data is missing say so.",
    )
    p.add_argument("summary", metavar="SUMMARY_JSON", nargs="?", default=None, help="a pipeline run's summary.json")
    p.add_argument(
        "--out", metavar="MD", type=output_file, default=None, help="the page to write (default: results.md beside it)"
    )
    p.add_argument(
        "--readme", metavar="MD", default=None, help="also replace the headline table between this README's markers"
    )
    p.add_argument(
        "--report", metavar="MD", type=output_file, default=None, help="also write the run's report.md again to MD"
    )
    p.add_argument(
        "--control",
        metavar="JSON",
        default=None,
        help="also write the control study in time from this `softarm evaluate --time --json` file: its block in "
        "--control-page and (with --readme) its summary in the README",
    )
    p.add_argument("--control-page", metavar="MD", default="docs/control_in_time.md", help="the control study's page")
    p.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 if --out (and --readme) differ from what the summary gives",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from validation.pipeline.results_page import rewrite_report, write_results
    from validation.studies.evaluation.in_time.page import write_pages

    out = console()
    if args.summary is None and args.control is None:
        raise SoftarmInputError("give SUMMARY_JSON (a pipeline run's summary.json) or --control JSON")
    if args.check:
        if args.summary is None:
            raise SoftarmInputError("--check checks the pages of SUMMARY_JSON: give it")
        page = Path(args.out) if args.out else Path(args.summary).parent / "results.md"
        return check(args.summary, page, None if args.readme is None else Path(args.readme))
    if args.summary is not None:
        page = Path(args.out) if args.out else Path(args.summary).parent / "results.md"
        for path in write_results(args.summary, page, args.readme):
            out.print(f"wrote {path}")
    if args.control is not None:
        for path in write_pages(args.control, args.control_page, args.readme):
            out.print(f"wrote {path}")
    if args.report and args.summary is not None:
        out.print(f"wrote {rewrite_report(args.summary, args.report)}")
    return 0


def check(summary: str, page: Path, readme: Path | None) -> int:
    """0 if `page` (and `readme`) are what `summary` gives, else 1, naming the stale files."""
    from validation.pipeline.results_page import load_run, readme_block, results_markdown, splice_readme

    run = load_run(summary)
    stale = [] if page.is_file() and page.read_text() == results_markdown(run, page) else [str(page)]
    if readme is not None:
        if not readme.is_file():
            raise SoftarmInputError(f"{readme}: no such file; give the README whose headline to check")
        text = readme.read_text()
        stale += [] if splice_readme(text, readme_block(run, readme), readme) == text else [str(readme)]
    out = console()
    if stale:
        out.print(f"stale (rerun without --check to rewrite): {', '.join(stale)}")
        return 1
    out.print(f"up to date with {summary}: {page}" + (f", {readme}" if readme else ""))
    return 0
