"""Figures of the verification (`softarm verify`): the FE mesh convergence."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from validation.plots import pyplot, save_figure

if TYPE_CHECKING:
    from validation.studies.verification.report import VerificationReport


def plot_convergence(report: VerificationReport, path: str | Path) -> Path:
    """Deflection error vs elements per segment (log-log) against the finest mesh, with an order-2 guide."""
    plt = pyplot()
    mc = report.mesh_convergence
    if mc is None:
        raise ValueError("the verification report has no mesh-convergence study to plot")
    n = np.asarray(mc.elements_per_segment, dtype=float)
    d = np.asarray(mc.deflection_mm)
    err = np.abs(d[:-1] - d[-1])
    fig, ax = plt.subplots(figsize=(5, 4), constrained_layout=True)
    ax.loglog(n[:-1], err, "o-", label=f"|f_N - f_{int(n[-1])}|")
    ax.loglog(n[:-1], err[0] * (n[0] / n[:-1]) ** 2, "k--", label="order 2")
    ax.set_xlabel("elements per active segment")
    ax.set_ylabel("tip deflection difference [mm]")
    ax.set_title(f"FE mesh convergence (p = {mc.observed_order:.2f}, GCI = {mc.gci_percent:.3f} %)")
    ax.legend()
    return save_figure(fig, path, dpi=120)
