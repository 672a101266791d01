"""The pipeline's stages in time: the evaluation in time, the reduced model in time, the fidelity ladder and the
training efficiency in time.

The evaluation in time runs the paper's policies and the model-based controllers on the static FE and on the FE in
time; the calibration in time fits the reduced model in time on FE transients; the ladder evaluates each training
variant's RRL and RL on both FE plants and on their own training level (the gap in time); the efficiency in time
compares RRL and RL env steps to 5 mm on the FE in time. Each stage is a function of the `PipelineContext` and of
earlier stages' results, cached as the static ones are (`validation.pipeline.stages_static`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from softarm_fem.provenance import write_json
from validation.defaults import CALIBRATE_SUBDIR
from validation.paper import TARGET_MAE_MM
from validation.pipeline.cache import cached_stage, file_hash, stage_hash, with_key
from validation.pipeline.context import PipelineConfig, PipelineContext
from validation.pipeline.results import TrainRun
from validation.pipeline.variants import Variant, training_level
from validation.studies.evaluation.policies import policy_name
from validation.studies.evaluation.registry import RL, RRL

if TYPE_CHECKING:
    from fidelity_levels.reduced_time import ReducedTimeFitConfig
    from softarm_fem import ArmSpec
    from training.config import Prior
    from training.policy import TrainedPolicy
    from validation.studies.calibration.model_score import ModelScoreConfig
    from validation.studies.evaluation.in_time.models import ControllerModels
    from validation.studies.evaluation.in_time.results import TimeReport
    from validation.studies.evaluation.in_time.run import TimeEvaluationConfig
    from validation.studies.training_in_time.efficiency import TimeCrossing


def time_fit_config(config: PipelineConfig) -> ReducedTimeFitConfig:
    """The `ReducedTimeFitConfig` of the pipeline's sizes `config` (its defaults where a size is None)."""
    from fidelity_levels.reduced_time import ReducedTimeFitConfig

    c, base = config, ReducedTimeFitConfig()
    train = base.train if c.time_transients is None else dataclasses.replace(base.train, n=c.time_transients)
    holdout = base.holdout
    if c.time_holdout_per_payload is not None:
        holdout = dataclasses.replace(holdout, n=c.time_holdout_per_payload)
    return dataclasses.replace(
        base,
        train=train,
        holdout=holdout,
        eigen_poses=base.eigen_poses if c.time_eigen_poses is None else c.time_eigen_poses,
        iterations=base.iterations if c.time_fit_iterations is None else c.time_fit_iterations,
    )


def model_score_config(config: PipelineConfig) -> ModelScoreConfig | None:
    """What the calibration in time scores its model on besides its held-out steps and ramps (None: nothing): the
    full score (`softarm calibrate --in-time`'s), or with `quick` one workspace pose and the steps at 10 % only."""
    from validation.studies.calibration.model_score import DEFAULT_SCORE, ModelScoreConfig

    if not config.time_model_score:
        return None
    if config.quick:
        return ModelScoreConfig(other_rates_hz=(), chirps=0, trajectories=(), mode_poses=1, scales=(0.1,))
    return DEFAULT_SCORE


def time_rates(config: PipelineConfig, spec: ArmSpec) -> tuple[float, ...] | None:
    """The control rates [Hz] of the evaluation and the tuning in time: `config.time_rates`; else None (the arm's
    rate and half of it, their defaults), or with `time_half_rate` off the arm's rate alone."""
    if config.time_rates is not None:
        return tuple(config.time_rates)
    return None if config.time_half_rate else (1.0 / spec.control.period,)


def time_evaluation_config(config: PipelineConfig, spec: ArmSpec) -> TimeEvaluationConfig:
    """The `TimeEvaluationConfig` of the pipeline's sizes `config` for the arm `spec` (`softarm evaluate --time`'s
    defaults where a size is None)."""
    from validation.studies.evaluation.in_time.run import LAP_TIMES, TimeEvaluationConfig

    c = config
    base = TimeEvaluationConfig()
    return dataclasses.replace(
        base,
        points=base.points if c.time_points is None else c.time_points,
        budget=base.budget if c.time_budget is None else c.time_budget,
        payloads=base.payloads if c.time_payloads is None else tuple(c.time_payloads),
        lap_times=LAP_TIMES if c.time_laps is None else tuple(c.time_laps),
        control_hz=time_rates(c, spec),
        effects_budget=c.time_effects_budget,
    )


def calibrate_in_time_stage(ctx: PipelineContext, static_artifact: str) -> dict[str, Any]:
    """The reduced model in time on FE transients about the static artifact (`softarm calibrate --dynamics`, into
    out/calibrate): calibration_time.json, with its key."""
    from validation.studies.calibration.in_time import calibrate_in_time, write_outputs

    cfg = time_fit_config(ctx.config)
    score = model_score_config(ctx.config)
    cal_dir = ctx.out / CALIBRATE_SUBDIR
    key = stage_hash(ctx.spec, "calibrate_time", cfg, score, file_hash(static_artifact))
    path = ctx.out / "calibration_time.json"
    if (hit := cached_stage(path, key)) is not None and Path(hit["artifact"]).exists():
        ctx.reuse("calibrate_time")
        return hit
    n = sum(d.n * len(d.payload_levels or (None,)) for d in (cfg.train, cfg.holdout))  # each pair at every level
    ctx.log(f"[calibrate in time] {n} FE transients, {cfg.eigen_poses} eigen-analyses, dynamic reduced model ...")
    result = calibrate_in_time(cal_dir, ctx.spec, static_artifact, cfg, log=ctx.detail, score=score)
    document = write_outputs(result, cal_dir, None)
    write_json(path, with_key(document, key))
    return with_key(document, key)


def tune_stage(ctx: PipelineContext, reduced_time_artifact: str) -> str:
    """The model-based controllers' tuning on the dynamic reduced model (`softarm tune`, into out/calibrate): the
    tuning file's path."""
    from controllers.tuning import TUNING_FILE
    from validation.studies.tuning import TuneConfig, tune_controllers

    base = TuneConfig()
    c = ctx.config
    cfg = dataclasses.replace(
        base,
        points=base.points if c.tune_points is None else c.tune_points,
        payloads=base.payloads if c.tune_payloads is None else tuple(c.tune_payloads),
        control_hz=time_rates(c, ctx.spec),
    )
    path = ctx.out / CALIBRATE_SUBDIR / TUNING_FILE
    key = stage_hash(ctx.spec, "tune", cfg, file_hash(Path(reduced_time_artifact) / "metadata.json"))
    stamp = ctx.out / "tune.json"
    if cached_stage(stamp, key) is not None and path.exists():
        ctx.reuse("tune")
        return str(path)
    ctx.log("[tune] gains, leads and horizons of the model-based controllers on the dynamic reduced model ...")
    tuning = tune_controllers(ctx.spec, reduced_time_artifact, cfg)
    tuning.save(path, ctx.spec)
    write_json(stamp, with_key({"tuning": str(path), "rates": [dataclasses.asdict(r) for r in tuning.rates]}, key))
    return str(path)


def evaluate_in_time_stage(
    ctx: PipelineContext, policy_dirs: Mapping[str, str], models: ControllerModels | None = None
) -> dict[str, Any]:
    """Every controller on the static FE and on the FE in time (`softarm evaluate --time`; `policy_dirs`: policy
    name -> directory; `models`: what the model-based controllers plan with, None: only those that need nothing):
    evaluate_time.json, the tracking and convergence figures, and (with models) the animations of the best
    model-based controller and of RRL on the moving circle; its JSON (without the key)."""
    from validation.studies.evaluation.in_time.figures import plot_time_convergence, plot_time_tracking
    from validation.studies.evaluation.in_time.models import ControllerModels
    from validation.studies.evaluation.in_time.run import controllers_to_run, evaluate_in_time
    from validation.studies.evaluation.policies import load_policies

    models = models or ControllerModels()
    base = time_evaluation_config(ctx.config, ctx.spec)  # keyed without the models: their files' hashes stand for them
    cfg = dataclasses.replace(base, models=models)
    key = stage_hash(
        ctx.spec,
        "evaluate_time",
        base,
        sorted(policy_dirs.items()),
        [file_hash(Path(d) / "policy.json") for d in policy_dirs.values()],
        *_model_hashes(models),
    )
    path = ctx.out / "evaluate_time.json"
    if (hit := cached_stage(path, key)) is not None:
        ctx.reuse("evaluate_time")
        return {k: v for k, v in hit.items() if k != "stage_key"}
    policies = load_policies(list(policy_dirs.values()), ctx.spec)
    names = ", ".join(controllers_to_run(cfg, policies))
    ctx.log(f"[evaluate in time] {names} on the static FE and the FE in time ...")

    def progress(done: int, total: int, simulated: float) -> None:
        if done == total or done % max(total // 10, 1) == 0:
            ctx.detail(f"{done}/{total} episodes, {simulated:.0f} s simulated")

    report = evaluate_in_time(ctx.spec, policies, cfg, progress=progress)
    if "moving" in cfg.tasks:
        plot_time_tracking(report, ctx.figures / "time_tracking.png")
        if models.tuning is not None:
            _animate_best(ctx, report, cfg, policies)
    if "points" in cfg.tasks:
        plot_time_convergence(report, ctx.figures / "time_convergence.png")
    document = report.to_dict()
    write_json(path, with_key(document, key))
    return document


def _model_hashes(models: ControllerModels) -> list[str]:
    """What the stage key of an evaluation with `models` records of them (nothing without models: the key of a run
    without the model-based controllers is unchanged)."""
    out = []
    for folder in (models.reduced, models.reduced_time):
        if folder is not None:
            out.append(file_hash(Path(folder) / "metadata.json"))
    if models.tuning is not None:
        out.append(models.tuning.model_digest + repr(models.tuning.rates))
    return out


def _animate_best(
    ctx: PipelineContext, report: TimeReport, cfg: TimeEvaluationConfig, policies: Mapping[str, TrainedPolicy]
) -> None:
    """GIFs of the best model-based controller and of RRL on the first trajectory's moving target on the FE in time,
    at the payload nearest 200 g and the arm's rate (the episode run again and replayed for the backbone)."""
    from validation.studies.evaluation.in_time.animation import animate_episode
    from validation.studies.evaluation.in_time.episodes import run_episode
    from validation.studies.evaluation.in_time.run import plan_episodes
    from validation.studies.evaluation.registry import CONTROLLERS

    traj, hz = cfg.trajectories[0], cfg.rates(ctx.spec)[0]
    rows = [
        r
        for r in report.rows
        if (r.task, r.trajectory, r.plant, r.effects, r.control_hz, r.payload_told)
        == ("moving", traj, "fem_time", "all", hz, True)
    ]
    if not rows:
        return
    g = min({r.payload_g for r in rows}, key=lambda v: abs(v - 200.0))
    model_based = [r for r in rows if r.payload_g == g and not CONTROLLERS[r.controller].learned]
    best = min(model_based, key=lambda r: r.mae_mm if r.mae_mm == r.mae_mm else float("inf"), default=None)
    names = ([best.controller] if best is not None else []) + ([RRL] if RRL in policies else [])
    one = dataclasses.replace(
        cfg, controllers=tuple(names), trajectories=(traj,), payloads=(g / 1e3,), tasks=("moving",),
        plants=("fem_time",), control_hz=(hz,), effects_budget=False, payload_unknown=False,
    )  # fmt: skip
    for ep in plan_episodes(ctx.spec, {n: p for n, p in policies.items() if n in names}, one):
        ctx.detail(f"animating {ep.controller} on the moving {traj} at {g:g} g")
        animate_episode(ctx.spec, ep, run_episode(ctx.spec, ep), ctx.figures / f"animation_{ep.controller}.gif")


def ladder_variant_stage(
    ctx: PipelineContext,
    variant: Variant,
    artifact: str,
    dirs: Mapping[str, str],
    in_time: Mapping[str, Any],
    models: ControllerModels | None = None,
) -> dict[str, Any]:
    """One row group of the fidelity ladder: the variant's policies on both FE plants (moving targets at the arm's
    rate; for the paper's variant `in_time`, the evaluation in time, already holds them), and on their own
    training level: ladder_<variant>.json, with its key.

    Args:
        ctx: the pipeline's context.
        variant: the training variant.
        artifact: the calibrated artifact of its level (the static one for a static level).
        dirs: its policies, policy name -> directory.
        in_time: the evaluation in time's JSON (`evaluate_in_time_stage`).
        models: the calibrated models and tuning (a residual on a model-based prior runs on that controller).
    """
    from validation.studies.evaluation.in_time.run import evaluate_in_time
    from validation.studies.evaluation.policies import load_policies
    from validation.studies.training_in_time.ladder import ladder_config, training_level_mae

    cfg = ladder_config(time_evaluation_config(ctx.config, ctx.spec), ctx.spec, list(dirs))
    hashes = [file_hash(Path(d) / "policy.json") for d in dirs.values()]
    model_keys = _model_hashes(models) if models is not None else []  # keyed by their files, not their paths
    key = stage_hash(
        ctx.spec, "ladder", variant.name, cfg, sorted(dirs.items()), hashes, file_hash(artifact), *model_keys
    )
    if models is not None:
        cfg = dataclasses.replace(cfg, models=models)
    path = ctx.out / f"ladder_{variant.name}.json"
    if (hit := cached_stage(path, key)) is not None:
        ctx.reuse(f"ladder {variant.name}")
        return hit
    policies = load_policies(list(dirs.values()), ctx.spec)
    report: Mapping[str, Any] = in_time
    if not variant.main:
        ctx.log(f"[ladder] {', '.join(dirs)} trained on {variant.level} ({variant.name}) on both FE plants ...")
        report = evaluate_in_time(ctx.spec, policies, cfg).to_dict()
    level = training_level(variant, ctx.spec, artifact, ctx.config.device)
    own = []
    for name, policy in policies.items():
        for (traj, g), mae in training_level_mae(policy, level, ctx.spec, cfg).items():
            own.append({"policy": name, "trajectory": traj, "payload_g": g, "mae_mm": mae})
    trained = {name: {"prior": p.config.env.prior_label, "observation": p.config.env.observation}
               for name, p in policies.items()}  # fmt: skip
    document = {"variant": variant.name, "rows": report["rows"], "training_level_mae_mm": own, "policies": trained}
    write_json(path, with_key(document, key))
    return with_key(document, key)


def ladder_stage(
    ctx: PipelineContext, groups: Mapping[Variant, Mapping[str, Any]]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(ladder rows, gap rows) of summary.json from each variant's `ladder_variant_stage` document."""
    from validation.studies.training_in_time.ladder import LadderRow, gap_rows, ladder_rows

    rate = 1.0 / ctx.spec.control.period
    rows: list[LadderRow] = []
    own: dict[tuple[str, str, bool, str, float], float] = {}  # (policy, level, randomised, trajectory, payload [g])
    for variant, doc in groups.items():
        rows += ladder_rows(doc, variant.controllers, variant.level, variant.randomised, rate, doc.get("policies", {}))
        for r in doc["training_level_mae_mm"]:
            own[(r["policy"], variant.level, variant.randomised, r["trajectory"], float(r["payload_g"]))] = r["mae_mm"]
    gaps = gap_rows(rows, own)
    return [dataclasses.asdict(r) for r in rows], [dataclasses.asdict(g) for g in gaps]


def efficiency_in_time_stage(
    ctx: PipelineContext, runs: Mapping[Prior, TrainRun], artifact: str | None = None
) -> dict[str, Any]:
    """RRL (on each prior) vs RL env steps to 5 mm and to 2 mm (and 10 mm, in case 5 mm is out of every budget) on
    the FE in time: each run's checkpoints (`runs`: prior -> run in time, every one with the same observation),
    bisected on the FE in time: efficiency_time.json; its JSON (without the key).

    Args:
        ctx: the pipeline's context.
        runs: the runs in time by prior ("none" is RL).
        artifact: the dynamic reduced model they trained on (a model-based prior inverts its static map).
    """
    from fidelity_levels.registry import make_level
    from training.efficiency import ratio_interval
    from validation.studies.training_in_time.efficiency import time_crossings

    c = ctx.config
    thresholds = (TARGET_MAE_MM, 2.0, 10.0)  # 5 mm (the paper's), 2 mm (the target in time), 10 mm (a fallback)
    key = stage_hash(ctx.spec, "efficiency_time", sorted((p, r.stage_key) for p, r in runs.items()),
                     c.time_fe_targets_per_payload, thresholds)  # fmt: skip
    path = ctx.out / "efficiency_time.json"
    if (hit := cached_stage(path, key)) is not None:
        ctx.reuse("efficiency_time")
        return {k: v for k, v in hit.items() if k != "stage_key"}
    ctx.log("[efficiency in time] checkpoints of the runs in time on the FE in time (bisection to 5 and 2 mm) ...")
    level = None
    if artifact is not None and any(p not in ("ik", "none") for p in runs):
        level = make_level("reduced_time", ctx.spec, artifact)
    found: dict[float, dict[str, TimeCrossing]] = {t: {} for t in thresholds}  # [mm] -> policy
    for prior, run in runs.items():  # one run's checkpoints, simulated once for every threshold
        crossings = time_crossings(
            run.directory, ctx.spec, thresholds, c.time_fe_targets_per_payload, log=ctx.detail, level=level
        )
        for t, crossing in zip(thresholds, crossings, strict=True):
            found[t][policy_name(prior)] = crossing
    names = [policy_name(p) for p in runs]
    document: dict[str, Any] = {}
    for t in thresholds:
        k = f"{t:g}mm"
        for name in names:
            document[f"{name}_steps_to_{k}"] = found[t][name].interval
        for name in names:  # each RRL against RL from scratch: the paper's ratio (RRL on the PCC IK: "rrl")
            if name != RL and RL in found[t]:
                suffix = "" if name == RRL else f"_{name}"
                document[f"ratio_interval_{k}{suffix}"] = ratio_interval(
                    [found[t][name].interval], [found[t][RL].interval]
                )
    document.update(
        {
            "budgets": {policy_name(p): r.env_steps for p, r in runs.items()},
            "wall_s": {policy_name(p): r.wall_s for p, r in runs.items()},
            "runs": {name: f.to_json() for name, f in found[TARGET_MAE_MM].items()},
            "runs_2mm": {name: f.to_json() for name, f in found[2.0].items()},
            "runs_10mm": {name: f.to_json() for name, f in found[10.0].items()},
            "note": (
                "[lo, hi] env steps: the first checkpoint found at or below the threshold's held-out MAE on the FE "
                "in time and the one before it; null: the last checkpoint is above it (more than the whole "
                "budget is needed). Held-out: fixed targets (each path's start), the arm at rest at the prior's "
                "start; wall_s: each run's training wall time [s]"
            ),
        }
    )
    write_json(path, with_key(document, key))
    return document


__all__ = [
    "calibrate_in_time_stage",
    "efficiency_in_time_stage",
    "evaluate_in_time_stage",
    "tune_stage",
    "ladder_stage",
    "ladder_variant_stage",
    "time_evaluation_config",
    "time_rates",
    "time_fit_config",
]
