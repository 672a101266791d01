"""`softarm pipeline`: the whole study on one arm, its stages, their cache, its summary and its report."""

from validation.pipeline.context import PRIORS, PipelineConfig, PipelineContext
from validation.pipeline.run import Pipeline
from validation.pipeline.variants import VARIANTS, Variant, run_name, variant_named

__all__ = [
    "PRIORS",
    "VARIANTS",
    "Pipeline",
    "PipelineConfig",
    "PipelineContext",
    "Variant",
    "run_name",
    "variant_named",
]
