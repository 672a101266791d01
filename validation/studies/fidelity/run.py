"""Fidelity validation: how far each cheaper level is from the FE ground truth, and why (paper §3.2, Fig. 4).

Three measurements per trajectory x payload, all judged on the FE model:

- `forward`: the level's tip vs the FE tip for the same pressures and payload. The pressure sets are the PCC IK
  solutions of the trajectory's points, so every level is compared on the same realistic poses.
- `ik_open_loop` (the paper's IK row): the level's own bounded IK for each target, applied open loop on the FE model;
  the error is FE tip vs target. For PCC the two metrics coincide (its IK is exact on itself).
- the error budget: the PCC open-loop error with the FE model's effects switched on one at a time (none, payload,
  self-weight, self-weight + connector mass, all), so a researcher sees which effect costs how many millimetres.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, cast

import numpy as np

from fidelity_levels import FidelityLevel, PCCModel, StaticLevelName, level_inverse, make_level
from fidelity_levels.fem import FEModel, FESettings
from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError
from validation.paper import IK_MAE_MM, PAYLOADS_KG, TRAJECTORY_POINTS
from validation.studies.evaluation.registry import IK_OPEN_LOOP
from validation.trajectories import ResolvedTrajectory, resolve_trajectories
from validation.units import GRAM, to_g, to_mm

LEVELS = ("pcc", "reduced")
"""Levels that `softarm validate` compares with the FE ground truth."""

BUDGET_EFFECTS: dict[str, dict[str, bool]] = {
    "none": {"gravity": False, "payload": False, "connector": False},
    "payload": {"gravity": False, "payload": True, "connector": False},
    "self_weight": {"gravity": True, "payload": False, "connector": False},
    "self_weight+connector": {"gravity": True, "payload": False, "connector": True},
    "self_weight+connector+payload": {"gravity": True, "payload": True, "connector": True},
}
"""FE switches of each error-budget row (the last is the full ground truth)."""

PAPER_IK_MAE_MM = IK_MAE_MM
"""The paper's inverse-kinematics rows of Table 1 [mm] (`validation.paper.IK_MAE_MM`), beside ours in figures."""


@dataclass(frozen=True)
class ValidationConfig:
    """What `run_validation` computes."""

    trajectories: tuple[str, ...] = ("circle", "viviani")
    payloads: tuple[float, ...] = PAYLOADS_KG  # [kg] paper §3.2: 0-300 g
    budget: bool = True  # compute the error budget (PCC only)
    points: int = TRAJECTORY_POINTS  # [-] points per built-in trajectory (paper: 50; a target file's rows as they are)
    fe_settings: FESettings = field(default_factory=FESettings)

    def __post_init__(self) -> None:
        _ = self.resolved  # every trajectory checked (each target file read) on construction, and kept
        for m in self.payloads:
            if not (np.isfinite(m) and 0.0 <= m <= self.fe_settings.max_payload):
                raise SoftarmInputError(
                    f"payload {to_g(m):g} g is outside [0, {to_g(self.fe_settings.max_payload):g}] g"
                )
        if not self.trajectories or not self.payloads:
            raise SoftarmInputError("at least one trajectory and one payload are needed")

    @cached_property
    def resolved(self) -> dict[str, ResolvedTrajectory]:
        """Each trajectory resolved once, at `points` points (a target file read once): name -> record."""
        return resolve_trajectories(self.trajectories, self.points)


@dataclass(frozen=True)
class ErrorRow:
    """One row of the validation table."""

    level: str
    trajectory: str
    payload_g: float
    metric: str  # "forward", or the open-loop IK of the level (the registry name IK_OPEN_LOOP)
    mae_mm: float
    max_mm: float
    n: int  # [-] points that entered the statistics (FE solves that converged)
    failed: int = 0  # [-] points whose FE solve did not converge (excluded from mae/max, never hidden)


@dataclass(frozen=True)
class BudgetRow:
    """One row of the PCC error budget."""

    trajectory: str
    payload_g: float
    effects: str
    mae_mm: float


@dataclass
class ValidationReport:
    """Everything `run_validation` measured, plus the per-point data the figures need."""

    spec_hash: str
    rows: list[ErrorRow]
    budget: list[BudgetRow]
    points: dict[tuple[str, str, float], dict[str, np.ndarray]] = field(default_factory=dict)
    """(level, trajectory, payload [kg]) -> {"targets", "pressures", "fe_tip", "level_tip"} arrays (n, 3)/(n, 6)."""

    def to_dict(self) -> dict[str, Any]:
        return {
            "spec_hash": self.spec_hash,
            "rows": [dataclasses.asdict(r) for r in self.rows],
            "budget": [dataclasses.asdict(b) for b in self.budget],
        }

    @staticmethod
    def from_dict(data: dict[str, Any]) -> ValidationReport:
        """The report back from `to_dict` (without the per-point data, which the JSON does not keep)."""
        return ValidationReport(
            spec_hash=data["spec_hash"],
            rows=[ErrorRow(**r) for r in data["rows"]],
            budget=[BudgetRow(**b) for b in data["budget"]],
        )

    def row(self, level: str, trajectory: str, payload_g: float, metric: str) -> ErrorRow:
        for r in self.rows:
            if (r.level, r.trajectory, r.metric) == (level, trajectory, metric) and abs(r.payload_g - payload_g) < 1e-9:
                return r
        raise KeyError((level, trajectory, payload_g, metric))


def make_levels(names: Iterable[str], spec: ArmSpec, reduced_artifact: str | Path | None = None) -> list[FidelityLevel]:
    """Instantiate validation levels by name (`LEVELS`, through `fidelity_levels.make_level`); a clear error lists the
    valid names."""
    for name in names:
        if name not in LEVELS:
            raise SoftarmInputError(f"unknown level '{name}'; valid levels: {', '.join(LEVELS)}")
    return [make_level(cast(StaticLevelName, name), spec, reduced_artifact) for name in names]  # checked above


def _errors(tips: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Euclidean errors (n,) [m]; NaN where a tip is NaN (a failed FE solve)."""
    return np.linalg.norm(tips - reference, axis=1)


def _row(level: str, traj: str, payload: float, metric: str, err: np.ndarray) -> ErrorRow:
    ok = np.isfinite(err)
    if not ok.any():
        return ErrorRow(level, traj, to_g(payload), metric, float("nan"), float("nan"), 0, int((~ok).sum()))
    e = to_mm(err[ok])
    return ErrorRow(
        level, traj, float(to_g(payload)), metric, float(e.mean()), float(e.max()), int(ok.sum()), int((~ok).sum())
    )


class _FECache:
    """FE solves memoised by (switches, payload, pressures), so no configuration is solved twice: the budget rows
    without payload are the same at every payload, and PCC's forward and open-loop rows share their solves."""

    def __init__(self, spec: ArmSpec, base: FESettings) -> None:
        self.spec, self.base = spec, base
        self.models: dict[tuple[bool, bool, bool], FEModel] = {}
        self.memo: dict[tuple[tuple[bool, bool, bool], float, bytes], np.ndarray] = {}
        self.solves = 0

    def tips(self, pressures: np.ndarray, mass: float, **switches: bool) -> np.ndarray:
        key = (switches.get("gravity", True), switches.get("payload", True), switches.get("connector", True))
        m = mass if key[1] else 0.0  # without the payload switch the payload value changes nothing
        memo_key = (key, m, np.ascontiguousarray(pressures, dtype=float).tobytes())
        if memo_key not in self.memo:
            if key not in self.models:
                settings = dataclasses.replace(self.base, gravity=key[0], payload=key[1], connector=key[2])
                self.models[key] = FEModel(self.spec, settings)
            res = self.models[key].solve_batch(pressures, np.full(len(pressures), m))
            self.solves += len(pressures)
            self.memo[memo_key] = res.tip  # NaN rows where the solve did not converge
        return self.memo[memo_key]


def run_validation(
    spec: ArmSpec,
    levels: Sequence[FidelityLevel],
    config: ValidationConfig = ValidationConfig(),
    progress: Callable[[str], None] | None = None,
) -> ValidationReport:
    """Forward and open-loop IK errors of `levels` against the FE model, and the PCC error budget.

    Args:
        spec: the arm (every level must model this arm).
        levels: fidelity levels to validate (each must offer an IK: `inverse` or `tip_position_torch`).
        config: trajectories, payloads, budget switch and FE settings.
        progress: called with a short message before each trajectory x payload block.
    """
    for lvl in levels:
        if lvl.spec.spec_hash != spec.spec_hash:
            raise SoftarmInputError(
                f"level '{lvl.name}' models arm {lvl.spec.spec_hash}, not the arm in use {spec.spec_hash}"
            )
    fe = _FECache(spec, config.fe_settings)
    # the level named "pcc" is a PCCModel (`make_level`); the protocol alone does not say it has `inverse`
    pcc = cast(PCCModel, next((lvl for lvl in levels if lvl.name == "pcc"), None) or PCCModel(spec))
    rows: list[ErrorRow] = []
    budget: list[BudgetRow] = []
    points: dict[tuple[str, str, float], dict[str, np.ndarray]] = {}
    for traj in config.trajectories:
        targets = config.resolved[traj].points
        n = len(targets)
        pcc_ik = pcc.inverse(targets, np.zeros(n))
        if not pcc_ik.success.all():
            raise SoftarmInputError(
                f"{(~pcc_ik.success).sum()} points of '{traj}' are outside the PCC workspace of this arm"
            )
        for m in config.payloads:
            if progress:
                progress(f"{traj}, {to_g(m):g} g")
            fe_at_pcc_ik = fe.tips(pcc_ik.pressures, m)
            for lvl in levels:
                mm = np.full(n, m)
                level_tip = lvl.tip_position(pcc_ik.pressures, mm)
                rows.append(_row(lvl.name, traj, m, "forward", _errors(level_tip, fe_at_pcc_ik)))
                if lvl is pcc:
                    ik = pcc_ik
                else:
                    ik = level_inverse(lvl, targets, mm)
                fe_tip = fe.tips(ik.pressures, m)
                rows.append(_row(lvl.name, traj, m, IK_OPEN_LOOP, _errors(fe_tip, targets)))
                points[(lvl.name, traj, m)] = {
                    "targets": targets,
                    "pressures": ik.pressures,
                    "fe_tip": fe_tip,
                    "level_tip": ik.tip,
                }
            if config.budget:
                for effects, switches in BUDGET_EFFECTS.items():
                    err = _errors(fe.tips(pcc_ik.pressures, m, **switches), targets)
                    budget.append(BudgetRow(traj, float(to_g(m)), effects, float(to_mm(np.nanmean(err)))))
    return ValidationReport(spec_hash=spec.spec_hash, rows=rows, budget=budget, points=points)


def payloads_from_grams(grams: Iterable[float]) -> tuple[float, ...]:
    """CLI payload list [g] -> config payloads [kg]."""
    return tuple(float(g) * GRAM for g in grams)
