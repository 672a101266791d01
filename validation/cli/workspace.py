"""`softarm workspace`: the PCC workspace cloud with both test trajectories, as a PNG (xy and xz views)."""

from __future__ import annotations

import argparse

from fidelity_levels import PCCModel
from validation.cli._common import add_arm_option, arm_from_args, console, positive_int
from validation.studies.workspace import sample_workspace
from validation.trajectories import circle, viviani
from validation.units import to_mm


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("workspace", help="plot the PCC workspace with both trajectories")
    p.add_argument("--plot", required=True, metavar="PNG", help="output image")
    p.add_argument(
        "--samples", type=positive_int, default=2**14, help="Sobol samples of the pressure box (default 16384)"
    )
    add_arm_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from validation.plots import pyplot

    plt = pyplot()
    spec = arm_from_args(args)
    ws = sample_workspace(PCCModel(spec), samples=args.samples)
    cloud = to_mm(ws.tips)
    fig, axes = plt.subplots(1, 2, figsize=(11, 5), constrained_layout=True)
    for ax, (i, j, label) in zip(axes, ((0, 1, "xy"), (0, 2, "xz")), strict=True):
        ax.scatter(cloud[:, i], cloud[:, j], s=1, c="0.75", alpha=0.4, label="PCC workspace", rasterized=True)
        for name, pts, colour in (("circle", circle(), "C0"), ("Viviani", viviani(), "C3")):
            p = to_mm(pts)
            ax.plot(p[:, i], p[:, j], "o-", ms=3, color=colour, label=name)
        ax.set_xlabel(f"{label[0]} [mm]")
        ax.set_ylabel(f"{label[1]} [mm]")
        ax.set_aspect("equal")
        ax.set_title(f"{label} view")
    axes[0].legend(loc="upper right", fontsize=8)
    fig.suptitle(f"arm '{spec.name}' ({spec.spec_hash}): {args.samples} sampled pressure sets")
    from validation.plots import save_figure

    path = save_figure(fig, args.plot)
    console().print(f"wrote {path}")
    return 0
