"""Every fidelity level by name: the one place that builds a level from what a user typed."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, get_args, overload

from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import ArmSpec

from .protocol import FidelityLevel, TimePlant

if TYPE_CHECKING:
    from .reduced_time import ReducedTimeModel
    from .time_fe import TimeFEBatch

StaticLevelName = Literal["pcc", "reduced", "fem"]
"""The levels of the arm at rest (`FidelityLevel`)."""
TimeLevelName = Literal["reduced_time", "fem_time"]
"""The levels of the arm in time (`TimePlant`)."""
LevelName = Literal[StaticLevelName, TimeLevelName]
LEVEL_NAMES: tuple[str, ...] = (*get_args(StaticLevelName), *get_args(TimeLevelName))
"""The level names `make_level` understands."""

LEVEL_OPTIONS: dict[str, tuple[str, ...]] = {
    "pcc": ("ik_settings",),
    "reduced": ("map_location",),
    "fem": ("settings", "taskwise"),
    "reduced_time": ("map_location", "config"),
    "fem_time": ("settings", "effects", "step_size", "control_period"),
}
"""The keyword options each level takes (see `make_level`)."""

_NEEDS_ARTIFACT = {
    "reduced": (
        "the calibrated model (it needs a calibrated artifact: pass --reduced PATH; `softarm calibrate` writes one)"
    ),
    "reduced_time": (
        "the calibrated model in time (it needs a calibrated artifact: pass --reduced-time PATH; "
        "`softarm calibrate --in-time` writes one)"
    ),
}


@overload
def make_level(
    name: StaticLevelName, spec: ArmSpec, artifact: str | Path | None = None, **options: Any
) -> FidelityLevel: ...
@overload
def make_level(
    name: Literal["reduced_time"], spec: ArmSpec, artifact: str | Path | None = None, **options: Any
) -> ReducedTimeModel: ...
@overload
def make_level(
    name: Literal["fem_time"], spec: ArmSpec, artifact: str | Path | None = None, **options: Any
) -> TimeFEBatch: ...
@overload
def make_level(
    name: str, spec: ArmSpec, artifact: str | Path | None = None, **options: Any
) -> FidelityLevel | TimePlant[Any]: ...
def make_level(
    name: str, spec: ArmSpec, artifact: str | Path | None = None, **options: Any
) -> FidelityLevel | TimePlant[Any]:
    """A fidelity level by name: a static one (`FidelityLevel`) or one in time (`TimePlant`).

    Args:
        name: "pcc" (`PCCModel`), "reduced" (`ReducedModel.load(artifact, spec)`), "fem" (`FEModel`, or
            `TaskwiseFE` with `taskwise=True`), "reduced_time" (`ReducedTimeModel.load(artifact, spec)`) or
            "fem_time" (`TimeFEBatch`).
        spec: the arm.
        artifact: the calibrated model's artifact directory, needed for "reduced" (`softarm calibrate` writes it)
            and "reduced_time" (`softarm calibrate --in-time` writes it), ignored otherwise.
        **options: per level (`LEVEL_OPTIONS`): pcc `ik_settings` (`IKSettings`); reduced `map_location` (torch
            device, default "cpu"); fem `settings` (`FESettings`) and `taskwise` (bool: one FE model per batch row,
            for rollouts); reduced_time `map_location` (torch device, default "cpu") and `config`
            (`ReducedTimeConfig`: the effects simulated; default all); fem_time `settings` (`FESettings`), `effects`
            (`Effects`, default all), `step_size` (largest integrator step [s]) and `control_period` ([s], default
            the arm's).

    Raises:
        SoftarmInputError: an unknown name, "reduced" or "reduced_time" without `artifact`, or no artifact (or
            another arm's) at `artifact`.
        TypeError: an option the level does not take.
    """
    if name not in LEVEL_NAMES:
        raise SoftarmInputError(f"unknown fidelity level {name!r}; valid levels: {', '.join(LEVEL_NAMES)}")
    unknown = sorted(set(options) - set(LEVEL_OPTIONS[name]))
    if unknown:
        raise TypeError(f"level {name!r} takes the options {LEVEL_OPTIONS[name]}, not {unknown}")
    if name == "pcc":
        from .pcc import PCCModel

        return PCCModel(spec, options.get("ik_settings"))
    if name in _NEEDS_ARTIFACT:
        if artifact is None:
            raise SoftarmInputError(f"level {name!r} needs {_NEEDS_ARTIFACT[name]}")
        if name == "reduced":
            from .reduced import ReducedModel

            return ReducedModel.load(artifact, spec, options.get("map_location", "cpu"))
        from .reduced_time import ReducedTimeModel

        return ReducedTimeModel.load(artifact, spec, **options)
    if name == "fem_time":
        from .time_fe import TimeFEBatch

        return TimeFEBatch(spec, **options)
    from .fem import FEModel, TaskwiseFE

    fem = TaskwiseFE if options.get("taskwise", False) else FEModel
    return fem(spec, options.get("settings"))
