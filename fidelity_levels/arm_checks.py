"""Arms that cannot work, refused before any FE solve: chambers that cannot move the arm (`check_actuation`), and a
pressure range that would put the arm through the plate it is mounted on (`check_mount_clearance`).

Both are checked on the cheap models (milliseconds, no FE), for every `--arm` a command is given (`check_arm`); the
description itself (types, units, plausible ranges, a zero-width pressure range) is `softarm_fem.spec`'s.
"""

from __future__ import annotations

import itertools

import numpy as np

from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import ArmSpec

from .pcc import PCCModel
from .reduced import ReducedConfig, ReducedModel

MIN_ACTUATION = 1e-3
"""[m] The least tip displacement a single chamber at its full range must give on the PCC model: below it the arm
cannot be actuated (its workspace is a point: chambers too weak for its stiffness, or ranges too narrow)."""

RAY_POINTS = 17
"""[-] pressure sets per ray of `check_mount_clearance`, from pressure_min to a corner of the range (the tip's path
along a ray is smooth; 17 points resolve where it crosses the mounting plane to 1/16 of the range)."""


def check_arm(spec: ArmSpec) -> None:
    """`check_actuation`, then `check_mount_clearance`.

    Raises:
        SoftarmInputError: the first that fails, with its reason.
    """
    check_actuation(spec)
    check_mount_clearance(spec)


def check_actuation(spec: ArmSpec) -> None:
    """Refuse an arm that its chambers cannot move: on the PCC model (no gravity), each chamber alone from its
    lower to its upper bound, the others at their lower bounds, must move the tip by at least `MIN_ACTUATION`.

    Raises:
        SoftarmInputError: naming the chamber and what it achieves.
    """
    lower, upper = spec.pressure_bounds
    pressures = np.tile(lower, (len(lower) + 1, 1))
    pressures[1:] += np.diag(upper - lower)
    tips = PCCModel(spec).tip_position(pressures, np.zeros(len(pressures)))
    moved = np.linalg.norm(tips[1:] - tips[0], axis=1)
    if not (np.isfinite(moved).all() and moved.max() >= MIN_ACTUATION):
        k = int(np.nanargmax(np.nan_to_num(moved, nan=-1.0)))
        raise SoftarmInputError(
            f"arm '{spec.name}' cannot be actuated: its strongest chamber ({k + 1}) over its whole range moves the PCC "
            f"tip by {moved[k] * 1e3:.3g} mm (at least {MIN_ACTUATION * 1e3:g} mm); the chambers are too weak for the "
            "arm's stiffness (shear modulus, radii) or their pressure ranges too narrow"
        )


def check_mount_clearance(spec: ArmSpec) -> None:
    """Refuse a pressure range that curls the arm's tip behind its mounting plane (the plane through the base,
    normal to the arm's axis there: the plate it hangs from, or the table it stands on).

    The tip is taken with gravity and without payload (the least sag, the most curl) on the reduced model's nominal
    physics (PCC + elastica sag, no learned residual: no calibration needed, within ~20 mm of the FE there, measured
    on the default arm at 240-400 kPa), along the ray from pressure_min to each of the 63 corners of the pressure
    range (`RAY_POINTS` each). The centreline reaching the plane already puts the arm's body one outer radius
    (30 mm on the default arm) into the mount, which covers the nominal model's error: the FE ground truth, which
    knows no contact, would simulate an arm passing through its mount. Neither the PCC model (no gravity) alone nor a
    margin is used: the default arm's PCC tip comes within 50 mm of the plane at 200 kPa, its tip with gravity
    181 mm.

    Raises:
        SoftarmInputError: naming the pressure set, how far behind the plane the tip gets, and the largest fraction
            of that ray's range that keeps it in front.
    """
    lower, upper = spec.pressure_bounds
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=len(lower)))[1:])  # (63, 6)
    s = np.linspace(0.0, 1.0, RAY_POINTS)
    pressures = lower + (corners[:, None, :] * s[None, :, None]).reshape(-1, len(lower)) * (upper - lower)
    model = ReducedModel(spec, ReducedConfig(residual=False))
    tips = model.tip_position(pressures, np.zeros(len(pressures)))
    mount = spec.mounting
    axial = ((tips - np.asarray(mount.base_position)) @ np.asarray(mount.rotation))[:, 2].reshape(len(corners), -1)
    behind = np.nan_to_num(axial, nan=np.inf) < 0.0
    if not behind.any():
        return
    ray, k = np.unravel_index(int(np.argmin(np.where(behind, axial, np.inf))), axial.shape)
    first = int(np.argmax(behind[ray]))
    worst = pressures.reshape(len(corners), RAY_POINTS, -1)[ray, k]
    shown = ", ".join(f"{v / 1e3:.4g}" for v in worst)
    raise SoftarmInputError(
        f"arm '{spec.name}': at pressures ({shown}) kPa its tip (with gravity, no payload) would be "
        f"{-axial[ray, k] * 1e3:.0f} mm behind its mounting plane, through the mount it is fixed to; the chambers "
        f"curl it past the mount from {s[first]:.0%} of that range on: lower pressure_max, or check the shear modulus "
        "and the chamber areas"
    )


__all__ = ["MIN_ACTUATION", "RAY_POINTS", "check_actuation", "check_arm", "check_mount_clearance"]
