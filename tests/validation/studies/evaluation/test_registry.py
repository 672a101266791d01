"""The registry of controller names: every name has one entry, the model-based and the learned controllers split
the names, `check_controllers` refuses what an evaluation cannot run with the valid names in the message, and every
evaluation builds its controllers from the registry's names."""

from __future__ import annotations

import pytest

from softarm_fem.errors import SoftarmInputError
from training.config import PRIORS
from validation.studies.evaluation.in_time.controllers import BASELINES, BUILDERS, TIME_CONTROLLERS
from validation.studies.evaluation.policies import policy_name
from validation.studies.evaluation.registry import (
    CONTROLLER_NAMES,
    CONTROLLERS,
    IK_OPEN_LOOP,
    JACOBIAN_CLOSED_LOOP,
    LEARNED,
    MODEL_BASED,
    RL,
    RRL,
    check_controllers,
    controller_help,
)
from validation.studies.evaluation.static.controllers import STATIC_BASELINES
from validation.studies.evaluation.static.run import TABLE1_CONTROLLERS
from validation.studies.training_in_time.ladder import LADDER_POLICIES

ALL = ", ".join(CONTROLLER_NAMES)
PAPER = (IK_OPEN_LOOP, JACOBIAN_CLOSED_LOOP, RRL, RL)
"""The controllers of the paper's study (more may follow, each a registry entry and its builders)."""


def test_every_name_has_one_entry_under_its_own_name():
    assert PAPER == ("ik_open_loop", "jacobian_closed_loop", "rrl", "rl")
    assert tuple(n for n in CONTROLLER_NAMES if n in PAPER) == PAPER  # the table order of the paper's controllers
    assert CONTROLLER_NAMES == tuple(CONTROLLERS) and len(set(CONTROLLER_NAMES)) == len(CONTROLLER_NAMES)
    for name, info in CONTROLLERS.items():
        assert info.name == name and info.summary.strip() and "\n" not in info.summary


def test_model_based_and_learned_partition_the_names():
    assert not set(MODEL_BASED) & set(LEARNED)
    assert set(MODEL_BASED) | set(LEARNED) == set(CONTROLLER_NAMES)
    assert MODEL_BASED == tuple(n for n in CONTROLLER_NAMES if n in MODEL_BASED)  # each in registry order
    assert LEARNED == tuple(n for n in CONTROLLER_NAMES if n in LEARNED)
    assert all(not CONTROLLERS[n].learned for n in MODEL_BASED) and all(CONTROLLERS[n].learned for n in LEARNED)
    assert {IK_OPEN_LOOP, JACOBIAN_CLOSED_LOOP} <= set(MODEL_BASED) and {RRL, RL} <= set(LEARNED)
    # a trained policy is named by its prior, one name per prior
    assert {policy_name(p) for p in PRIORS} == set(LEARNED) and len(PRIORS) == len(LEARNED)


def test_check_controllers_keeps_the_order_given():
    assert check_controllers([RL, IK_OPEN_LOOP]) == (RL, IK_OPEN_LOOP)
    assert check_controllers(()) == ()


@pytest.mark.parametrize(
    ("names", "message"),
    [
        (["pid"], f"unknown controller 'pid'; valid controllers: {ALL}"),
        (["rrl", "lqr", "pid"], f"unknown controllers 'lqr', 'pid'; valid controllers: {ALL}"),
        (["rl", "ik_open_loop", "rl"], f"controller 'rl' named more than once; valid controllers: {ALL}"),
        (["RRL"], f"unknown controller 'RRL'; valid controllers: {ALL}"),  # names are case-sensitive
    ],
)
def test_check_controllers_refuses_unknown_and_repeated_names_listing_the_valid_ones(names, message):
    with pytest.raises(SoftarmInputError) as info:
        check_controllers(names)
    assert str(info.value) == message


def test_check_controllers_refuses_a_controller_the_evaluation_cannot_run():
    with pytest.raises(SoftarmInputError) as info:
        check_controllers([RRL], valid=(IK_OPEN_LOOP, JACOBIAN_CLOSED_LOOP))
    assert str(info.value) == (
        "controller 'rrl' cannot run in this evaluation; valid controllers: ik_open_loop, jacobian_closed_loop"
    )


def test_help_names_every_controller_with_its_summary():
    text = controller_help(CONTROLLER_NAMES)
    for name, info in CONTROLLERS.items():
        assert f"{name}: {info.summary}" in text


def test_every_controller_runs_in_time_through_one_builder_table():
    assert set(BUILDERS) == set(CONTROLLER_NAMES)
    assert TIME_CONTROLLERS == CONTROLLER_NAMES and BASELINES == MODEL_BASED


def test_the_static_study_and_the_ladder_keep_their_own_orders_of_registry_names():
    assert set(STATIC_BASELINES) <= set(MODEL_BASED)
    assert TABLE1_CONTROLLERS == ("ik_open_loop", "jacobian_closed_loop", "rl", "rrl")  # the paper's columns
    # the ladder's rows: the learned ones, the paper's two baselines, then the other model-based ones in registry order
    others = tuple(c for c in MODEL_BASED if c not in ("jacobian_closed_loop", "ik_open_loop"))
    assert others == ("ff_pcc", "ff_reduced", "ff_integral", "mpc", "jacobian_low_gain")
    assert LADDER_POLICIES == ("rrl", "rl", "jacobian_closed_loop", "ik_open_loop", *others)
    assert set(TABLE1_CONTROLLERS) == set(PAPER) and set(PAPER) < set(LADDER_POLICIES)
