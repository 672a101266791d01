"""Options, argument types and helpers shared by the subcommands.

Every mistake in a flag is reported as one line, ``softarm CMD: error: ...``, with exit status 2: argparse's own
errors through `SoftarmParser`, value checks in a command's body as `SoftarmInputError`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np
from rich.console import Console
from rich.table import Table

from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import ArmSpec, default_arm, load_arm
from validation import paper
from validation.csv_format import DIGITS, FORMAT_HINT, decimal

PAYLOADS_DEFAULT = ",".join(f"{g:g}" for g in paper.PAYLOADS_G)
"""The `--payloads` default [g]: the paper's test loads."""


class SoftarmParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (no usage block) and exit status 2."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message} (see '{self.prog} --help')", file=sys.stderr)
        sys.exit(2)


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 (ASCII digits; no separators, no exponent)."""
    if not DIGITS.fullmatch(text.strip()):
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer")
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be an integer >= 1")
    return value


def positive_float(unit: str) -> Callable[[str], float]:
    """An argparse type: a finite number > 0 in `unit` (NaN and infinities are refused)."""

    def parse(text: str) -> float:
        try:
            value = decimal(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{exc} [{unit}]") from None
        if value <= 0.0:
            raise argparse.ArgumentTypeError(f"{text} {unit} must be a finite number > 0 {unit}")
        return value

    parse.__name__ = f"number in {unit}"
    return parse


def output_file(text: str) -> str:
    """An argparse type for a file the command will write: refused before any work if it cannot be one."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a directory; give a file name such as {path / 'results.json'}")
    parent = next((p for p in path.absolute().parents if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: {parent} is a file, not a directory")
    return text


def add_arm_option(parser: argparse.ArgumentParser) -> None:
    """`--arm PATH`: a TOML arm description (default: the embedded default arm)."""
    parser.add_argument("--arm", metavar="TOML", default=None, help="arm description (default: the embedded arm)")


def add_json_option(parser: argparse.ArgumentParser) -> None:
    """`--json PATH`: write the same numbers the table shows as JSON."""
    parser.add_argument(
        "--json", metavar="PATH", type=output_file, default=None, help="also write the results as JSON to PATH"
    )


def arm_from_args(args: argparse.Namespace) -> ArmSpec:
    """The arm named by `--arm` (refused if it cannot work: `fidelity_levels.arm_checks.check_arm`), or the default
    arm."""
    if not getattr(args, "arm", None):
        return default_arm()
    from fidelity_levels.arm_checks import check_arm

    spec = load_arm(args.arm)
    try:
        check_arm(spec)  # chambers that cannot move it, or a range that curls it through its mount: before any work
    except SoftarmInputError as exc:
        raise SoftarmInputError(f"{args.arm}: {exc}") from None
    return spec


def parse_vector(text: str, n: int, what: str, unit: str) -> np.ndarray:
    """Parse 'a,b,c' into a finite float array of length n [unit], with an error naming `what`."""
    values = parse_list(text, what, unit)
    if len(values) != n:
        raise SoftarmInputError(
            f"{what} {text!r} has {len(values)} numbers; it must be {n} comma-separated numbers [{unit}]"
        )
    return np.array(values)


def list_items(text: str, what: str) -> list[str]:
    """The items of the comma-separated list `text` (blanks around each removed); an empty item is refused.

    Raises:
        SoftarmInputError: the list is empty or has an empty item ('10,,5', a trailing comma).
    """
    items = [s.strip() for s in text.split(",")]
    if not any(items):
        raise SoftarmInputError(f"{what} {text!r} is empty")
    if not all(items):
        raise SoftarmInputError(f"{what} {text!r} has an empty item (item {items.index('') + 1}); remove the comma")
    return items


def parse_list(text: str, what: str, unit: str) -> list[float]:
    """Parse 'a,b,...' into finite floats [unit] (any length >= 1; each a number as `decimal` reads it), with an
    error naming `what`."""
    try:
        items = list_items(text, what)
    except SoftarmInputError as exc:
        raise SoftarmInputError(f"{exc}; it must be comma-separated numbers [{unit}]") from None
    values = []
    for item in items:
        try:
            values.append(decimal(item))
        except ValueError as exc:
            raise SoftarmInputError(
                f"{what} {text!r} must be comma-separated numbers [{unit}]: {exc}; {FORMAT_HINT}"
            ) from None
    return values


def parse_names(text: str, what: str, valid: Sequence[str]) -> tuple[str, ...]:
    """Parse 'a,b' into names, each one of `valid`; at least one."""
    try:
        names = tuple(list_items(text, what))
    except SoftarmInputError as exc:
        raise SoftarmInputError(f"{exc}; choose among {', '.join(valid)}") from None
    for name in names:
        if name not in valid:
            raise SoftarmInputError(f"{what}: unknown {name!r}; valid: {', '.join(valid)}")
    return names


def console() -> Console:
    """A rich console that prints text as written (no markup: "[mm]" is a unit, not a style tag)."""
    return Console(markup=False, highlight=False)


def table(title: str, columns: Sequence[str], right: Sequence[str] = ()) -> Table:
    """A rich table (print it with `console()`, so that units in brackets survive)."""
    t = Table(title=title)
    for col in columns:
        t.add_column(col, justify="right" if col in right else "left")
    return t


def add_executor_options(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """`--scheduler` and `--workers`: where the FE work runs (a Dask cluster, or a local pool of processes)."""
    parser.add_argument(
        "--scheduler", default=None, metavar="ADDR", help="Dask scheduler address, e.g. tcp://host:8786"
    )
    parser.add_argument(
        "--workers", type=positive_int, default=None, help="local FE worker processes (default: one per core)"
    )


def add_task_options(parser: argparse.ArgumentParser) -> None:
    """`--trajectories`, `--targets`, `--payloads` [g] and `--reduced`: which tasks to run (the paper's curves and a
    lab's target files), on which reduced model."""
    from validation.trajectories import TRAJECTORIES

    names = ",".join(TRAJECTORIES)
    parser.add_argument(
        "--trajectories",
        default=names,
        help=f"comma-separated among {names} (default all), or none to run only the --targets files",
    )
    parser.add_argument(
        "--targets",
        metavar="CSV[,CSV...]",
        default=None,
        help="target files (header x_mm,y_mm,z_mm; docs/measurements.md), comma-separated, run beside "
        "--trajectories, each its rows in order, named by its path as given",
    )
    parser.add_argument("--payloads", default=PAYLOADS_DEFAULT, help=f"payloads in grams (default {PAYLOADS_DEFAULT})")
    parser.add_argument("--reduced", metavar="PATH", default=None, help="reduced-model artifact (softarm calibrate)")


def tasks_from_args(args: argparse.Namespace) -> tuple[tuple[str, ...], tuple[float, ...]]:
    """(trajectory names, payloads [kg]) of `add_task_options`, each checked (every target file read) before any
    work: the built-in curves of `--trajectories`, then the files of `--targets`."""
    from validation.trajectories import TRAJECTORIES, check_trajectory, is_target_file, trajectory_stem
    from validation.units import GRAM

    files: tuple[str, ...] = ()
    if args.targets is not None:
        try:
            files = tuple(dict.fromkeys(list_items(args.targets, "--targets")))
        except SoftarmInputError as exc:
            raise SoftarmInputError(f"{exc}; give target files NAME.csv, comma-separated") from None
    for path in files:
        if not is_target_file(path):
            raise SoftarmInputError(f"--targets {path!r} is not a CSV file; a target file's name ends in .csv")
        check_trajectory(path)
    names = parse_names(args.trajectories, "--trajectories", (*TRAJECTORIES, "none"))
    builtins = tuple(name for name in names if name != "none")
    stems: dict[str, str] = {name: name for name in builtins}
    for path in files:  # a figure and a table row are named by the stem: two of one name would overwrite each other
        other = stems.setdefault(trajectory_stem(path), path)
        if other != path:
            raise SoftarmInputError(
                f"--targets {path!r} and {other!r} are both named {trajectory_stem(path)!r} in figure names and "
                "tables (one would overwrite the other's figure); rename one of them"
            )
    if not builtins and not files:
        raise SoftarmInputError("--trajectories none leaves nothing to run; give target files with --targets CSV")
    return (*builtins, *files), tuple(g * GRAM for g in parse_list(args.payloads, "--payloads", "g"))
