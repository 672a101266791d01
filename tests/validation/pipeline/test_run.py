"""The whole pipeline, for real: FE verification, FE sweeps, reduced-model fit, validation, rsl-rl PPO for RRL and RL,
evaluation on the reduced and FE plants, the arm in time (calibration, tuning, evaluation, the ladder, efficiency),
report.

The default run takes the static study and the evaluation in time at a smoke size (a few FE solves and PPO
iterations, short rollouts on the FE in time; about a minute) and reruns it; the slow tests run the `--quick` size
once (every stage, about 10 minutes on 2 cores): the README's numbers must already hold there, and every table, cell,
figure and report section of the study in time is checked on it."""

import dataclasses
import json

import pytest

from controllers.tuning import TUNING_FILE
from validation.paper import PAYLOADS_G, TARGET_REDUCED_HOLDOUT_MM
from validation.pipeline import Pipeline, PipelineConfig
from validation.pipeline.results import PipelineSummary
from validation.studies.evaluation.registry import (
    CONTROLLER_NAMES,
    CONTROLLERS,
    MODEL_BASED,
    RRL_FF_INTEGRAL,
    RRL_FF_REDUCED,
)

# rewritten by every run, reused or not: the summary, the report and the two figures drawn from the summary
_PER_RUN = {"summary.json", "report.md", "figures/fig8_learning_curves.png", "figures/sim_to_sim_gap.png"}
# the stages of a run without the arm in time's ladder (`PipelineConfig.ladder` off)
_STATIC_STAGES = {"verify", "calibrate", "validate", "train rrl-s0", "train rl-s0", "evaluate", "evaluate_time"}


def _stage_files(out):
    """{relative path: (mtime [ns], size [B])} of everything the stages wrote."""
    files = {str(p.relative_to(out)): p.stat() for p in out.rglob("*") if p.is_file()}
    return {k: (s.st_mtime_ns, s.st_size) for k, s in files.items() if k not in _PER_RUN}


def _rerun_recomputes_nothing(out, config, first, stages):
    """Run `config` again in `out`: every stage in `stages` is reused, no stage file rewritten, the same summary."""
    before = _stage_files(out)
    again = Pipeline(out, config=config, log=lambda _s: None).execute()
    assert set(again.reused_stages) == stages
    # a stage that recomputed would have rewritten its JSON, datasets, checkpoints or figures (atomic renames)
    assert _stage_files(out) == before
    # what the resumed run read back is what the first run computed
    fresh, resumed = first.to_json(), again.to_json()
    for per_run in ("wall_s", "reused_stages"):
        fresh.pop(per_run), resumed.pop(per_run)
    assert json.loads(json.dumps(resumed)) == json.loads(json.dumps(fresh))
    assert PipelineSummary.from_json(again.to_json()) == again


SMOKE = dataclasses.replace(
    PipelineConfig.quick_config(),
    rrl_steps=3_000,
    rl_steps=3_000,
    calibration_samples=48,
    holdout_pressure_sets=4,
    anchor_every=25,
    reduced_steps=100,
    fe_checkpoints=1,
    fe_eval_targets_per_payload=1,
    points=3,
    time_points=1,
    time_budget=0.5,
    time_payloads=(0.2,),
    time_laps=(("circle", 1.0), ("viviani", 1.0)),
    ladder=False,
    num_envs=64,
    train_eval_targets=4,
)
"""The static study and the evaluation in time at the smallest size that still exercises them (a few PPO iterations
per prior, 1 s rollouts on the FE in time); without the ladder, so without the calibration in time and the
model-based controllers that plan on it (the quick run below has them)."""


def test_the_static_study_and_the_evaluation_in_time_end_to_end_at_a_smoke_size(tmp_path):
    out = tmp_path / "smoke"
    summary = Pipeline(out, config=SMOKE, log=lambda _s: None).execute()
    assert summary.verify_passed is True
    assert json.loads((out / "summary.json").read_text()) == json.loads(json.dumps(summary.to_json()))
    combos = {(r.trajectory, r.payload_g, r.controller, r.plant) for r in summary.table1}
    assert len(combos) == len(summary.table1) == 2 * 4 * 4 * 2  # trajectories x payloads x controllers x plants
    # in time: the controllers that need no calibration in time, and the two policies, on both plants and tasks
    rows = summary.time_evaluation["rows"]
    plain = {c for c in CONTROLLER_NAMES if not CONTROLLERS[c].needs}
    assert {"ik_open_loop", "rrl", "rl"} <= plain
    assert {(r["controller"], r["plant"], r["task"]) for r in rows} == {
        (c, p, t) for c in plain for p in ("fem_static", "fem_time") for t in ("points", "moving")
    }
    assert all(r["mae_mm"] > 0 for r in rows) and summary.ladder == [] and summary.calibration_time == {}
    assert (out / "figures" / "time_tracking.png").read_bytes()[:4] == b"\x89PNG"
    _rerun_recomputes_nothing(out, SMOKE, summary, _STATIC_STAGES)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pipeline")
    summary = Pipeline(out, config=PipelineConfig.quick_config(), log=lambda _s: None).execute()
    return out, summary


@pytest.mark.slow
def test_quick_pipeline_meets_the_readme_claims(quick_run):
    _, summary = quick_run
    assert summary.verify_passed is True
    # the README's claim for the reduced model, here at the quick size: below 1 mm held-out MAE against FE
    assert summary.calibration_holdout_mae_mm < TARGET_REDUCED_HOLDOUT_MM
    # on the ground truth, RRL (60k steps here) at least halves the error of the IK prior it starts from
    mae = {(r.trajectory, r.payload_g, r.controller, r.plant): r.mae_mm for r in summary.table1}
    for traj in ("circle", "viviani"):
        for g in PAYLOADS_G:
            assert mae[(traj, g, "rrl", "fem")] < 0.5 * mae[(traj, g, "ik_open_loop", "fem")], (traj, g)


@pytest.mark.slow
def test_the_quick_run_writes_every_table_and_figure(quick_run):
    out, summary = quick_run
    assert summary.verify_passed is True
    assert json.loads((out / "summary.json").read_text()) == json.loads(json.dumps(summary.to_json()))
    combos = {(r.trajectory, r.payload_g, r.controller, r.plant) for r in summary.table1}
    assert len(combos) == len(summary.table1) == 2 * 4 * 4 * 2  # trajectories x payloads x controllers x plants
    assert {r.payload_g for r in summary.table1} == set(PAYLOADS_G)
    # the gap is reported for both policies, at every trajectory and payload
    assert {(g.policy, g.trajectory, g.payload_g) for g in summary.gap} == {
        (p, t, g) for p in ("rl", "rrl") for t in ("circle", "viviani") for g in PAYLOADS_G
    }
    assert [s.seed for s in summary.efficiency.rrl.seeds] == [s.seed for s in summary.efficiency.rl.seeds] == [0]
    for name in (
        "fig4_ik_mae_vs_payload",
        "fig6_tracking_viviani",
        "fig7_tracking_circle",
        "fig8_learning_curves",
        "sim_to_sim_gap",
        "mesh_convergence",
        "time_tracking",
        "time_convergence",
    ):
        assert (out / "figures" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    # the evaluation in time: every controller on both plants, on both tasks
    rows = summary.time_evaluation["rows"]
    # (the residuals on a model-based prior are the ladder's: they train on the calibration in time)
    main = [c for c in CONTROLLER_NAMES if c not in (RRL_FF_REDUCED, RRL_FF_INTEGRAL)]
    assert {(r["controller"], r["plant"], r["task"]) for r in rows} == {
        (c, p, t) for c in main for p in ("fem_static", "fem_time") for t in ("points", "moving")
    }
    # the model-based controllers planned on the pipeline's own calibration, and the best one and RRL are animated
    assert (out / "calibrate" / TUNING_FILE).is_file()
    best = {f.name for f in (out / "figures").glob("animation_*.gif")}
    assert "animation_rrl.gif" in best and len(best) == 2, best


@pytest.mark.slow
def test_the_ladder_has_every_training_level_on_both_plants_and_the_gap_in_time(quick_run):
    _, summary = quick_run
    keys = {"train_level", "randomised", "policy", "prior", "observation", "eval_plant", "trajectory", "payload_g",
            "mae_mm"}  # fmt: skip
    assert all(set(r) == keys for r in summary.ladder)
    cells = {(r["train_level"], r["randomised"], r["policy"], r["eval_plant"]) for r in summary.ladder}
    trained = {("pcc", False), ("reduced", False), ("reduced_time", False), ("reduced_time", True)}
    timed = {("reduced_time", False), ("reduced_time", True)}  # with RRL on the model-based prior too
    plants = ("fem_static", "fem_time")
    assert cells == {(lv, rand, p, e) for lv, rand in trained for p in ("rrl", "rl") for e in plants} | {
        (None, False, p, e) for p in MODEL_BASED for e in plants
    } | {(lv, rand, RRL_FF_INTEGRAL, e) for lv, rand in timed for e in plants}
    # each row says what its policy was added to and what it observed
    how = {(r["train_level"], r["policy"], r["prior"], r["observation"]) for r in summary.ladder}
    assert ("reduced", "rrl", "pcc_ik", "paper") in how and ("reduced_time", "rl", "none", "preview") in how
    assert ("reduced_time", RRL_FF_INTEGRAL, "ff_integral", "preview") in how
    assert all((r["prior"] is None) == (r["train_level"] is None) for r in summary.ladder)
    payloads = {round(1e3 * m, 6) for m in PipelineConfig.quick_config().time_payloads}  # [g]
    assert {round(r["payload_g"], 6) for r in summary.ladder} == payloads and all(
        r["mae_mm"] > 0 for r in summary.ladder
    )
    # a gap for every trained policy, trajectory and payload; it is its fem_time cell minus its own level's MAE
    gaps = {
        (g["policy"], g["train_level"], g["randomised"], g["trajectory"], g["payload_g"]) for g in summary.gap_time_mm
    }
    tracks = [(t, g) for t in ("circle", "viviani") for g in sorted({r["payload_g"] for r in summary.ladder})]
    assert gaps == {(p, lv, rand, *tg) for lv, rand in trained for p in ("rrl", "rl") for tg in tracks} | {
        (RRL_FF_INTEGRAL, lv, rand, *tg) for lv, rand in timed for tg in tracks
    }
    cell = ("policy", "train_level", "randomised", "trajectory", "payload_g")
    fem_time = {tuple(r[k] for k in cell): r["mae_mm"] for r in summary.ladder if r["eval_plant"] == "fem_time"}
    for g in summary.gap_time_mm:
        assert g["gap_mm"] == pytest.approx(fem_time[tuple(g[k] for k in cell)] - g["train_mae_mm"])
    eff = summary.efficiency_time
    assert {f"{n}_steps_to_{k}" for n in ("rrl", "rl", RRL_FF_INTEGRAL) for k in ("5mm", "2mm")} <= set(eff)
    for name in ("rrl", "rl", RRL_FF_INTEGRAL):
        for k in ("5mm", "2mm"):
            interval = eff[f"{name}_steps_to_{k}"]
            assert interval is None or 0 <= interval[0] <= interval[1] <= eff["budgets"][name]
        assert eff["runs"][name]["evaluated"], "no checkpoint was simulated on the FE in time"
    assert summary.calibration_time["fe_transients"] > 0 and "heldout_mae_mm" in summary.calibration_time
    # the model scored as a model: a row per held-out transient, the horizon, modes and cause tables, the targets
    score = summary.calibration_time["score"]
    assert {r["kind"] for r in score["heldout"]} <= {"step", "ramp"} and len(score["heldout"]) == 4  # 1 x 4 g
    assert [h["horizon_s"] for h in score["horizon"]] == [0.5, 1.0, 2.0, 5.0]
    assert len(score["modes"]) == 4 and all(m["fe_hz"] > 0 and m["fe_zeta"] > 0 for m in score["modes"])
    causes = {c["cause"].split(" (")[0]: c for c in score["causes"]}
    assert causes["actuation and creep"]["part_error"] < 1e-6  # the torch ports equal the FE plant's models
    assert set(summary.calibration_time["targets"]) == {
        "heldout_mae_mm", "heldout_max_mm", "first_mode_hz_error_pct", "first_mode_zeta_error_pct"}  # fmt: skip


@pytest.mark.slow
def test_report_opens_with_the_headline_and_keeps_verification_for_the_appendix(quick_run):
    out, summary = quick_run
    report = (out / "report.md").read_text()
    sections = [line for line in report.splitlines() if line.startswith("## ")]
    assert sections[0] == "## Headline"
    assert sections[1] == "## The fidelity ladder of training (headline table)"
    assert sections[2].startswith("## 1. The fidelity ladder and Table 1")
    assert sections[3].startswith("## 2. Sim-to-sim gap")
    ladder = report.split("## The fidelity ladder of training")[1].split("## 1.")[0]
    for level in ("PCC (static)", "reduced (static)", "reduced in time", "reduced in time, randomised"):
        assert f"| {level} | rrl |" in ladder and f"| {level} | rl |" in ladder
    for level in ("reduced in time", "reduced in time, randomised"):
        assert f"| {level} | {RRL_FF_INTEGRAL} | ff_integral / preview |" in ladder
    assert "RRL in time on the model-based prior ff_integral, on the FE in time" in ladder
    assert "RRL trained in time, on the FE in time" in ladder and "RRL reaches 5 mm on the FE in time" in ladder
    assert sections[-1] == "## Appendix A. Verification cases"
    headline = report.split("## 1.")[0]
    assert f"{summary.calibration_holdout_mae_mm:.3f} mm" in headline and "FE verification: passed" in headline
    # no verification row before the appendix
    assert "| mattiasson_" not in report.split("## Appendix A")[0]


@pytest.mark.slow
def test_rerun_reuses_every_finished_stage_and_recomputes_nothing(quick_run):
    out, first = quick_run
    _rerun_recomputes_nothing(
        out,
        PipelineConfig.quick_config(),
        first,
        {
            *_STATIC_STAGES,
            "calibrate_time",
            "tune",
            *(f"train {p}-{v}-s0" for p in ("rrl", "rl") for v in ("pcc", "time", "time-rand")),
            *(f"train {RRL_FF_INTEGRAL}-{v}-s0" for v in ("time", "time-rand")),
            *(f"ladder {v}" for v in ("reduced", "pcc", "time", "time_rand", "time_prior", "time_prior_rand")),
            "efficiency_time",
        },
    )
