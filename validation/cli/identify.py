"""`softarm identify`: the FE model's physical parameters fitted to a measurement CSV; writes the identified arm
(TOML), the report (JSON) and the held-out residual figure.

Exit status 0; 1 if the least squares stopped at its evaluation limit before converging (the files are written,
and the arm file says so); 2 for a bad flag or a bad file.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from softarm_fem.errors import SoftarmInputError
from validation.cli._common import (
    add_arm_option,
    add_executor_options,
    add_json_option,
    arm_from_args,
    console,
    positive_float,
    table,
)

if TYPE_CHECKING:
    from rich.console import Console

    from validation.studies.identification import IdentificationResult

from validation.studies.identification.output import ARM_FILE, FIGURE_FILE, REPORT_FILE


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from validation.studies.identification import GROUPS, LOSSES, MAX_HOLDOUT, IdentifyConfig

    defaults = IdentifyConfig()
    p = sub.add_parser("identify", help="fit the FE model's physical parameters to measured tips (measurement CSV)")
    p.add_argument("--data", required=True, metavar="CSV", help="measurement file (softarm measure, or the lab's)")
    p.add_argument(
        "--out", required=True, metavar="DIR", help=f"output folder for {ARM_FILE}, {REPORT_FILE}, {FIGURE_FILE}"
    )
    p.add_argument(
        "--parameters",
        default=None,
        help="comma-separated parameters to fit (default: the 21 static ones, and damping_ratio, time_constant when "
        "the data hold step responses); groups: "
        + ", ".join(GROUPS)
        + "; single ones: shear_modulus, density, tip_mass, area_scale[k], modulus_scale[k], base_rotation_x/y/z, "
        "base_position[k]; in time: damping_ratio, time_constant, dead_time",
    )
    p.add_argument(
        "--holdout",
        type=float,
        default=defaults.holdout_fraction,
        help=f"share of samples held out, in (0, {MAX_HOLDOUT:g}] (default {defaults.holdout_fraction:g})",
    )
    p.add_argument(
        "--seed", type=int, default=defaults.seed, help=f"seed of the fit / held-out split (default {defaults.seed})"
    )
    p.add_argument(
        "--loss", choices=LOSSES, default=defaults.loss, help=f"least-squares loss (default {defaults.loss})"
    )
    p.add_argument(
        "--noise-mm",
        type=positive_float("mm"),
        default=None,
        help="measurement noise per coordinate [mm] (default: the arm's sensing.noise); sets the robust loss's scale "
        "and the identifiability screen before the fit",
    )
    p.add_argument(
        "--accept-residual",
        action="store_true",
        help="exit 0 even when the fit's RMS residual exceeds 10 times the noise (by default that exits 1: the "
        "model does not explain the measurements)",
    )
    add_executor_options(p)
    add_arm_option(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from softarm_fem.provenance import write_json
    from validation.cli.calibrate import check_scheduler
    from validation.studies.identification import (
        MAX_HOLDOUT,
        IdentifyConfig,
        identify,
        resolve_parameters,
    )
    from validation.studies.identification.output import write_identification
    from validation.studies.measurements.format import read_measurements
    from validation.units import MM

    parameters = None if args.parameters is None else resolve_parameters(args.parameters)
    if not (0.0 < args.holdout <= MAX_HOLDOUT):
        raise SoftarmInputError(f"--holdout {args.holdout:g} must be in (0, {MAX_HOLDOUT:g}]")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise SoftarmInputError(f"--out {out} is a file; give a folder for {ARM_FILE}, {REPORT_FILE}, {FIGURE_FILE}")
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    spec = arm_from_args(args)
    data = read_measurements(args.data, spec)
    term = console()
    config = IdentifyConfig(
        parameters=parameters,
        holdout_fraction=args.holdout,
        seed=args.seed,
        loss=args.loss,
        noise=None if args.noise_mm is None else args.noise_mm * MM,
    )
    result = identify(
        spec,
        data,
        config,
        workers=args.workers,
        scheduler=args.scheduler,
        log=lambda line: term.print(line, soft_wrap=True),
    )
    paths = write_identification(out, result, args.data, len(data), args.arm or "the embedded default arm",
                                 args.holdout, args.seed)  # fmt: skip
    if args.json:
        write_json(args.json, result.to_json())
    print_report(result, term)
    term.print(f"wrote {paths['arm']}, {paths['report']}, {paths['figure']}", soft_wrap=True)
    if result.residual_verdict is not None:
        accepted = "; accepted (--accept-residual)" if args.accept_residual else "; --accept-residual accepts it"
        term.print(f"identify: {result.residual_verdict}{accepted}", soft_wrap=True)
        if not args.accept_residual:
            return 1
    return 0 if result.converged else 1  # a fit that stopped at its evaluation limit is not a result to trust


def print_report(result: IdentificationResult, term: Console) -> None:
    """The parameter table (start, identified, standard error) and a one-line summary."""
    from validation.units import to_mm

    tab = table(
        "identified parameters (SI units)",
        ("parameter", "unit", "start", "identified", "std error", "status"),
        right=("start", "identified", "std error"),
    )
    for e in result.estimates:
        se = "-" if e.std_error is None else f"{e.std_error:.3g}"
        tab.add_row(e.name, e.unit, f"{e.start:.6g}", f"{e.value:.6g}", se, "fitted" if e.identifiable else "left")
    term.print(tab)
    for name, reason in result.unidentifiable.items():
        term.print(f"left at its start value: {name}: {reason}", soft_wrap=True)
    from validation.studies.identification.result import summary_line

    worst = max((r.max for r in result.heldout_by_payload), default=float("nan"))
    term.print(
        f"{len(result.identifiable)} of {len(result.estimates)} parameters identified; {summary_line(result)}; "
        f"largest held-out static residual {to_mm(worst):.3f} mm"
        + f"; {result.jacobians} Jacobians, {'' if result.converged else 'the fit did not converge: '}{result.message}",
        soft_wrap=True,
    )


def interrupted(args: argparse.Namespace) -> str:
    """What an interrupted identification left: nothing (the files are written once the fit is done)."""
    return f"nothing was written to {args.out} (its files are written once the fit is done)"
