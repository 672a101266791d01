"""The arm: its description, chamber mechanics, PCC geometry and the Exudyn FE model."""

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
    "ArmSpec",
    "ConnectorSpec",
    "MaterialSpec",
    "MountingSpec",
    "SectionProperties",
    "SegmentSpec",
    "arm_from_dict",
    "default_arm",
    "load_arm",
    "section_properties",
    "validate_payload",
]
