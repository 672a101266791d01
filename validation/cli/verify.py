"""`softarm verify`: the FE ground truth against published and analytic references, and its model-form spread."""

from __future__ import annotations

import argparse
import math
import sys

from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import write_json
from validation.cli._common import add_arm_option, add_json_option, arm_from_args, console, parse_names, table
from validation.studies.verification import family_names, run_verification


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("verify", help="verify the FE model against published benchmarks (exit 1 if any fails)")
    p.add_argument("--quick", action="store_true", help="a subset that runs in under a minute")
    p.add_argument(
        "--only",
        metavar="FAMILY[,FAMILY...]",
        default=None,
        help="run only these verification families (with --quick: at the quick size); families: "
        + ", ".join(family_names()),
    )
    p.add_argument("--plot", metavar="PNG", default=None, help="write the mesh-convergence plot to PNG")
    add_arm_option(p)
    add_json_option(p)
    p.set_defaults(func=run)


def _fmt(x: float | None) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.6g}"


def run(args: argparse.Namespace) -> int:
    only = None if args.only is None else parse_names(args.only, "--only", family_names())
    if args.plot and only is not None and "mesh_convergence" not in only:
        raise SoftarmInputError(f"--plot {args.plot} needs the mesh_convergence family; add it to --only {args.only}")
    out = console()
    spec = arm_from_args(args)
    report = run_verification(
        quick=args.quick, spec=spec, progress=lambda name: print(f"verify: {name} ...", file=sys.stderr), only=only
    )
    scope = "" if only is None else f", only {', '.join(report.only or ())}"
    t = table(
        f"FE verification ({'quick' if args.quick else 'full'}{scope}, {report.elapsed_s:.0f} s)",
        ["case", "quantity", "reference", "computed", "error", "tolerance", "pass"],
        right=["reference", "computed", "error", "tolerance"],
    )
    for c in report.cases:
        t.add_row(
            c.name,
            c.quantity,
            _fmt(c.reference),
            _fmt(c.computed),
            _fmt(c.abs_error),
            _fmt(c.tolerance) if c.tolerance is not None else "info",
            "yes" if c.passed else "NO",
        )
    out.print(t)
    mc = report.mesh_convergence
    if mc is not None:
        m = table(
            f"Mesh convergence, tip deflection at the 100 mm pose, {mc.payload_kg * 1e3:g} g",
            ["elements/segment", "deflection [mm]"],
            right=["elements/segment", "deflection [mm]"],
        )
        for n, d in zip(mc.elements_per_segment, mc.deflection_mm, strict=True):
            m.add_row(str(n), f"{d:.5f}")
        out.print(m)
        out.print(
            f"observed order {mc.observed_order:.2f}, GCI at the default mesh (N = {mc.default_elements}) "
            f"{mc.gci_percent:.4f} %"
        )
    if report.model_form:
        f = table(
            "The ground truth's model-form uncertainty: |tip(choice) - tip(default)| over random poses",
            ["choice", "payload [g]", "mean [mm]", "max [mm]", "poses", "why the default"],
            right=["payload [g]", "mean [mm]", "max [mm]", "poses"],
        )
        for row in report.model_form:
            f.add_row(
                row.choice, f"{row.payload_g:g}", f"{row.mean_mm:.3f}", f"{row.max_mm:.3f}", str(row.poses), row.reason
            )
        out.print(f)
    failed = [c for c in report.cases if not c.passed]
    out.print(f"{len(report.cases) - len(failed)} of {len(report.cases)} cases passed")
    if args.json:
        write_json(args.json, report.to_dict())
    if args.plot and mc is not None:
        from validation.studies.verification.figures import plot_convergence

        plot_convergence(report, args.plot)
    return 0 if report.passed else 1
