"""The controllers in time are built by name through one table: what each builder returns, and the refusals of a
name the registry does not know or of a learned controller without its policy (no policy trained, no FE work)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from softarm_fem import default_arm
from softarm_fem.errors import SoftarmInputError
from training.config import EnvConfig
from validation.studies.evaluation.in_time.controllers import TIME_CONTROLLERS, time_controller
from validation.studies.evaluation.registry import IK_OPEN_LOOP, JACOBIAN_CLOSED_LOOP, LEARNED

SPEC = default_arm()
TARGET = np.array([0.1, 0.0, -0.36])  # [m] the circle's first point


def test_ik_open_loop_commands_the_ik_pressures_whatever_it_measures():
    law, dtype = time_controller(IK_OPEN_LOOP, SPEC, EnvConfig())
    ik = np.linspace(1e3, 6e3, 6)  # [Pa]
    out = law(TARGET + 0.05, TARGET, 0.1, np.zeros(6), ik)
    assert dtype == torch.float64
    np.testing.assert_array_equal(out, ik)
    assert out is not ik  # a new command, not the caller's array


def test_the_jacobian_loop_moves_each_chamber_at_most_one_action_scale():
    env = EnvConfig()
    law, dtype = time_controller(JACOBIAN_CLOSED_LOOP, SPEC, env)
    start = np.full(6, 20e3)  # [Pa]
    out = law(TARGET + np.array([0.0, 0.0, 0.02]), TARGET, 0.1, start, start)
    step = np.abs(out - start)
    assert dtype == torch.float64 and step.max() > 0.0  # a 20 mm error moves the arm
    assert step.max() <= env.action_scale * (1 + 1e-12)  # the MDP's action law: one action scale per period [Pa]


def test_an_unknown_controller_is_refused_listing_the_valid_ones():
    with pytest.raises(SoftarmInputError) as info:
        time_controller("pid", SPEC, EnvConfig())
    assert str(info.value) == f"unknown controller 'pid'; valid controllers: {', '.join(TIME_CONTROLLERS)}"


@pytest.mark.parametrize("name", LEARNED)
def test_a_learned_controller_needs_its_policy_directory(name):
    with pytest.raises(SoftarmInputError, match=f"controller '{name}' needs a policy directory"):
        time_controller(name, SPEC, EnvConfig())
