"""`softarm bench` entries of the reduced level and the FE sweeps that calibrate it."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import torch

from fidelity_levels.reduced import ReducedModel, torch_threads
from fidelity_levels.sweep import SampleDesign, design_samples, make_executor, run_sweep
from softarm_fem.spec import default_arm
from validation.bench.rates import best_rate


def bench_reduced(quick: bool) -> dict[str, float]:
    """`reduced_forward_per_s`: reduced-model tips/s (batch 4,096, float32 torch, CPU, one torch thread, default
    structure), and
    `fe_samples_per_s`: FE samples/s of a Sobol sweep on the default local pool (one worker per core), timed after
    the pool and its warm FE models are up (`fe_pool_startup_s` is that one-off cost)."""
    spec = default_arm()
    model = ReducedModel(spec)
    batch = 4096
    g = torch.Generator().manual_seed(0)
    lower, upper = (torch.as_tensor(b, dtype=torch.float32) for b in spec.pressure_bounds)
    p = lower + torch.rand(batch, 6, generator=g) * (upper - lower)
    m = torch.rand(batch, generator=g) * 0.4
    with torch.no_grad(), torch_threads(1):
        forward = best_rate(lambda: model.tip_position_torch(p, m), batch, repeats=3 if quick else 5)

    n = 64 if quick else 256
    pressures, payload = design_samples(spec, SampleDesign(n_sobol=n, seed=12345))
    warm_p, warm_m = design_samples(spec, SampleDesign(n_sobol=32, seed=54321))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        with make_executor() as ex:
            run_sweep(Path(tmp) / "warm", spec, warm_p, warm_m, executor=ex, chunk_size=4)
            startup = time.perf_counter() - t0
            _, stats = run_sweep(Path(tmp) / "bench", spec, pressures, payload, executor=ex, chunk_size=8)
    return {
        "reduced_forward_per_s": forward,
        "fe_samples_per_s": stats.solved_samples / stats.wall_seconds,
        "fe_pool_startup_s": startup,
    }
