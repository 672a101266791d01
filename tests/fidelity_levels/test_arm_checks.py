"""`fidelity_levels.arm_checks`: an arm whose pressure range curls it through its own mount is refused, and the
refusal is the FE ground truth's verdict too (real FE solves along the ray the check names)."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from fidelity_levels.arm_checks import check_arm, check_mount_clearance
from fidelity_levels.fem import FEModel
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import default_arm

BASE = default_arm()


def _axial(spec, pressures) -> np.ndarray:
    """[m] the FE tip's distance in front of the mounting plane (negative: behind it), no payload."""
    tips = FEModel(spec).tip_position(pressures, np.zeros(len(pressures)))
    return ((tips - np.asarray(spec.mounting.base_position)) @ np.asarray(spec.mounting.rotation))[:, 2]


def test_the_default_arm_and_a_softer_one_keep_clear_of_their_mount():
    check_arm(BASE)
    softer = dataclasses.replace(  # a lab's arm 15 % softer with 15 % larger chambers: 35 % more actuation
        BASE, area_scale=(1.15,) * 6, material=dataclasses.replace(BASE.material, shear_modulus=85e3)
    )
    check_mount_clearance(softer)


def test_a_range_that_curls_the_arm_through_its_mount_is_refused_and_the_fe_agrees():
    spec = dataclasses.replace(BASE, pressure_max=(300e3,) * 6)
    with pytest.raises(SoftarmInputError, match="mm behind its mounting plane") as info:
        check_mount_clearance(spec)
    shown = re.search(r"at pressures \(([^)]*)\) kPa", str(info.value)).group(1)
    named = np.array([float(v) for v in shown.split(",")]) * 1e3
    # the FE along the ray to the named pressures (continuation from the resting arm) ends behind the plane too,
    # by more than the nominal model's ~20 mm error would allow it to be in front
    ray = np.outer(np.linspace(0.0, 1.0, 9), named)
    assert _axial(spec, ray)[-1] < 0.0
    # and 240 kPa, which the check accepts, keeps the FE tip in front at the same corner
    ok = dataclasses.replace(BASE, pressure_max=(240e3,) * 6)
    check_mount_clearance(ok)
    assert _axial(ok, ray * 0.8)[-1] > 0.0
