"""`softarm evaluate --time`: its options, its configuration from the command line, and its run (every controller
in closed loop on the FE arm in time and on the static FE through the same loop; `validation.cli.evaluate` registers
them)."""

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
from validation.cli._common import (
    add_executor_options,
    arm_from_args,
    console,
    list_items,
    parse_list,
    parse_names,
    positive_float,
    table,
    tasks_from_args,
)
from validation.defaults import REDUCED_ARTIFACT, REDUCED_TIME_ARTIFACT, TUNING_DEFAULT
from validation.studies.evaluation.in_time.episodes import TIME_PLANTS, TIME_TASKS
from validation.studies.evaluation.in_time.run import DEFAULT_SPEED, MAX_CONTROL_HZ, TimeEvaluationConfig
from validation.studies.evaluation.policies import load_policies
from validation.studies.evaluation.registry import check_controllers, controller_help

if TYPE_CHECKING:
    from softarm_fem import ArmSpec
    from training.policy import TrainedPolicy
    from validation.studies.evaluation.in_time.episodes import Episode
    from validation.studies.evaluation.in_time.models import ControllerModels
    from validation.studies.evaluation.in_time.results import TimeReport


def trained_on(policy: TrainedPolicy) -> dict[str, Any]:
    """Where a policy came from: its directory, training level and the artifact behind that level."""
    return {
        "directory": str(policy.directory),
        "level": policy.level,
        "level_artifact": policy.meta.get("level_artifact"),
    }


TIME_ONLY = (
    ("--controllers", "controllers"),
    ("--tasks", "tasks"),
    ("--control-hz", "control_hz"),
    ("--time-budget", "time_budget"),
    ("--lap-times", "lap_times"),
    ("--budget-payload", "budget_payload"),
    ("--budget-trajectories", "budget_trajectories"),
    ("--no-effects-budget", "no_effects_budget"),
    ("--payload-unknown", "payload_unknown"),
    ("--lap-sweep", "lap_sweep"),
    ("--animate", "animate"),
    ("--reduced-time", "reduced_time"),
    ("--tuning", "tuning"),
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
        help=f"comma-separated among {', '.join(TIME_CONTROLLERS)} (default: each of {', '.join(BASELINES)} whose "
        "models are found: --reduced, --reduced-time, --tuning; and each --policy). "
        f"{controller_help(TIME_CONTROLLERS)}",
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
        "--payload-unknown",
        action="store_true",
        help="also run every controller that inverts at the stated payload without telling it the payload (it sees "
        "none: its feedback and estimator absorb the load)",
    )
    g.add_argument(
        "--lap-sweep",
        default=None,
        metavar="S,...",
        help="also run the first trajectory's moving target at these lap times [s] (at the budget payload and the "
        "first rate, FE in time): MAE against the target's speed (a table, speed_sweep in the JSON and "
        "time_speed_sweep.png under --plots)",
    )
    g.add_argument(
        "--animate",
        default=None,
        metavar="NAME,...",
        help="also write a GIF of each named controller on the first trajectory's moving target (FE in time, budget "
        "payload, first rate) into the --plots folder: the FE backbone in 3-D, the target, the tip's trace, the "
        "commanded pressures and the error (the episode run once more and replayed)",
    )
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
    kw["payload_unknown"] = bool(args.payload_unknown)
    if args.scheduler is not None:
        from validation.cli.calibrate import check_scheduler

        check_scheduler(args.scheduler)
    return dataclasses.replace(d, **kw)


def parse_controllers(text: str, valid: Sequence[str], flag: str = "--controllers") -> tuple[str, ...]:
    """'a,b' into controller names (at least one), each checked against the registry and `valid`
    (`check_controllers`: an unknown or repeated name is refused in one line listing the valid ones)."""
    try:
        names = tuple(list_items(text, flag))
    except SoftarmInputError as exc:
        raise SoftarmInputError(f"{exc}; valid controllers: {', '.join(valid)}") from None
    try:
        return check_controllers(names, valid)
    except SoftarmInputError as exc:
        raise SoftarmInputError(f"{flag}: {exc}") from None


def parse_lap_times(
    text: str, defaults: tuple[tuple[str, float], ...], trajectories: tuple[str, ...] = ()
) -> tuple[tuple[str, float], ...]:
    """'circle=10,viviani=20' [s] into (name, seconds) pairs over `defaults` (names not given keep theirs); a name is
    one of `defaults` or of `trajectories` (the target files run)."""
    laps = dict(defaults)
    valid = tuple(dict.fromkeys((*laps, *trajectories)))
    given: set[str] = set()
    for item in list_items(text, "--lap-times"):
        name, sep, value = item.partition("=")
        if not sep or name.strip() not in valid:
            raise SoftarmInputError(
                f"--lap-times {item!r} must be NAME=SECONDS with NAME among {', '.join(valid)}, e.g. circle=10"
            )
        if name.strip() in given:
            raise SoftarmInputError(f"--lap-times names {name.strip()} twice; give each trajectory once")
        given.add(name.strip())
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
    if args.animate is not None:
        from validation.studies.evaluation.in_time.controllers import TIME_CONTROLLERS

        if not args.plots:
            raise SoftarmInputError("--animate writes into the --plots folder: give --plots DIR")
        if "moving" not in config.tasks:
            raise SoftarmInputError("--animate animates the moving task: add 'moving' to --tasks")
        animated = parse_controllers(args.animate, config.controllers or TIME_CONTROLLERS, "--animate")
        missing = [c for c in animated if not any(e.controller == c for e in episodes)]
        if missing:
            raise SoftarmInputError(f"--animate: {', '.join(missing)} not among the controllers evaluated")
    rates = ", ".join(f"{hz:g}" for hz in config.rates(spec))
    out.print(
        f"{len(episodes)} episodes, {sum(e.simulated_s for e in episodes):.0f} s simulated, control at {rates} Hz"
    )
    provenance = {name: trained_on(pol) for name, pol in policies.items()}
    t0 = time.perf_counter()
    with out.status("evaluating in time ...") as status:

        def progress(done: int, total: int, simulated: float) -> None:
            status.update(f"evaluating in time: {done}/{total} episodes, {simulated:.0f} s simulated")

        report = evaluate_in_time(spec, policies, config, args.scheduler, args.workers, progress, episodes)
    sweep = []
    if args.lap_sweep is not None:
        from validation.studies.evaluation.in_time.speed import speed_sweep

        laps = tuple(parse_list(args.lap_sweep, "--lap-sweep", "s"))
        with out.status("lap-time sweep ...") as status:
            sweep = speed_sweep(
                spec, policies, config, laps, args.scheduler, args.workers,
                lambda d, n: status.update(f"lap-time sweep: {d}/{n} lap times"),
            )  # fmt: skip
    wall = time.perf_counter() - t0
    print_time_tables(report, out)
    if sweep:
        tab = table("MAE against the target's speed, FE in time [mm]", ["speed [mm/s]", "lap [s]", "controller", "MAE"])
        for r in sweep:
            tab.add_row(f"{r.speed_mm_s:.1f}", f"{r.lap_s:g}", r.controller, f"{r.mae_mm:.2f}")
        out.print(tab)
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
        if sweep:
            from validation.studies.evaluation.in_time.speed import plot_speed_sweep

            out.print(f"wrote {plot_speed_sweep(sweep, folder / 'time_speed_sweep.png')}")
        for path in write_animations(args, spec, config, episodes, folder):
            out.print(f"wrote {path}")
    if args.json:
        write_json(
            args.json,
            {
                **report.to_dict(),
                "config": config_dict(config, spec),
                "speed_sweep": [dataclasses.asdict(r) for r in sweep],
                "trained_on": provenance,
                "wall_s": wall,
                "versions": package_versions(),
            },
        )
    return 1 if report.failures else 0


def write_animations(
    args: argparse.Namespace, spec: ArmSpec, config: TimeEvaluationConfig, episodes: list[Episode], folder: Path
) -> list[Path]:
    """The GIFs of `--animate`: each named controller's moving episode on the FE in time at the budget payload and
    the first rate, on the first trajectory (run again, then replayed for the backbone)."""
    if args.animate is None:
        return []
    from validation.studies.evaluation.in_time.animation import animate_episode
    from validation.studies.evaluation.in_time.controllers import TIME_CONTROLLERS
    from validation.studies.evaluation.in_time.episodes import run_episode

    traj, hz = config.trajectories[0], config.rates(spec)[0]
    out = []
    for c in parse_controllers(args.animate, config.controllers or TIME_CONTROLLERS, "--animate"):
        mine = [
            e
            for e in episodes
            if (e.task, e.trajectory, e.controller, e.plant, e.control_hz, e.payload_told)
            == ("moving", traj, c, "fem_time", hz, True)
            and e.effects.label == "all"
        ]
        ep = min(mine, key=lambda e: abs(e.payload - config.budget_payload))
        name = f"animation_{c}_{config.resolved[traj].stem}_{round(ep.payload * 1e3):d}g_{hz:g}hz.gif"
        out.append(animate_episode(spec, ep, run_episode(spec, ep), folder / name))
    return out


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
