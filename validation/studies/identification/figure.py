"""The held-out residual figure of `softarm identify`: how far the identified arm's FE tips are from the measured ones,
per payload, against what the measurement noise alone would give."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from validation.plots import pyplot, save_figure
from validation.units import to_g, to_mm

from .result import IdentificationResult

NOISE_NORM = 2.0 * math.sqrt(2.0 / math.pi)
"""[-] mean norm of a 3D Gaussian with unit std per coordinate: what |residual| averages to for pure noise."""


def plot_residuals(result: IdentificationResult, path: str | Path) -> Path:
    """Held-out residual norm |measured - FE| [mm] of every sample, per payload [g], with the per-payload RMS (per
    coordinate) and the noise level; written atomically as PNG."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    norms = to_mm(np.linalg.norm(result.heldout_residuals, axis=1))
    rng = np.random.default_rng(0)  # horizontal jitter only, so that coincident points stay visible
    for k, r in enumerate(result.heldout_by_payload):
        rows = np.flatnonzero((result.heldout_payloads == r.payload) & np.isfinite(norms))
        ax.scatter(k + rng.uniform(-0.15, 0.15, len(rows)), norms[rows], s=12, alpha=0.7, color="tab:blue")
        ax.plot([k - 0.3, k + 0.3], [to_mm(r.rms)] * 2, color="tab:orange", lw=2)
    ax.axhline(to_mm(result.noise) * NOISE_NORM, color="grey", ls="--", lw=1)
    ax.set_xticks(range(len(result.heldout_by_payload)))
    ax.set_xticklabels([f"{to_g(r.payload):g}\n(n={r.n})" for r in result.heldout_by_payload])
    ax.set_xlabel("payload [g]")
    ax.set_ylabel("held-out |measured - FE| [mm]")
    ax.set_ylim(bottom=0.0)
    ax.set_title(
        f"identified arm: held-out RMS {to_mm(result.heldout_rms):.3f} mm per coordinate\n"
        f"orange: RMS per payload; dashed: mean |noise| at the declared {to_mm(result.noise):g} mm per coordinate",
        fontsize=9,
    )
    fig.tight_layout()
    return save_figure(fig, path)


__all__ = ["NOISE_NORM", "plot_residuals"]
