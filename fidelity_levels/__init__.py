"""The fidelity ladder: the batched protocols (static and in time), the levels that implement them (pcc, reduced, fem;
reduced_time, fem_time in time), and their registry."""

from .fem import FEBatchResult, FEModel, FESettings, TaskwiseFE
from .ik import IKResult, IKSettings, level_inverse, solve_ik
from .pcc import PCCModel
from .protocol import BackboneLevel, FidelityLevel, TimePlant, TorchLevel
from .reduced import FitReport, ReducedConfig, ReducedModel, fit_reduced
from .registry import LEVEL_NAMES, LEVEL_OPTIONS, LevelName, StaticLevelName, TimeLevelName, make_level
from .sweep import SampleDesign, SweepDataset, SweepResult, design_samples, generate_dataset, make_executor, run_sweep

__all__ = [
    "LEVEL_NAMES",
    "LEVEL_OPTIONS",
    "BackboneLevel",
    "FEBatchResult",
    "FEModel",
    "FESettings",
    "FidelityLevel",
    "FitReport",
    "IKResult",
    "IKSettings",
    "LevelName",
    "PCCModel",
    "ReducedConfig",
    "ReducedModel",
    "SampleDesign",
    "StaticLevelName",
    "SweepDataset",
    "SweepResult",
    "TaskwiseFE",
    "TimeLevelName",
    "TimePlant",
    "TorchLevel",
    "design_samples",
    "fit_reduced",
    "generate_dataset",
    "level_inverse",
    "make_executor",
    "make_level",
    "run_sweep",
    "solve_ik",
]
