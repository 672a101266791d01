"""Configuration of the dynamic reduced model and of its calibration on FE transients."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from softarm_fem.errors import SoftarmInputError

from ..time_fe import Effects
from .transients import TransientDesign

FORMS = ("pressure", "tip")
"""What the modes move. `pressure`: the modules' bending pressures (a dynamic pose q, the tip is the static map at
q, so large swings follow the arm's curling geometry); `tip`: the tip itself, about the static map at the
effective pressures (a linear oscillator in a radial / tangential / vertical frame)."""

SWING_AXES = ("bending", "radial")
"""The first bending pair's horizontal swing axes in the `pressure` form (in-plane on the higher frequency, the other
across it). `bending`: along the sum of the two modules' bending vectors b_1 + b_2; `radial`: along the horizontal
line from the base to the tip (the sagless PCC tip at the effective pressures), which is where the FE's eigenvectors
of the pair move the tip (docs/modelling.md)."""


@dataclass(frozen=True)
class ReducedTimeConfig:
    """Structure of the dynamic reduced model.

    Raises:
        SoftarmInputError: a field outside its range (the message names it, its unit and the range).
    """

    form: str = "pressure"  # [-] one of FORMS
    effects: Effects = field(default_factory=Effects)  # which effects are simulated (names as the FE time plant)
    substeps: int | None = None  # [-] sub-intervals per control period (None: the FE plant's, period / 0.01 s)
    control_period: float | None = None  # [s] seconds per control step (None: the arm's `control.period`)
    swing_axes: str = "bending"  # [-] one of SWING_AXES (the pressure form's modal axes)

    def __post_init__(self) -> None:
        if self.form not in FORMS:
            raise SoftarmInputError(f"ReducedTimeConfig.form = {self.form!r}; forms are {', '.join(FORMS)}")
        if self.swing_axes not in SWING_AXES:
            raise SoftarmInputError(
                f"ReducedTimeConfig.swing_axes = {self.swing_axes!r}; swing axes are {', '.join(SWING_AXES)}"
            )
        if not isinstance(self.effects, Effects):
            raise SoftarmInputError(f"ReducedTimeConfig.effects = {self.effects!r} must be an Effects")
        if self.substeps is not None and not (isinstance(self.substeps, int) and 1 <= self.substeps <= 1000):
            raise SoftarmInputError(
                f"ReducedTimeConfig.substeps = {self.substeps!r} [-] must be an integer in [1, 1000]"
            )
        period = self.control_period
        if period is not None and not (isinstance(period, int | float) and 0.0 < period < math.inf):
            raise SoftarmInputError(f"ReducedTimeConfig.control_period = {period!r} s must be a finite number > 0 s")


@dataclass(frozen=True, eq=False)
class RowVariation:
    """Per-row overrides of the arm description for domain randomisation (each None: the arm's own value).

    Given to `ReducedTimeModel.reset`, it holds until the next reset; the values are checked there (a tensor of
    shape (B,), B the rows of the batch, each value in its range, else `SoftarmInputError`). A field whose effect
    is off (`Effects`) is checked but has no effect. The dead time and rate limit of the valves, the relaxation
    times of the creep and the sensor's rate and latency stay the arm's.
    """

    time_constant: torch.Tensor | None = None  # (B,) [s] actuation first-order time constant per row, each > 0
    # (B,) [-] factor on every Prony modulus per row, each >= 0, and factor * sum(moduli) < 1
    creep_scale: torch.Tensor | None = None
    noise: torch.Tensor | None = None  # (B,) [m] sensor noise standard deviation per row, each >= 0


@dataclass(frozen=True)
class ReducedTimeFitConfig:
    """What `fit_reduced_time` simulates on the FE and how it fits.

    Raises:
        SoftarmInputError: a field outside its range (the message names it, its unit and the range).
    """

    train: TransientDesign = field(default_factory=lambda: TransientDesign(n=48, seed=0))
    holdout: TransientDesign = field(
        default_factory=lambda: TransientDesign(n=6, duration=5.0, seed=1, payload_levels=(0.0, 0.1, 0.2, 0.3))
    )
    eigen_poses: int = 96  # [-] Sobol poses (pressures x payload 0-300 g) of the FE eigen-analyses
    eigen_per_task: int = 8  # [-] eigen-analyses per executor task
    iterations: int = 40  # [-] L-BFGS iterations of the transient fit
    modes: int = 2  # [-] modes per swing direction: 1 (first bending pair) or 2 (and the second pair)
    model: ReducedTimeConfig = field(default_factory=ReducedTimeConfig)  # effects: sensing is off in the fit
    seed: int = 0  # [-] eigen-pose design

    def __post_init__(self) -> None:
        if self.modes not in (1, 2):
            raise SoftarmInputError(f"ReducedTimeFitConfig.modes = {self.modes!r} [-] must be 1 or 2")
        for name, low in (("eigen_poses", 8), ("eigen_per_task", 1), ("iterations", 0), ("seed", 0)):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= low):
                raise SoftarmInputError(f"ReducedTimeFitConfig.{name} = {value!r} [-] must be an integer >= {low}")


__all__ = ["FORMS", "SWING_AXES", "ReducedTimeConfig", "ReducedTimeFitConfig", "RowVariation"]
