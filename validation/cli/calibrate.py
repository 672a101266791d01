"""`softarm calibrate`: FE datasets, the calibrated reduced model, and its held-out error report (`--in-time`: the
reduced model in time, fitted on FE transients)."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from softarm_fem.errors import SoftarmInputError
from validation.cli._common import (
    add_arm_option,
    add_executor_options,
    add_json_option,
    arm_from_args,
    console,
    positive_int,
)
from validation.defaults import CALIBRATE_DIR, REDUCED_ARTIFACT

if TYPE_CHECKING:  # imported lazily at run time (rich and the calibration study are heavy)
    from rich.console import Console

    from fidelity_levels.sweep import SweepProgress
    from validation.studies.calibration.in_time import CalibrationInTimeResult
    from validation.studies.calibration.static import CalibrationResult


def register(sub: argparse._SubParsersAction) -> None:
    from validation.studies.calibration.static import CalibrationConfig

    d = CalibrationConfig()
    p = sub.add_parser("calibrate", help="generate FE datasets and fit the reduced model (physics + residual)")
    p.add_argument(
        "--samples", type=positive_int, default=d.samples, help=f"Sobol training samples (default {d.samples})"
    )
    p.add_argument(
        "--out",
        default=str(CALIBRATE_DIR),
        help=f"output folder (default {CALIBRATE_DIR}; datasets are reused from here)",
    )
    add_executor_options(p)
    p.add_argument(
        "--chunk-size", type=positive_int, default=d.chunk_size, help="FE samples per task (larger on clusters)"
    )
    p.add_argument(
        "--holdout", type=positive_int, default=d.holdout_pressure_sets, help="held-out pressure sets per payload"
    )
    p.add_argument("--seed", type=int, default=d.seed, help="sample-design and fit seed")
    p.add_argument(
        "--anchor-every", type=positive_int, default=d.anchor_every, help="anchor every k-th trajectory point"
    )
    p.add_argument(
        "--trajectory-every", type=positive_int, default=d.trajectory_every, help="evaluate every k-th point"
    )
    p.add_argument("--steps", type=positive_int, default=d.reduced.steps, help="Adam steps of the residual MLP")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_in_time_options(p)
    add_arm_option(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from validation.studies.calibration.static import CalibrationConfig, run_calibration, write_outputs

    if args.dynamics:
        print("softarm calibrate: --dynamics is deprecated and will be removed; use --in-time", file=sys.stderr)
    if args.in_time or args.dynamics:
        return run_in_time(args)
    if args.transients is not None or args.reduced is not None or args.no_score or args.swing_axes is not None:
        raise SoftarmInputError(
            "--transients, --reduced, --swing-axes and --no-score belong to --in-time; add --in-time or leave them out"
        )
    if args.samples < 16:
        raise SoftarmInputError(f"--samples {args.samples} is too small: at least 16 FE samples are needed")
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    base = CalibrationConfig()
    cfg = dataclasses.replace(
        base,
        samples=args.samples,
        holdout_pressure_sets=args.holdout,
        chunk_size=args.chunk_size,
        anchor_every=args.anchor_every,
        trajectory_every=args.trajectory_every,
        seed=args.seed,
        reduced=dataclasses.replace(base.reduced, steps=args.steps, seed=args.seed),
    )
    out = console()
    spec = arm_from_args(args)
    with sweep_bars(out, enabled=not args.no_progress) as progress:
        result = run_calibration(
            args.out,
            spec,
            cfg,
            scheduler=args.scheduler,
            workers=args.workers,
            progress=progress,
            log=out.print,
        )
    print_report(result, out)
    payload = write_outputs(result, args.out, args.json)
    out.print(f"report: {payload['figure']}, {args.out}/calibration.json")
    return 0


@contextlib.contextmanager
def sweep_bars(console: Console, enabled: bool = True) -> Iterator[SweepProgress | None]:
    """The FE sweeps' progress (`fidelity_levels.sweep.SweepProgress`) as rich bars, one per sweep while it runs;
    None when not `enabled`."""
    if not enabled:
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeRemainingColumn

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    with Progress(*columns, console=console, transient=True) as bars:
        tasks: dict[str, TaskID] = {}

        def progress(dataset: str, done: int, total: int) -> None:
            if dataset not in tasks:
                tasks[dataset] = bars.add_task(f"FE sweep {dataset}", total=total)
            bars.update(tasks[dataset], completed=done)
            if done >= total:
                bars.remove_task(tasks.pop(dataset))

        yield progress


def print_report(result: CalibrationResult, console: Console) -> None:
    """The human tables: held-out error per payload and trajectory error per payload, PCC vs physics vs reduced."""
    from rich.table import Table

    from validation.units import to_g, to_mm

    tab = Table(title="held-out FE samples: tip error vs FE, mean / max [mm]")
    for col in ("payload [g]", "n", "PCC", "physics fit", "reduced"):
        tab.add_column(col, justify="right")
    for r in result.holdout:
        tab.add_row(
            f"{to_g(r['payload']):.0f}",
            str(r["n"]),
            f"{to_mm(r['pcc_mae']):.1f} / {to_mm(r['pcc_max']):.1f}",
            f"{to_mm(r['physics_mae']):.3f} / {to_mm(r['physics_max']):.3f}",
            f"{to_mm(r['reduced_mae']):.3f} / {to_mm(r['reduced_max']):.3f}",
        )
    console.print(tab)
    tab = Table(title="trajectories at their PCC IK pressures: tip error vs FE, mean / max [mm]")
    for col in ("trajectory", "payload [g]", "n", "PCC", "physics fit", "reduced"):
        tab.add_column(col, justify="right")
    for row in result.trajectories:
        tab.add_row(
            row["trajectory"],
            f"{to_g(row['payload']):.0f}",
            str(row["n"]),
            f"{to_mm(row['pcc_mae']):.1f} / {to_mm(row['pcc_max']):.1f}",
            f"{to_mm(row['physics_mae']):.3f} / {to_mm(row['physics_max']):.3f}",
            f"{to_mm(row['reduced_mae']):.3f} / {to_mm(row['reduced_max']):.3f}",
        )
    console.print(tab)
    f = result.fit
    console.print(
        f"fit on {f.n_train} converged samples ({f.n_excluded_failed} failed excluded); validation MAE: "
        f"PCC {to_mm(f.pcc_mae):.2f} mm, nominal physics {to_mm(f.nominal_physics_mae):.3f} mm, "
        f"fitted physics {to_mm(f.physics_mae):.3f} mm, + residual {to_mm(f.residual_mae):.3f} mm"
    )
    console.print(
        f"FE: {result.fe_solved_samples} samples solved in {result.fe_seconds:.1f} s; fit {result.fit_seconds:.1f} s; "
        f"failed samples {result.failed}; artifact {result.artifact}"
    )


def add_in_time_options(p: argparse.ArgumentParser) -> None:
    """`--in-time` and its options: the reduced model in time, fitted on FE transients about a static artifact."""
    from fidelity_levels.reduced_time import SWING_AXES, ReducedTimeFitConfig

    d = ReducedTimeFitConfig()
    p.add_argument(
        "--in-time",
        action="store_true",
        help="fit the reduced model in time (modes, actuation, creep, sensor) on FE transients about --reduced",
    )
    p.add_argument("--dynamics", action="store_true", help="deprecated spelling of --in-time")
    p.add_argument(
        "--reduced",
        metavar="DIR",
        default=None,
        help=f"with --in-time: the static reduced-model artifact (default {REDUCED_ARTIFACT})",
    )
    p.add_argument(
        "--transients",
        type=positive_int,
        default=None,
        help=f"with --in-time: training FE transients (default {d.train.n}; held out: {d.holdout.n} per payload)",
    )
    p.add_argument(
        "--swing-axes",
        choices=SWING_AXES,
        default=None,
        help=f"with --in-time: the modes' horizontal axes (default {d.model.swing_axes}; radial: where the FE's "
        "eigenvectors swing the tip, docs/modelling.md)",
    )
    p.add_argument(
        "--no-score",
        action="store_true",
        help="with --in-time: skip the model score (chirps, trajectories, both rates, modes, error by cause; "
        "~4 min of FE on 2 cores): only the per-payload held-out steps and ramps",
    )


def run_in_time(args: argparse.Namespace) -> int:
    """`softarm calibrate --in-time`: fit, score, print the per-payload table, write the artifact and JSON."""
    from fidelity_levels.reduced_time import ReducedTimeFitConfig
    from validation.studies.calibration.in_time import calibrate_in_time, write_outputs
    from validation.studies.calibration.model_score import ModelScoreConfig

    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    base = ReducedTimeFitConfig()
    cfg = base
    if args.transients is not None:
        cfg = dataclasses.replace(cfg, train=dataclasses.replace(base.train, n=args.transients))
    if args.swing_axes is not None:
        cfg = dataclasses.replace(cfg, model=dataclasses.replace(base.model, swing_axes=args.swing_axes))
    out = console()
    spec = arm_from_args(args)
    static = args.reduced if args.reduced is not None else str(REDUCED_ARTIFACT)
    result = calibrate_in_time(
        args.out,
        spec,
        static,
        cfg,
        scheduler=args.scheduler,
        workers=args.workers,
        log=out.print,
        score=None if args.no_score else ModelScoreConfig(),
    )
    print_in_time_report(result, out)
    if result.score is not None:
        print_model_score(result, out)
    write_outputs(result, args.out, args.json)
    out.print(f"artifact {result.artifact}; report {args.out}/calibration_time.json")
    return 0


def print_in_time_report(result: CalibrationInTimeResult, console: Console) -> None:
    """Held-out tip-trajectory MAE per payload: the quasi-static reduced model vs the one in time."""
    from rich.table import Table

    from validation.studies.calibration.in_time import TARGET_MAE
    from validation.units import to_g, to_mm

    r = result.report
    tab = Table(title="held-out FE transients: tip-trajectory MAE over time vs FE [mm]")
    for col in ("payload [g]", "n", "quasi-static", "dynamic"):
        tab.add_column(col, justify="right")
    for m, mae in r.heldout_mae.items():
        tab.add_row(
            f"{to_g(m):.0f}", str(result.config.holdout.n), f"{to_mm(r.quasi_static_mae[m]):.2f}", f"{to_mm(mae):.2f}"
        )
    console.print(tab)
    verdict = "met" if result.target_met else "NOT met"
    console.print(
        f"target <= {to_mm(TARGET_MAE):.0f} mm at every payload: {verdict} (worst "
        f"{to_mm(max(r.heldout_mae.values())):.2f} mm; largest instantaneous error {to_mm(r.heldout_max):.1f} mm); "
        f"training MAE {to_mm(r.train_mae):.2f} mm; eigen regression {100 * r.eigen_fit_error:.2f} %"
    )
    console.print(
        f"FE: {r.fe_transients} transients + {r.eigen_poses} eigen-analyses in {r.fe_seconds:.0f} s; fit "
        f"{r.fit_seconds:.0f} s; total {result.wall_seconds:.0f} s"
    )


def print_model_score(result: CalibrationInTimeResult, console: Console) -> None:
    """The model score: MAE/max per kind and rate, the horizon table, the error by cause, the targets."""
    from rich.table import Table

    from validation.studies.calibration.model_page import payload_means

    assert result.score is not None
    doc = result.score.to_json()
    groups: dict[tuple[str, float], list[dict[str, Any]]] = {}
    for r in doc["heldout"]:
        groups.setdefault((r["kind"], r["control_hz"]), []).append(r)
    tab = Table(title="the model on held-out FE transients, open loop [mm]")
    for col in ("kind", "rate [Hz]", "n", "MAE (worst payload)", "max"):
        tab.add_column(col, justify="right")
    for (kind, hz), rows in sorted(groups.items()):
        worst = max(payload_means(rows).values())
        tab.add_row(kind, f"{hz:g}", str(len(rows)), f"{worst:.2f}", f"{max(r['max_mm'] for r in rows):.1f}")
    console.print(tab)
    console.print(
        "MAE over the first H s: " + ", ".join(f"{h['horizon_s']:g} s {h['mae_mm']:.2f} mm" for h in doc["horizon"])
    )
    causes = Table(title="error by cause (held-out steps and ramps at the fit's rate)")
    for col in ("part", "its error", "MAE with the FE's in its place [mm]"):
        causes.add_column(col)
    for c in doc["causes"]:
        err = "" if c["part_error"] is None else f"{c['part_error']:.3g} {c['unit']}"
        causes.add_row(c["cause"], err, "" if c["mae_mm"] is None else f"{c['mae_mm']:.2f}")
    console.print(causes)
    for name, t in result.targets().items():
        console.print(f"target {name} <= {t['target']:g}: {'met' if t['met'] else 'NOT met'} ({t['value']:.3g})")
    console.print(f"model score: FE {doc['fe_s']:.0f} s, total {doc['wall_s']:.0f} s")


SCHEDULER_CONNECT_S = 5.0
"""How long `check_scheduler` waits for a TCP connection to the Dask scheduler [s]."""


def check_scheduler(address: str) -> None:
    """Refuse a Dask scheduler address that is malformed or where nothing listens, before any FE work starts.

    A ``tcp://host:port`` address is probed with one TCP connection (``SCHEDULER_CONNECT_S``); other protocols
    (tls, ucx, inproc) are left to Dask, which then reports its own connection error.
    """
    import socket
    from urllib.parse import urlsplit

    scheme, _, rest = address.partition("://")
    if not rest:
        raise SoftarmInputError(f"--scheduler {address!r} is not an address like tcp://host:8786")
    if scheme != "tcp":
        return
    try:
        url = urlsplit(address)
        host, port = url.hostname, url.port
    except ValueError:
        host = port = None
    if not host or port is None:
        raise SoftarmInputError(f"--scheduler {address!r} needs a host and a port, like tcp://host:8786")
    try:
        socket.create_connection((host, port), timeout=SCHEDULER_CONNECT_S).close()
    except OSError as exc:
        raise SoftarmInputError(
            f"--scheduler {address}: no Dask scheduler answers there ({exc.strerror or exc}); start one with "
            "`dask scheduler`, or leave out --scheduler to use local worker processes"
        ) from None


def interrupted(args: argparse.Namespace) -> str:
    """Where an interrupted calibration stopped and how to continue."""
    return (
        f"the FE chunks finished so far are kept in {args.out}; run the same command again to continue from them "
        "(the datasets come out identical to an uninterrupted run)"
    )
