"""`softarm calibrate`: FE datasets -> the calibrated reduced model -> held-out and trajectory errors -> report.

Three FE datasets are generated (or resumed, or reused) under `OUT/datasets/`, all through one executor:

- `train`: a scrambled Sobol design over the six pressures and 0-400 g, plus local samples around anchor pressure
  sets: the PCC IK solutions of the test trajectories (what open-loop IK commands) and the IK solutions of the
  nominal gravity-aware physics at 0/100/200/300 g (where a controller that compensates the sag will go).
- `holdout`: an independent Sobol design over the pressures (another seed), each pressure set at every evaluation
  payload, so the held-out error is reported per payload.
- `trajectories`: the PCC IK pressures of the circle and the Viviani curve at every evaluation payload: how well
  the reduced model predicts the FE arm along the paths the paper tests.

The reduced model is fitted on `train` only (`fidelity_levels.reduced.fit_reduced`), saved to `OUT/reduced/`, and
evaluated against the FE tips; PCC and the physics stage alone are evaluated on the same samples, so the report
shows what each stage buys. Failed FE samples are excluded from fits and errors and counted in the report.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fidelity_levels.pcc import PCCModel
from fidelity_levels.reduced import FitReport, ReducedConfig, ReducedModel, fit_reduced
from fidelity_levels.sweep import (
    PlantFactory,
    SampleDesign,
    SweepProgress,
    SweepResult,
    default_plant_factory,
    generate_dataset,
    make_executor,
    run_sweep,
)
from softarm_fem.provenance import write_json
from softarm_fem.spec import ArmSpec
from validation.defaults import REDUCED_SUBDIR
from validation.paper import PAYLOADS_KG
from validation.trajectories import TRAJECTORIES
from validation.units import to_g, to_mm

EVAL_PAYLOADS = PAYLOADS_KG  # [kg] the paper's loads


@dataclass(frozen=True)
class CalibrationConfig:
    """What `softarm calibrate` generates and fits."""

    samples: int = 1024  # [-] Sobol training samples (plus the anchor samples); ~0.1 mm held-out MAE already
    payload_range: tuple[float, float] = (0.0, 0.4)  # [kg] training payloads, wider than the 0-300 g evaluated
    n_per_anchor: int = 1  # [-] training samples around each anchor pressure set
    anchor_spread: float = 0.04  # [-] std of the anchor perturbation, fraction of the pressure range
    anchor_every: int = 1  # [-] use every k-th trajectory point as an anchor (1: all 100 points)
    trajectory_every: int = 1  # [-] evaluate every k-th trajectory point (1: all 50 per trajectory)
    holdout_pressure_sets: int = 96  # [-] held-out Sobol pressure sets, each at every evaluation payload
    eval_payloads: tuple[float, ...] = EVAL_PAYLOADS  # [kg]
    seed: int = 0  # [-] training design seed; the holdout design uses seed + 1
    chunk_size: int = 32  # [-] samples per FE task
    fe_settings: Any = None  # FESettings (None: the FE model's defaults)
    reduced: ReducedConfig = field(default_factory=ReducedConfig)


@dataclass(frozen=True)
class CalibrationResult:
    """Everything `softarm calibrate` reports (SI inside; `to_json` converts to mm/g)."""

    artifact: Path
    samples: int  # [-] requested Sobol training samples
    train_samples: int  # [-] training samples including anchors
    failed: dict[str, int]  # [-] failed FE samples per dataset
    holdout: list[dict[str, float]]  # per payload: payload [kg], reduced/physics/pcc mean and max errors [m]
    trajectories: list[dict[str, Any]]  # per trajectory and payload
    fit: FitReport
    fit_seconds: float  # [s]
    fe_seconds: float  # [s] wall time of the FE sweeps run by this call (0 when every dataset was reused)
    fe_solved_samples: int  # [-] FE samples solved by this call
    total_seconds: float  # [s]

    def to_json(self) -> dict[str, Any]:
        """The JSON that `--json` writes (mm, g): `summary().to_json()`."""
        return self.summary().to_json()

    def summary(self, figure: str | None = None) -> CalibrationSummary:
        """The reported numbers in mm and g (what calibration.json holds)."""
        mm = to_mm
        return CalibrationSummary(
            artifact=str(self.artifact),
            samples=self.samples,
            train_samples=self.train_samples,
            failed_samples=int(sum(self.failed.values())),
            failed_by_dataset=self.failed,
            holdout=[
                HoldoutRow(
                    payload_g=float(to_g(r["payload"])),
                    mae_mm=float(mm(r["reduced_mae"])),
                    max_mm=float(mm(r["reduced_max"])),
                    physics_mae_mm=float(mm(r["physics_mae"])),
                    pcc_mae_mm=float(mm(r["pcc_mae"])),
                    n=int(r["n"]),
                )
                for r in self.holdout
            ],
            pcc_holdout_mae_mm=float(mm(_pooled(self.holdout, "pcc"))),
            physics_holdout_mae_mm=float(mm(_pooled(self.holdout, "physics"))),
            reduced_holdout_mae_mm=float(mm(_pooled(self.holdout, "reduced"))),
            trajectories=[
                TrajectoryRow(
                    trajectory=r["trajectory"],
                    payload_g=float(to_g(r["payload"])),
                    mae_mm=float(mm(r["reduced_mae"])),
                    max_mm=float(mm(r["reduced_max"])),
                    pcc_mae_mm=float(mm(r["pcc_mae"])),
                    n=int(r["n"]),
                )
                for r in self.trajectories
            ],
            fit={
                "n_train_converged": self.fit.n_train,
                "validation_pcc_mae_mm": float(mm(self.fit.pcc_mae)),
                "validation_nominal_physics_mae_mm": float(mm(self.fit.nominal_physics_mae)),
                "validation_physics_mae_mm": float(mm(self.fit.physics_mae)),
                "validation_reduced_mae_mm": float(mm(self.fit.residual_mae)),
                "physics_seconds": self.fit.physics_seconds,
                "residual_seconds": self.fit.residual_seconds,
                "physics_parameters": self.fit.physics_parameters,
            },
            fit_seconds=self.fit_seconds,
            fe_seconds=self.fe_seconds,
            fe_solved_samples=self.fe_solved_samples,
            total_seconds=self.total_seconds,
            figure=figure,
        )


@dataclass(frozen=True)
class HoldoutRow:
    """Held-out error of the reduced model (and of PCC and the physics stage) at one payload."""

    payload_g: float  # [g]
    mae_mm: float  # [mm] reduced model
    max_mm: float  # [mm] reduced model
    physics_mae_mm: float  # [mm] the physics stage alone
    pcc_mae_mm: float  # [mm]
    n: int  # [-] converged held-out samples


@dataclass(frozen=True)
class TrajectoryRow:
    """Error of the reduced model (and of PCC) along one test trajectory at its PCC IK pressures, at one payload."""

    trajectory: str
    payload_g: float  # [g]
    mae_mm: float  # [mm] reduced model
    max_mm: float  # [mm] reduced model
    pcc_mae_mm: float  # [mm]
    n: int  # [-] converged samples


@dataclass(frozen=True)
class CalibrationSummary:
    """calibration.json: the calibration's reported numbers (mm, g), and the artifact they belong to."""

    artifact: str  # the reduced-model artifact directory
    samples: int  # [-] requested Sobol training samples
    train_samples: int  # [-] training samples including anchors
    failed_samples: int  # [-] failed FE samples over all datasets
    failed_by_dataset: dict[str, int]
    holdout: list[HoldoutRow]
    pcc_holdout_mae_mm: float  # [mm] pooled over the payloads
    physics_holdout_mae_mm: float  # [mm]
    reduced_holdout_mae_mm: float  # [mm]
    trajectories: list[TrajectoryRow]
    fit: dict[str, Any]  # the fit report's validation errors [mm], timings [s] and fitted physics parameters
    fit_seconds: float  # [s]
    fe_seconds: float  # [s]
    fe_solved_samples: int  # [-]
    total_seconds: float  # [s]
    figure: str | None = None  # calibration.png, once written

    def to_json(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["holdout"] = [dataclasses.asdict(r) for r in self.holdout]
        out["trajectories"] = [dataclasses.asdict(r) for r in self.trajectories]
        if self.figure is None:
            del out["figure"]
        return out

    @staticmethod
    def from_json(data: dict[str, Any]) -> CalibrationSummary:
        names = {f.name for f in dataclasses.fields(CalibrationSummary)}
        fields_ = {k: v for k, v in data.items() if k in names}
        fields_["holdout"] = [HoldoutRow(**r) for r in data["holdout"]]
        fields_["trajectories"] = [TrajectoryRow(**r) for r in data["trajectories"]]
        return CalibrationSummary(**fields_)


def _pooled(rows: list[dict[str, float]], level: str) -> float:
    n = sum(r["n"] for r in rows)
    return sum(r[f"{level}_mae"] * r["n"] for r in rows) / n if n else math.nan


# ----------------------------------------------------------------------------------------------------------------
def trajectory_ik(spec: ArmSpec) -> tuple[np.ndarray, list[str]]:
    """PCC IK pressures (M, 6) [Pa] of every point of every test trajectory, and each point's trajectory name."""
    pcc = PCCModel(spec)
    pressures, names = [], []
    for name, fn in TRAJECTORIES.items():
        targets = fn()
        res = pcc.inverse(targets, 0.0)
        pressures.append(res.pressures)
        names += [name] * len(targets)
    return np.concatenate(pressures), names


def physics_ik_anchors(spec: ArmSpec, payloads: tuple[float, ...], every: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """IK pressures of the trajectories on the nominal gravity-aware physics (no FE, no fit) at each payload.

    The nominal physics is fixed here (not the calibrated defaults), so the training design, and with it the
    dataset's identity, does not change when the reduced model's structure is tuned.

    Args:
        spec: the arm.
        payloads: [kg] one IK solve per trajectory point and payload.
        every: use every k-th trajectory point.

    Returns:
        pressures (M, 6) [Pa] and the payload (M,) [kg] each set belongs to, payload-major.
    """
    from fidelity_levels.ik import IKSettings, solve_ik

    nominal = ReducedModel(spec, ReducedConfig(points_per_arc=6, sag_iterations=5, residual=False))
    targets = np.concatenate([fn() for fn in TRAJECTORIES.values()])[::every]
    lower, upper = (torch.as_tensor(b) for b in spec.pressure_bounds)
    # anchors only need to be near the right pressures: 0.1 mm and a few LM iterations from the middle of the box
    settings = IKSettings(tolerance=1e-4, max_iterations=15, table_size=0, starts=(0.5,))
    t = torch.as_tensor(np.tile(targets, (len(payloads), 1)))
    m = torch.as_tensor(np.repeat(np.asarray(payloads, dtype=float), len(targets)))
    res = solve_ik(nominal.physics_tip_torch, t, m, lower, upper, settings)
    return res.pressures.detach().numpy(), m.numpy()


def _errors(levels: dict[str, Any], data: SweepResult) -> dict[str, np.ndarray]:
    ok = data.converged
    p, m, tip = data.pressures[ok], data.payload[ok], data.tip[ok]
    return {name: np.linalg.norm(fn(p, m) - tip, axis=1) for name, fn in levels.items()}


def _level_functions(model: ReducedModel, spec: ArmSpec) -> dict[str, Any]:
    pcc = PCCModel(spec)

    def physics(p: np.ndarray, m: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return model.physics_tip_torch(torch.as_tensor(p), torch.as_tensor(m)).numpy()

    return {"reduced": model.tip_position, "physics": physics, "pcc": pcc.tip_position}


def _rows(errors: dict[str, np.ndarray], payload: np.ndarray, key: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = dict(key)
    row["n"] = int(len(payload))
    for name, e in errors.items():
        row[f"{name}_mae"] = float(e.mean()) if len(e) else math.nan
        row[f"{name}_max"] = float(e.max()) if len(e) else math.nan
    return row


def run_calibration(
    out: str | Path,
    spec: ArmSpec,
    config: CalibrationConfig | None = None,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    plant_factory: PlantFactory = default_plant_factory,
    progress: SweepProgress | None = None,
    log: Any = print,
) -> CalibrationResult:
    """Generate (or reuse) the FE datasets, fit the reduced model, evaluate it, and save the artifact.

    Args:
        out: output folder (datasets/, reduced/, calibration.json/png are written there).
        spec: the arm.
        config: what to generate and fit.
        scheduler: Dask scheduler address for the FE sweeps; None for the local process pool.
        workers: local pool size (default: one per core).
        plant_factory: the FE plant (the Exudyn FE model; tests may inject a cheap stand-in).
        progress: told how far each FE sweep is (the CLI draws progress bars with it); None: nothing.
        log: where progress lines go.
    """
    cfg = config or CalibrationConfig()
    out = Path(out)
    t_start = time.perf_counter()
    log("computing anchor pressure sets (PCC IK and nominal-physics IK of the test trajectories) ...")
    plan = _plan(spec, cfg)
    data = _generate_datasets(out / "datasets", spec, cfg, plan, scheduler, workers, plant_factory, progress, log)

    log(f"fitting the reduced model on {int(data.train.converged.sum())} converged samples ...")
    t_fit = time.perf_counter()
    model, report = fit_reduced(spec, data.train, cfg.reduced)
    fit_seconds = time.perf_counter() - t_fit

    holdout_rows, traj_rows = _evaluate(_level_functions(model, spec), data, plan.trajectory_label, cfg.eval_payloads)
    failed = {
        "train": data.train.n_failed,
        "holdout": data.holdout.n_failed,
        "trajectories": data.trajectories.n_failed,
    }
    artifact = model.save(
        out / REDUCED_SUBDIR,
        metadata={
            "dataset_manifest_hash": data.train.manifest_hash,
            "holdout_manifest_hash": data.holdout.manifest_hash,
            "fit_report": dataclasses.asdict(report),
            "holdout": holdout_rows,
            "failed_samples": failed,
        },
    )
    return CalibrationResult(
        artifact=artifact,
        samples=cfg.samples,
        train_samples=data.train.n_samples,
        failed=failed,
        holdout=holdout_rows,
        trajectories=traj_rows,
        fit=report,
        fit_seconds=fit_seconds,
        fe_seconds=data.fe_seconds,
        fe_solved_samples=data.fe_solved,
        total_seconds=time.perf_counter() - t_start,
    )


@dataclass(frozen=True)
class _Plan:
    """The three FE designs of a calibration run (before anything is solved)."""

    train: SampleDesign
    anchors: np.ndarray  # (A, 6) [Pa] anchor pressure sets of the training design
    anchor_payload: np.ndarray  # (A,) [kg] their payloads (NaN: sampled from the payload range)
    holdout: SampleDesign
    trajectory_pressures: np.ndarray  # (T, 6) [Pa] PCC IK pressures of the evaluated trajectory points x payloads
    trajectory_payload: np.ndarray  # (T,) [kg]
    trajectory_label: np.ndarray  # (T,) trajectory name of each row


def _plan(spec: ArmSpec, cfg: CalibrationConfig) -> _Plan:
    """The training design with its anchors, the holdout design and the trajectory samples."""
    traj_p, traj_names = trajectory_ik(spec)
    phys_p, phys_m = physics_ik_anchors(spec, cfg.eval_payloads, cfg.anchor_every)
    pick = np.arange(0, len(traj_p), cfg.anchor_every)
    anchors = np.concatenate([traj_p[pick], phys_p])
    anchor_payload = np.concatenate([np.full(len(pick), np.nan), phys_m])
    keep = np.arange(0, len(traj_p), cfg.trajectory_every)
    traj_p, traj_names = traj_p[keep], [traj_names[k] for k in keep]
    n_levels = len(cfg.eval_payloads)
    return _Plan(
        train=SampleDesign(
            n_sobol=cfg.samples,
            payload_range=cfg.payload_range,
            n_per_anchor=cfg.n_per_anchor,
            anchor_spread=cfg.anchor_spread,
            seed=cfg.seed,
        ),
        anchors=anchors,
        anchor_payload=anchor_payload,
        holdout=SampleDesign(
            n_sobol=cfg.holdout_pressure_sets, payload_levels=cfg.eval_payloads, n_per_anchor=0, seed=cfg.seed + 1
        ),
        trajectory_pressures=np.repeat(traj_p, n_levels, axis=0),
        trajectory_payload=np.tile(np.asarray(cfg.eval_payloads, dtype=float), len(traj_p)),
        trajectory_label=np.repeat(np.asarray(traj_names), n_levels),
    )


@dataclass(frozen=True)
class _Datasets:
    train: SweepResult
    holdout: SweepResult
    trajectories: SweepResult
    fe_seconds: float  # [s] wall time of the sweeps solved by this call
    fe_solved: int  # [-] samples solved by this call


def _generate_datasets(
    datasets: Path,
    spec: ArmSpec,
    cfg: CalibrationConfig,
    plan: _Plan,
    scheduler: str | None,
    workers: int | None,
    plant_factory: PlantFactory,
    progress: SweepProgress | None,
    log: Any,
) -> _Datasets:
    """Solve (or resume, or reuse) the three FE datasets through one executor."""
    common = {"settings": cfg.fe_settings, "plant_factory": plant_factory, "chunk_size": cfg.chunk_size}
    with make_executor(scheduler, workers) as ex:
        train, st1 = generate_dataset(
            datasets / "train",
            spec,
            plan.train,
            anchors=plan.anchors,
            anchor_payload=plan.anchor_payload,
            executor=ex,
            progress=progress,
            **common,
        )
        log(f"train dataset: {train.n_samples} samples, {train.n_failed} failed, {st1.solved_samples} solved now")
        holdout, st2 = generate_dataset(
            datasets / "holdout", spec, plan.holdout, executor=ex, progress=progress, **common
        )
        log(f"holdout dataset: {holdout.n_samples} samples, {holdout.n_failed} failed, {st2.solved_samples} solved now")
        trajs, st3 = run_sweep(
            datasets / "trajectories",
            spec,
            plan.trajectory_pressures,
            plan.trajectory_payload,
            design={
                "kind": "pcc_ik_of_test_trajectories",
                "trajectories": list(TRAJECTORIES),
                "payloads_kg": list(cfg.eval_payloads),
            },
            executor=ex,
            progress=progress,
            **common,
        )
        log(f"trajectory dataset: {trajs.n_samples} samples, {trajs.n_failed} failed, {st3.solved_samples} solved now")
    stats = (st1, st2, st3)
    return _Datasets(
        train,
        holdout,
        trajs,
        fe_seconds=sum((st.wall_seconds for st in stats), 0.0),
        fe_solved=sum(st.solved_samples for st in stats),
    )


def _evaluate(
    levels: dict[str, Any], data: _Datasets, traj_label: np.ndarray, payloads: tuple[float, ...]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Held-out rows per payload, and trajectory rows per trajectory and payload, of every level."""
    holdout, trajs = data.holdout, data.trajectories
    holdout_rows = []
    for m in payloads:
        sub = holdout.subset(np.isclose(holdout.payload, m))
        holdout_rows.append(_rows(_errors(levels, sub), sub.payload[sub.converged], {"payload": m}))
    traj_rows = []
    for name in TRAJECTORIES:
        for m in payloads:
            sub = trajs.subset((traj_label == name) & np.isclose(trajs.payload, m))
            key = {"trajectory": name, "payload": m}
            traj_rows.append(_rows(_errors(levels, sub), sub.payload[sub.converged], key))
    return holdout_rows, traj_rows


def write_outputs(result: CalibrationResult, out: str | Path, json_path: str | Path | None) -> dict[str, Any]:
    """calibration.json and calibration.png in `out` (and the JSON also at `json_path`)."""
    from validation.studies.calibration.figures import plot_calibration

    out = Path(out)
    payload = result.summary(figure=str(plot_calibration(result, out / "calibration.png"))).to_json()
    write_json(out / "calibration.json", payload)
    if json_path is not None:
        write_json(json_path, payload)
    return payload
