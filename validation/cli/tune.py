"""`softarm tune`: the gains, leads and horizons of the model-based controllers in time, chosen on the dynamic reduced
model (never on the FE), written as the tuning file that `softarm evaluate --time` reads."""

from __future__ import annotations

import argparse

from validation.cli._common import add_arm_option, add_json_option, arm_from_args, console
from validation.defaults import REDUCED_TIME_ARTIFACT, TUNING_DEFAULT


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tune", help="tune the model-based controllers in time on the dynamic reduced model")
    p.add_argument(
        "--reduced-time",
        metavar="DIR",
        default=str(REDUCED_TIME_ARTIFACT),
        help=f"dynamic reduced-model artifact (default {REDUCED_TIME_ARTIFACT}; softarm calibrate --in-time)",
    )
    p.add_argument("--out", default=str(TUNING_DEFAULT), help=f"tuning file to write (default {TUNING_DEFAULT})")
    p.add_argument(
        "--control-hz",
        default=None,
        metavar="HZ",
        help="control rates [Hz], comma-separated (default 10,5: the arm's rate and half of it)",
    )
    p.add_argument("--gain-margin", type=float, default=2.0, help="design gain margin on the stability limit (> 1)")
    add_arm_option(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from softarm_fem.provenance import write_json
    from validation.cli._common import parse_list, table
    from validation.studies.tuning import TuneConfig, tune_controllers

    spec = arm_from_args(args)
    rates = None if args.control_hz is None else tuple(parse_list(args.control_hz, "--control-hz", "Hz"))
    config = TuneConfig(control_hz=rates, gain_margin=args.gain_margin)
    out = console()
    with out.status("tuning on the dynamic reduced model ...") as status:
        tuning = tune_controllers(
            spec, args.reduced_time, config, progress=lambda d, n: status.update(f"tuning: {d}/{n} linearisations")
        )
    path = tuning.save(args.out, spec)
    tab = table(
        "tuning on the dynamic reduced model",
        ["rate [Hz]", "lead [s]", "f1 [Hz]", "M", "k_i [1/s]", "k_max [1/s]", "PM [deg]", "Jacobian gain", "MPC [s]"],
    )
    for r in tuning.rates:
        tab.add_row(
            f"{r.control_hz:g}", f"{r.lead:.3f}", f"{r.first_mode_hz:.2f}", str(r.filter_length),
            f"{r.integral_gain:.3f}", f"{r.integral_gain_limit:.3f}", f"{r.phase_margin_deg:.0f}",
            f"{r.jacobian_gain:.3f}", f"{r.mpc_horizon:.2f}",
        )  # fmt: skip
    out.print(tab)
    out.print(f"wrote {path}")
    if args.json:
        write_json(args.json, {"rates": [asdict(r) for r in tuning.rates], "procedure": tuning.procedure})
    return 0
