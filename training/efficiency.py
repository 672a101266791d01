"""Training efficiency read off learning curves: when a held-out MAE threshold is first reached, and how RRL's step
count compares with RL's (paper section 4.3, Fig. 8).

A learning curve is a list of rows with at least ``mae_mm`` [mm] and the columns asked for (``env_steps``, and
``wall_s`` [s] for training curves); the runner's curve and a curve of checkpoints scored on another plant both fit.
Plain Python: no torch, so reporting code can import it cheaply.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from typing import Any

THRESHOLDS_MM = (10.0, 5.0)
"""Held-out MAE thresholds [mm] whose first crossing is reported (env steps and wall seconds)."""


def threshold_key(threshold_mm: float) -> str:
    """The key a threshold has in every record: ``10.0 -> "10"``, ``2.5 -> "2.5"``."""
    return f"{threshold_mm:g}"


def first_crossings(
    curve: Sequence[dict[str, Any]], thresholds_mm: Sequence[float] = THRESHOLDS_MM, column: str = "env_steps"
) -> dict[str, Any]:
    """The `column` of the first curve row whose MAE is at or below each threshold.

    Args:
        curve: Learning-curve rows in training order, each with ``mae_mm`` [mm] and `column`.
        thresholds_mm: MAE thresholds [mm].
        column: What to report of the first row at or below a threshold: ``"env_steps"``, ``"wall_s"`` [s], ...

    Returns:
        ``{threshold_key(t): value or None}``: None where the curve never reaches ``t``. The values are the rows'
        own (an int step count stays an int).
    """
    out: dict[str, Any] = {}
    for t in thresholds_mm:
        hit = next((row for row in curve if row["mae_mm"] <= t), None)
        out[threshold_key(t)] = None if hit is None else hit[column]
    return out


def crossing_intervals(
    curve: Sequence[dict[str, Any]], thresholds_mm: Sequence[float] = THRESHOLDS_MM, column: str = "env_steps"
) -> dict[str, list[Any] | None]:
    """Where each threshold's first crossing lies: ``[lo, hi]`` with hi the `column` of the first row at or below it
    and lo that of the row before (the last evaluation above it; equal to hi when the first row is already below).

    Returns:
        ``{threshold_key(t): [lo, hi] or None}``: None where the curve never reaches ``t``.
    """
    out: dict[str, list[Any] | None] = {}
    for t in thresholds_mm:
        i = next((i for i, row in enumerate(curve) if row["mae_mm"] <= t), None)
        out[threshold_key(t)] = None if i is None else [curve[max(i - 1, 0)][column], curve[i][column]]
    return out


def ratio_interval(rrl: Sequence[Sequence[float] | None], rl: Sequence[Sequence[float] | None]) -> list[float] | None:
    """The range of mean RRL steps / mean RL steps that the runs' crossing intervals allow: ``[mean(rrl lo) /
    mean(rl hi), mean(rrl hi) / mean(rl lo)]``, or None unless every run of both got there (and the RL means are
    positive)."""
    if not rrl or not rl or any(i is None for i in (*rrl, *rl)):
        return None
    lo = [statistics.fmean(i[0] for i in runs if i is not None) for runs in (rrl, rl)]
    hi = [statistics.fmean(i[1] for i in runs if i is not None) for runs in (rrl, rl)]
    if lo[1] <= 0 or hi[1] <= 0:
        return None
    return [lo[0] / hi[1], hi[0] / lo[1]]


def steps_ratio_rrl_over_rl(rrl_steps: Sequence[float | None], rl_steps: Sequence[float | None]) -> float | None:
    """Mean RRL env steps over mean RL env steps to one threshold (below 1: RRL needs fewer steps).

    Args:
        rrl_steps: Env steps to the threshold of each RRL run (prior ``ik``); None for a run that never got there.
        rl_steps: The same for the RL runs (prior ``none``).

    Returns:
        ``mean(rrl_steps) / mean(rl_steps)``, or None unless every run of both reached the threshold and RL's mean
        is positive (a ratio over the runs that got there would flatter the slower method).
    """
    rrl_reached = [s for s in rrl_steps if s is not None]
    rl_reached = [s for s in rl_steps if s is not None]
    if not rrl_steps or not rl_steps or len(rrl_reached) < len(rrl_steps) or len(rl_reached) < len(rl_steps):
        return None
    rl = statistics.fmean(rl_reached)
    return statistics.fmean(rrl_reached) / rl if rl > 0 else None
