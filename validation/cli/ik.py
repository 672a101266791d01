"""`softarm ik`: pressures that put the tip at a target, on the PCC, the reduced or the FE model, with a payload."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import write_json
from softarm_fem.spec import ArmSpec
from validation.cli._common import add_arm_option, add_json_option, arm_from_args, console, parse_vector
from validation.defaults import REDUCED_ARTIFACT
from validation.units import GRAM, MM, to_g, to_kpa, to_mm

if TYPE_CHECKING:
    from fidelity_levels.ik import IKResult


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ik", help="bounded inverse kinematics for one target (PCC, reduced or FE, with a payload)")
    p.add_argument("--target", required=True, help="X,Y,Z in metres (or millimetres with --mm)")
    p.add_argument("--mm", action="store_true", help="the target is given in millimetres")
    p.add_argument(
        "--level",
        choices=("pcc", "reduced", "fem"),
        default="pcc",
        help="the model to invert (default pcc); fem: refined on the FE from the reduced model's IK",
    )
    p.add_argument("--payload", type=float, default=0.0, help="tip payload [g] (default 0; PCC ignores it)")
    p.add_argument(
        "--reduced",
        metavar="PATH",
        default=str(REDUCED_ARTIFACT),
        help=f"calibrated reduced model for --level reduced and fem (default {REDUCED_ARTIFACT})",
    )
    add_arm_option(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fidelity_levels import PCCModel
    from fidelity_levels.fem import FEModel, FESettings

    spec = arm_from_args(args)
    target = parse_vector(args.target, 3, "--target", "mm" if args.mm else "m") * (MM if args.mm else 1.0)
    max_g = to_g(FESettings().max_payload)  # what the FE model accepts
    if not (np.isfinite(args.payload) and 0.0 <= args.payload <= max_g):
        raise SoftarmInputError(f"--payload {args.payload:g} g is outside [0, {max_g:g}] g")
    m = args.payload * GRAM
    out = console()
    fe = FEModel(spec)
    solves = 0
    if args.level == "pcc":
        res = PCCModel(spec).inverse(target[None], m)
    else:
        res = _reduced_ik(args, spec, target, m)
        if args.level == "fem":
            from fidelity_levels.fem_ik import fem_inverse

            res, solves = fem_inverse(spec, target, m, res.pressures[0], model=fe)
    p_kpa = to_kpa(res.pressures[0])
    fe_tip = res.tip[0] if args.level == "fem" else np.asarray(fe.tip_position(res.pressures, np.array([m])))[0]
    fe_residual = float(np.linalg.norm(fe_tip - target))
    out.print(f"target   [mm]: {np.array2string(to_mm(target), precision=2)}  payload {args.payload:g} g")
    for j in range(2):
        chambers = "  ".join(f"{v:7.2f}" for v in p_kpa[3 * j : 3 * j + 3])
        out.print(f"segment {j + 1} [kPa]: {chambers}")
    out.print(f"tip on {args.level} [mm]: {np.array2string(to_mm(res.tip[0]), precision=3)}")
    status = "reached" if res.success[0] else "NOT reachable: closest tip shown"
    out.print(f"residual on {args.level} [mm]: {to_mm(res.residual[0]):.4g}  ({status})")
    if args.level != "fem":
        out.print(f"residual on the FE ground truth [mm]: {to_mm(fe_residual):.4g}")
    else:
        out.print(f"FE solves: {solves}")
    if args.json:
        write_json(
            args.json,
            {
                "level": args.level,
                "payload_g": args.payload,
                "pressures_kpa": p_kpa.tolist(),
                "tip_mm": to_mm(res.tip[0]).tolist(),
                "residual_mm": float(to_mm(res.residual[0])),
                "success": bool(res.success[0]),
                "fe_tip_mm": to_mm(fe_tip).tolist(),
                "fe_residual_mm": float(to_mm(fe_residual)),
                "fe_solves": solves,
            },
        )
    return 0 if res.success[0] else 1


def _reduced_ik(args: argparse.Namespace, spec: ArmSpec, target: np.ndarray, m: float) -> IKResult[np.ndarray]:
    """The reduced model's bounded IK (the FE IK's start)."""
    from fidelity_levels.ik import level_inverse
    from fidelity_levels.reduced import ReducedModel

    if not (Path(args.reduced) / "metadata.json").is_file():
        raise SoftarmInputError(
            f"--level {args.level} needs the calibrated reduced model: none at {args.reduced} (run `softarm calibrate` "
            "or pass --reduced PATH)"
        )
    return level_inverse(ReducedModel.load(args.reduced, spec), target[None], np.array([m]))
