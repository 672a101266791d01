"""RRL vs RL from scratch (paper section 4.3, Fig. 8): env steps to reach held-out MAE thresholds, over seeds.

Both priors use the same config in every other respect (network, PPO hyperparameters, MDP, held-out set), as
the paper's comparison requires; only ``env.prior`` differs.
"""

from __future__ import annotations

import dataclasses
import statistics
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from training.config import TrainConfig
from training.runner import THRESHOLDS_MM, TrainResult, train


def compare_priors(
    level: Any,
    cfg: TrainConfig,
    seeds: Sequence[int],
    out_root: str | Path,
    *,
    spec: Any = None,
    device: str = "cpu",
    stop_at_mm: float | None = 5.0,
    on_result: Callable[[TrainResult], None] | None = None,
) -> dict[str, Any]:
    """Train prior ``ik`` and prior ``none`` for every seed and compare env steps to each threshold.

    Args:
        level: The training level.
        cfg: The shared config (its ``env.prior`` and ``seed`` are replaced per run; ``cfg`` is not modified).
        seeds: Training seeds.
        out_root: Runs go to ``out_root/{prior}-s{seed}``.
        spec: The arm (defaults to ``level.spec``).
        device: Torch device.
        stop_at_mm: Stop each run once its held-out MAE is at or below this [mm] (None: full budget).
        on_result: Called with each finished run.

    Returns:
        ``{"runs": [summary rows], "ratio": {threshold: mean RL steps / mean RRL steps or None}}``; a ratio is None
        unless every run of both priors reached that threshold. Step counts have the resolution of one held-out
        evaluation (``cfg.eval_interval`` iterations).
    """
    runs: list[dict[str, Any]] = []
    for seed in seeds:
        for prior in ("ik", "none"):
            run_cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, prior=prior), seed=int(seed))
            result = train(
                level, run_cfg, Path(out_root) / f"{prior}-s{seed}", spec=spec, device=device, stop_at_mm=stop_at_mm
            )
            runs.append(
                {
                    **result.summary_json(),
                    "wall_s_to_mm": result.wall_s_to_mm,
                    "start_mae_mm": result.start_mae_mm,
                }
            )
            if on_result is not None:
                on_result(result)
    ratio: dict[str, float | None] = {}
    for t in THRESHOLDS_MM:
        key = f"{t:g}"
        rrl = [r["steps_to_mm"][key] for r in runs if r["prior"] == "ik"]
        rl = [r["steps_to_mm"][key] for r in runs if r["prior"] == "none"]
        ok = rrl and rl and None not in rrl and None not in rl and statistics.mean(rrl) > 0
        ratio[key] = statistics.mean(rl) / statistics.mean(rrl) if ok else None
    return {"runs": runs, "ratio": ratio}
