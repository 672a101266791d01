"""Tests for `validation.studies.calibration.static` and `softarm calibrate`."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from fidelity_levels.reduced import ReducedConfig, ReducedModel
from softarm_fem.kinematics import tip_position
from softarm_fem.spec import default_arm
from validation.paper import TARGET_REDUCED_HOLDOUT_MM
from validation.studies.calibration.static import CalibrationConfig, run_calibration, write_outputs

SPEC = default_arm()


class _SagPlant:
    """Unit-test stand-in for the FE model: PCC plus an analytic payload/self-weight sag, failing at one corner."""

    def solve_batch(self, pressures, payload):
        tip = tip_position(pressures, SPEC)
        lateral = np.linalg.norm(tip[:, :2], axis=1)  # [m]
        sag = (0.4 + payload)[:, None] * lateral[:, None] * np.array([0.0, 0.0, -0.5])  # [m]
        tip = tip + sag
        failed = (pressures[:, 3] > 196e3) & (payload > 0.3)
        return SimpleNamespace(
            tip=tip, converged=~failed, iterations=np.full(len(tip), 4), residual=np.where(failed, 1e-1, 1e-12)
        )


def _sag_factory(spec, settings):
    return _SagPlant()


TINY = CalibrationConfig(
    samples=256,
    n_per_anchor=1,
    anchor_every=10,
    trajectory_every=10,
    holdout_pressure_sets=16,
    chunk_size=64,
    reduced=ReducedConfig(steps=400, physics_fit_samples=200, hidden=(32, 32)),
)


def test_calibration_workflow_writes_the_contract(tmp_path):
    result = run_calibration(tmp_path / "cal", SPEC, TINY, workers=1, plant_factory=_sag_factory, log=lambda *_: None)
    payload = write_outputs(result, tmp_path / "cal", tmp_path / "c.json")
    on_disk = json.loads((tmp_path / "c.json").read_text())
    assert on_disk == json.loads(json.dumps(payload))
    for key in ("artifact", "samples", "failed_samples", "holdout", "pcc_holdout_mae_mm", "fit_seconds", "fe_seconds"):
        assert key in on_disk
    assert on_disk["samples"] == 256
    assert [r["payload_g"] for r in on_disk["holdout"]] == [0.0, 100.0, 200.0, 300.0]
    assert all(set(r) >= {"payload_g", "mae_mm", "max_mm"} for r in on_disk["holdout"])
    assert on_disk["failed_by_dataset"]["train"] > 0  # the corner failure is exercised and counted
    assert on_disk["failed_samples"] == sum(on_disk["failed_by_dataset"].values())
    figure = tmp_path / "cal" / "calibration.png"
    assert on_disk["figure"] == str(figure) and figure.read_bytes()[:4] == b"\x89PNG"
    # the stand-in plant sags PCC's tip by 0.5 (0.4 kg + m) |lateral offset|, and the holdout design solves the same
    # pressure sets at every payload (none fails at <= 300 g): PCC's held-out error / (0.4 kg + m) is one constant.
    # Rows mixed up between payloads, or a payload off by a unit, break the proportion
    per_kg = [r["pcc_mae_mm"] / (0.4 + r["payload_g"] * 1e-3) for r in on_disk["holdout"]]
    assert all(r["n"] == TINY.holdout_pressure_sets for r in on_disk["holdout"])
    assert np.allclose(per_kg, per_kg[0], rtol=1e-9), per_kg
    # the artifact loads for this arm and reproduces the evaluated numbers
    model = ReducedModel.load(on_disk["artifact"], SPEC)
    meta = model.metadata
    assert len(meta["dataset_manifest_hash"]) == 16 and meta["holdout"] == result.holdout
    assert meta["spec_hash"] == SPEC.spec_hash
    # rerunning reuses every dataset: no FE time is spent
    again = run_calibration(tmp_path / "cal", SPEC, TINY, workers=1, plant_factory=_sag_factory, log=lambda *_: None)
    assert again.fe_solved_samples == 0
    assert again.to_json()["holdout"] == on_disk["holdout"]


def test_calibrate_command_end_to_end_on_the_fe_model(tmp_path):
    """`softarm calibrate` with real Exudyn solves, shrunk to seconds."""
    pytest.importorskip("exudyn")
    from validation.cli import main

    out, js = tmp_path / "cal", tmp_path / "c.json"
    argv = ["calibrate", "--samples", "48", "--holdout", "3", "--anchor-every", "25", "--trajectory-every", "25"]
    argv += ["--steps", "100", "--workers", "2", "--out", str(out), "--json", str(js), "--no-progress"]
    assert main(argv) == 0
    result = json.loads(js.read_text())
    assert result["samples"] == 48 and result["failed_samples"] == 0
    assert result["pcc_holdout_mae_mm"] > 10.0  # gravity matters on this arm
    pooled = np.mean([r["mae_mm"] for r in result["holdout"]])
    assert pooled < result["pcc_holdout_mae_mm"] / 10
    assert ReducedModel.load(result["artifact"], SPEC).spec == SPEC


def test_calibrate_refuses_bad_flags(tmp_path, capsys):
    from validation.cli import main

    assert main(["calibrate", "--samples", "4", "--out", str(tmp_path)]) == 2
    assert "--samples 4" in capsys.readouterr().err


@pytest.mark.slow
def test_default_calibration_meets_the_target(tmp_path):
    """The default `softarm calibrate` (minutes): below 1 mm held-out MAE at every payload (the README's claim), and
    the saved artifact carries the numbers that were reported."""
    result = run_calibration(tmp_path / "cal", SPEC, log=lambda *_: None)
    rows = result.to_json()
    for r in rows["holdout"]:
        assert r["mae_mm"] < TARGET_REDUCED_HOLDOUT_MM, r
    assert rows["reduced_holdout_mae_mm"] < TARGET_REDUCED_HOLDOUT_MM
    assert ReducedModel.load(result.artifact, SPEC).metadata["holdout"] == result.holdout
