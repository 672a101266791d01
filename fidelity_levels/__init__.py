"""The fidelity ladder: one batched protocol, and the levels that implement it (pcc, reduced, fem)."""

from .fem import FEBatchResult, FEModel, FESettings
from .ik import IKResult, IKSettings, level_inverse, solve_ik
from .pcc import PCCModel
from .protocol import BackboneLevel, FidelityLevel, TorchLevel
from .reduced import FitReport, ReducedConfig, ReducedModel, fit_reduced
from .sweep import SampleDesign, SweepDataset, SweepResult, design_samples, generate_dataset, make_executor, run_sweep

__all__ = [
    "BackboneLevel",
    "FEBatchResult",
    "FEModel",
    "FESettings",
    "FidelityLevel",
    "FitReport",
    "IKResult",
    "IKSettings",
    "PCCModel",
    "ReducedConfig",
    "ReducedModel",
    "SampleDesign",
    "SweepDataset",
    "SweepResult",
    "TorchLevel",
    "design_samples",
    "fit_reduced",
    "generate_dataset",
    "level_inverse",
    "make_executor",
    "run_sweep",
    "solve_ik",
]
