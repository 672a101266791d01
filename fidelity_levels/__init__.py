"""The fidelity ladder: one batched protocol, and the levels that implement it (pcc, reduced, fem)."""

from .ik import IKResult, IKSettings, solve_ik
from .pcc import PCCModel
from .protocol import BackboneLevel, FidelityLevel, TorchLevel

__all__ = ["BackboneLevel", "FidelityLevel", "IKResult", "IKSettings", "PCCModel", "TorchLevel", "solve_ik"]
