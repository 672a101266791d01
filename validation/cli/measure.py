"""`softarm measure`: a simulated experiment on the FE ground truth, written as a measurement CSV
(docs/measurements.md) that `read_measurements` and the identification read like a lab's file."""

from __future__ import annotations

import argparse
import math
import time

from softarm_fem.errors import SoftarmInputError
from softarm_fem.plausibility import PLAUSIBLE
from softarm_fem.provenance import package_versions, write_json
from validation.cli._common import (
    PAYLOADS_DEFAULT,
    add_arm_option,
    add_executor_options,
    add_json_option,
    arm_from_args,
    console,
    output_file,
    parse_list,
    positive_int,
)
from validation.units import GRAM, MM, to_g


def register(sub: argparse._SubParsersAction) -> None:
    from validation.studies.measurements.experiment import STEP_DURATION, STEP_RATE

    p = sub.add_parser("measure", help="simulate tip measurements on the FE ground truth and write them as CSV")
    p.add_argument("--samples", type=positive_int, required=True, help="scrambled-Sobol pressure sets")
    p.add_argument("--noise-mm", type=float, required=True, help="std of the Gaussian noise per coordinate [mm]")
    p.add_argument("--seed", type=int, default=0, help="seed of the design and the noise (default 0)")
    p.add_argument(
        "--payloads",
        default=PAYLOADS_DEFAULT,
        help=f"payloads [g] the samples cycle through (default {PAYLOADS_DEFAULT})",
    )
    p.add_argument(
        "--steps",
        type=int,
        default=0,
        help="also this many step responses in time, on the time-domain FE plant (default 0: static samples only)",
    )
    p.add_argument(
        "--duration", type=float, default=STEP_DURATION, help=f"[s] of each step response (default {STEP_DURATION:g})"
    )
    p.add_argument(
        "--rate",
        type=float,
        default=STEP_RATE,
        help=f"[Hz] sampling rate of the step responses (default {STEP_RATE:g})",
    )
    p.add_argument("--out", type=output_file, required=True, metavar="CSV", help="the measurement file to write")
    add_executor_options(p)
    add_arm_option(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from validation.cli.calibrate import check_scheduler
    from validation.studies.measurements.experiment import simulate_measurements
    from validation.studies.measurements.format import write_measurements

    if not (math.isfinite(args.noise_mm) and args.noise_mm >= 0.0):
        raise SoftarmInputError(f"--noise-mm {args.noise_mm:g} must be a finite number >= 0 mm")
    if args.steps < 0:
        raise SoftarmInputError(f"--steps {args.steps} must be an integer >= 0 (step responses)")
    payloads_g = parse_list(args.payloads, "--payloads", "g")
    plausible = PLAUSIBLE["mass"]
    for g in payloads_g:
        if not plausible.contains(g * GRAM):
            raise SoftarmInputError(
                f"--payloads {g:g} g is outside the plausible range [{to_g(plausible.lo):g}, {to_g(plausible.hi):g}] "
                "g for a soft arm"
            )
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    spec = arm_from_args(args)
    started = time.perf_counter()
    m = simulate_measurements(
        spec,
        args.samples,
        args.noise_mm * MM,
        seed=args.seed,
        payloads=[g * GRAM for g in payloads_g],
        workers=args.workers,
        scheduler=args.scheduler,
        steps=args.steps,
        duration=args.duration,
        rate=args.rate,
    )
    comments = [
        "written by softarm measure: a simulated experiment on the FE ground truth",
        m.source,
        f"arm hash: {spec.spec_hash}",
        f"arm file: {args.arm or 'the embedded default arm'}",
        f"samples: {args.samples}",
        f"payloads [g]: {','.join(f'{g:g}' for g in payloads_g)}",
        f"noise [mm]: {args.noise_mm:g}",
        *([f"step responses: {args.steps} of {args.duration:g} s at {args.rate:g} Hz"] if args.steps else []),
        f"seed: {args.seed}",
        f"softarm version: {package_versions().get('softarm') or 'not installed'}",
    ]
    path = write_measurements(args.out, m, comments)
    wall = time.perf_counter() - started
    n_static = len(m.static_rows()) - len(m.series_rows())
    left_out = (
        f" ({args.samples - n_static} FE solves did not converge and were left out)" if n_static < args.samples else ""
    )
    series = (
        f" (of them {len(m) - len(m.static_rows())} in {len(m.series_rows())} step responses)" if args.steps else ""
    )
    console().print(
        f"wrote {len(m)} measurements{series}{left_out} at payloads {','.join(f'{g:g}' for g in payloads_g)} g, noise "
        f"{args.noise_mm:g} mm, seed {args.seed} to {path} ({wall:.1f} s)",
        soft_wrap=True,  # one line, whatever the terminal's width
    )
    if args.json:
        write_json(
            args.json,
            {
                "rows": len(m),
                "step_responses": len(m.series_rows()),
                "payloads_g": payloads_g,
                "noise_mm": args.noise_mm,
                "seed": args.seed,
                "spec_hash": spec.spec_hash,
                "csv": str(path),
                "wall_s": wall,
            },
        )
    return 0


def interrupted(args: argparse.Namespace) -> str:
    """What an interrupted run left: nothing; the file is written once every FE solve is done."""
    return f"nothing was written to {args.out} (it is written only once every FE solve is done)"
