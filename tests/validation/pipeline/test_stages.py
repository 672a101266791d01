"""The pipeline's parts without running a study: the training-variant registry, the stage cache, and stages that
read only the context they are given (the FE, calibration and training are stubbed or not reached)."""

from __future__ import annotations

import dataclasses
import json

import pytest

from controllers.tuning import RateTuning, Tuning
from softarm_fem import default_arm
from softarm_fem.errors import SoftarmInputError
from validation.pipeline import Pipeline, PipelineConfig, PipelineContext
from validation.pipeline.cache import cached_stage, stage_hash, with_key
from validation.pipeline.stages_in_time import (
    ladder_stage,
    model_score_config,
    time_evaluation_config,
    time_fit_config,
)
from validation.pipeline.stages_static import verify_stage
from validation.pipeline.variants import (
    LADDER_VARIANTS,
    PCC,
    REDUCED,
    TIME,
    TIME_PRIOR,
    TIME_PRIOR_RAND,
    TIME_RAND,
    VARIANT_NAMES,
    VARIANTS,
    run_name,
    train_config,
    variant_named,
)
from validation.studies.evaluation.in_time.episodes import plant_effects
from validation.studies.evaluation.policies import policy_name
from validation.studies.evaluation.registry import LEARNED, MODEL_BASED, RL, RRL, check_controllers
from validation.studies.training_in_time.ladder import EVAL_PLANTS, TRAIN_LEVELS
from validation.studies.verification.report import VerificationReport

# the policy directories a pipeline run writes (docs and earlier runs' folders use these names)
DOCUMENTED_RUN_NAMES = {
    ("ik", "reduced"): "rrl-s{seed}",
    ("ik", "pcc"): "rrl-pcc-s{seed}",
    ("ik", "time"): "rrl-time-s{seed}",
    ("ik", "time_rand"): "rrl-time-rand-s{seed}",
    ("none", "reduced"): "rl-s{seed}",
    ("none", "pcc"): "rl-pcc-s{seed}",
    ("none", "time"): "rl-time-s{seed}",
    ("none", "time_rand"): "rl-time-rand-s{seed}",
    ("ff_integral", "time_prior"): "rrl_ff_integral-time-s{seed}",
    ("ff_integral", "time_prior_rand"): "rrl_ff_integral-time-rand-s{seed}",
}
# every budget field of PipelineConfig at a distinct value, so that a variant reading the wrong one is caught
BUDGETS = PipelineConfig(
    rrl_steps=11_000, rl_steps=13_000, pcc_rrl_steps=17_000, pcc_rl_steps=19_000, time_rrl_steps=23_000,
    time_rl_steps=29_000,
)  # fmt: skip
EXPECTED_BUDGET = {
    ("reduced", "ik"): 11_000,
    ("reduced", "none"): 13_000,
    ("pcc", "ik"): 17_000,
    ("pcc", "none"): 19_000,
    ("time", "ik"): 23_000,
    ("time", "none"): 29_000,
    ("time_rand", "ik"): 23_000,
    ("time_rand", "none"): 29_000,
    ("time_prior", "ff_integral"): 23_000,
    ("time_prior_rand", "ff_integral"): 23_000,
}
RUNS = [(v, p) for v in VARIANTS for p in v.priors]
"""Every run of the ladder: each variant with each of its priors."""
RATE = RateTuning(
    control_hz=10.0, lead=0.12, first_mode_hz=1.08, filter_length=9, integral_gain_limit=4.28, integral_gain=2.14,
    jacobian_gain_limit=0.043, jacobian_gain=0.022, gain_margin=2.0, phase_margin_deg=39.0, mpc_horizon=1.0,
)  # fmt: skip
TUNING = Tuning(rates=(RATE,), model="cal/reduced_time", model_digest="0" * 64, poses=1, procedure="a test")


# ------------------------------------------------------------------------------------------- the variant registry
@pytest.mark.parametrize("seed", [0, 2])
def test_every_variant_names_its_runs_as_documented(seed):
    names = {(prior, v.name): run_name(prior, seed, v) for v, prior in RUNS}
    assert names == {k: n.format(seed=seed) for k, n in DOCUMENTED_RUN_NAMES.items()}
    assert len(set(names.values())) == len(names)  # no two runs share a policy directory
    assert run_name("ik", seed) == f"rrl-s{seed}"  # the paper's variant by default


def test_the_registry_holds_the_four_variants_once_each_with_their_levels():
    assert VARIANT_NAMES == ("reduced", "pcc", "time", "time_rand", "time_prior", "time_prior_rand")
    assert VARIANTS == (REDUCED, PCC, TIME, TIME_RAND, TIME_PRIOR, TIME_PRIOR_RAND)
    assert {v.name: v.level for v in VARIANTS} == {
        "reduced": "reduced",
        "pcc": "pcc",
        "time": "reduced_time",
        "time_rand": "reduced_time",
        "time_prior": "reduced_time",
        "time_prior_rand": "reduced_time",
    }
    assert {v.level for v in VARIANTS} <= set(TRAIN_LEVELS)
    assert all(v.in_time == (v.level == "reduced_time") for v in VARIANTS)
    assert [v.name for v in VARIANTS if v.randomised] == ["time_rand", "time_prior_rand"]
    assert [v.name for v in VARIANTS if not v.from_artifact] == ["pcc"]  # PCC is built from the arm alone
    assert [v.name for v in VARIANTS if v.main] == ["reduced"]
    assert LADDER_VARIANTS == (PCC, TIME, TIME_RAND, TIME_PRIOR, TIME_PRIOR_RAND)
    # the variants in time observe the reference ahead; the static ones the paper's 13 values
    assert {v.name: v.observation for v in VARIANTS if v.in_time} == dict.fromkeys(VARIANT_NAMES[2:], "preview")
    assert all(v.observation == "paper" for v in VARIANTS if not v.in_time)
    assert [v.name for v in VARIANTS if v.model_based_prior] == ["time_prior", "time_prior_rand"]
    assert all(variant_named(v.name) is v for v in VARIANTS)


def test_ladder_controllers_are_registered_and_only_the_papers_variant_carries_the_baselines():
    for v in VARIANTS:
        assert check_controllers(v.controllers) == v.controllers
        # its learned controllers are the policies of its priors
        assert {c for c in v.controllers if c in LEARNED} == {policy_name(p) for p in v.priors}
        assert bool(set(MODEL_BASED) & set(v.controllers)) == v.main


@pytest.mark.parametrize(("variant", "prior"), RUNS, ids=[f"{v.name}-{p}" for v, p in RUNS])
def test_budgets_come_from_the_config_fields_of_the_variant(variant, prior):
    assert variant.budget(BUDGETS, prior) == EXPECTED_BUDGET[(variant.name, prior)]
    spec = default_arm()
    cfg = train_config(BUDGETS, spec, prior, 3, variant, TUNING)
    assert cfg.total_env_steps == EXPECTED_BUDGET[(variant.name, prior)]
    assert (cfg.env.prior, cfg.seed) == (prior, 3)
    # a variant in time trains at the arm's control period, and only the randomised one with randomisation
    assert cfg.env.control_period == (spec.control.period if variant.in_time else None)
    assert (cfg.env.randomisation is not None) == variant.randomised
    assert cfg.env.observation == variant.observation
    if variant.model_based_prior:  # its prior's lead, gain and filter length are the tuning's, at the arm's rate
        assert (cfg.env.prior_lead, cfg.env.prior_gain, cfg.env.prior_filter_length) == (0.12, 2.14, 9)
        with pytest.raises(SoftarmInputError, match="prior 'ff_integral' needs its gain and filter length"):
            train_config(BUDGETS, spec, prior, 3, variant)


def test_an_unknown_variant_is_refused_in_one_line_naming_the_valid_ones():
    with pytest.raises(SoftarmInputError) as err:
        variant_named("reduced-time")
    message = str(err.value)
    assert "'reduced-time'" in message and "\n" not in message
    assert all(name in message for name in VARIANT_NAMES)


# ---------------------------------------------------------------------------------------------- the stage cache
def test_a_document_is_reused_with_its_key_and_refused_with_another(tmp_path):
    spec = default_arm()
    key = stage_hash(spec, "verify", True)
    other = stage_hash(spec, "verify", False)
    assert key != other and key == stage_hash(spec, "verify", True)
    path = tmp_path / "stage.json"
    assert cached_stage(path, key) is None  # nothing written yet
    path.write_text(json.dumps(with_key({"x": 1.5}, key)))
    assert cached_stage(path, key) == {"x": 1.5, "stage_key": key}
    assert cached_stage(path, other) is None
    path.write_text('{"x": 1.5, "stage_key": ')  # an interrupted write: recomputed, not a crash
    assert cached_stage(path, key) is None


class _StubVerification:
    """`run_verification` without the FE: records what it was asked, returns an empty passing report."""

    def __init__(self):
        self.calls = []

    def __call__(self, quick=False, spec=None, progress=None):
        self.calls.append((quick, spec.spec_hash))
        progress("stub case")
        return VerificationReport(
            cases=[], mesh_convergence=None, quick=quick, elapsed_s=0.25, spec_hash=spec.spec_hash
        )


@pytest.fixture
def stub_verification(monkeypatch):
    stub = _StubVerification()
    monkeypatch.setattr("validation.studies.verification.run_verification", stub)
    return stub


def test_the_verify_stage_computes_once_per_key_and_reuses_after(tmp_path, stub_verification):
    spec = default_arm()
    ctx = PipelineContext(tmp_path, spec, PipelineConfig(quick=True), log=lambda _s: None)
    first = verify_stage(ctx)
    assert stub_verification.calls == [(True, spec.spec_hash)] and ctx.reused == []
    again = verify_stage(ctx)  # same key: loaded, not recomputed
    assert stub_verification.calls == [(True, spec.spec_hash)] and ctx.reused == ["verify"]
    assert again.to_dict() == first.to_dict()
    full = PipelineContext(tmp_path, spec, PipelineConfig(quick=False), log=lambda _s: None)
    assert verify_stage(full).quick is False  # another key: recomputed, and the document replaced
    assert stub_verification.calls[-1] == (False, spec.spec_hash) and full.reused == []
    assert json.loads((tmp_path / "verify.json").read_text())["stage_key"] == stage_hash(spec, "verify", False)


def test_a_stage_reads_its_arm_folder_and_log_from_the_context_alone(tmp_path, stub_verification):
    spec = default_arm()
    other = dataclasses.replace(spec, tip_mass=spec.tip_mass + 0.05)
    lines_a, lines_b = [], []
    a = PipelineContext(tmp_path / "a", spec, PipelineConfig(quick=True), log=lines_a.append)
    b = PipelineContext(tmp_path / "b", other, PipelineConfig(quick=True), log=lines_b.append)
    verify_stage(a)
    verify_stage(b)  # another arm, another folder: nothing of a's is seen or touched
    assert stub_verification.calls == [(True, spec.spec_hash), (True, other.spec_hash)]
    assert [p.name for p in (tmp_path / "a").iterdir()] == ["verify.json"]
    assert json.loads((tmp_path / "b" / "verify.json").read_text())["spec_hash"] == other.spec_hash
    assert lines_a == lines_b == ["[verify] FE verification suite (quick) ...", "  stub case"]
    assert a.reused == b.reused == []


def test_the_pipeline_shares_one_reused_list_with_its_stages(tmp_path, stub_verification):
    pipeline = Pipeline(tmp_path, config=PipelineConfig(quick=True), log=lambda _s: None)
    verify_stage(pipeline.context)
    verify_stage(pipeline.context)
    assert pipeline.reused == ["verify"] and pipeline.context.figures == tmp_path / "figures"


def test_the_configs_in_time_come_from_the_pipeline_sizes_alone():
    sized = PipelineConfig(
        time_points=3, time_budget=1.5, time_payloads=(0.1,), time_laps=(("circle", 2.0), ("viviani", 3.0)),
        time_rates=(5.0,), time_effects_budget=False, time_transients=7, time_holdout_per_payload=2, time_eigen_poses=9,
        time_fit_iterations=4,
    )  # fmt: skip
    ev = time_evaluation_config(sized, default_arm())
    assert (ev.points, ev.budget, ev.payloads, ev.lap_times, ev.control_hz, ev.effects_budget) == (
        3, 1.5, (0.1,), (("circle", 2.0), ("viviani", 3.0)), (5.0,), False
    )  # fmt: skip
    fit = time_fit_config(sized)
    assert (fit.train.n, fit.holdout.n, fit.eigen_poses, fit.iterations) == (7, 2, 9, 4)
    # None: the defaults of `softarm evaluate --time` and `softarm calibrate --dynamics`
    from fidelity_levels.reduced_time import ReducedTimeFitConfig
    from validation.studies.evaluation.in_time.run import TimeEvaluationConfig

    assert time_evaluation_config(PipelineConfig(), default_arm()) == TimeEvaluationConfig()
    # the quick run: the arm's own control rate only (0.1 s period: 10 Hz), and no effects budget
    quick = time_evaluation_config(PipelineConfig.quick_config(), default_arm())
    assert (quick.control_hz, quick.effects_budget) == ((10.0,), False)
    assert time_fit_config(PipelineConfig()) == ReducedTimeFitConfig()
    # the model score: `softarm calibrate --in-time`'s by default, a small one in the quick run, or none
    from validation.studies.calibration.model_score import DEFAULT_SCORE

    assert model_score_config(PipelineConfig()) == DEFAULT_SCORE
    quick = model_score_config(PipelineConfig(quick=True))
    assert quick is not None and (quick.trajectories, quick.other_rates_hz, quick.mode_poses) == ((), (), 1)
    assert model_score_config(PipelineConfig(time_model_score=False)) is None


def _ladder_document(rate_hz, controllers, own_mae):
    """A ladder_<variant>.json: each controller's moving-target cell on both plants at `rate_hz`, and the trained
    policies' MAE on their own level."""
    rows = [
        {"task": "moving", "controller": c, "control_hz": rate_hz, "plant": plant,
         "effects": plant_effects(plant).label, "trajectory": "circle", "payload_g": 200.0,
         "mae_mm": 1.0 + i + (10.0 if plant == "fem_time" else 0.0)}
        for i, c in enumerate(controllers) for plant in EVAL_PLANTS
    ]  # fmt: skip
    own = [{"policy": p, "trajectory": "circle", "payload_g": 200.0, "mae_mm": m} for p, m in own_mae.items()]
    trained = {p: {"prior": f"prior of {p}", "observation": f"observation of {p}"} for p in own_mae}
    return {"rows": rows, "training_level_mae_mm": own, "policies": trained}


def test_the_ladder_rows_take_level_randomisation_and_rate_from_the_variant_and_the_contexts_arm(tmp_path):
    spec = default_arm()
    ctx = PipelineContext(tmp_path, spec, PipelineConfig(), log=lambda _s: None)
    rate = 1.0 / spec.control.period
    every = (*LEARNED, *MODEL_BASED)
    groups = {
        REDUCED: _ladder_document(rate, every, {RRL: 2.0, RL: 4.0}),
        TIME_RAND: _ladder_document(rate, every, {RRL: 3.0, RL: 5.0}),
    }
    rows, gaps = ladder_stage(ctx, groups)
    cells = {(r["train_level"], r["randomised"], r["policy"], r["eval_plant"]) for r in rows}
    assert len(rows) == len(cells) == (2 * len((RRL, RL)) + len(MODEL_BASED)) * len(EVAL_PLANTS)
    # the baselines only from the paper's variant (trained on nothing); TIME_RAND's rows are its RRL and RL only
    assert cells == {(lv, rand, p, e) for lv, rand in (("reduced", False), ("reduced_time", True))
                     for p in (RRL, RL) for e in EVAL_PLANTS} | {(None, False, p, e) for p in MODEL_BASED
                                                                 for e in EVAL_PLANTS}  # fmt: skip
    # each learned row says what its policy was trained with (the document's record); the model-based say nothing
    for r in rows:
        learned = r["train_level"] is not None
        assert (r["prior"], r["observation"]) == (
            (f"prior of {r['policy']}", f"observation of {r['policy']}") if learned else (None, None)
        )
    fem_time = {(r["policy"], r["train_level"]): r["mae_mm"] for r in rows if r["eval_plant"] == "fem_time"}
    own = {(RRL, "reduced"): 2.0, (RL, "reduced"): 4.0, (RRL, "reduced_time"): 3.0, (RL, "reduced_time"): 5.0}
    assert {(g["policy"], g["train_level"]): g["gap_mm"] for g in gaps} == {k: fem_time[k] - m for k, m in own.items()}
    # the same documents on an arm with another control rate: no cell at the context's rate
    slow = dataclasses.replace(spec, control=dataclasses.replace(spec.control, period=2 * spec.control.period))
    assert ladder_stage(dataclasses.replace(ctx, spec=slow), groups) == ([], [])
