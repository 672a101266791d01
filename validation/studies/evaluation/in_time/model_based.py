"""The builders of the model-based controllers in time that plan with the calibrated models (`controllers`).

Each builder takes a `ControllerInputs` and returns a new controller and the dtype of its commands (float64). The
models are loaded once per worker process from the folders in `ControllerInputs.models`; gains, leads and horizons
come from its tuning (`softarm tune`), the feedforward's default lead from the arm description.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import torch

from controllers import Controller, ControllerStart, Observation
from controllers.feedforward import Feedforward, FeedforwardConfig
from controllers.integral import FeedforwardIntegral, IntegralConfig
from controllers.inverse import LevelInverse
from controllers.linear_model import LinearArm, identify_linear_arm
from controllers.mpc import ModelPredictiveController, MPCConfig
from validation.studies.evaluation.in_time.models import pcc_model, reduced_model, reduced_time_model

if TYPE_CHECKING:
    from validation.studies.evaluation.in_time.controllers import ControllerInputs


def _lead(inputs: ControllerInputs) -> float:
    """The tuned lead at the loop's rate [s]."""
    return inputs.models.tuned(inputs.name).at(1.0 / inputs.control_period).lead


def build_ff_pcc(inputs: ControllerInputs) -> tuple[Controller, torch.dtype]:
    inverse = LevelInverse(pcc_model(inputs.spec), continuation=True)
    ff = Feedforward(inputs.name, inverse, inputs.spec, inputs.control_period, FeedforwardConfig(lead=_lead(inputs)))
    return ff, torch.float64


def reduced_feedforward(inputs: ControllerInputs) -> Feedforward:
    """The reduced model's feedforward with preview at the tuned (or the arm's default) lead."""
    model = reduced_model(inputs.models.need("reduced", inputs.name), inputs.spec)
    cfg = FeedforwardConfig(lead=_lead(inputs))
    return Feedforward(inputs.name, LevelInverse(model, continuation=True), inputs.spec, inputs.control_period, cfg)


def build_ff_reduced(inputs: ControllerInputs) -> tuple[Controller, torch.dtype]:
    return reduced_feedforward(inputs), torch.float64


def build_ff_integral(inputs: ControllerInputs) -> tuple[Controller, torch.dtype]:
    rate = inputs.models.tuned(inputs.name).at(1.0 / inputs.control_period)
    cfg = IntegralConfig(gain=rate.integral_gain, filter_length=rate.filter_length)
    return FeedforwardIntegral(inputs.name, reduced_feedforward(inputs), inputs.spec, cfg), torch.float64


class LinearisedMPC:
    """`ModelPredictiveController` on the dynamic reduced model linearised at each episode's start (`Controller`):
    the arm at rest at the start pressures with the stated payload (the model's own payload-free arm when none is
    stated), identified once per start and payload in a process."""

    def __init__(self, inputs: ControllerInputs) -> None:
        self.name = inputs.name
        self.spec = inputs.spec
        self.period = inputs.control_period
        self.static = reduced_model(inputs.models.need("reduced", inputs.name), inputs.spec)
        self.dynamic = reduced_time_model(inputs.models.need("reduced_time", inputs.name), inputs.spec, self.period)
        horizon = inputs.models.tuned(inputs.name).at(1.0 / self.period).mpc_horizon
        self.config = MPCConfig(horizon=horizon)
        self.preview = math.ceil(horizon / self.period - 1e-9)
        self.inverse = LevelInverse(self.static, continuation=True)
        self._mpc: ModelPredictiveController | None = None

    def reset(self, start: ControllerStart) -> None:
        payload = 0.0 if start.payload is None else float(start.payload)
        key = (tuple(np.round(start.start, 6)), payload, self.period)
        if key not in _LINEAR:
            _LINEAR[key] = identify_linear_arm(self.dynamic, np.asarray(start.start, dtype=float), payload)
        self._mpc = ModelPredictiveController(
            self.name, self.spec, self.static, _LINEAR[key], self.config, inverse=self.inverse
        )
        self._mpc.reset(start)

    def decide(self, observation: Observation) -> np.ndarray:
        if self._mpc is None:
            raise RuntimeError("call reset() before decide()")
        return self._mpc.decide(observation)

    def stats(self) -> dict[str, float | int]:
        """The episode's MPC counters (`ModelPredictiveController.stats`)."""
        return {} if self._mpc is None else self._mpc.stats()


_LINEAR: dict[tuple[tuple[float, ...], float, float], LinearArm] = {}


def build_mpc(inputs: ControllerInputs) -> tuple[Controller, torch.dtype]:
    return LinearisedMPC(inputs), torch.float64


__all__ = ["LinearisedMPC", "build_ff_integral", "build_ff_pcc", "build_ff_reduced", "build_mpc", "reduced_feedforward"]
