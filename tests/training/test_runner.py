"""End to end through the real rsl-rl `OnPolicyRunner` and PPO: learning, artifacts, ONNX, loading, resuming."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil

import numpy as np
import pytest
import torch

from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import load_tensors, sha256_file, with_digest
from training.config import EnvConfig, ModelConfig, PPOConfig, RewardConfig, TrainConfig
from training.evaluation import held_out_tasks
from training.policy import load_policy
from training.runner import train

ENV = EnvConfig(
    num_envs=256,
    episode_length=16,
    task_pool_size=512,
    task_pool_refresh=64,
    task_pool_refresh_interval=32,
    reward=RewardConfig(progress_weight=1.0),
)
CFG = TrainConfig(
    env=ENV,
    actor=ModelConfig(hidden_dims=(64, 64)),
    critic=ModelConfig(hidden_dims=(64, 64)),
    ppo=PPOConfig(num_mini_batches=8),
    total_env_steps=256 * 24 * 8,
    eval_interval=4,
    eval_targets_per_payload=16,
    seed=1,
)


@pytest.fixture(scope="module")
def run(sag_level, tmp_path_factory):
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("rrl")
    return train(sag_level, CFG, out)


def test_ppo_through_our_adapter_lowers_the_held_out_mae(run):
    # 8 PPO iterations (49k env steps) on the stand-in plant, fixed seed: the residual policy must beat the
    # untrained one (which starts as the IK prior alone) by a clear margin.
    assert run.initial_mae_mm == pytest.approx(run.start_mae_mm, abs=1.0)  # ~zero initial residual
    assert run.start_mae_mm > 25.0  # the stand-in's sag makes the IK prior wrong by centimetres
    assert run.final_mae_mm < run.initial_mae_mm - 3.0
    assert [row["env_steps"] for row in run.curve] == [0, 4 * 6144, 8 * 6144]
    assert run.env_steps == 8 * 6144


def test_run_directory_records_provenance(run, spec):
    d = run.directory
    for name in ("policy.json", "config.json", "model_final.pt", "policy.onnx", "learning_curve.csv", "summary.json"):
        assert (d / name).is_file(), name
    assert list(d.glob("events.out.tfevents*")), "rsl-rl wrote no TensorBoard events"
    meta = json.loads((d / "policy.json").read_text())
    assert meta["spec_hash"] == spec.spec_hash and meta["level"] == "sag" and meta["prior"] == "ik"
    assert meta["seed"] == 1 and meta["versions"]["rsl-rl-lib"] == "5.5.1"
    summary = json.loads((d / "summary.json").read_text())
    expected = {"prior", "level", "seed", "env_steps", "wall_s", "final_mae_mm", "steps_to_mm", "checkpoint", "onnx"}
    expected.add("steps_to_mm_interval")
    assert expected <= set(summary) and set(run.summary_json()) == expected
    assert set(summary["steps_to_mm"]) == {"10", "5"} and set(summary["steps_to_mm_interval"]) == {"10", "5"}
    for key, interval in summary["steps_to_mm_interval"].items():  # the crossing lies in [lo, hi], hi the point
        assert (interval is None) == (summary["steps_to_mm"][key] is None)
        assert interval is None or interval[0] <= interval[1] == summary["steps_to_mm"][key]
    lines = (d / "learning_curve.csv").read_text().splitlines()
    assert lines[0] == "iteration,env_steps,wall_s,mae_mm,within_5mm" and len(lines) == 1 + len(run.curve)


def test_onnx_matches_torch_on_a_batch(run, spec, sag_level):
    import onnxruntime as ort

    policy = load_policy(run.directory, spec)
    mdp = policy.mdp(sag_level, spec)
    tasks = held_out_tasks(mdp, policy.config)
    tip = mdp.plant(tasks.start_pressures, tasks.payloads)
    obs = mdp.observe(tip, tasks.targets, tasks.payloads, tasks.start_pressures)
    session = ort.InferenceSession(str(run.onnx), providers=["CPUExecutionProvider"])
    onnx_actions = session.run(["actions"], {"obs": obs.numpy()})[0]
    assert onnx_actions.shape == (len(tasks), 6)
    np.testing.assert_allclose(onnx_actions, policy(obs).numpy(), atol=1e-5)
    assert run.onnx_max_abs_diff < 1e-5


def test_loaded_policy_reproduces_the_final_held_out_mae(run, spec, sag_level):
    policy = load_policy(run.directory, spec)
    mdp = policy.mdp(sag_level, spec)
    result = policy.rollout(mdp, held_out_tasks(mdp, policy.config))
    assert result.mae_mm == pytest.approx(run.final_mae_mm, rel=1e-6)


def test_policy_for_another_arm_is_refused(run, spec):
    other = dataclasses.replace(spec, tip_mass=spec.tip_mass + 0.05)
    with pytest.raises(ValueError, match="trained for arm .* not for arm"):
        load_policy(run.directory, other)


def test_existing_run_needs_resume(run, sag_level):
    with pytest.raises(SoftarmInputError, match="pass --resume"):
        train(sag_level, CFG, run.directory)


def test_resume_continues_from_the_latest_checkpoint(sag_level, tmp_path):
    cfg = dataclasses.replace(CFG, total_env_steps=256 * 24 * 2, eval_interval=2, eval_targets_per_payload=4)
    first = train(sag_level, cfg, tmp_path)
    more = dataclasses.replace(cfg, total_env_steps=256 * 24 * 4)
    second = train(sag_level, more, tmp_path, resume=True)
    assert [row["iteration"] for row in second.curve] == [0, 2, 4]
    assert second.curve[:2] == first.curve
    assert second.env_steps == 4 * 6144
    state = load_tensors(tmp_path / "model_final.pt")
    assert state["iter"] == 4  # rsl-rl's counter continued: iterations 0-1, then 2-3, next is 4
    with pytest.raises(ValueError, match="config differs"):
        train(sag_level, dataclasses.replace(more, seed=5), tmp_path, resume=True)


class _NumpyOnly:
    """The stand-in plant seen through the numpy protocol only (as the FE level is)."""

    name = "sag-numpy"

    def __init__(self, level):
        self.spec, self._level = level.spec, level

    def tip_position(self, pressures, payload):
        return self._level.tip_position(pressures, payload)


def test_policy_runs_the_same_mdp_through_the_numpy_protocol(run, spec, sag_level):
    policy = load_policy(run.directory, spec)
    torch_mdp = policy.mdp(sag_level, spec)
    numpy_mdp = policy.mdp(_NumpyOnly(sag_level), spec)
    tasks = torch_mdp.tasks_for(
        torch_mdp.sample_tasks(8, torch.Generator().manual_seed(2)).targets, torch.full((8,), 0.2)
    )
    a, b = policy.rollout(torch_mdp, tasks), policy.rollout(numpy_mdp, tasks)
    torch.testing.assert_close(a.errors, b.errors)


def test_policy_runs_on_the_fe_ground_truth(run, spec, sag_level):
    from fidelity_levels import FEModel

    policy = load_policy(run.directory, spec)
    fe = FEModel(spec)
    mdp = policy.mdp(fe, spec)
    targets = torch.tensor([[0.05, 0.0, -0.33], [0.0, -0.06, -0.32]], dtype=torch.float64)
    payloads = torch.tensor([0.0, 0.3])
    tasks = mdp.tasks_for(targets, payloads)
    result = policy.rollout(mdp, tasks, steps=3)
    assert result.errors.shape == (4, 2)
    # the errors are the FE model's own: its tip at the start and at the final pressures, solved here directly
    start_tip = torch.as_tensor(fe.tip_position(tasks.start_pressures.double().numpy(), payloads.double().numpy()))
    final_tip = torch.as_tensor(fe.tip_position(result.pressures.double().numpy(), payloads.double().numpy()))
    torch.testing.assert_close(result.errors[0].double(), torch.linalg.vector_norm(targets - start_tip, dim=-1))
    torch.testing.assert_close(result.errors[-1].double(), torch.linalg.vector_norm(targets - final_tip, dim=-1))
    torch.testing.assert_close(result.tip.double(), final_tip)
    # the policy acted (the pressures moved), and on another plant than the one it was trained on
    assert torch.all((result.pressures - tasks.start_pressures).abs().amax(dim=-1) > 100.0)  # [Pa]
    sag = policy.rollout(policy.mdp(sag_level, spec), tasks, steps=3)
    assert (sag.errors[0] - result.errors[0]).abs().max() > 1e-3  # [m] the sag stand-in is not the FE model


def _copy_run(run, tmp_path):
    d = tmp_path / "copy"
    shutil.copytree(run.directory, d)
    return d


def test_policy_records_the_sha256_of_its_files(run):
    meta = json.loads((run.directory / "policy.json").read_text())
    assert meta["sha256"] == {
        "model_final.pt": sha256_file(run.directory / "model_final.pt"),
        "policy.onnx": sha256_file(run.directory / "policy.onnx"),
        "config.json": sha256_file(run.directory / "config.json"),
    }
    assert meta["level_artifact"] is None  # the stand-in level is defined by the arm alone


@pytest.mark.parametrize("byte", [0.3, 0.6, 0.9])
def test_a_flipped_bit_in_the_weights_is_refused(run, spec, tmp_path, byte):
    d = _copy_run(run, tmp_path)
    blob = bytearray((d / "model_final.pt").read_bytes())
    blob[int(byte * len(blob))] ^= 0x01
    (d / "model_final.pt").write_bytes(bytes(blob))
    with pytest.raises(ValueError, match="SHA-256"):
        load_policy(d, spec)


class _Payload:
    """A pickle that runs code when unpickled: what a malicious checkpoint carries."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.makedirs, (str(self.marker),))


def test_a_pickled_checkpoint_is_refused_and_never_run(run, spec, tmp_path):
    d = _copy_run(run, tmp_path)
    marker = tmp_path / "code_ran"
    torch.save({"actor_state_dict": _Payload(marker)}, d / "model_final.pt")
    # the attacker also controls policy.json: record the evil file's hash, so only weights_only stands in the way
    meta = json.loads((d / "policy.json").read_text())
    meta["sha256"]["model_final.pt"] = sha256_file(d / "model_final.pt")
    (d / "policy.json").write_text(json.dumps(with_digest(meta)))
    with pytest.raises(ValueError, match="refused"):
        load_policy(d, spec)
    assert not marker.exists()


SHORT = dataclasses.replace(CFG, total_env_steps=256 * 24 * 6, eval_interval=2, eval_targets_per_payload=4)
"""Six iterations, evaluated and checkpointed after iterations 2, 4 and 6 (files model_1.pt, model_3.pt, model_5.pt)."""


@pytest.fixture(scope="module")
def uninterrupted(sag_level, tmp_path_factory):
    torch.set_num_threads(1)
    return train(sag_level, SHORT, tmp_path_factory.mktemp("uninterrupted"))


def _truncate(path):
    path.write_bytes(path.read_bytes()[:1000])


@pytest.mark.parametrize(
    "damaged, used",
    [
        (["model_latest.pt"], "model_3.pt"),  # the same point as latest: nothing is redone
        (["model_latest.pt", "model_3.pt"], "model_1.pt"),  # iterations 2-3 are done again
    ],
)
def test_resume_falls_back_to_the_newest_valid_checkpoint(sag_level, uninterrupted, tmp_path, damaged, used):
    train(sag_level, dataclasses.replace(SHORT, total_env_steps=256 * 24 * 4), tmp_path)
    for name in damaged:
        _truncate(tmp_path / name)
    with pytest.warns(UserWarning, match="from " + used) as caught:
        resumed = train(sag_level, SHORT, tmp_path, resume=True)
    message = str(caught[0].message)
    assert all(name in message for name in damaged) and "damaged" in message
    # the run goes on from that checkpoint's own state (curve, iteration, environments, random states), so it
    # ends bit for bit where the uninterrupted run ended
    assert [r["iteration"] for r in resumed.curve] == [0, 2, 4, 6]
    assert [r["mae_mm"] for r in resumed.curve] == [r["mae_mm"] for r in uninterrupted.curve]
    assert load_tensors(tmp_path / "model_final.pt")["iter"] == 6
    # every checkpoint (numbered ones included: none is left over from the discarded branch) holds the weights of
    # the uninterrupted run's file of the same name
    names = sorted(p.name for p in uninterrupted.directory.glob("model_*.pt"))
    assert sorted(p.name for p in tmp_path.glob("model_*.pt")) == names
    for name in names:
        a = load_tensors(uninterrupted.directory / name)["actor_state_dict"]
        b = load_tensors(tmp_path / name)["actor_state_dict"]
        for key in a:
            torch.testing.assert_close(b[key], a[key], rtol=0, atol=0, msg=f"{name} {key}")
    state = json.loads((tmp_path / "train_state.json").read_text())
    assert sorted(state["checkpoints"]) == ["model_1.pt", "model_3.pt", "model_5.pt", "model_latest.pt"]
    for name, rec in state["checkpoints"].items():
        assert rec["sha256"] == sha256_file(tmp_path / name)


def test_resume_with_every_checkpoint_damaged_names_the_directory(sag_level, tmp_path):
    cfg = dataclasses.replace(SHORT, total_env_steps=256 * 24 * 2)
    train(sag_level, cfg, tmp_path)
    for name in ("model_latest.pt", "model_1.pt"):
        _truncate(tmp_path / name)
    with pytest.raises(SoftarmInputError, match=f"cannot resume {tmp_path}: no valid checkpoint .*model_1.pt"):
        train(sag_level, SHORT, tmp_path, resume=True)


def test_resume_on_another_level_artifact_is_refused(spec, sag_level, tmp_path):
    a, b = type(sag_level)(spec), type(sag_level)(spec)
    a.metadata, b.metadata = {"metadata_sha256": "a" * 64}, {"metadata_sha256": "b" * 64}
    cfg = dataclasses.replace(CFG, total_env_steps=256 * 24 * 2, eval_interval=2, eval_targets_per_payload=4)
    train(a, cfg, tmp_path)
    meta = json.loads((tmp_path / "policy.json").read_text())
    assert meta["level_artifact"] == {"kind": "sag", "sha256": "a" * 64}
    more = dataclasses.replace(cfg, total_env_steps=256 * 24 * 4)
    with pytest.raises(ValueError, match="artifact"):
        train(b, more, tmp_path, resume=True)
    assert train(a, more, tmp_path, resume=True).env_steps == 4 * 6144


def test_interrupted_and_resumed_training_gives_the_uninterrupted_weights(sag_level, tmp_path):
    """On CPU with one seed: 2 iterations, stop, resume to 4 gives bit for bit what 4 in one go give (the
    checkpoint carries the environments' state and every random state PPO draws from)."""
    cfg = dataclasses.replace(CFG, total_env_steps=256 * 24 * 4, eval_interval=2, eval_targets_per_payload=4)
    whole = train(sag_level, cfg, tmp_path / "whole")
    half = dataclasses.replace(cfg, total_env_steps=256 * 24 * 2)
    train(sag_level, half, tmp_path / "cut")
    resumed = train(sag_level, cfg, tmp_path / "cut", resume=True)
    a = load_tensors(tmp_path / "whole" / "model_final.pt")["actor_state_dict"]
    b = load_tensors(tmp_path / "cut" / "model_final.pt")["actor_state_dict"]
    assert a.keys() == b.keys()
    for key in a:
        torch.testing.assert_close(b[key], a[key], rtol=0, atol=0)
    assert [r["mae_mm"] for r in resumed.curve] == [r["mae_mm"] for r in whole.curve]


def test_a_failure_while_learning_closes_the_log_and_the_writer(sag_level, tmp_path, monkeypatch):
    import training.runner as runner_module
    from training.vec_env import SoftArmVecEnv

    built = {}
    build = runner_module._build_runner

    def spy(env, cfg, directory, device, log):
        built["log"], built["runner"] = log, build(env, cfg, directory, device, log)
        return built["runner"]

    step = SoftArmVecEnv.step
    calls = iter(range(1_000_000))

    def failing_step(self, actions):
        if next(calls) == 30:  # in the second PPO iteration: the TensorBoard writer is open
            raise RuntimeError("plant failed")
        return step(self, actions)

    monkeypatch.setattr(runner_module, "_build_runner", spy)
    monkeypatch.setattr(SoftArmVecEnv, "step", failing_step)
    with pytest.raises(RuntimeError, match="plant failed"):
        train(sag_level, SHORT, tmp_path)
    assert built["log"].closed
    writer = built["runner"].logger.writer
    assert writer is not None and writer.all_writers is None  # SummaryWriter.close() drops its file writers


@pytest.mark.parametrize("stop_at_mm", [math.nan, -1.0, 0.0, math.inf])
def test_a_stop_threshold_that_is_not_a_positive_number_is_refused(sag_level, tmp_path, stop_at_mm):
    with pytest.raises(SoftarmInputError, match=f"stop_at_mm = {stop_at_mm!r} mm must be a finite number > 0 mm"):
        train(sag_level, SHORT, tmp_path, stop_at_mm=stop_at_mm)
    assert not any(tmp_path.iterdir())  # refused before anything was written
