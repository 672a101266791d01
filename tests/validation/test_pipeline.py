"""The whole pipeline, for real, at its --quick size (about 2 minutes on 2 cores): FE verification, FE sweeps,
reduced-model fit, validation, rsl-rl PPO for RRL and RL, evaluation on the reduced and FE plants, report."""

import json

import pytest

from validation.pipeline import Pipeline, PipelineConfig


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pipeline")
    summary = Pipeline(out, config=PipelineConfig.quick_config(), log=lambda _s: None).run()
    return out, summary


def test_quick_pipeline_end_to_end(quick_run):
    out, summary = quick_run
    assert summary["verify_passed"] is True
    assert set(summary) >= {"table1", "gap_mm", "efficiency", "verify_passed", "calibration_holdout_mae_mm"}
    assert json.loads((out / "summary.json").read_text())["table1"] == summary["table1"]
    rows = summary["table1"]
    combos = {(r["trajectory"], r["payload_g"], r["controller"], r["plant"]) for r in rows}
    assert len(combos) == len(rows) == 2 * 4 * 4 * 2  # trajectories x payloads x controllers x plants
    # the reduced model is calibrated on FE: its held-out error is far below the PCC model's tens of millimetres
    assert summary["calibration_holdout_mae_mm"] < 1.0
    # every trained policy starts where its prior puts it, and the gap is reported for both policies
    assert {g["policy"] for g in summary["gap_mm"]} == {"rl", "rrl"}
    assert set(summary["efficiency"]) >= {"rrl", "rl", "steps_ratio_5mm"}
    report = (out / "report.md").read_text()
    assert "## 4. Table 1" in report and "## 7. Targets" in report
    for name in (
        "fig4_ik_mae_vs_payload",
        "fig6_tracking_viviani",
        "fig7_tracking_circle",
        "fig8_learning_curves",
        "sim_to_sim_gap",
        "mesh_convergence",
    ):
        assert (out / "figures" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"


def test_rerun_reuses_every_finished_stage(quick_run):
    out, first = quick_run
    again = Pipeline(out, config=PipelineConfig.quick_config(), log=lambda _s: None).run()
    assert set(again["reused_stages"]) == {"verify", "calibrate", "validate", "train rrl-s0", "train rl-s0", "evaluate"}
    assert again["table1"] == first["table1"]
    assert again["wall_s"] < first["wall_s"] / 5
