"""The `softarm` console script: a thin shell over the library (each subcommand is a module of this package).

Exit status: 0 success; 1 the command ran but its verdict failed (a target out of reach, a check that failed);
2 a user mistake (a bad flag, a bad arm description, a missing artifact), reported as one line on stderr with no
traceback; 130 interrupted with Ctrl-C, with a line saying where it stopped and how to continue. Any other
exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

from softarm_fem.errors import SoftarmInputError
from validation.cli._common import SoftarmParser, positive_int

COMMAND_MODULES = [
    "info", "ik", "workspace", "verify", "validate", "calibrate", "measure", "identify", "train", "evaluate",
    "tune", "pipeline", "results", "bench",
]  # fmt: skip
"""Subcommand modules of `validation.cli`, in the order `softarm --help` lists them. A module defines
`register(subparsers)` and may define `interrupted(args) -> str`: where an interrupted run stopped and how to go on."""


def build_parser() -> SoftarmParser:
    parser = SoftarmParser(
        prog="softarm",
        description="Multi-fidelity verification and residual-RL control of pneumatic soft robotic arms.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"validation.cli.{name}").register(sub)
    for command in sub.choices.values():
        command.add_argument(
            "--threads",
            type=positive_int,
            default=1,
            help="torch CPU threads (default 1: the batched kernels are small, and on a busy 2-core machine extra "
            "threads measured 10-30x slower)",
        )
    return parser


def _interrupted_message(args) -> str:
    module = importlib.import_module(f"validation.cli.{args.command}")
    hint = getattr(module, "interrupted", None)
    return hint(args) if hint is not None else "nothing it was writing was left half-written"


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    try:
        return int(args.func(args) or 0)
    except SoftarmInputError as exc:  # a user mistake: one clear line, no traceback
        print(f"softarm {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (PermissionError, IsADirectoryError, NotADirectoryError) as exc:
        if exc.filename is None:
            raise
        print(f"softarm {args.command}: error: cannot use {exc.filename}: {exc.strerror}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\nsoftarm {args.command}: interrupted (Ctrl-C); {_interrupted_message(args)}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["COMMAND_MODULES", "build_parser", "main"]
