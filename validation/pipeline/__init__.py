"""`softarm pipeline`: the whole study on one arm, its stages, their cache, its summary and its report."""

from validation.pipeline.run import PRIORS, Pipeline, PipelineConfig

__all__ = ["PRIORS", "Pipeline", "PipelineConfig"]
