"""`softarm evaluate`: the paper's Table 1 on the reduced model and the FE ground truth, with the sim-to-sim gap;
with `--time`, every controller in closed loop on the FE arm in time (inertia, pneumatic lag, creep, the sensor)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console

from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import package_versions, write_json
from validation import paper
from validation.cli._common import (
    add_arm_option,
    add_json_option,
    add_task_options,
    arm_from_args,
    console,
    parse_names,
    positive_int,
    table,
    tasks_from_args,
)
from validation.cli._evaluate_time import TIME_ONLY, add_time_options, run_time, trained_on
from validation.studies.evaluation.in_time.episodes import TIME_PLANTS
from validation.studies.evaluation.in_time.run import TimeEvaluationConfig
from validation.studies.evaluation.policies import load_policies
from validation.studies.evaluation.registry import IK_OPEN_LOOP, RL, RRL
from validation.studies.evaluation.static.run import (
    PLANTS,
    TABLE1_CONTROLLERS,
    EvaluationConfig,
    EvaluationReport,
    evaluate_controllers,
)

if TYPE_CHECKING:
    pass

PAPER_COLUMNS = (RL, RRL, IK_OPEN_LOOP)
"""The controllers of the paper's Table 1 printed beside ours, in its column order."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="track the test trajectories with every controller on reduced and FE plants")
    p.add_argument(
        "--policy",
        metavar="DIR",
        action="append",
        default=[],
        help="a policy directory from softarm train (repeat for RRL and RL; its prior names it)",
    )
    add_task_options(p)
    p.add_argument(
        "--plants",
        default=None,
        help=f"comma-separated among {', '.join(PLANTS)} (default all); with --time among {', '.join(TIME_PLANTS)}",
    )
    p.add_argument(
        "--points",
        type=positive_int,
        default=None,
        help=f"points per built-in trajectory, uniformly spaced (default {paper.TRAJECTORY_POINTS}, as in the paper; "
        f"with --time {TimeEvaluationConfig.points} fixed targets, --points {paper.TRAJECTORY_POINTS} for all); a "
        "--targets file's rows are all used, as they are",
    )
    p.add_argument("--jacobian", default="pcc", choices=("pcc", "reduced"), help="Jacobian of the closed-loop baseline")
    p.add_argument("--plots", metavar="DIR", default=None, help="write tracking figures (PNG) into DIR")
    add_time_options(p)
    add_arm_option(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.time:
        return run_time(args)
    unused = [flag for flag, dest in TIME_ONLY if getattr(args, dest) not in (None, False)]
    if unused:
        raise SoftarmInputError(f"{unused[0]} is an option of the evaluation in time; add --time")
    spec = arm_from_args(args)
    plants = parse_names(args.plants or ",".join(PLANTS), "--plants", PLANTS)
    trajectories, payloads = tasks_from_args(args)
    config = EvaluationConfig(
        trajectories=trajectories,
        payloads=payloads,
        plants=plants,
        jacobian_model=args.jacobian,
        points=args.points or paper.TRAJECTORY_POINTS,
    )
    policies = load_policies(args.policy, spec)
    reduced = None
    if args.reduced:
        from fidelity_levels.reduced import ReducedModel

        reduced = ReducedModel.load(args.reduced, spec)
    out = console()
    provenance = {name: trained_on(pol) for name, pol in policies.items()}
    for name, what in provenance.items():
        out.print(
            f"{name}: {policies[name].directory}, trained on {what['level']}"
            + (f" (artifact {what['level_artifact']['sha256'][:16]})" if what["level_artifact"] else "")
        )
        mine = reduced.metadata.get("metadata_sha256") if reduced is not None else None
        if what["level_artifact"] and mine and what["level_artifact"]["sha256"] != mine:
            out.print(f"  note: {args.reduced} is not the reduced model {name} was trained on")
    t0 = time.perf_counter()
    with out.status("evaluating ...") as status:
        report = evaluate_controllers(
            spec, policies, reduced, config, progress=lambda m: status.update(f"evaluating: {m}")
        )
    wall = time.perf_counter() - t0
    print_table1(report, out)
    out.print(f"{wall:.1f} s on this machine")
    if args.plots:
        from validation.studies.evaluation.static.figures import plot_policy_tracking

        for traj in config.trajectories:
            stem = config.resolved[traj].stem
            path = plot_policy_tracking(report, traj, Path(args.plots) / f"tracking_{stem}.png")
            out.print(f"wrote {path}")
    if args.json:
        write_json(
            args.json,
            {**report.to_dict(), "trained_on": provenance, "wall_s": wall, "versions": package_versions()},
        )
    return 0


def print_table1(report: EvaluationReport, out: Console) -> None:
    """Table 1 shaped like the paper's: MAE [mm] per payload, one column per trajectory x controller x plant."""
    trajs = list(dict.fromkeys(r.trajectory for r in report.rows))
    plants = list(dict.fromkeys(r.plant for r in report.rows))
    controllers = [c for c in TABLE1_CONTROLLERS if any(r.controller == c for r in report.rows)]
    for traj in trajs:
        cols = ["payload [g]"] + [f"{c} on {p}" for c in controllers for p in plants] + ["paper RL / RRL / IK"]
        tab = table(f"{traj}: tracking MAE [mm] (max in brackets)", cols)
        for g in sorted({r.payload_g for r in report.rows if r.trajectory == traj}):
            cells = []
            for c in controllers:
                for p in plants:
                    r = next(
                        r for r in report.rows if (r.trajectory, r.payload_g, r.controller, r.plant) == (traj, g, c, p)
                    )
                    cells.append(f"{r.mae_mm:.2f} ({r.max_mm:.1f})")
            published = " / ".join(
                f"{paper.TABLE1_MM.get((traj, c), {}).get(int(round(g)), float('nan')):.1f}" for c in PAPER_COLUMNS
            )
            tab.add_row(f"{g:g}", *cells, published)
        out.print(tab)
    if report.gap:
        tab = table(
            "sim-to-sim gap: MAE on fem - MAE on reduced [mm]", ["policy", "trajectory", "payload [g]", "gap [mm]"]
        )
        for gr in report.gap:
            tab.add_row(gr.policy, gr.trajectory, f"{gr.payload_g:g}", f"{gr.gap_mm:+.2f}")
        out.print(tab)


# ---------------------------------------------------------------------------------------------------- --time
