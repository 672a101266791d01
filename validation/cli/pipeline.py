"""`softarm pipeline`: [identify from --data ->] verify -> calibrate -> validate -> train -> evaluate -> report."""

from __future__ import annotations

import argparse
from pathlib import Path

from validation import paper
from validation.cli._common import add_arm_option, arm_from_args, console
from validation.cli.train import check_device
from validation.defaults import OUT_DIR
from validation.pipeline import Pipeline, PipelineConfig
from validation.pipeline.variants import REDUCED, TIME, TIME_PRIOR, TIME_RAND


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("pipeline", help="the whole study on one arm, ending in report.md and summary.json")
    p.add_argument("--out", metavar="DIR", default=str(OUT_DIR), help=f"output folder (default {OUT_DIR})")
    p.add_argument("--quick", action="store_true", help="a few-minute run: small samples, one seed")
    p.add_argument("--device", default="cpu", help="torch device for training: cpu, cuda or cuda:N (default cpu)")
    p.add_argument(
        "--data",
        default=None,
        metavar="CSV",
        help="a measurement file (softarm measure, or the lab's): identify the arm from it first (starting from "
        "--arm) and run the whole study on the identified arm",
    )
    add_arm_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import dataclasses

    spec = arm_from_args(args)
    config = PipelineConfig.quick_config() if args.quick else PipelineConfig()
    check_device(args.device)
    config = dataclasses.replace(config, device=args.device)
    out = console()
    identification: dict = {}
    if args.data is not None:
        from validation.pipeline.identify import identify_stage

        Path(args.out).mkdir(parents=True, exist_ok=True)
        label = args.arm or "the embedded default arm"
        spec, identification = identify_stage(Path(args.out), spec, args.data, label, log=out.print)
        out.print(f"identified arm {identification['arm_file']}: {identification['summary']}", soft_wrap=True)
    pipeline = Pipeline(Path(args.out), spec, config, log=out.print, identification=identification)
    summary = pipeline.execute()
    out.print(f"report: {Path(args.out) / 'report.md'}   summary: {Path(args.out) / 'summary.json'}")
    ratio = summary.efficiency.steps_ratio_5mm
    out.print(
        f"verification passed: {summary.verify_passed};  reduced-model held-out MAE "
        f"{summary.calibration_holdout_mae_mm:.3f} mm;  RRL/RL env steps to 5 mm: "
        + ("not reached by every run" if ratio is None else f"{ratio:.3f} (paper: {paper.STEPS_RATIO:g})")
    )
    line = time_verdict(summary.ladder)
    if line:
        out.print(line)
    return 0 if summary.verify_passed else 1


def time_verdict(ladder: list[dict]) -> str:
    """One line: RRL's MAE range on the FE in time by training level and prior (moving targets, 0-300 g)."""
    parts = []
    for variant, label in (
        (REDUCED, "static"),
        (TIME, "in time"),
        (TIME_RAND, "in time, randomised"),
        (TIME_PRIOR, "in time on ff_integral"),
    ):
        cell = (variant.level, variant.randomised, variant.controllers[0], "fem_time")
        mae = [r["mae_mm"] for r in ladder if (r["train_level"], r["randomised"], r["policy"], r["eval_plant"])
               == cell and r["mae_mm"] is not None]  # fmt: skip
        if mae:
            parts.append(f"trained {label} {min(mae):.1f}-{max(mae):.1f} mm")
    return "RRL on the FE in time (moving targets): " + ";  ".join(parts) if parts else ""


def interrupted(args: argparse.Namespace) -> str:
    """Where an interrupted pipeline stopped and how to continue."""
    return (
        f"the stages finished so far are kept in {args.out}; run the same command again to continue "
        "(finished stages are reused, an interrupted training resumes from its last checkpoint)"
    )
