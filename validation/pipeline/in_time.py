"""The pipeline's stages in time: the dynamic reduced model, the fidelity ladder and training efficiency in time.

`TimeStages` is a part of `validation.pipeline.Pipeline` (its stages use the pipeline's output folder, arm, config,
log and stage cache): the evaluation in time of the paper's policies, the dynamic reduced model calibrated on FE
transients, the ladder (each training variant's RRL and RL on the static FE and the FE in time, and on their own
training level: the gap in time), and RRL vs RL env steps to 5 mm on the FE in time.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from softarm_fem.provenance import write_json
from validation.defaults import CALIBRATE_SUBDIR
from validation.paper import TARGET_MAE_MM
from validation.pipeline.cache import cached_stage, file_hash, stage_hash, with_key
from validation.pipeline.results import TrainRun
from validation.studies.evaluation.policies import policy_name

if TYPE_CHECKING:
    from training.config import Prior

VARIANTS = ("reduced", "pcc", "time", "time_rand")
"""Training variants: the static reduced model (the paper's), PCC, the dynamic reduced model in time, and that with
domain randomisation."""
VARIANT_LEVEL = {"reduced": "reduced", "pcc": "pcc", "time": "reduced_time", "time_rand": "reduced_time"}
"""The ladder's `train_level` of each variant."""
EVAL_RATIO = 1.1
"""Geometric spacing of every run's held-out evaluations: a threshold crossing is resolved within 10 %."""


def run_name(prior: Prior, seed: int, variant: str = "reduced") -> str:
    """The policy directory name of a run: rrl-s0 (static reduced), rrl-pcc-s0, rrl-time-s0, rrl-time-rand-s0."""
    infix = {"reduced": "", "pcc": "-pcc", "time": "-time", "time_rand": "-time-rand"}[variant]
    return f"{policy_name(prior)}{infix}-s{seed}"


class TimeStages:
    """The stages in time of `validation.pipeline.Pipeline` (see the module docstring)."""

    out: Path
    spec: Any
    config: Any
    figures: Path
    reused: list[str]
    log: Callable[[str], None]

    def level(self, variant: str, artifact: str) -> Any:  # the pipeline's
        raise NotImplementedError

    def calibrate_time(self, static_artifact: str) -> dict[str, Any]:
        """The dynamic reduced model on FE transients about the static artifact (`softarm calibrate --dynamics`)."""
        from fidelity_levels.reduced_time import ReducedTimeFitConfig
        from validation.studies.calibration.in_time import run_dynamic_calibration, write_outputs

        cfg = self.time_fit_config()
        cal_dir = self.out / CALIBRATE_SUBDIR
        key = stage_hash(self.spec, "calibrate_time", cfg, file_hash(static_artifact))
        path = self.out / "calibration_time.json"
        if (hit := cached_stage(path, key)) is not None and Path(hit["artifact"]).exists():
            self.reused.append("calibrate_time")
            return hit
        n = cfg.train.n + cfg.holdout.n * len(cfg.holdout.payload_levels)
        self.log(f"[calibrate in time] {n} FE transients, {cfg.eigen_poses} eigen-analyses, dynamic reduced model ...")
        assert isinstance(cfg, ReducedTimeFitConfig)
        result = run_dynamic_calibration(cal_dir, self.spec, static_artifact, cfg, log=lambda s: self.log(f"  {s}"))
        document = write_outputs(result, cal_dir, None)
        write_json(path, with_key(document, key))
        return with_key(document, key)

    def time_fit_config(self) -> Any:
        """The `ReducedTimeFitConfig` of this pipeline's sizes."""
        from fidelity_levels.reduced_time import ReducedTimeFitConfig

        c, base = self.config, ReducedTimeFitConfig()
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

    def time_config(self) -> Any:
        """The `TimeEvaluationConfig` of this pipeline's sizes."""
        from validation.studies.evaluation.in_time.run import LAP_TIMES, TimeEvaluationConfig

        c = self.config
        base = TimeEvaluationConfig()
        return dataclasses.replace(
            base,
            points=base.points if c.time_points is None else c.time_points,
            budget=base.budget if c.time_budget is None else c.time_budget,
            payloads=base.payloads if c.time_payloads is None else tuple(c.time_payloads),
            lap_times=LAP_TIMES if c.time_laps is None else tuple(c.time_laps),
            control_hz=None if c.time_rates is None else tuple(c.time_rates),
            effects_budget=c.time_effects_budget,
        )

    def evaluate_time(self, policy_dirs: dict[str, str]) -> dict[str, Any]:
        """Every controller on the static FE and on the FE in time (`softarm evaluate --time`); its JSON."""
        from validation.studies.evaluation.in_time.figures import plot_time_convergence, plot_time_tracking
        from validation.studies.evaluation.in_time.run import evaluate_in_time
        from validation.studies.evaluation.policies import load_policies

        cfg = self.time_config()
        key = stage_hash(
            self.spec,
            "evaluate_time",
            cfg,
            sorted(policy_dirs.items()),
            [file_hash(Path(d) / "policy.json") for d in policy_dirs.values()],
        )
        path = self.out / "evaluate_time.json"
        if (hit := cached_stage(path, key)) is not None:
            self.reused.append("evaluate_time")
            return {k: v for k, v in hit.items() if k != "stage_key"}
        self.log("[evaluate in time] IK, Jacobian closed loop, RRL and RL on the static FE and the FE in time ...")
        policies = load_policies(list(policy_dirs.values()), self.spec)

        def progress(done: int, total: int, simulated: float) -> None:
            if done == total or done % max(total // 10, 1) == 0:
                self.log(f"  {done}/{total} episodes, {simulated:.0f} s simulated")

        report = evaluate_in_time(self.spec, policies, cfg, progress=progress)
        if "moving" in cfg.tasks:
            plot_time_tracking(report, self.figures / "time_tracking.png")
        if "points" in cfg.tasks:
            plot_time_convergence(report, self.figures / "time_convergence.png")
        document = report.to_dict()
        write_json(path, with_key(document, key))
        return document

    def ladder_variant(self, variant: str, artifact: str, dirs: dict[str, str], in_time: dict[str, Any]) -> dict:
        """One row group of the fidelity ladder: the variant's policies on both FE plants (moving targets at the
        arm's rate; for ``reduced`` the evaluation in time already holds them), and on their own training level."""
        from validation.studies.evaluation.in_time.run import evaluate_in_time
        from validation.studies.evaluation.policies import load_policies
        from validation.studies.training_in_time.ladder import ladder_config, training_level_mae

        cfg = ladder_config(self.time_config(), self.spec, ["rrl", "rl"])
        hashes = [file_hash(Path(d) / "policy.json") for d in dirs.values()]
        key = stage_hash(self.spec, "ladder", variant, cfg, sorted(dirs.items()), hashes, file_hash(artifact))
        path = self.out / f"ladder_{variant}.json"
        if (hit := cached_stage(path, key)) is not None:
            self.reused.append(f"ladder {variant}")
            return hit
        policies = load_policies(list(dirs.values()), self.spec)
        if variant == "reduced":
            report = in_time
        else:
            self.log(f"[ladder] RRL and RL trained on {VARIANT_LEVEL[variant]} ({variant}) on both FE plants ...")
            report = evaluate_in_time(self.spec, policies, cfg).to_dict()
        level = self.level(variant, artifact)
        own = []
        for name, policy in policies.items():
            for (traj, g), mae in training_level_mae(policy, level, self.spec, cfg).items():
                own.append({"policy": name, "trajectory": traj, "payload_g": g, "mae_mm": mae})
        document = {"variant": variant, "rows": report["rows"], "training_level_mae_mm": own}
        write_json(path, with_key(document, key))
        return with_key(document, key)

    def ladder(self, groups: dict[str, dict[str, Any]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """(ladder rows, gap rows) of summary.json from each variant's `ladder_variant` document."""
        from validation.studies.training_in_time.ladder import gap_rows, ladder_rows

        rate = 1.0 / self.spec.control.period
        rows, own = [], {}
        for variant, doc in groups.items():
            level, randomised = VARIANT_LEVEL[variant], variant == "time_rand"
            controllers = (
                ["rrl", "rl", "jacobian_closed_loop", "ik_open_loop"] if variant == "reduced" else ["rrl", "rl"]
            )
            rows += ladder_rows(doc, controllers, level, randomised, rate)
            for r in doc["training_level_mae_mm"]:
                own[(r["policy"], level, randomised, r["trajectory"], float(r["payload_g"]))] = r["mae_mm"]
        gaps = gap_rows(rows, own)
        return [dataclasses.asdict(r) for r in rows], [dataclasses.asdict(g) for g in gaps]

    def efficiency_time(self, runs: Mapping[Prior, TrainRun]) -> dict[str, Any]:
        """RRL vs RL env steps to 5 mm on the FE in time: each run's checkpoints, bisected on the FE in time."""
        from training.efficiency import ratio_interval
        from validation.studies.training_in_time.efficiency import time_crossings

        c = self.config
        thresholds = (TARGET_MAE_MM, 10.0)  # 5 mm (the paper's), and 10 mm in case 5 mm is out of both budgets
        key = stage_hash(self.spec, "efficiency_time", sorted((p, r.stage_key) for p, r in runs.items()),
                         c.time_fe_targets_per_payload, thresholds)  # fmt: skip
        path = self.out / "efficiency_time.json"
        if (hit := cached_stage(path, key)) is not None:
            self.reused.append("efficiency_time")
            return {k: v for k, v in hit.items() if k != "stage_key"}
        self.log("[efficiency in time] checkpoints of the runs in time on the FE in time (bisection to 5 mm) ...")
        found: dict[float, dict[str, Any]] = {t: {} for t in thresholds}
        for prior, run in runs.items():  # one run's checkpoints, simulated once for both thresholds
            crossings = time_crossings(
                run.directory, self.spec, thresholds, c.time_fe_targets_per_payload, log=lambda s: self.log(f"  {s}")
            )
            for t, crossing in zip(thresholds, crossings, strict=True):
                found[t][policy_name(prior)] = crossing
        document: dict[str, Any] = {}
        for t in thresholds:
            k = f"{t:g}mm"
            document[f"rrl_steps_to_{k}"] = found[t]["rrl"].interval
            document[f"rl_steps_to_{k}"] = found[t]["rl"].interval
            document[f"ratio_interval_{k}"] = ratio_interval([found[t]["rrl"].interval], [found[t]["rl"].interval])
        document.update(
            {
                "budgets": {policy_name(p): r.env_steps for p, r in runs.items()},
                "wall_s": {policy_name(p): r.wall_s for p, r in runs.items()},
                "runs": {name: f.to_json() for name, f in found[TARGET_MAE_MM].items()},
                "runs_10mm": {name: f.to_json() for name, f in found[10.0].items()},
                "note": (
                    "[lo, hi] env steps: the first checkpoint found at or below the threshold's held-out MAE on the FE "
                    "in time and the one before it; null: the last checkpoint is above it (more than the whole "
                    "budget is needed)"
                ),
            }
        )
        write_json(path, with_key(document, key))
        return document


__all__ = ["EVAL_RATIO", "VARIANTS", "VARIANT_LEVEL", "TimeStages", "run_name"]
