"""`softarm tune`: the gains, leads and horizons of the model-based controllers in time, chosen on the dynamic reduced
model only (the FE in time is their test set)."""

from .run import TuneConfig, tune_controllers

__all__ = ["TuneConfig", "tune_controllers"]
