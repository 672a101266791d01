"""`softarm pipeline`: the whole study on one arm, end to end, reusing whatever a previous run already finished.

verify (the FE model solves its equations right) -> calibrate (FE datasets, reduced model) -> calibrate in time (FE
transients, the dynamic reduced model) -> validate (PCC and reduced vs FE) -> train RRL and RL (rsl-rl PPO on the
reduced model, several seeds; and one seed each on PCC, on the dynamic reduced model, and on it with domain
randomisation) -> evaluate (Table 1 on reduced and FE, sim-to-sim gap) -> evaluate in time (every controller on the
static FE and on the FE in time: inertia, pneumatic lag, creep, the sensor) -> the fidelity ladder (every training
level's policies on both FE plants, and the gap in time) -> training efficiency (learning curves on reduced,
checkpoints on FE; the runs in time, checkpoints on the FE in time) -> report.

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
from typing import TYPE_CHECKING, Any

import numpy as np

from softarm_fem import ArmSpec, default_arm
from softarm_fem.provenance import load_tensors, package_versions, write_json
from validation.defaults import CALIBRATE_SUBDIR
from validation.paper import TRAJECTORY_POINTS
from validation.pipeline.cache import cached_stage, file_hash, stage_hash, with_key
from validation.pipeline.in_time import EVAL_RATIO, VARIANTS, TimeStages, run_name
from validation.pipeline.results import CheckpointMAE, EfficiencySummary, FECurve, PipelineSummary, TrainRun
from validation.studies.calibration.static import CalibrationSummary
from validation.studies.evaluation.policies import policy_name
from validation.studies.evaluation.static.run import EvaluationReport
from validation.studies.fidelity.run import ValidationReport
from validation.studies.verification.report import VerificationReport

if TYPE_CHECKING:  # training (torch, rsl-rl) is imported only by the stages that train
    from training.config import Prior

PRIORS: tuple[Prior, ...] = ("ik", "none")
"""Training priors of the two methods: the IK prior (RRL) and the seeded random guess (RL)."""


@dataclass(frozen=True)
class PipelineConfig:
    """Sizes of every stage. `PipelineConfig.quick()` is the few-minute variant the end-to-end test runs."""

    quick: bool = False  # the subset of verification, fewer samples/steps/seeds
    seeds: tuple[int, ...] = (0, 1, 2)  # [-] training seeds per prior (efficiency statistics over these)
    # budgets [env steps, summed over environments]: the same networks and hyperparameters, but RL from scratch
    # needs ~5x the steps of RRL to reach 5 mm, and the ratio is only measurable if both get there
    rrl_steps: int = 400_000
    rl_steps: int = 800_000
    calibration_samples: int = 2048  # [-] Sobol FE samples for the reduced model
    holdout_pressure_sets: int = 96  # [-] held-out pressure sets of the calibration (each at 4 payloads)
    anchor_every: int = 1  # [-] calibration anchors at every k-th trajectory point
    reduced_steps: int = 6000  # [-] Adam steps of the reduced model's residual MLP
    fe_checkpoints: int = 4  # [-] checkpoints per run evaluated on FE for the efficiency curves
    fe_eval_targets_per_payload: int = 4  # [-] held-out FE targets per payload per checkpoint (16 episodes)
    points: int = TRAJECTORY_POINTS  # [-] points per trajectory (paper: 50)
    device: str = "cpu"  # torch device for training
    # the evaluation in time (validation.studies.evaluation.in_time.run; None: `softarm evaluate --time`'s defaults)
    time_points: int | None = None  # [-] fixed targets per trajectory, each for `time_budget` seconds
    time_budget: float | None = None  # [s]
    time_payloads: tuple[float, ...] | None = None  # [kg] None: 0/100/200/300 g
    time_laps: tuple[tuple[str, float], ...] | None = None  # [s] lap time per trajectory; None: circle 10, Viviani 20
    time_rates: tuple[float, ...] | None = None  # [Hz] None: the arm's control rate and half of it
    time_effects_budget: bool = True  # also the moving targets with each effect off (the error budget)
    # the dynamic reduced model (softarm calibrate --dynamics; None: its defaults)
    time_transients: int | None = None  # [-] training FE transients
    time_holdout_per_payload: int | None = None  # [-] held-out FE transients per payload
    time_eigen_poses: int | None = None  # [-] FE eigen-analyses
    time_fit_iterations: int | None = None  # [-] L-BFGS iterations
    # the fidelity ladder: one seed per prior on each further level (budgets in env steps)
    ladder: bool = True  # train on pcc and in time (with and without randomisation), evaluate on both FE plants
    pcc_rrl_steps: int = 200_000
    pcc_rl_steps: int = 400_000
    time_rrl_steps: int = 1_000_000
    time_rl_steps: int = 1_000_000
    time_moving_target: bool = True  # train in time on moving targets (the ladder tracks moving targets)
    time_fe_targets_per_payload: int = 2  # [-] held-out targets per payload of each checkpoint on the FE in time

    @staticmethod
    def quick_config() -> PipelineConfig:
        """A few minutes on 2 cores: every stage runs for real, on small samples, one seed."""
        return PipelineConfig(
            quick=True,
            seeds=(0,),
            rrl_steps=60_000,
            rl_steps=60_000,
            calibration_samples=256,
            holdout_pressure_sets=16,
            anchor_every=5,
            reduced_steps=1500,
            fe_checkpoints=2,
            fe_eval_targets_per_payload=2,
            points=8,
            time_points=2,
            time_budget=2.0,
            time_payloads=(0.0, 0.3),
            time_laps=(("circle", 4.0), ("viviani", 4.0)),
            time_transients=4,
            time_holdout_per_payload=1,
            time_eigen_poses=16,
            time_fit_iterations=5,
            pcc_rrl_steps=20_000,
            pcc_rl_steps=20_000,
            time_rrl_steps=30_000,
            time_rl_steps=30_000,
            time_fe_targets_per_payload=1,
        )


@dataclass
class Pipeline(TimeStages):
    """One pipeline run in `out` (see module docstring)."""

    out: Path
    spec: ArmSpec = field(default_factory=default_arm)
    config: PipelineConfig = field(default_factory=PipelineConfig)
    log: Callable[[str], None] = print
    reused: list[str] = field(default_factory=list)
    identification: dict[str, Any] = field(default_factory=dict)  # `pipeline_identify.identify_stage`'s summary

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        self.figures = self.out / "figures"

    # ------------------------------------------------------------------------------------------------- stages
    def verify(self) -> VerificationReport:
        from validation.studies.verification import run_verification
        from validation.studies.verification.figures import plot_convergence

        path = self.out / "verify.json"
        key = stage_hash(self.spec, "verify", self.config.quick)
        if (hit := cached_stage(path, key)) is not None:
            self.reused.append("verify")
            return VerificationReport.from_dict(hit)
        self.log(f"[verify] FE verification suite ({'quick' if self.config.quick else 'full'}) ...")
        report = run_verification(quick=self.config.quick, spec=self.spec, progress=lambda s: self.log(f"  {s}"))
        if report.mesh_convergence is not None:
            plot_convergence(report, self.figures / "mesh_convergence.png")
        write_json(path, with_key(report.to_dict(), key))
        return report

    def calibrate(self) -> CalibrationSummary:
        from fidelity_levels.reduced import ReducedConfig
        from validation.studies.calibration.static import CalibrationConfig, run_calibration, write_outputs

        cal_dir = self.out / CALIBRATE_SUBDIR  # where `softarm calibrate`, `train` and `bench` look by default
        c = self.config
        cfg = CalibrationConfig(
            samples=c.calibration_samples,
            holdout_pressure_sets=c.holdout_pressure_sets,
            anchor_every=c.anchor_every,
            trajectory_every=c.anchor_every,
            reduced=ReducedConfig(steps=c.reduced_steps),
        )
        key = stage_hash(self.spec, "calibrate", cfg)
        path = self.out / "calibration.json"
        if (hit := cached_stage(path, key)) is not None and Path(hit["artifact"]).exists():
            self.reused.append("calibrate")
            return CalibrationSummary.from_json(hit)
        self.log(f"[calibrate] FE sweep of {cfg.samples} samples and reduced-model fit ...")
        result = run_calibration(cal_dir, self.spec, cfg, progress=False, log=lambda s: self.log(f"  {s}"))
        document = write_outputs(result, cal_dir, None)
        write_json(path, with_key(document, key))
        return CalibrationSummary.from_json(document)

    def validate(self, artifact: str) -> ValidationReport:
        from validation.studies.fidelity.figures import plot_mae_vs_payload, plot_tracking
        from validation.studies.fidelity.run import ValidationConfig, make_levels, run_validation

        cfg = ValidationConfig(points=self.config.points)
        key = stage_hash(self.spec, "validate", cfg, file_hash(artifact))
        path = self.out / "validate.json"
        if (hit := cached_stage(path, key)) is not None:
            self.reused.append("validate")
            return ValidationReport.from_dict(hit)
        self.log("[validate] PCC and reduced levels against the FE ground truth ...")
        levels = make_levels(["pcc", "reduced"], self.spec, artifact)
        report = run_validation(self.spec, levels, cfg)
        plot_mae_vs_payload(report, self.figures / "fig4_ik_mae_vs_payload.png")
        plot_tracking(report, "pcc", self.figures / "ik_tracking_pcc.png")
        write_json(path, with_key(report.to_dict(), key))
        return report

    def train(self, artifact: str, prior: Prior, seed: int, variant: str = "reduced") -> TrainRun:
        """One training run on `variant`'s level (see `VARIANTS`); `artifact` is the level's artifact (unused for
        pcc: the key and the level come from the arm alone)."""
        from training.runner import train

        cfg = self.train_config(prior, seed, variant)
        directory = self.out / "policies" / run_name(prior, seed, variant)
        key = stage_hash(self.spec, "train", variant, cfg, file_hash(artifact) if variant != "pcc" else None)
        path = directory / "pipeline_stage.json"
        if (hit := cached_stage(path, key)) is not None and (directory / "policy.json").exists():
            self.reused.append(f"train {directory.name}")
            return TrainRun.from_json(hit)
        if directory.exists():  # a run with other settings, or one that was interrupted: start it afresh
            import shutil

            shutil.rmtree(directory)
        level = self.level(variant, artifact)
        steps = cfg.num_iterations * cfg.steps_per_iteration
        self.log(f"[train] {directory.name}: {steps:,} env steps on {level.name} ...")
        result = train(level, cfg, directory, spec=self.spec, device=self.config.device)
        document = {**result.summary_json(), "directory": str(directory), "curve": result.curve}
        write_json(path, with_key(document, key))
        return TrainRun.from_json(with_key(document, key))

    def level(self, variant: str, artifact: str) -> Any:
        """The training level of a variant: PCC, the static reduced model, or the dynamic one (`artifact`)."""
        if variant == "pcc":
            from fidelity_levels import PCCModel

            return PCCModel(self.spec)
        if variant == "reduced":
            from fidelity_levels.reduced import ReducedModel

            return ReducedModel.load(artifact, self.spec).to(self.config.device)
        from fidelity_levels.reduced_time import ReducedTimeModel

        return ReducedTimeModel.load(artifact, self.spec, map_location=self.config.device)

    def train_config(self, prior: Prior, seed: int, variant: str = "reduced") -> Any:
        """The `TrainConfig` of one run: defaults, with this pipeline's prior, seed, budget and environments; the
        held-out evaluations geometrically spaced (within 10 %), so that steps-to-threshold is resolved."""
        from training.config import RandomisationConfig, RunnerConfig, TrainConfig

        if variant not in VARIANTS:
            raise ValueError(f"unknown training variant {variant!r}; variants: {', '.join(VARIANTS)}")
        c = self.config
        base = TrainConfig()
        budgets = {
            "reduced": (c.rrl_steps, c.rl_steps),
            "pcc": (c.pcc_rrl_steps, c.pcc_rl_steps),
            "time": (c.time_rrl_steps, c.time_rl_steps),
            "time_rand": (c.time_rrl_steps, c.time_rl_steps),
        }
        env = dataclasses.replace(base.env, prior=prior)
        if variant in ("time", "time_rand"):
            env = dataclasses.replace(
                env,
                control_period=float(self.spec.control.period),
                moving_target=c.time_moving_target,
                randomisation=RandomisationConfig() if variant == "time_rand" else None,
            )
        steps = budgets[variant][0 if prior == "ik" else 1]
        cfg = dataclasses.replace(base, env=env, total_env_steps=steps, seed=seed, eval_ratio=EVAL_RATIO)
        # checkpoints spread over the run, for the FE learning curve
        interval = max(1, cfg.num_iterations // max(self.config.fe_checkpoints, 1))
        return dataclasses.replace(cfg, runner=dataclasses.replace(RunnerConfig(), save_interval=interval))

    def evaluate(self, artifact: str, policy_dirs: dict[str, str]) -> EvaluationReport:
        from fidelity_levels.reduced import ReducedModel
        from validation.studies.evaluation.policies import load_policies
        from validation.studies.evaluation.static.figures import plot_policy_tracking
        from validation.studies.evaluation.static.run import EvaluationConfig, evaluate_controllers

        cfg = EvaluationConfig(points=self.config.points)
        key = stage_hash(
            self.spec,
            "evaluate",
            cfg,
            file_hash(artifact),
            sorted(policy_dirs.items()),
            [file_hash(Path(d) / "policy.json") for d in policy_dirs.values()],
        )
        path = self.out / "evaluate.json"
        if (hit := cached_stage(path, key)) is not None:
            self.reused.append("evaluate")
            return EvaluationReport.from_dict(hit)
        self.log("[evaluate] IK, Jacobian closed loop, RL and RRL on the reduced model and the FE model ...")
        policies = load_policies(list(policy_dirs.values()), self.spec)
        reduced = ReducedModel.load(artifact, self.spec)
        report = evaluate_controllers(self.spec, policies, reduced, cfg, progress=lambda s: self.log(f"  {s}"))
        for traj, fig in (("viviani", "fig6"), ("circle", "fig7")):
            plot_policy_tracking(report, traj, self.figures / f"{fig}_tracking_{traj}.png")
        write_json(path, with_key(report.to_dict(), key))
        return report

    def fe_curve(self, run: TrainRun) -> FECurve:
        """Held-out MAE on the FE model of each saved checkpoint of one run (env steps, MAE [mm])."""
        from training.checkpoint import checkpoint_env_steps
        from training.evaluation import held_out_tasks
        from training.policy import build_actor, load_policy

        directory = Path(run.directory)
        path = directory / "fe_curve.json"
        key = stage_hash(
            self.spec, "fe_curve", run.stage_key, self.config.fe_eval_targets_per_payload, self.config.fe_checkpoints
        )
        if (hit := cached_stage(path, key)) is not None:
            return FECurve.from_json(hit)
        policy = load_policy(directory, self.spec)
        cfg = dataclasses.replace(policy.config, eval_targets_per_payload=self.config.fe_eval_targets_per_payload)
        from fidelity_levels import TaskwiseFE

        mdp = policy.mdp(TaskwiseFE(self.spec), self.spec)
        tasks = held_out_tasks(mdp, cfg)  # targets reachable on the FE model itself
        saved = sorted((c for c in directory.glob("model_*.pt") if _iteration(c) >= 0), key=_iteration)
        # rsl-rl saves at its interval and at the end of every chunk between evaluations: take fe_checkpoints + 1
        # of them, evenly spread from the first to the last, so the FE cost does not grow with the chunking
        picks = np.unique(np.linspace(0, len(saved) - 1, self.config.fe_checkpoints + 1).round().astype(int))
        curve = []
        for ckpt in (saved[i] for i in picks) if saved else ():
            it = _iteration(ckpt)
            actor = build_actor(policy.config)
            actor.load_state_dict(load_tensors(ckpt)["actor_state_dict"])  # tensors only: rsl-rl's own files
            policy.actor = actor.eval()
            res = policy.rollout(mdp, tasks)
            curve.append(CheckpointMAE(it, checkpoint_env_steps(it, policy.config.steps_per_iteration), res.mae_mm))
            self.log(f"  {directory.name}: checkpoint {it} on FE: {res.mae_mm:.2f} mm")
        result = FECurve(curve, key)
        write_json(path, result.to_json())
        return result

    # ---------------------------------------------------------------------------------------------------- run
    def execute(self) -> PipelineSummary:
        """Every stage in order (reusing finished ones), the summary figures, summary.json and report.md."""
        from validation.pipeline.report import plot_efficiency, plot_gap, write_report

        t0 = time.perf_counter()
        self.out.mkdir(parents=True, exist_ok=True)
        verify = self.verify()
        cal = self.calibrate()
        validate = self.validate(cal.artifact)
        runs: dict[str, list[TrainRun]] = {
            prior: [self.train(cal.artifact, prior, s) for s in self.config.seeds] for prior in PRIORS
        }
        first = {policy_name(prior): rs[0].directory for prior, rs in runs.items()}
        evaluation = self.evaluate(cal.artifact, first)
        in_time = self.evaluate_time(first)
        time_cal: dict[str, Any] = {}
        ladder: list[dict[str, Any]] = []
        gaps: list[dict[str, Any]] = []
        efficiency_time: dict[str, Any] = {}
        if self.config.ladder:
            time_cal = self.calibrate_time(cal.artifact)
            artifacts = {"reduced": cal.artifact, "pcc": cal.artifact, "time": time_cal["artifact"]}
            artifacts["time_rand"] = artifacts["time"]
            seed = self.config.seeds[0]
            more = {v: {p: self.train(artifacts[v], p, seed, v) for p in PRIORS} for v in ("pcc", "time", "time_rand")}
            groups = {"reduced": self.ladder_variant("reduced", cal.artifact, first, in_time)}
            for v, rs in more.items():
                dirs = {policy_name(p): r.directory for p, r in rs.items()}
                groups[v] = self.ladder_variant(v, artifacts[v], dirs, in_time)
            ladder, gaps = self.ladder(groups)
            efficiency_time = self.efficiency_time(more["time"])
        self.log("[efficiency] checkpoints of every run on the FE model ...")
        fe_curves: dict[str, list[FECurve]] = {p: [self.fe_curve(r) for r in rs] for p, rs in runs.items()}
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
            spec_hash=self.spec.spec_hash,
            config=dataclasses.asdict(self.config),
            reused_stages=self.reused,
            wall_s=time.perf_counter() - t0,
            versions=package_versions(),
        )
        plot_efficiency(runs, fe_curves, self.figures / "fig8_learning_curves.png")
        plot_gap(evaluation.gap, self.figures / "sim_to_sim_gap.png")
        write_json(self.out / "summary.json", summary.to_json())
        write_report(self.out / "report.md", summary, verify, cal)
        return summary

    def run(self) -> dict[str, Any]:
        """`execute()`, returned as the summary.json document."""
        return self.execute().to_json()


def _iteration(path: Path) -> int:
    stem = path.stem.removeprefix("model_")
    return int(stem) if stem.isdigit() else -1
