"""The arm: its description, chamber mechanics, PCC geometry and the Exudyn FE model."""

from .beam import BeamChain, BeamSection, SolverNotConvergedError
from .fe_model import ArmFEModel, FESettings, FESolution
from .sections import SectionProperties, section_properties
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

__all__ = [
    "ArmFEModel",
    "ArmSpec",
    "BeamChain",
    "BeamSection",
    "ConnectorSpec",
    "FESettings",
    "FESolution",
    "MaterialSpec",
    "MountingSpec",
    "SectionProperties",
    "SegmentSpec",
    "SolverNotConvergedError",
    "arm_from_dict",
    "default_arm",
    "load_arm",
    "section_properties",
    "validate_payload",
]
