"""The calibrated models and the tuning that the model-based controllers in time are built from.

`ControllerModels` is what an episode carries (picklable: folder paths and the tuning record); each worker process
loads a model once (`reduced_model`, `reduced_time_model`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from controllers.tuning import Tuning
from fidelity_levels import PCCModel, ReducedModel
from fidelity_levels.reduced_time import ReducedTimeModel
from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError


@dataclass(frozen=True)
class ControllerModels:
    """Where the model-based controllers find their models (None: not given; a controller that needs it refuses)."""

    reduced: str | None = None  # the static reduced-model artifact folder (softarm calibrate)
    reduced_time: str | None = None  # the dynamic reduced-model artifact folder (softarm calibrate --in-time)
    tuning: Tuning | None = None  # gains, leads and horizons (softarm tune)

    def need(self, what: str, controller: str) -> str:
        """The folder of `what` ("reduced" or "reduced_time") for `controller`.

        Raises:
            SoftarmInputError: it was not given.
        """
        path = getattr(self, what)
        if path is None:
            flag = "--reduced" if what == "reduced" else "--reduced-time"
            how = "softarm calibrate" if what == "reduced" else "softarm calibrate --in-time"
            raise SoftarmInputError(f"controller '{controller}' needs the {what} model: pass {flag} DIR ({how})")
        return str(path)

    def tuned(self, controller: str) -> Tuning:
        """The tuning, for `controller`.

        Raises:
            SoftarmInputError: none was given.
        """
        if self.tuning is None:
            raise SoftarmInputError(f"controller '{controller}' needs a tuning: pass --tuning FILE (softarm tune)")
        return self.tuning


_PCC: dict[str, PCCModel] = {}
_REDUCED: dict[tuple[str, str], ReducedModel] = {}
_REDUCED_TIME: dict[tuple[str, str, float], ReducedTimeModel] = {}


def pcc_model(spec: ArmSpec) -> PCCModel:
    """The PCC model of `spec`, built once per process."""
    if spec.spec_hash not in _PCC:
        _PCC[spec.spec_hash] = PCCModel(spec)
    return _PCC[spec.spec_hash]


def reduced_model(path: str | Path, spec: ArmSpec) -> ReducedModel:
    """The static reduced model in `path`, loaded once per process (checked against `spec`)."""
    key = (str(Path(path).resolve()), spec.spec_hash)
    if key not in _REDUCED:
        _REDUCED[key] = ReducedModel.load(path, spec).double()
    return _REDUCED[key]


def reduced_time_model(path: str | Path, spec: ArmSpec, control_period: float) -> ReducedTimeModel:
    """The dynamic reduced model in `path` at `control_period` [s], loaded once per process and period."""
    key = (str(Path(path).resolve()), spec.spec_hash, float(control_period))
    if key not in _REDUCED_TIME:
        model = ReducedTimeModel.load(path, spec)
        _REDUCED_TIME[key] = ReducedTimeModel(
            model.static.double(),
            model.law.double(),
            replace(model.config, control_period=float(control_period), substeps=None),
        )
    return _REDUCED_TIME[key]


__all__ = ["ControllerModels", "pcc_model", "reduced_model", "reduced_time_model"]
