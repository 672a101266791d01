"""`softarm train`: residual RL (``--prior ik`` on the PCC IK, ``--prior ff_reduced`` on the reduced model's
feedforward with preview, in time) or RL from scratch (``--prior none``) with rsl-rl PPO.

Thin shell over `training.runner.train`: builds the level and the config from the flags (mm, kPa, g here only),
shows progress, prints a summary and optionally writes it as JSON (its keys are a documented contract).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

from softarm_fem.errors import SoftarmInputError
from training.config import MODEL_BASED_PRIORS, OBSERVATIONS, PRIORS, EnvConfig
from validation.cli._common import add_arm_option, add_json_option, arm_from_args, positive_float, positive_int
from validation.defaults import REDUCED_ARTIFACT, REDUCED_TIME_ARTIFACT, TUNING_DEFAULT

if TYPE_CHECKING:  # imported lazily at run time (the levels and the trainer are heavy)
    from controllers.tuning import RateTuning
    from softarm_fem.spec import ArmSpec
    from training.runner import TrainLevel

DEFAULT_STEPS = 1_000_000
"""Default training budget [env steps, summed over environments]."""
DEFAULT_REDUCED = str(REDUCED_ARTIFACT)
"""Where `softarm calibrate` writes the reduced-model artifact by default."""
DEFAULT_REDUCED_TIME = str(REDUCED_TIME_ARTIFACT)
"""Where `softarm calibrate --in-time` writes the dynamic reduced-model artifact by default."""
LEVELS = ("reduced", "pcc", "reduced_time")
"""Training levels: the static reduced model, the PCC model, the dynamic reduced model (the MDP in time)."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``train`` subcommand."""
    p = subparsers.add_parser(
        "train",
        help="train a reaching policy with rsl-rl PPO (RRL with the IK prior, or RL from scratch)",
        description="Train a reaching policy with rsl-rl PPO on a fidelity level and report the held-out MAE.",
    )
    p.add_argument(
        "--prior",
        choices=PRIORS,
        default="ik",
        help="ik: residual RL on the PCC IK (the paper's); ff_reduced (in time): residual RL on the reduced model's "
        "feedforward with preview; ff_integral (in time): on that plus the tuned integral feedback; none: RL from "
        "scratch",
    )
    p.add_argument(
        "--level",
        choices=LEVELS,
        default="reduced",
        help="training level (default reduced); reduced_time: the arm in time at its control period",
    )
    p.add_argument(
        "--reduced",
        metavar="PATH",
        default=DEFAULT_REDUCED,
        help=f"calibrated reduced model from softarm calibrate (default {DEFAULT_REDUCED})",
    )
    p.add_argument(
        "--reduced-time",
        metavar="PATH",
        default=DEFAULT_REDUCED_TIME,
        help=f"with --level reduced_time: the model from softarm calibrate --in-time (default {DEFAULT_REDUCED_TIME})",
    )
    t = p.add_argument_group("the MDP in time (--level reduced_time)")
    t.add_argument(
        "--observation",
        choices=OBSERVATIONS,
        default="paper",
        help="paper: the 13 values of the paper; extended: also the previous action, tip motion, time (23); "
        "preview: the paper's, the previous action, tip motion, the reference over the next --preview-steps "
        "instants and the prior's command",
    )
    t.add_argument(
        "--preview-steps",
        type=positive_int,
        default=EnvConfig.preview_steps,
        help=f"with --observation preview: control instants of the reference ahead (default {EnvConfig.preview_steps})",
    )
    t.add_argument(
        "--tuning",
        metavar="FILE",
        default=None,
        help=f"with --prior ff_reduced or ff_integral: the prior's lead (and gain, filter length) from softarm tune "
        f"(default {TUNING_DEFAULT} where it exists; ff_reduced without one: the arm's lag as lead)",
    )
    t.add_argument("--moving-target", action="store_true", help="targets move during each episode")
    t.add_argument(
        "--randomise",
        action="store_true",
        help="domain randomisation: actuation time constant, creep moduli, sensor noise, payload error per episode",
    )
    p.add_argument(
        "--steps", type=positive_int, default=DEFAULT_STEPS, help=f"env steps to train (default {DEFAULT_STEPS:,})"
    )
    p.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    p.add_argument("--out", metavar="DIR", default=None, help="policy directory (default runs/train-LEVEL-PRIOR-sSEED)")
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda or cuda:N (default cpu)")
    p.add_argument(
        "--num-envs", type=positive_int, default=None, help="parallel environments (default from the config)"
    )
    p.add_argument(
        "--stop-at-mm", type=positive_float("mm"), default=None, help="stop once the held-out MAE is <= this [mm]"
    )
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its latest checkpoint")
    add_arm_option(p)
    add_json_option(p)
    p.set_defaults(func=run)


def _level(args: argparse.Namespace, spec: ArmSpec) -> TrainLevel:
    """The training level the flags name (`fidelity_levels.make_level`), refused with the flag to fix."""
    from fidelity_levels import make_level

    if args.level == "reduced_time":
        if not (Path(args.reduced_time) / "metadata.json").is_file():
            raise SoftarmInputError(
                f"no dynamic reduced model at {args.reduced_time}: run `softarm calibrate --in-time` first or pass "
                "--reduced-time PATH"
            )
        return make_level("reduced_time", spec, args.reduced_time)
    options = (
        (f"--observation {args.observation}", args.observation != "paper"),
        (f"--prior {args.prior}", args.prior in MODEL_BASED_PRIORS),
        ("--moving-target", args.moving_target),
        ("--randomise", args.randomise),
    )
    timed = [flag for flag, on in options if on]
    if timed:
        raise SoftarmInputError(f"{', '.join(timed)} belong to the MDP in time: add --level reduced_time")
    if args.level == "reduced" and not (Path(args.reduced) / "metadata.json").is_file():
        raise SoftarmInputError(
            f"no calibrated reduced model at {args.reduced}: run `softarm calibrate` first, pass --reduced PATH, "
            "or train on --level pcc"
        )
    return make_level(args.level, spec, args.reduced)


def prior_tuning(args: argparse.Namespace, spec: ArmSpec, period: float) -> RateTuning | None:
    """The tuning (`softarm tune`) at the loop's rate for a model-based prior: `--tuning`, else the default file
    where it exists; None for the other priors (and for ff_reduced without a tuning: the arm's lag is its lead).

    Raises:
        SoftarmInputError: a `--tuning` file that is missing.
    """
    from controllers.tuning import Tuning

    if args.prior not in MODEL_BASED_PRIORS:
        return None
    path = args.tuning if args.tuning is not None else (TUNING_DEFAULT if TUNING_DEFAULT.exists() else None)
    if path is None:
        return None
    if not Path(path).is_file():
        raise SoftarmInputError(f"--tuning {path} does not exist (softarm tune writes it)")
    return Tuning.load(path, spec).at(1.0 / period)


def run(args: argparse.Namespace) -> int:
    """Run ``softarm train``; returns the exit code."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from fidelity_levels import TimePlant
    from softarm_fem.provenance import write_json
    from training.config import RandomisationConfig, TrainConfig
    from training.feedforward_prior import with_prior
    from training.runner import train

    check_device(args.device)
    out = out_dir(args)  # an existing run without --resume, or --resume of nothing, is refused by `train`
    console = Console()
    spec = arm_from_args(args)
    level = _level(args, spec)
    env = EnvConfig()
    rate = None
    if isinstance(level, TimePlant):
        env = dataclasses.replace(
            env,
            control_period=level.control_period,
            observation=args.observation,
            preview_steps=args.preview_steps,
            moving_target=args.moving_target,
            randomisation=RandomisationConfig() if args.randomise else None,
        )
        rate = prior_tuning(args, spec, level.control_period)
    if args.prior == "ff_integral" and rate is None:
        raise SoftarmInputError(
            f"--prior ff_integral needs its gain and filter length from softarm tune: pass --tuning FILE (no "
            f"{TUNING_DEFAULT})"
        )
    env = with_prior(env, args.prior, rate)
    if args.num_envs is not None:
        env = dataclasses.replace(env, num_envs=args.num_envs)
    cfg = TrainConfig(env=env, total_env_steps=args.steps, seed=args.seed)
    timing = ""
    if cfg.env.in_time:
        timing = (
            f" period={cfg.env.control_period:g} s observation={cfg.env.observation} moving_target="
            f"{cfg.env.moving_target} randomised={cfg.env.randomisation is not None}"
        )
    console.print(
        f"[bold]softarm train[/] prior={args.prior} level={args.level} seed={args.seed} device={args.device} "
        f"envs={cfg.env.num_envs} budget={cfg.num_iterations * cfg.steps_per_iteration:,} steps{timing} -> {out}"
    )

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:,.0f}/{task.total:,.0f} steps"),
        TextColumn("held-out MAE {task.fields[mae]}"),
        TimeElapsedColumn(),
        console=console,
    ) as progress:
        task = progress.add_task("training", total=cfg.num_iterations * cfg.steps_per_iteration, mae="-")

        def on_row(row: dict[str, float]) -> None:
            progress.update(task, completed=row["env_steps"], mae=f"{row['mae_mm']:.2f} mm")
            if row["env_steps"] == 0:
                progress.console.print(f"untrained policy: held-out MAE {row['mae_mm']:.2f} mm")

        result = train(
            level,
            cfg,
            out,
            spec=spec,
            device=args.device,
            resume=args.resume,
            stop_at_mm=args.stop_at_mm,
            progress=on_row,
        )

    table = Table(title=f"softarm train: {result.prior} on {result.level} (seed {result.seed})")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row("held-out MAE at episode start (prior alone)", f"{result.start_mae_mm:.2f} mm")
    table.add_row("held-out MAE, untrained policy", f"{result.initial_mae_mm:.2f} mm")
    table.add_row("held-out MAE, final policy", f"{result.final_mae_mm:.2f} mm")
    for t in ("10", "5"):
        steps, wall = result.steps_to_mm[t], result.wall_s_to_mm[t]
        reached = "not reached" if steps is None else f"{steps:,} steps, {wall:.1f} s"
        table.add_row(f"to {t} mm", reached)
    table.add_row("env steps / wall time", f"{result.env_steps:,} / {result.wall_s:.1f} s")
    table.add_row("clipped actions / pressures", f"{result.clipping['action']:.2%} / {result.clipping['pressure']:.2%}")
    table.add_row("ONNX vs torch max |diff|", f"{result.onnx_max_abs_diff:.2e}")
    table.add_row("checkpoint", str(result.checkpoint))
    table.add_row("onnx", str(result.onnx))
    console.print(table)
    if args.json:
        write_json(args.json, result.summary_json())
        console.print(f"wrote {args.json}")
    return 0


def out_dir(args: argparse.Namespace) -> Path:
    """The policy directory: --out, or runs/train-LEVEL-PRIOR-sSEED."""
    return Path(args.out) if args.out else Path("runs") / f"train-{args.level}-{args.prior}-s{args.seed}"


def check_device(device: str) -> None:
    """Refuse a torch device that is not cpu/cuda[:N] or that this machine does not have."""
    import torch

    if not (device == "cpu" or device == "cuda" or (device.startswith("cuda:") and device[5:].isdigit())):
        raise SoftarmInputError(f"--device {device!r} is not cpu, cuda or cuda:N")
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            raise SoftarmInputError(f"--device {device}: CUDA is not available on this machine (use --device cpu)")
        index = int(device[5:]) if ":" in device else 0
        if index >= torch.cuda.device_count():
            raise SoftarmInputError(
                f"--device {device}: this machine has {torch.cuda.device_count()} CUDA device(s), cuda:0 to "
                f"cuda:{torch.cuda.device_count() - 1}"
            )


def interrupted(args: argparse.Namespace) -> str:
    """Where an interrupted training stopped and how to continue."""
    out = out_dir(args)
    latest = out / "model_latest.pt"
    if not latest.exists():
        return f"no checkpoint was written yet in {out}; start again (remove {out} first if it exists)"
    flags = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in (("prior", args.prior), ("level", args.level)))
    if args.level == "reduced_time":
        flags += f" --reduced-time {args.reduced_time} --observation {args.observation}"
        flags += " --moving-target" * args.moving_target + " --randomise" * args.randomise
    return (
        f"the last checkpoint is {latest}; continue with: softarm train {flags} --seed {args.seed} --out {out} --resume"
    )
