"""Tests for `fidelity_levels.ik`: the settings the project solves with reach the tolerance they state on reachable
targets of the PCC model, and a bad value is refused when the settings are built, naming the value and its range."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from fidelity_levels.ik import JACOBIAN_STEP, IKSettings, central_tip_jacobian, level_inverse, solve_ik, tip_jacobian
from fidelity_levels.pcc import PCCModel
from fidelity_levels.reduced import ReducedModel
from softarm_fem import default_arm, kinematics
from softarm_fem.errors import SoftarmInputError

SPEC = default_arm()
ANCHOR = IKSettings(tolerance=1e-4, max_iterations=15, table_size=0, starts=(0.5,))
"""The calibration's anchor IK (`validation.studies.calibration.static.physics_ik_anchors`): 0.1 mm, 15 iterations
from the middle of the pressure box, no start table, for the points of the test trajectories."""


class _AutogradPCC:
    """The PCC tip seen as any torch level (no `inverse`, no analytic Jacobian): `level_inverse` solves it as it
    solves the reduced level, with autograd Jacobians and a start table of its own."""

    name = "pcc-autograd"
    spec = SPEC
    tip_position_torch = staticmethod(PCCModel(SPEC).tip_position_torch)


def _achieved(pressures: np.ndarray) -> np.ndarray:
    """The PCC tip (B, 3) [m] at pressures (B, 6) [Pa], by the analytic forward kinematics (not the IK's model)."""
    return kinematics.tip_position(np.asarray(pressures, dtype=float), SPEC)


def _check_reached(pressures: np.ndarray, success: np.ndarray, targets: np.ndarray, tolerance: float) -> None:
    lower, upper = SPEC.pressure_bounds
    assert np.all(pressures >= lower) and np.all(pressures <= upper)
    assert success.all()
    assert np.linalg.norm(_achieved(pressures) - targets, axis=1).max() < tolerance


@pytest.mark.parametrize("route", ["analytic", "autograd"])
def test_the_default_settings_reach_every_reachable_target(route):
    # the default settings are those of the PCC level's own inverse (the RL prior, `softarm ik`: analytic Jacobian)
    # and of `level_inverse` on any other torch level (the reduced one: autograd Jacobian)
    settings = IKSettings()
    # targets that some pressures reach exactly: the tips of random pressure sets over the whole box
    rng = np.random.default_rng(7)
    lower, upper = SPEC.pressure_bounds
    targets = _achieved(rng.uniform(lower, upper, (100, 6)))
    zero = np.zeros(len(targets))
    if route == "analytic":
        res = PCCModel(SPEC, settings).inverse(targets, zero)
    else:
        res = level_inverse(_AutogradPCC(), targets, zero, settings)
    _check_reached(res.pressures, res.success, targets, settings.tolerance)


def test_the_calibration_anchor_settings_reach_the_trajectory_points():
    from validation.trajectories import TRAJECTORIES

    targets = np.concatenate([fn() for fn in TRAJECTORIES.values()])
    lower, upper = (torch.as_tensor(b) for b in SPEC.pressure_bounds)
    pcc = PCCModel(SPEC)
    res = solve_ik(
        pcc.tip_position_torch, torch.as_tensor(targets), torch.zeros(len(targets), dtype=torch.float64), lower, upper,
        ANCHOR, jacobian_fn=pcc.tip_and_jacobian_torch,
    ).numpy()  # fmt: skip
    _check_reached(res.pressures, res.success, targets, ANCHOR.tolerance)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"max_iterations": 0}, r"IKSettings.max_iterations = 0 \[-\] must be an integer >= 1"),
        ({"table_size": 2.5}, r"IKSettings.table_size = 2.5 \[-\] must be an integer >= 0"),
        ({"table_starts": -1}, r"IKSettings.table_starts = -1 \[-\] must be an integer >= 0"),
        ({"table_seed": True}, r"IKSettings.table_seed = True \[-\] must be an integer >= 0"),
        ({"tolerance": 0.0}, r"IKSettings.tolerance = 0.0 \[m\] must be finite and in \(0, inf\)"),
        ({"regularisation": -1e-3}, r"IKSettings.regularisation = -0.001 \[m\^2\] must be finite and in \[0, inf\)"),
        ({"regularisation_decay": 1.5}, r"IKSettings.regularisation_decay = 1.5 \[-\] must be finite and in \[0, 1\]"),
        ({"regularisation_floor": np.inf}, r"IKSettings.regularisation_floor = inf \[m\^2\] must be finite"),
        ({"initial_damping": float("nan")}, r"IKSettings.initial_damping = nan \[m\^2\] must be finite"),
        ({"starts": (0.5, 1.2)}, r"IKSettings.starts = \(0.5, 1.2\) \[-\] must each be in \[0, 1\]"),
        ({"starts": (), "table_size": 0}, r"IKSettings.starts = \(\) gives no start"),
    ],
)
def test_bad_settings_are_refused_naming_field_value_unit_and_range(change, message):
    with pytest.raises(SoftarmInputError, match=f"^{message}"):
        IKSettings(**change)


def test_a_variant_of_the_settings_in_use_is_checked_too():
    # variants are built with dataclasses.replace, which runs the same checks
    with pytest.raises(SoftarmInputError, match=r"^IKSettings.tolerance = -0.0001 \[m\] must be finite and in \(0, "):
        dataclasses.replace(ANCHOR, tolerance=-1e-4)
    with pytest.raises(SoftarmInputError, match=r"^IKSettings.starts = \(\) gives no start and neither does the table"):
        dataclasses.replace(ANCHOR, starts=())


def test_a_target_absurdly_far_away_gets_the_bounded_closest_tip_not_a_crash():
    pcc = PCCModel(default_arm())
    far = np.array([[1e157, 0.0, -0.3], [0.0, -1e157, 0.0]])  # squared distances overflow a float
    result = pcc.inverse(far, np.zeros(2))
    lower, upper = default_arm().pressure_bounds
    assert np.isfinite(result.pressures).all()
    assert (result.pressures >= lower).all() and (result.pressures <= upper).all()
    # the closest tip leans toward the target: +x for the first, -y for the second
    tips = pcc.tip_position(result.pressures, np.zeros(2))
    assert tips[0, 0] > 0.1 and tips[1, 1] < -0.1


def test_central_differences_match_autograd_to_second_order_on_the_reduced_model():
    # the controllers' Jacobian (one batched forward pass) against the three reverse passes, on the reduced model's
    # sag solve at bent poses (not the straight arm, where the bending direction has no derivative): the error is
    # the O(h^2) truncation, so halving the step quarters it, and at the step in use it is far below what a
    # Gauss-Newton step or a linearisation notices
    model = ReducedModel(SPEC).double()
    lower, upper = SPEC.pressure_bounds
    p = np.random.default_rng(3).uniform(0.0, 120e3, (16, 6))
    p[:4, :3], p[4:8, 3:] = lower[:3], upper[3:]  # at the bounds too, where the steps leave the box
    p = torch.as_tensor(p)
    m = torch.linspace(0.0, 0.3, 16, dtype=torch.float64)
    tip, jac = tip_jacobian(model.tip_position_torch, p, m)
    scale = jac.abs().amax((1, 2))
    errors = {}
    for step in (JACOBIAN_STEP, JACOBIAN_STEP / 2):
        tip_c, jac_c = central_tip_jacobian(model.tip_position_torch, p, m, step)
        assert torch.equal(tip_c, tip)  # the centre row is the tip itself
        errors[step] = ((jac_c - jac).abs().amax((1, 2)) / scale).max().item()
    assert errors[JACOBIAN_STEP] < 1e-6
    assert errors[JACOBIAN_STEP / 2] < errors[JACOBIAN_STEP] / 3  # second order: 4x for a halved step
    # float32 pressures: differenced in float64 all the same, answered in float32
    tip32, jac32 = central_tip_jacobian(model.tip_position_torch, p.float(), m.float())
    assert tip32.dtype == jac32.dtype == torch.float32
    assert ((jac32.double() - jac).abs().amax((1, 2)) / scale).max().item() < 1e-6
