"""`softarm calibrate --in-time`: FE transients -> the dynamic reduced model -> its held-out trajectory error.

Thin layer over `fidelity_levels.reduced_time.fit_reduced_time`: loads the static reduced model, runs the FE work on
one executor, scores the model as a model on held-out FE transients (`model_score`: steps, ramps, chirps and the
paper's trajectories at both control rates, the horizon and modes tables, the error by cause), writes the artifact
to `OUT/reduced_time/` and the numbers (mm, g) to `OUT/calibration_time.json`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fidelity_levels.reduced import ReducedModel
from fidelity_levels.reduced_time import ReducedTimeFitConfig, ReducedTimeReport, fit_reduced_time
from fidelity_levels.sweep import make_executor
from softarm_fem.provenance import write_json
from softarm_fem.spec import ArmSpec
from validation.defaults import REDUCED_TIME_SUBDIR
from validation.studies.calibration.model_score import DEFAULT_SCORE, ModelScore, ModelScoreConfig, score_model
from validation.units import to_g, to_mm

TARGET_MAE = 1e-3  # [m] held-out tip-trajectory MAE the dynamic model aims for, at every payload
TARGET_MAX = 3e-3  # [m] and the largest held-out tip error at any instant
TARGET_FREQUENCY = 0.02  # [-] first-mode frequency against the FE's eigen-analysis, at every workspace pose
TARGET_DAMPING = 0.10  # [-] first-mode damping ratio against the FE's damped eigen-analysis


@dataclass(frozen=True)
class CalibrationInTimeResult:
    """What `softarm calibrate --in-time` reports (SI inside; `to_json` converts to mm and g)."""

    artifact: Path
    static_artifact: Path
    report: ReducedTimeReport
    config: ReducedTimeFitConfig
    wall_seconds: float  # [s] the whole calibration, FE included
    score: ModelScore | None = None  # the model scored as a model (None: not scored)

    @property
    def target_met(self) -> bool:
        """Every payload's held-out MAE is at or below `TARGET_MAE`."""
        return all(v <= TARGET_MAE for v in self.report.heldout_mae.values())

    def targets(self) -> dict[str, dict[str, Any]]:
        """The model score's targets, each {value, target, met} (empty without a score)."""
        if self.score is None:
            return {}
        sc = self.score
        freq = [abs(m["model_hz"] / m["fe_hz"] - 1.0) for m in sc.modes]
        zeta = [abs(m["model_zeta"] / m["fe_zeta"] - 1.0) for m in sc.modes]
        rows = {
            "heldout_mae_mm": (to_mm(sc.worst("mae")), to_mm(TARGET_MAE)),
            "heldout_max_mm": (to_mm(sc.worst("max")), to_mm(TARGET_MAX)),
            "first_mode_hz_error_pct": (100.0 * max(freq, default=math.nan), 100.0 * TARGET_FREQUENCY),
            "first_mode_zeta_error_pct": (100.0 * max(zeta, default=math.nan), 100.0 * TARGET_DAMPING),
        }
        return {k: {"value": float(v), "target": float(t), "met": bool(v <= t)} for k, (v, t) in rows.items()}

    def to_json(self) -> dict[str, Any]:
        """calibration_time.json: per-payload errors in mm keyed by payload in g, sizes, times."""
        r = self.report

        def per_payload(d: dict[float, float]) -> dict[str, float]:
            return {f"{to_g(m):g}": float(to_mm(v)) for m, v in d.items()}

        return {
            "heldout_mae_mm": per_payload(r.heldout_mae),
            "heldout_max_mm": float(to_mm(r.heldout_max)),
            "quasi_static_mae_mm": per_payload(r.quasi_static_mae),
            "train_mae_mm": float(to_mm(r.train_mae)),
            "target_mae_mm": float(to_mm(TARGET_MAE)),
            "target_met": self.target_met,
            "form": self.config.model.form,
            "swing_axes": self.config.model.swing_axes,
            "fe_transients": r.fe_transients,
            "heldout_transients_per_payload": self.config.holdout.n,
            "transient_duration_s": self.config.train.duration,
            "eigen_poses": r.eigen_poses,
            "eigen_fit_error_pct": 100.0 * r.eigen_fit_error,
            "fe_s": r.fe_seconds,
            "fit_s": r.fit_seconds,
            "wall_s": self.wall_seconds,
            "artifact": str(self.artifact),
            "static_artifact": str(self.static_artifact),
            "law": r.law,
            **({} if self.score is None else {"score": self.score.to_json(), "targets": self.targets()}),
        }


def calibrate_in_time(
    out: str | Path,
    spec: ArmSpec,
    static_path: str | Path,
    config: ReducedTimeFitConfig,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    log: Callable[[str], None] | None = None,
    score: ModelScoreConfig | None = DEFAULT_SCORE,
) -> CalibrationInTimeResult:
    """Fit the dynamic reduced model on the static artifact `static_path`, score it (`score`; None: only the
    calibration's own per-payload score) and write its artifact.

    Raises:
        SoftarmInputError: no static artifact at `static_path`, or one for another arm.
    """
    t0 = time.perf_counter()
    static = ReducedModel.load(static_path, spec)
    with make_executor(scheduler, workers) as executor:
        model, report, data = fit_reduced_time(spec, static, config, executor=executor, log=log)
        scored = None
        if score is not None:
            scored = score_model(spec, model, data["holdout"], config, executor, score, log)
    wall = time.perf_counter() - t0
    artifact = Path(out) / REDUCED_TIME_SUBDIR
    partial = CalibrationInTimeResult(artifact, Path(static_path), report, config, wall, scored)
    model.save(artifact, static_path, {"report": partial.to_json()})
    return partial


def write_outputs(result: CalibrationInTimeResult, out: str | Path, json_path: str | Path | None) -> dict[str, Any]:
    """calibration_time.json in `out` (and the same JSON at `json_path`)."""
    payload = result.to_json()
    write_json(Path(out) / "calibration_time.json", payload)
    if json_path is not None:
        write_json(json_path, payload)
    return payload


__all__ = [
    "REDUCED_TIME_SUBDIR",
    "TARGET_DAMPING",
    "TARGET_FREQUENCY",
    "TARGET_MAE",
    "TARGET_MAX",
    "CalibrationInTimeResult",
    "calibrate_in_time",
    "write_outputs",
]
