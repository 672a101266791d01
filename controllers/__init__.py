"""Controllers in time: the protocol every controller follows (`protocol`) and the model-based controllers built from
the arm's calibrated models.

Layer: above `fidelity_levels` (the models they invert and plan on), below `training` (whose residual policies may
use a model-based controller as their prior) and `validation` (which evaluates them)."""

from .protocol import Controller, ControllerStart, Observation, check_range, lead_target, preview_needed, preview_window

__all__ = [
    "Controller",
    "ControllerStart",
    "Observation",
    "check_range",
    "lead_target",
    "preview_needed",
    "preview_window",
]
