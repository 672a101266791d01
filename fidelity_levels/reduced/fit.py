"""Calibrating the reduced model on FE samples: physics parameters by least squares, then the residual MLP."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator

import numpy as np
import torch
from torch import nn

from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import ArmSpec

from ..sweep import SweepResult
from .config import PHYSICS_BOUNDS, PHYSICS_PARAMETERS, FitReport, ReducedConfig
from .model import ReducedModel


def _converged_arrays(data: SweepResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ok = data.converged
    return data.pressures[ok], data.payload[ok], data.tip[ok]


def mean_error(pred: np.ndarray, tip: np.ndarray) -> float:
    """Mean Euclidean tip error [m] between (B, 3) arrays."""
    return float(np.linalg.norm(pred - tip, axis=1).mean()) if len(tip) else math.nan


def fit_reduced(
    spec: ArmSpec,
    data: SweepResult,
    config: ReducedConfig | None = None,
    *,
    progress: bool = False,
    threads: int | None = 1,
) -> tuple[ReducedModel, FitReport]:
    """Calibrate a reduced model on FE samples: physics parameters by least squares, then the residual MLP.

    Args:
        spec: the arm (must be the dataset's; checked through the manifest's spec hash).
        data: an FE dataset; non-converged samples are excluded (and counted in the report).
        config: model structure and fit settings.
        progress: print the MLP's validation error now and then.
        threads: torch intra-op threads during the fit (None: leave torch's setting alone).

    Returns:
        the fitted model (CPU, float64 buffers, float32 MLP) and the report of what each stage bought.
    """
    with torch_threads(threads):
        return _fit(spec, data, config or ReducedConfig(), progress)


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run a block with `n` torch intra-op threads (None: unchanged), restoring the setting afterwards.

    The reduced model's tensors are small, (batch, ~15 elements): one thread is as fast as two on an idle machine
    and many times faster on a busy one (measured: 2 threads under load were 10-30x slower than 1).
    """
    if n is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _fit(spec: ArmSpec, data: SweepResult, cfg: ReducedConfig, progress: bool) -> tuple[ReducedModel, FitReport]:
    from scipy.optimize import least_squares

    if data.manifest.get("spec_hash") not in (None, spec.spec_hash):
        raise SoftarmInputError(
            f"dataset's 'spec_hash' is {data.manifest.get('spec_hash')!r}, expected {spec.spec_hash!r} (the arm in "
            "use): it was produced for another arm"
        )
    p, m, tip = _converged_arrays(data)
    n_failed = data.n_failed
    if len(p) < 20:
        raise SoftarmInputError(f"the dataset has {len(p)} converged FE samples; at least 20 are needed to calibrate")
    rng = np.random.default_rng(cfg.seed)
    perm = rng.permutation(len(p))
    n_val = max(1, int(round(cfg.validation_fraction * len(p))))
    val, train = perm[:n_val], perm[n_val:]
    model = ReducedModel(spec, cfg)
    pt, mt = torch.as_tensor(p), torch.as_tensor(m)

    def physics_tip(params: np.ndarray | None, idx: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            th = None if params is None else torch.as_tensor(params)
            return model.physics_tip_torch(pt[idx], mt[idx], th).numpy()

    from softarm_fem.kinematics import tip_position as pcc_tip

    pcc_mae = mean_error(pcc_tip(p[val], spec), tip[val])
    nominal_mae = mean_error(physics_tip(np.zeros(len(PHYSICS_PARAMETERS)), val), tip[val])

    t0 = time.perf_counter()
    sub = train[: cfg.physics_fit_samples]

    def residuals(th: np.ndarray) -> np.ndarray:
        return ((physics_tip(th, sub) - tip[sub]) * 1e3).ravel()  # [mm]: well-scaled for the solver

    bounds = tuple(np.array([PHYSICS_BOUNDS[name][side] for name in PHYSICS_PARAMETERS]) for side in (0, 1))
    sol = least_squares(residuals, np.zeros(len(PHYSICS_PARAMETERS)), method="trf", bounds=bounds, diff_step=1e-4)
    model.physics.copy_(torch.as_tensor(sol.x))
    physics_seconds = time.perf_counter() - t0
    physics_mae = mean_error(physics_tip(None, val), tip[val])

    residual_mae = physics_mae
    t1 = time.perf_counter()
    if cfg.residual:
        residual_mae = _train_residual(model, pt, mt, torch.as_tensor(tip), train, val, cfg, progress)
    residual_seconds = time.perf_counter() - t1
    report = FitReport(
        n_train=len(p),
        n_excluded_failed=n_failed,
        pcc_mae=pcc_mae,
        nominal_physics_mae=nominal_mae,
        physics_mae=physics_mae,
        residual_mae=residual_mae,
        physics_seconds=physics_seconds,
        residual_seconds=residual_seconds,
        physics_parameters=dict(zip(PHYSICS_PARAMETERS, (float(v) for v in sol.x), strict=True)),
    )
    return model, report


def _train_residual(
    model: ReducedModel,
    p: torch.Tensor,
    m: torch.Tensor,
    tip: torch.Tensor,
    train: np.ndarray,
    val: np.ndarray,
    cfg: ReducedConfig,
    progress: bool,
) -> float:
    """Fit the MLP to the physics stage's remaining error; keeps the weights with the best validation MAE."""
    torch.manual_seed(cfg.seed)
    with torch.no_grad():
        target = tip - model.physics_tip_torch(p, m)  # (N, 3) [m]
        x = model.features(p, m).float()
    scale = target[train].std(0).clamp_min(1e-6)
    model.residual_scale.copy_(scale)
    y = (target / scale).float()
    mlp = model.mlp.float()
    for mod in mlp.modules():  # a fresh, seeded initialisation whatever the module held before
        if isinstance(mod, nn.Linear):
            mod.reset_parameters()
    opt = torch.optim.AdamW(mlp.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=cfg.learning_rate, total_steps=cfg.steps, pct_start=0.05, final_div_factor=50.0
    )
    gen = torch.Generator().manual_seed(cfg.seed)
    tr = torch.as_tensor(train)
    va = torch.as_tensor(val)
    scale_f = scale.float()
    best: tuple[float, dict[str, torch.Tensor] | None] = (math.inf, None)
    check_every = max(1, cfg.steps // 40)
    for step in range(cfg.steps):
        idx = tr[torch.randint(len(tr), (min(cfg.batch_size, len(tr)),), generator=gen)]
        pred = mlp(x[idx])
        # the Euclidean error is what is reported; a smooth L1 on its components trains it well
        loss = nn.functional.smooth_l1_loss(pred, y[idx], beta=0.05)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if step % check_every == check_every - 1 or step == cfg.steps - 1:
            with torch.no_grad():
                err = ((mlp(x[va]) - y[va]) * scale_f).norm(dim=1).mean().item()
            if err < best[0]:
                best = (err, {k: v.clone() for k, v in mlp.state_dict().items()})
            if progress:
                print(f"  residual MLP step {step + 1}/{cfg.steps}: validation MAE {err * 1e3:.3f} mm")
    assert best[1] is not None
    mlp.load_state_dict(best[1])
    return float(best[0])
