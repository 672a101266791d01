"""Tests for `fidelity_levels.registry`: every level by name, and the errors a user sees for a wrong one."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, get_args

import numpy as np
import pytest
import torch

from fidelity_levels import (
    LEVEL_NAMES,
    LEVEL_OPTIONS,
    FEModel,
    FESettings,
    IKSettings,
    PCCModel,
    ReducedModel,
    StaticLevelName,
    TaskwiseFE,
    TimeLevelName,
    make_level,
)
from fidelity_levels.protocol import FidelityLevel, TimePlant
from fidelity_levels.reduced_time import ModalLaw, ReducedTimeConfig, ReducedTimeModel
from fidelity_levels.time_fe import Effects, TimeFEBatch
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import default_arm

SPEC = default_arm()


def _reduced_time_artifact(tmp_path) -> tuple:
    """A static artifact (the nominal physics) and a model in time on it (one constant mode per direction)."""
    static = ReducedModel(SPEC)
    static_dir = static.save(tmp_path / "reduced")
    law = ModalLaw(float(SPEC.pressure_bounds[1].max()), 1)
    with torch.no_grad():
        law.eig[:, 0] = torch.tensor([math.log(1.2), math.log(1.4)], dtype=torch.float64)
    return static_dir, ReducedTimeModel(static, law).save(tmp_path / "reduced_time", static_dir)


def test_names_are_the_static_and_the_time_levels_each_with_its_options():
    assert LEVEL_NAMES == get_args(StaticLevelName) + get_args(TimeLevelName)
    assert LEVEL_NAMES == ("pcc", "reduced", "fem", "reduced_time", "fem_time")
    assert set(LEVEL_OPTIONS) == set(LEVEL_NAMES)


def test_every_static_name_builds_its_level_for_the_arm(tmp_path):
    path = ReducedModel(SPEC).save(tmp_path / "reduced")
    built = {name: make_level(name, SPEC, path) for name in get_args(StaticLevelName)}
    assert {name: type(level) for name, level in built.items()} == {
        "pcc": PCCModel,
        "reduced": ReducedModel,
        "fem": FEModel,
    }
    for name, level in built.items():
        assert isinstance(level, FidelityLevel) and level.name == name and level.spec is SPEC
        assert not isinstance(level, TimePlant)


def test_every_time_name_builds_a_time_plant_for_the_arm(tmp_path):
    _, dyn = _reduced_time_artifact(tmp_path)
    built = {name: make_level(name, SPEC, dyn) for name in get_args(TimeLevelName)}
    assert {name: type(level) for name, level in built.items()} == {
        "reduced_time": ReducedTimeModel,
        "fem_time": TimeFEBatch,
    }
    for name, level in built.items():
        assert isinstance(level, TimePlant) and level.name == name and level.spec is SPEC
        assert level.control_period == SPEC.control.period
        assert not isinstance(level, FidelityLevel)


def test_the_time_plants_keep_the_protocol_shapes(tmp_path):
    """Both levels in time through the protocol alone: reset gives measured tips (B, 3), a step measured and true
    tips (B, 3) each, numpy for the FE and torch for the reduced model (every effect off: a static solve per step)."""
    _, dyn = _reduced_time_artifact(tmp_path)
    off = Effects.none()
    fe = make_level("fem_time", SPEC, effects=off, settings=FESettings(elements_per_segment=4))
    reduced = make_level("reduced_time", SPEC, dyn, config=ReducedTimeConfig(effects=off))
    lower, upper = SPEC.pressure_bounds
    start = np.stack([lower, 0.5 * (lower + upper)])
    command = np.stack([0.3 * upper, 0.6 * upper])
    payload = np.array([0.0, 0.1])
    plants: list[tuple[TimePlant, Callable[[np.ndarray], Any]]] = [(fe, np.asarray), (reduced, torch.as_tensor)]
    for plant, to in plants:
        with torch.no_grad():  # the reduced model's residual network has parameters
            measured = plant.reset(to(start), to(payload))
            assert type(measured) is type(to(start)) and tuple(measured.shape) == (2, 3)
            measured, tip = plant.step(to(command))
        assert type(tip) is type(to(start)) and tuple(measured.shape) == tuple(tip.shape) == (2, 3)
        # sensing off: the sensor reads the true tip
        assert np.array_equal(np.asarray(measured), np.asarray(tip))


def test_options_reach_the_level(tmp_path):
    ik = IKSettings(table_size=0)
    assert make_level("pcc", SPEC, ik_settings=ik).ik_settings is ik
    settings = FESettings(elements_per_segment=4)
    assert make_level("fem", SPEC, settings=settings).settings is settings
    taskwise = make_level("fem", SPEC, settings=settings, taskwise=True)
    assert isinstance(taskwise, TaskwiseFE) and taskwise.name == "fem" and taskwise.settings is settings
    with pytest.raises(TypeError, match=r"level 'pcc' takes the options \('ik_settings',\), not \['settings'\]"):
        make_level("pcc", SPEC, settings=settings)
    _, dyn = _reduced_time_artifact(tmp_path)
    off = Effects.none().without("sensing")
    assert make_level("reduced_time", SPEC, dyn, config=ReducedTimeConfig(effects=off)).effects == off
    fe = make_level("fem_time", SPEC, effects=off, control_period=0.05, step_size=0.025)
    fe.reset(SPEC.pressure_bounds[0][None, :], [0.0])
    assert fe.control_period == 0.05 and fe.plants[0].effects == off and fe.plants[0].substeps == 2
    with pytest.raises(TypeError, match=r"level 'fem_time' takes the options .*, not \['map_location'\]"):
        make_level("fem_time", SPEC, map_location="cpu")


def test_the_devices_are_those_of_loading_by_hand(tmp_path):
    """`make_level` loads exactly what a hand-built level is: the static reduced model `.to(device)`, the one in time
    with `map_location=device` (bit for bit)."""
    static_dir, dyn = _reduced_time_artifact(tmp_path)
    p = torch.as_tensor(SPEC.pressure_bounds[1] * 0.4)[None, :]
    m = torch.tensor([0.2], dtype=torch.float64)
    by_name = make_level("reduced", SPEC, static_dir, map_location="cpu")
    by_hand = ReducedModel.load(static_dir, SPEC).to("cpu")
    with torch.no_grad():
        assert torch.equal(by_name.tip_position_torch(p, m), by_hand.tip_position_torch(p, m))
    timed = make_level("reduced_time", SPEC, dyn, map_location="cpu")
    by_hand_time = ReducedTimeModel.load(dyn, SPEC, map_location="cpu")
    outs = []
    with torch.no_grad():
        for plant in (timed, by_hand_time):
            plant.reset(p, m, torch.Generator().manual_seed(3))
            outs.append(plant.step(p * 1.5))
    assert all(torch.equal(a, b) for a, b in zip(*outs, strict=True))


def test_wrong_names_and_a_missing_artifact_are_one_line_input_errors(tmp_path):
    valid = "pcc, reduced, fem, reduced_time, fem_time"
    with pytest.raises(SoftarmInputError, match=f"^unknown fidelity level 'mujoco'; valid levels: {valid}$"):
        make_level("mujoco", SPEC)
    with pytest.raises(SoftarmInputError, match="level 'reduced' needs the calibrated model.*--reduced PATH"):
        make_level("reduced", SPEC)
    with pytest.raises(SoftarmInputError, match="no reduced-model artifact"):
        make_level("reduced", SPEC, tmp_path / "nowhere")
    with pytest.raises(
        SoftarmInputError, match="level 'reduced_time' needs the calibrated model in time.*--reduced-time PATH"
    ):
        make_level("reduced_time", SPEC)
    with pytest.raises(SoftarmInputError, match="no dynamic reduced-model artifact"):
        make_level("reduced_time", SPEC, tmp_path / "nowhere")
    with pytest.raises(SoftarmInputError, match=r"control period 0\.0 s must be a finite number > 0 s"):
        make_level("fem_time", SPEC, control_period=0.0)
