"""`softarm evaluate`: the paper's Table 1 on the reduced model and the FE ground truth, with the sim-to-sim gap;
with `--time`, every controller in closed loop on the FE arm in time (inertia, pneumatic lag, creep, the sensor)."""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rich.console import Console

from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import package_versions, write_json
from validation import paper
from validation.cli._common import (
    add_arm_option,
    add_executor_options,
    add_json_option,
    add_task_options,
    arm_from_args,
    console,
    parse_list,
    parse_names,
    positive_float,
    positive_int,
    table,
    tasks_from_args,
)
from validation.defaults import REDUCED_ARTIFACT, REDUCED_TIME_ARTIFACT, TUNING_DEFAULT
from validation.studies.evaluation.in_time.episodes import TIME_PLANTS, TIME_TASKS
from validation.studies.evaluation.in_time.run import DEFAULT_SPEED, MAX_CONTROL_HZ, TimeEvaluationConfig
from validation.studies.evaluation.policies import load_policies
from validation.studies.evaluation.registry import IK_OPEN_LOOP, RL, RRL, check_controllers, controller_help
from validation.studies.evaluation.static.run import (
    PLANTS,
    TABLE1_CONTROLLERS,
    EvaluationConfig,
    EvaluationReport,
    evaluate_controllers,
)

if TYPE_CHECKING:
    from softarm_fem import ArmSpec
    from training.policy import TrainedPolicy
    from validation.studies.evaluation.in_time.models import ControllerModels
    from validation.studies.evaluation.in_time.results import TimeReport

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
    trained_on = {name: _trained_on(pol) for name, pol in policies.items()}
    for name, what in trained_on.items():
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
            {**report.to_dict(), "trained_on": trained_on, "wall_s": wall, "versions": package_versions()},
        )
    return 0


def _trained_on(policy: TrainedPolicy) -> dict[str, Any]:
    """Where a policy came from: its directory, training level and the artifact behind that level."""
    return {
        "directory": str(policy.directory),
        "level": policy.level,
        "level_artifact": policy.meta.get("level_artifact"),
    }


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
TIME_ONLY = (
    ("--controllers", "controllers"),
    ("--tasks", "tasks"),
    ("--control-hz", "control_hz"),
    ("--time-budget", "time_budget"),
    ("--lap-times", "lap_times"),
    ("--budget-payload", "budget_payload"),
    ("--budget-trajectories", "budget_trajectories"),
    ("--no-effects-budget", "no_effects_budget"),
    ("--workers", "workers"),
    ("--scheduler", "scheduler"),
)
"""(flag, dest) of the options that only the evaluation in time uses."""


def add_time_options(p: argparse.ArgumentParser) -> None:
    """The options of `softarm evaluate --time` (docs/evaluation_in_time.md)."""
    from validation.studies.evaluation.in_time.controllers import BASELINES, TIME_CONTROLLERS

    d = TimeEvaluationConfig()
    g = p.add_argument_group("evaluation in time (--time)")
    g.add_argument(
        "--time",
        action="store_true",
        help="run every controller in closed loop on the FE arm in time (inertia, lag, creep, sensor) and on the "
        "static FE through the same loop, instead of Table 1",
    )
    g.add_argument(
        "--controllers",
        default=None,
        help=f"comma-separated among {', '.join(TIME_CONTROLLERS)} (default: {', '.join(BASELINES)} and each "
        f"--policy). {controller_help(TIME_CONTROLLERS)}",
    )
    g.add_argument("--tasks", default=None, help=f"comma-separated among {', '.join(TIME_TASKS)} (default both)")
    g.add_argument(
        "--control-hz",
        default=None,
        metavar="HZ",
        help=f"control rates [Hz], comma-separated, each in (0, {MAX_CONTROL_HZ:g}] Hz (default: the arm's "
        "control.period as a rate, and half of it: 10,5 for the default arm); the first one is the budget's",
    )
    g.add_argument(
        "--time-budget",
        type=positive_float("s"),
        default=None,
        metavar="S",
        help=f"seconds per fixed target (default {d.budget:g} s)",
    )
    laps = ",".join(f"{name}={s:g}" for name, s in d.lap_times)
    g.add_argument(
        "--lap-times",
        default=None,
        metavar="NAME=S,...",
        help=f"seconds per lap of each moving target (default {laps}; a --targets file: its closed path, last row "
        f"back to the first, at the circle's {DEFAULT_SPEED * 1e3:.1f} mm/s)",
    )
    g.add_argument(
        "--budget-payload",
        type=float,
        default=None,
        metavar="G",
        help=f"payload [g] of the effects budget (default {d.budget_payload * 1e3:g} g)",
    )
    g.add_argument(
        "--budget-trajectories",
        default=None,
        help="moving targets of the effects budget, comma-separated among --trajectories and --targets (default "
        "the first)",
    )
    g.add_argument("--no-effects-budget", action="store_true", help="skip the runs with one effect off")
    g.add_argument(
        "--reduced-time",
        metavar="DIR",
        default=None,
        help=f"dynamic reduced-model artifact that the MPC plans on (default {REDUCED_TIME_ARTIFACT} if it exists; "
        "softarm calibrate --in-time); --reduced (default "
        f"{REDUCED_ARTIFACT} if it exists) is the static one the feedforwards invert",
    )
    g.add_argument(
        "--tuning",
        metavar="FILE",
        default=None,
        help=f"gains, leads and horizons of the model-based controllers (default {TUNING_DEFAULT} if it exists; "
        "softarm tune)",
    )
    add_executor_options(g)


def time_config_from_args(args: argparse.Namespace, policy_periods: Iterable[float] = ()) -> TimeEvaluationConfig:
    """The `TimeEvaluationConfig` of the command line (each flag checked, naming the flag); without --control-hz,
    the rates of `policy_periods` [s], the control periods of the policies trained in time, if any (such a policy
    runs at its own rate only)."""
    from validation.studies.evaluation.in_time.controllers import TIME_CONTROLLERS
    from validation.units import GRAM

    trajectories, payloads = tasks_from_args(args)
    d = TimeEvaluationConfig()
    kw: dict = {"trajectories": trajectories, "payloads": payloads}
    if args.plants is not None:
        kw["plants"] = parse_names(args.plants, "--plants", TIME_PLANTS)
    if args.controllers is not None:
        kw["controllers"] = parse_controllers(args.controllers, TIME_CONTROLLERS)
    if args.tasks is not None:
        kw["tasks"] = parse_names(args.tasks, "--tasks", TIME_TASKS)
    if args.control_hz is not None:
        rates = parse_list(args.control_hz, "--control-hz", "Hz")
        for hz in rates:
            if not 0.0 < hz <= MAX_CONTROL_HZ:
                raise SoftarmInputError(f"--control-hz {hz:g} Hz is outside (0, {MAX_CONTROL_HZ:g}] Hz")
        kw["control_hz"] = tuple(rates)
    elif periods := set(policy_periods):
        kw["control_hz"] = tuple(sorted(1.0 / p for p in periods))
    if args.points is not None:
        kw["points"] = args.points
    if args.time_budget is not None:
        kw["budget"] = args.time_budget
    if args.lap_times is not None:
        kw["lap_times"] = parse_lap_times(args.lap_times, d.lap_times, trajectories)
    if args.budget_payload is not None:
        kw["budget_payload"] = args.budget_payload * GRAM
    if args.budget_trajectories is not None:
        kw["budget_trajectories"] = parse_names(args.budget_trajectories, "--budget-trajectories", trajectories)
    kw["effects_budget"] = not args.no_effects_budget
    if args.scheduler is not None:
        from validation.cli.calibrate import check_scheduler

        check_scheduler(args.scheduler)
    return dataclasses.replace(d, **kw)


def parse_controllers(text: str, valid: Sequence[str]) -> tuple[str, ...]:
    """'a,b' into controller names (at least one), each checked against the registry and `valid`
    (`check_controllers`: an unknown or repeated name is refused in one line listing the valid ones)."""
    names = tuple(s.strip() for s in text.split(",") if s.strip())
    try:
        if not names:
            raise SoftarmInputError(f"{text!r} is empty; valid controllers: {', '.join(valid)}")
        return check_controllers(names, valid)
    except SoftarmInputError as exc:
        raise SoftarmInputError(f"--controllers: {exc}") from None


def parse_lap_times(
    text: str, defaults: tuple[tuple[str, float], ...], trajectories: tuple[str, ...] = ()
) -> tuple[tuple[str, float], ...]:
    """'circle=10,viviani=20' [s] into (name, seconds) pairs over `defaults` (names not given keep theirs); a name is
    one of `defaults` or of `trajectories` (the target files run)."""
    laps = dict(defaults)
    valid = tuple(dict.fromkeys((*laps, *trajectories)))
    for item in (s.strip() for s in text.split(",") if s.strip()):
        name, sep, value = item.partition("=")
        if not sep or name.strip() not in valid:
            raise SoftarmInputError(
                f"--lap-times {item!r} must be NAME=SECONDS with NAME among {', '.join(valid)}, e.g. circle=10"
            )
        laps[name.strip()] = parse_list(value, f"--lap-times {name.strip()}", "s")[0]
        if laps[name.strip()] <= 0.0:
            raise SoftarmInputError(f"--lap-times {item}: {value} s must be a finite number > 0 s")
    return tuple(laps.items())


def run_time(args: argparse.Namespace) -> int:
    """`softarm evaluate --time`: the table, the figures and the JSON of `evaluate_in_time`."""
    from validation.studies.evaluation.in_time.figures import plot_time_convergence, plot_time_tracking
    from validation.studies.evaluation.in_time.run import config_dict, evaluate_in_time, plan_episodes

    spec = arm_from_args(args)
    policies = load_policies(args.policy, spec)
    periods = {t for pol in policies.values() if (t := pol.config.env.control_period) is not None}
    config = dataclasses.replace(time_config_from_args(args, periods), models=models_from_args(args, spec))
    out = console()
    if args.control_hz is None and periods:  # a policy trained in time runs at its own rate only
        out.print(
            f"policies trained in time: control at their own rate ({', '.join(f'{1 / p:g}' for p in periods)} Hz)"
        )
    episodes = plan_episodes(spec, policies, config)  # checks everything before any worker starts
    rates = ", ".join(f"{hz:g}" for hz in config.rates(spec))
    out.print(
        f"{len(episodes)} episodes, {sum(e.simulated_s for e in episodes):.0f} s simulated, control at {rates} Hz"
    )
    trained_on = {name: _trained_on(pol) for name, pol in policies.items()}
    t0 = time.perf_counter()
    with out.status("evaluating in time ...") as status:

        def progress(done: int, total: int, simulated: float) -> None:
            status.update(f"evaluating in time: {done}/{total} episodes, {simulated:.0f} s simulated")

        report = evaluate_in_time(spec, policies, config, args.scheduler, args.workers, progress, episodes)
    wall = time.perf_counter() - t0
    print_time_tables(report, out)
    for failure in report.failures:
        out.print(f"solver failure: {failure}")
    cpu = sum(report.episode_cpu_s.values())
    out.print(f"{wall:.1f} s on this machine ({report.simulated_s:.0f} s simulated, {cpu:.0f} CPU-s in the episodes)")
    if args.plots:
        folder = Path(args.plots)
        if "moving" in config.tasks:
            for traj in config.trajectories:
                path = folder / f"time_tracking_{config.resolved[traj].stem}.png"
                out.print(f"wrote {plot_time_tracking(report, path, traj)}")
        if "points" in config.tasks:
            out.print(f"wrote {plot_time_convergence(report, folder / 'time_convergence.png')}")
    if args.json:
        write_json(
            args.json,
            {
                **report.to_dict(),
                "config": config_dict(config, spec),
                "trained_on": trained_on,
                "wall_s": wall,
                "versions": package_versions(),
            },
        )
    return 1 if report.failures else 0


def models_from_args(args: argparse.Namespace, spec: ArmSpec) -> ControllerModels:
    """The models of the model-based controllers: each flag given, else its default folder where it exists (a
    controller whose model is missing is left out of the default set, and refused by name)."""
    from controllers.tuning import Tuning
    from validation.studies.evaluation.in_time.models import ControllerModels

    def pick(given: str | None, default: Path) -> str | None:
        if given is not None:
            if not Path(given).exists():
                raise SoftarmInputError(f"{given} does not exist")
            return given
        return str(default) if default.exists() else None

    tuning = pick(args.tuning, TUNING_DEFAULT)
    return ControllerModels(
        reduced=pick(args.reduced, REDUCED_ARTIFACT),
        reduced_time=pick(args.reduced_time, REDUCED_TIME_ARTIFACT),
        tuning=None if tuning is None else Tuning.load(tuning, spec),
    )


def print_time_tables(report: TimeReport, out: Console) -> None:
    """The tables of `validation.studies.evaluation.in_time.figures.time_tables`, with rich."""
    from validation.studies.evaluation.in_time.figures import time_tables

    for t in time_tables(report):
        tab = table(t.title, t.columns)
        for row in t.rows:
            tab.add_row(*row)
        out.print(tab)
