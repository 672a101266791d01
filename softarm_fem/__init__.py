"""The arm: its description, chamber mechanics, PCC geometry, the Exudyn FE model, and the arm in time (valve and
tube dynamics, creep of the chamber law, the tip sensor).

The names below are imported on first use (PEP 562), so that `softarm_fem.spec` and the other light modules load
without Exudyn or torch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .actuation import Actuation, actuation_step_response
    from .beam import BeamChain, BeamSection, SolverNotConvergedError
    from .creep import Creep, chamber_stretch_history, creep_step_response
    from .fe_model import ArmFEModel, FESolution
    from .fe_settings import FESettings
    from .sections import SectionProperties, section_properties
    from .sensing import TipSensor
    from .spec import (
        ArmSpec,
        ConnectorSpec,
        MaterialSpec,
        MountingSpec,
        SegmentSpec,
        arm_from_dict,
        default_arm,
        load_arm,
        validate_payload,
    )
    from .spec_time import ActuationSpec, ControlSpec, SensingSpec

# public name -> the submodule that defines it
_SUBMODULE = {
    "Actuation": "actuation",
    "actuation_step_response": "actuation",
    "BeamChain": "beam",
    "BeamSection": "beam",
    "SolverNotConvergedError": "beam",
    "Creep": "creep",
    "chamber_stretch_history": "creep",
    "creep_step_response": "creep",
    "ArmFEModel": "fe_model",
    "FESettings": "fe_settings",
    "FESolution": "fe_model",
    "SectionProperties": "sections",
    "section_properties": "sections",
    "TipSensor": "sensing",
    "ArmSpec": "spec",
    "ConnectorSpec": "spec",
    "MaterialSpec": "spec",
    "MountingSpec": "spec",
    "SegmentSpec": "spec",
    "arm_from_dict": "spec",
    "default_arm": "spec",
    "load_arm": "spec",
    "validate_payload": "spec",
    "ActuationSpec": "spec_time",
    "ControlSpec": "spec_time",
    "SensingSpec": "spec_time",
}


def __getattr__(name: str) -> Any:
    submodule = _SUBMODULE.get(name)
    if submodule is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{submodule}"), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_SUBMODULE})


__all__ = [
    "Actuation",
    "ActuationSpec",
    "ArmFEModel",
    "ArmSpec",
    "BeamChain",
    "BeamSection",
    "ConnectorSpec",
    "ControlSpec",
    "Creep",
    "FESettings",
    "FESolution",
    "MaterialSpec",
    "MountingSpec",
    "SectionProperties",
    "SegmentSpec",
    "SensingSpec",
    "SolverNotConvergedError",
    "TipSensor",
    "actuation_step_response",
    "arm_from_dict",
    "chamber_stretch_history",
    "creep_step_response",
    "default_arm",
    "load_arm",
    "section_properties",
    "validate_payload",
]
