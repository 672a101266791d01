"""`compare_priors` trains both priors per seed with one shared config and reports the step ratio."""

from __future__ import annotations

import dataclasses

from fidelity_levels import PCCModel
from training.config import EnvConfig, TrainConfig
from training.study import compare_priors


def test_compare_priors_runs_both_priors_with_the_same_config(spec, tmp_path):
    env = EnvConfig(num_envs=32, episode_length=8, task_pool_size=64, task_pool_refresh=16)
    cfg = TrainConfig(env=env, total_env_steps=1, eval_targets_per_payload=4)
    out = compare_priors(PCCModel(spec), cfg, seeds=[0], out_root=tmp_path, stop_at_mm=None)
    assert [(r["prior"], r["seed"]) for r in out["runs"]] == [("ik", 0), ("none", 0)]
    configs = [tmp_path / f"{p}-s0" / "config.json" for p in ("ik", "none")]
    texts = [c.read_text().replace('"prior": "none"', '"prior": "ik"') for c in configs]
    assert texts[0] == texts[1]  # identical apart from the prior
    # On PCC the IK start is exact (0 steps to 5 mm) while random starts are not yet at 5 mm after one iteration.
    assert out["runs"][0]["steps_to_mm"]["5"] == 0
    assert out["ratio"]["5"] is None or out["runs"][1]["steps_to_mm"]["5"] is not None
    assert dataclasses.asdict(cfg)["env"]["prior"] == "ik"  # the given config is untouched
