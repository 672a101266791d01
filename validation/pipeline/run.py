"""`softarm pipeline`: the whole study on one arm, end to end, reusing whatever a previous run already finished.

verify (the FE model solves its equations right) -> calibrate (FE datasets, reduced model) -> validate (PCC and
reduced vs FE) -> train RRL and RL (rsl-rl PPO on the reduced model, several seeds) -> evaluate (Table 1 on reduced
and FE, sim-to-sim gap) -> evaluate in time (every controller on the static FE and on the FE in time: inertia,
pneumatic lag, creep, the sensor) -> calibrate in time (FE transients, the dynamic reduced model) -> train the
ladder's variants (one seed each on PCC, on the dynamic reduced model, and on it with domain randomisation) -> the
fidelity ladder (every training level's policies on both FE plants, and the gap in time) -> training efficiency (the
runs in time, checkpoints on the FE in time; learning curves on reduced, checkpoints on FE) -> report.

The stages are functions of one `PipelineContext` (`validation.pipeline.stages_static`,
`validation.pipeline.stages_in_time`); the training variants are `validation.pipeline.variants`.

With `--data` an identification of the arm from a lab's measurements comes first (`validation.pipeline.identify`)
and every stage runs on the identified arm.

Every stage writes its results under the output folder with a key (arm hash + the stage's settings); a rerun with
the same key loads them instead of recomputing, so an interrupted pipeline resumes at the first unfinished stage.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from softarm_fem import ArmSpec, default_arm
from softarm_fem.provenance import package_versions, write_json
from validation.pipeline.context import PRIORS, PipelineConfig, PipelineContext
from validation.pipeline.results import EfficiencySummary, FECurve, PipelineSummary, TrainRun
from validation.pipeline.stages_in_time import (
    calibrate_in_time_stage,
    efficiency_in_time_stage,
    evaluate_in_time_stage,
    ladder_stage,
    ladder_variant_stage,
    tune_stage,
)
from validation.pipeline.stages_static import (
    calibrate_stage,
    evaluate_stage,
    fe_curve_stage,
    train_stage,
    validate_stage,
    verify_stage,
)
from validation.pipeline.variants import LADDER_VARIANTS, REDUCED, TIME, TIME_PRIOR, Variant
from validation.studies.evaluation.policies import policy_name


@dataclass
class Pipeline:
    """One pipeline run in `out` (see module docstring): the stages of `validation.pipeline.stages_static` and
    `validation.pipeline.stages_in_time`, composed in order on one `PipelineContext`."""

    out: Path
    spec: ArmSpec = field(default_factory=default_arm)
    config: PipelineConfig = field(default_factory=PipelineConfig)
    log: Callable[[str], None] = print
    reused: list[str] = field(default_factory=list)
    identification: dict[str, Any] = field(default_factory=dict)  # `identify.identify_stage`'s summary

    def __post_init__(self) -> None:
        self.out = Path(self.out)

    @property
    def context(self) -> PipelineContext:
        """What every stage reads: the output folder, the arm, the sizes, the log (and `reused`, shared)."""
        return PipelineContext(self.out, self.spec, self.config, self.log, self.reused)

    def execute(self) -> PipelineSummary:
        """Every stage in order (reusing finished ones), the summary figures, summary.json and report.md."""
        from validation.pipeline.report import plot_efficiency, plot_gap, write_report

        t0 = time.perf_counter()
        ctx = self.context
        ctx.out.mkdir(parents=True, exist_ok=True)
        verify = verify_stage(ctx)
        cal = calibrate_stage(ctx)
        validate = validate_stage(ctx, cal.artifact)
        runs: dict[str, list[TrainRun]] = {
            prior: [train_stage(ctx, cal.artifact, prior, s, REDUCED) for s in ctx.config.seeds] for prior in PRIORS
        }
        first = {policy_name(prior): rs[0].directory for prior, rs in runs.items()}
        evaluation = evaluate_stage(ctx, cal.artifact, first)
        time_cal: dict[str, Any] = {}
        models = None
        if ctx.config.ladder:  # the calibration in time first: the model-based controllers in time plan on it
            time_cal = calibrate_in_time_stage(ctx, cal.artifact)
            if ctx.config.time_model_based:
                from controllers.tuning import Tuning
                from validation.studies.evaluation.in_time.models import ControllerModels

                tuning = Tuning.load(tune_stage(ctx, str(time_cal["artifact"])), ctx.spec)
                models = ControllerModels(cal.artifact, str(time_cal["artifact"]), tuning)
        in_time = evaluate_in_time_stage(ctx, first, models)
        ladder: list[dict[str, Any]] = []
        gaps: list[dict[str, Any]] = []
        efficiency_time: dict[str, Any] = {}
        if ctx.config.ladder:

            def artifact(v: Variant) -> str:  # a variant in time trains on the calibration in time
                return str(time_cal["artifact"]) if v.in_time else cal.artifact

            seed = ctx.config.seeds[0]
            tuned = None if models is None else models.tuning
            # RRL on a model-based prior needs that controller's tuning (off with `time_model_based`)
            variants = [v for v in LADDER_VARIANTS if tuned is not None or not v.model_based_prior]
            more = {v: {p: train_stage(ctx, artifact(v), p, seed, v, tuned) for p in v.priors} for v in variants}
            groups = {REDUCED: ladder_variant_stage(ctx, REDUCED, artifact(REDUCED), first, in_time)}
            for v, rs in more.items():
                dirs = {policy_name(p): r.directory for p, r in rs.items()}
                groups[v] = ladder_variant_stage(ctx, v, artifact(v), dirs, in_time, models)
            ladder, gaps = ladder_stage(ctx, groups)
            # the paper's prior, RL from scratch and (where trained) the model-based prior, on the same observation
            efficiency_time = efficiency_in_time_stage(
                ctx, {**more[TIME], **more.get(TIME_PRIOR, {})}, str(time_cal["artifact"])
            )
        ctx.log("[efficiency] checkpoints of every run on the FE model ...")
        fe_curves: dict[str, list[FECurve]] = {p: [fe_curve_stage(ctx, r) for r in rs] for p, rs in runs.items()}
        summary = PipelineSummary(
            table1=evaluation.rows,
            gap=evaluation.gap,
            time_evaluation=in_time,
            calibration_time={k: v for k, v in time_cal.items() if k not in ("stage_key", "law")},
            ladder=ladder,
            gap_time_mm=gaps,
            efficiency_time=efficiency_time,
            identification=self.identification,
            efficiency=EfficiencySummary.of(runs, fe_curves),
            verify_passed=bool(verify.passed),
            calibration_holdout_mae_mm=cal.reduced_holdout_mae_mm,
            validation=validate.rows,
            budget=validate.budget,
            spec_hash=ctx.spec.spec_hash,
            config=dataclasses.asdict(ctx.config),
            reused_stages=ctx.reused,
            wall_s=time.perf_counter() - t0,
            versions=package_versions(),
        )
        plot_efficiency(runs, fe_curves, ctx.figures / "fig8_learning_curves.png")
        plot_gap(evaluation.gap, ctx.figures / "sim_to_sim_gap.png")
        write_json(ctx.out / "summary.json", summary.to_json())
        write_report(ctx.out / "report.md", summary, verify, cal)
        return summary

    def run(self) -> dict[str, Any]:
        """`execute()`, returned as the summary.json document."""
        return self.execute().to_json()


__all__ = ["PRIORS", "Pipeline", "PipelineConfig"]
