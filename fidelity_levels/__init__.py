"""The fidelity ladder: one batched protocol, and the levels that implement it (pcc, reduced, fem)."""

from .fem import FEBatchResult, FEModel, FESettings
from .ik import IKResult, IKSettings, level_inverse, solve_ik
from .pcc import PCCModel
from .protocol import BackboneLevel, FidelityLevel, TorchLevel

__all__ = [
    "BackboneLevel",
    "FEBatchResult",
    "FEModel",
    "FESettings",
    "FidelityLevel",
    "IKResult",
    "IKSettings",
    "PCCModel",
    "TorchLevel",
    "level_inverse",
    "solve_ik",
]
