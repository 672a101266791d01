"""The pipeline's static stages: verify, calibrate, validate, train, evaluate and each run's FE learning curve.

Each stage is a function of the `PipelineContext` and of earlier stages' results. It writes its document under
`ctx.out` with its key (the arm's hash and the stage's settings, `validation.pipeline.cache`) and, when a document
with the same key is already there, loads it (and records the stage in `ctx.reused`) instead of recomputing.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from softarm_fem.provenance import load_tensors, write_json
from validation.defaults import CALIBRATE_SUBDIR
from validation.pipeline.cache import cached_stage, file_hash, stage_hash, with_key
from validation.pipeline.context import PipelineContext
from validation.pipeline.results import CheckpointMAE, FECurve, TrainRun
from validation.pipeline.variants import REDUCED, Variant, run_name, train_config, training_level
from validation.studies.calibration.static import CalibrationSummary
from validation.studies.evaluation.static.run import EvaluationReport
from validation.studies.fidelity.run import ValidationReport
from validation.studies.verification.report import VerificationReport

if TYPE_CHECKING:  # training (torch, rsl-rl) is imported only by the stages that train
    from controllers.tuning import Tuning
    from training.config import Prior


def verify_stage(ctx: PipelineContext) -> VerificationReport:
    """The FE verification suite (`softarm verify`; its quick subset with `ctx.config.quick`): verify.json and the
    mesh-convergence figure."""
    from validation.studies.verification import run_verification
    from validation.studies.verification.figures import plot_convergence

    path = ctx.out / "verify.json"
    key = stage_hash(ctx.spec, "verify", ctx.config.quick)
    if (hit := cached_stage(path, key)) is not None:
        ctx.reuse("verify")
        return VerificationReport.from_dict(hit)
    ctx.log(f"[verify] FE verification suite ({'quick' if ctx.config.quick else 'full'}) ...")
    report = run_verification(quick=ctx.config.quick, spec=ctx.spec, progress=ctx.detail)
    if report.mesh_convergence is not None:
        plot_convergence(report, ctx.figures / "mesh_convergence.png")
    write_json(path, with_key(report.to_dict(), key))
    return report


def calibrate_stage(ctx: PipelineContext) -> CalibrationSummary:
    """FE datasets and the reduced model (`softarm calibrate`, into out/calibrate): calibration.json."""
    from fidelity_levels.reduced import ReducedConfig
    from validation.studies.calibration.static import CalibrationConfig, run_calibration, write_outputs

    cal_dir = ctx.out / CALIBRATE_SUBDIR  # where `softarm calibrate`, `train` and `bench` look by default
    c = ctx.config
    cfg = CalibrationConfig(
        samples=c.calibration_samples,
        holdout_pressure_sets=c.holdout_pressure_sets,
        anchor_every=c.anchor_every,
        trajectory_every=c.anchor_every,
        reduced=ReducedConfig(steps=c.reduced_steps),
    )
    key = stage_hash(ctx.spec, "calibrate", cfg)
    path = ctx.out / "calibration.json"
    if (hit := cached_stage(path, key)) is not None and Path(hit["artifact"]).exists():
        ctx.reuse("calibrate")
        return CalibrationSummary.from_json(hit)
    ctx.log(f"[calibrate] FE sweep of {cfg.samples} samples and reduced-model fit ...")
    result = run_calibration(cal_dir, ctx.spec, cfg, log=ctx.detail)
    document = write_outputs(result, cal_dir, None)
    write_json(path, with_key(document, key))
    return CalibrationSummary.from_json(document)


def validate_stage(ctx: PipelineContext, artifact: str) -> ValidationReport:
    """PCC and the reduced model (`artifact`) against the FE ground truth (`softarm validate`): validate.json and
    the paper's Fig. 4."""
    from validation.studies.fidelity.figures import plot_mae_vs_payload, plot_tracking
    from validation.studies.fidelity.run import ValidationConfig, make_levels, run_validation

    cfg = ValidationConfig(points=ctx.config.points)
    key = stage_hash(ctx.spec, "validate", cfg, file_hash(artifact))
    path = ctx.out / "validate.json"
    if (hit := cached_stage(path, key)) is not None:
        ctx.reuse("validate")
        return ValidationReport.from_dict(hit)
    ctx.log("[validate] PCC and reduced levels against the FE ground truth ...")
    levels = make_levels(["pcc", "reduced"], ctx.spec, artifact)
    report = run_validation(ctx.spec, levels, cfg)
    plot_mae_vs_payload(report, ctx.figures / "fig4_ik_mae_vs_payload.png")
    plot_tracking(report, "pcc", ctx.figures / "ik_tracking_pcc.png")
    write_json(path, with_key(report.to_dict(), key))
    return report


def train_stage(
    ctx: PipelineContext,
    artifact: str,
    prior: Prior,
    seed: int,
    variant: Variant = REDUCED,
    tuning: Tuning | None = None,
) -> TrainRun:
    """One training run on `variant`'s level (rsl-rl PPO; policies/<run_name>/).

    Args:
        ctx: the pipeline's context.
        artifact: the calibrated artifact of the variant's level (unused for a level built from the arm alone:
            then its key and its level come from the arm alone).
        prior: "ik" (RRL), a model-based prior (RRL in time on it) or "none" (RL).
        seed: the run's seed.
        variant: what it trains on.
        tuning: the tuning of the model-based controllers (a model-based prior's lead and gains).
    """
    from training.runner import train

    cfg = train_config(ctx.config, ctx.spec, prior, seed, variant, tuning)
    directory = ctx.out / "policies" / run_name(prior, seed, variant)
    level_key = file_hash(artifact) if variant.from_artifact else None
    key = stage_hash(ctx.spec, "train", variant.name, cfg, level_key)
    path = directory / "pipeline_stage.json"
    if (hit := cached_stage(path, key)) is not None and (directory / "policy.json").exists():
        ctx.reuse(f"train {directory.name}")
        return TrainRun.from_json(hit)
    if directory.exists():  # a run with other settings, or one that was interrupted: start it afresh
        import shutil

        shutil.rmtree(directory)
    level = training_level(variant, ctx.spec, artifact, ctx.config.device)
    steps = cfg.num_iterations * cfg.steps_per_iteration
    ctx.log(f"[train] {directory.name}: {steps:,} env steps on {level.name} ...")
    result = train(level, cfg, directory, spec=ctx.spec, device=ctx.config.device)
    document = {**result.summary_json(), "directory": str(directory), "curve": result.curve}
    write_json(path, with_key(document, key))
    return TrainRun.from_json(with_key(document, key))


def evaluate_stage(ctx: PipelineContext, artifact: str, policy_dirs: Mapping[str, str]) -> EvaluationReport:
    """Table 1: IK, Jacobian closed loop, RRL and RL (`policy_dirs`: policy name -> directory) on the reduced model
    (`artifact`) and the FE model, and the sim-to-sim gap (`softarm evaluate`): evaluate.json, Figs. 6 and 7."""
    from fidelity_levels.reduced import ReducedModel
    from validation.studies.evaluation.policies import load_policies
    from validation.studies.evaluation.static.figures import plot_policy_tracking
    from validation.studies.evaluation.static.run import EvaluationConfig, evaluate_controllers

    cfg = EvaluationConfig(points=ctx.config.points)
    key = stage_hash(
        ctx.spec,
        "evaluate",
        cfg,
        file_hash(artifact),
        sorted(policy_dirs.items()),
        [file_hash(Path(d) / "policy.json") for d in policy_dirs.values()],
    )
    path = ctx.out / "evaluate.json"
    if (hit := cached_stage(path, key)) is not None:
        ctx.reuse("evaluate")
        return EvaluationReport.from_dict(hit)
    ctx.log("[evaluate] IK, Jacobian closed loop, RL and RRL on the reduced model and the FE model ...")
    policies = load_policies(list(policy_dirs.values()), ctx.spec)
    reduced = ReducedModel.load(artifact, ctx.spec)
    report = evaluate_controllers(ctx.spec, policies, reduced, cfg, progress=ctx.detail)
    for traj, fig in (("viviani", "fig6"), ("circle", "fig7")):
        plot_policy_tracking(report, traj, ctx.figures / f"{fig}_tracking_{traj}.png")
    write_json(path, with_key(report.to_dict(), key))
    return report


def fe_curve_stage(ctx: PipelineContext, run: TrainRun) -> FECurve:
    """Held-out MAE on the FE model of each saved checkpoint of one run (env steps, MAE [mm]):
    policies/<name>/fe_curve.json."""
    from fidelity_levels import TaskwiseFE
    from training.checkpoint import checkpoint_env_steps
    from training.evaluation import held_out_tasks
    from training.policy import build_actor, load_policy

    c = ctx.config
    directory = Path(run.directory)
    path = directory / "fe_curve.json"
    key = stage_hash(ctx.spec, "fe_curve", run.stage_key, c.fe_eval_targets_per_payload, c.fe_checkpoints)
    if (hit := cached_stage(path, key)) is not None:
        return FECurve.from_json(hit)
    policy = load_policy(directory, ctx.spec)
    cfg = dataclasses.replace(policy.config, eval_targets_per_payload=c.fe_eval_targets_per_payload)
    mdp = policy.mdp(TaskwiseFE(ctx.spec), ctx.spec)
    tasks = held_out_tasks(mdp, cfg)  # targets reachable on the FE model itself
    saved = sorted((p for p in directory.glob("model_*.pt") if checkpoint_iteration(p) >= 0), key=checkpoint_iteration)
    # rsl-rl saves at its interval and at the end of every chunk between evaluations: take fe_checkpoints + 1
    # of them, evenly spread from the first to the last, so the FE cost does not grow with the chunking
    picks = np.unique(np.linspace(0, len(saved) - 1, c.fe_checkpoints + 1).round().astype(int))
    curve = []
    for ckpt in (saved[i] for i in picks) if saved else ():
        it = checkpoint_iteration(ckpt)
        actor = build_actor(policy.config)
        actor.load_state_dict(load_tensors(ckpt)["actor_state_dict"])  # tensors only: rsl-rl's own files
        policy.actor = actor.eval()
        res = policy.rollout(mdp, tasks)
        curve.append(CheckpointMAE(it, checkpoint_env_steps(it, policy.config.steps_per_iteration), res.mae_mm))
        ctx.detail(f"{directory.name}: checkpoint {it} on FE: {res.mae_mm:.2f} mm")
    result = FECurve(curve, key)
    write_json(path, result.to_json())
    return result


def checkpoint_iteration(path: Path) -> int:
    """The PPO iteration of an rsl-rl checkpoint file model_<it>.pt (-1 for any other name)."""
    stem = path.stem.removeprefix("model_")
    return int(stem) if stem.isdigit() else -1


__all__ = [
    "calibrate_stage",
    "checkpoint_iteration",
    "evaluate_stage",
    "fe_curve_stage",
    "train_stage",
    "validate_stage",
    "verify_stage",
]
