"""`softarm validate`: forward and open-loop IK error of each level against the FE ground truth, and the budget."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from rich.console import Console

from softarm_fem.provenance import package_versions, write_json
from softarm_fem.spec import ArmSpec
from validation import paper
from validation.cli._common import (
    add_arm_option,
    add_json_option,
    add_task_options,
    arm_from_args,
    console,
    parse_names,
    table,
    tasks_from_args,
)
from validation.studies.evaluation.registry import IK_OPEN_LOOP
from validation.studies.fidelity.run import (
    LEVELS,
    ValidationConfig,
    ValidationReport,
    make_levels,
    run_validation,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="errors of the PCC (and reduced) level against the FE ground truth")
    p.add_argument("--levels", default="pcc", help=f"comma-separated levels among {', '.join(LEVELS)} (default pcc)")
    add_task_options(p)
    p.add_argument("--no-budget", action="store_true", help="skip the error budget")
    p.add_argument("--plots", metavar="DIR", default=None, help="write the figures (PNG) into DIR")
    add_arm_option(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    spec = arm_from_args(args)
    names = list(parse_names(args.levels, "--levels", LEVELS))
    trajs, payloads = tasks_from_args(args)
    config = ValidationConfig(
        trajectories=trajs,
        payloads=payloads,
        budget=not args.no_budget,
    )
    levels = make_levels(names, spec, args.reduced)
    out = console()
    t0 = time.perf_counter()
    with out.status("validating ...") as status:
        report = run_validation(spec, levels, config, progress=lambda msg: status.update(f"validating: {msg}"))
    wall = time.perf_counter() - t0
    print_report(report, out)
    out.print(f"{wall:.1f} s on this machine")
    if args.plots:
        from validation.studies.fidelity.figures import plot_mae_vs_payload, plot_tracking

        d = Path(args.plots)
        written = [
            plot_mae_vs_payload(report, d / "ik_mae_vs_payload.png"),
            plot_mae_vs_payload(report, d / "forward_mae_vs_payload.png", metric="forward"),
        ]
        written += [plot_tracking(report, lvl.name, d / f"tracking_{lvl.name}_ik.png") for lvl in levels]
        written.append(_backbone_figure(spec, d / "backbones_pcc_vs_fe.png"))
        out.print("figures: " + ", ".join(str(p) for p in written))
    if args.json:
        write_json(args.json, {**report.to_dict(), "wall_s": wall, "versions": package_versions()})
    return 0


def print_report(report: ValidationReport, out: Console) -> None:
    """The validation table shaped like the paper's IK rows, then the error budget."""
    trajs = list(dict.fromkeys(r.trajectory for r in report.rows))
    cols = ["level", "metric", "payload [g]"] + [f"{t} MAE / max [mm]" for t in trajs] + ["paper IK [mm]"]
    tab = table(f"fidelity vs FE ground truth (arm {report.spec_hash})", cols)
    keys = list(dict.fromkeys((r.level, r.metric, r.payload_g) for r in report.rows))
    for level, metric, g in keys:
        cells = []
        for t in trajs:
            r = report.row(level, t, g, metric)
            failed = f" ({r.failed} FE failed)" if r.failed else ""
            cells.append(f"{r.mae_mm:6.2f} / {r.max_mm:6.2f}{failed}")
        published = (
            " / ".join(
                f"{paper.IK_MAE_MM[t].get(int(round(g)), float('nan')):.1f}" for t in trajs if t in paper.IK_MAE_MM
            )
            if metric == IK_OPEN_LOOP
            else ""
        )
        tab.add_row(level, metric, f"{g:g}", *cells, published)
    out.print(tab)
    if report.budget:
        effects = list(dict.fromkeys(b.effects for b in report.budget))
        btab = table(
            "PCC open-loop IK error budget on the FE model: MAE [mm] with only these effects on",
            ["trajectory", "payload [g]"] + effects,
        )
        for t in trajs:
            for g in sorted({b.payload_g for b in report.budget if b.trajectory == t}):
                vals = {b.effects: b.mae_mm for b in report.budget if b.trajectory == t and b.payload_g == g}
                btab.add_row(t, f"{g:g}", *(f"{vals[e]:.2f}" for e in effects))
        out.print(btab)


def _backbone_figure(spec: ArmSpec, path: Path) -> Path:
    from fidelity_levels import PCCModel
    from validation.studies.fidelity.figures import plot_backbones
    from validation.trajectories import representative_targets

    targets = representative_targets()
    return plot_backbones(spec, path, PCCModel(spec).inverse(targets, np.zeros(len(targets))).pressures)
