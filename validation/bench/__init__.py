"""`softarm bench`: throughput of every level, measured on this machine.

Each entry of `BENCHMARKS` is a callable `f(quick: bool) -> dict[str, float]`; each level's lives in its own module
(`fem`, `reduced`, `training`, `mpc`), PCC's here.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from fidelity_levels import PCCModel
from softarm_fem import default_arm
from validation.bench.fem import bench_fem
from validation.bench.fem_in_time import bench_fem_in_time
from validation.bench.mpc import bench_mpc
from validation.bench.rates import best_rate
from validation.bench.reduced import bench_reduced
from validation.bench.reduced_time import bench_reduced_time
from validation.bench.training import bench_env_steps


def bench_pcc(quick: bool) -> dict[str, float]:
    """PCC forward tips/s (batch 4,096, float64 torch, CPU) and IK targets/s (batch 4,096 reachable targets)."""
    spec = default_arm()
    model = PCCModel(spec)
    lower, upper = spec.pressure_bounds
    rng = np.random.default_rng(0)
    batch = 4096
    p = torch.as_tensor(rng.uniform(lower, upper, (batch, 6)))
    m = torch.zeros(batch, dtype=torch.float64)
    with torch.no_grad():
        forward = best_rate(lambda: model.tip_position_torch(p, m), batch, repeats=3 if quick else 5)
    targets = model.tip_position(p.numpy(), m.numpy())
    ik = best_rate(lambda: model.inverse(targets, 0.0), batch, repeats=1 if quick else 3, min_seconds=0.0)
    return {"pcc_forward_per_s": forward, "pcc_ik_per_s": ik}


BENCHMARKS: list[Callable[[bool], dict[str, float]]] = [
    bench_pcc,
    bench_fem,
    bench_fem_in_time,
    bench_env_steps,
    bench_reduced,
    bench_reduced_time,
    bench_mpc,
]
"""Every benchmark `softarm bench` runs, in order."""

__all__ = [
    "BENCHMARKS",
    "bench_env_steps",
    "bench_fem",
    "bench_fem_in_time",
    "bench_mpc",
    "bench_pcc",
    "bench_reduced",
    "bench_reduced_time",
    "best_rate",
]
