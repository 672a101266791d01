"""The `softarm bench` environment-throughput entry: what it counts, the level it reports, and that it leaves the
caller's torch thread count as it found it (timings themselves are not asserted)."""

from __future__ import annotations

import itertools

import pytest
import torch

import validation.bench.training as bench
from training.vec_env import SoftArmVecEnv


@pytest.fixture
def no_artifact(monkeypatch, tmp_path):
    monkeypatch.setenv("SOFTARM_REDUCED", str(tmp_path / "no-artifact"))


def test_rate_counts_the_timed_steps_of_every_environment_on_one_thread(no_artifact, monkeypatch):
    threads_seen = []
    step = SoftArmVecEnv.step

    def spy(self, actions):
        threads_seen.append(torch.get_num_threads())
        return step(self, actions)

    monkeypatch.setattr(SoftArmVecEnv, "step", spy)
    clock = itertools.count(start=100.0, step=2.0)  # every perf_counter call advances the clock by 2 s
    monkeypatch.setattr(bench.time, "perf_counter", lambda: next(clock))
    out = bench.bench_env_steps(quick=True)
    # quick: a warm-up step, then 16 timed steps of 4,096 environments in the 2 s between the two clock reads
    assert len(threads_seen) == 1 + 16 and set(threads_seen) == {1}
    assert out == {"env_steps_per_s": 16 * 4096 / 2.0, "env_steps_level_is_reduced": 0.0}


def test_thread_count_is_restored_even_when_a_step_fails(no_artifact, monkeypatch):
    def fail(self, actions):
        raise RuntimeError("step failed")

    monkeypatch.setattr(SoftArmVecEnv, "step", fail)
    before = torch.get_num_threads()
    torch.set_num_threads(2 if before != 2 else 3)
    wanted = torch.get_num_threads()
    try:
        with pytest.raises(RuntimeError, match="step failed"):
            bench.bench_env_steps(quick=True)
        assert torch.get_num_threads() == wanted
    finally:
        torch.set_num_threads(before)
