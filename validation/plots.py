"""Matplotlib, imported lazily, and atomic figure saving.

The figures are written to files, never shown, so any backend will do. The backend is left alone wherever one is
usable: a notebook's inline backend, an IDE's, or whatever `MPLBACKEND` or matplotlibrc selects. Only where
matplotlib would otherwise try a GUI backend without a display (a headless server, a CI runner) is the headless
Agg backend selected, and never after pyplot was imported (that would switch a running session's backend).
"""

from __future__ import annotations

import io
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from softarm_fem.provenance import write_atomic
from validation.units import to_g


def pyplot() -> Any:
    """`matplotlib.pyplot`, on the Agg backend only if no display is available and nothing chose a backend."""
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - matplotlib is a dependency, but keep the message clear
        raise ImportError("plots need matplotlib: pip install matplotlib") from exc
    if "matplotlib.pyplot" not in sys.modules and _needs_headless_backend():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _needs_headless_backend() -> bool:
    """True when no backend was chosen explicitly and there is no display for a GUI one (Linux/BSD without X or
    Wayland). macOS and Windows always have their native backend; matplotlib's own fallback handles the rest."""
    if os.environ.get("MPLBACKEND"):
        return False
    import matplotlib

    # rcParams["backend"] holds matplotlib's auto-selection sentinel until matplotlibrc or code chooses one
    sentinel = getattr(matplotlib.rcsetup, "_auto_backend_sentinel", None)
    if sentinel is not None and dict.__getitem__(matplotlib.rcParams, "backend") is not sentinel:
        return False
    if sys.platform.startswith(("darwin", "win")):
        return False
    return not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def save_figure(fig: Any, path: str | Path, dpi: int = 130) -> Path:
    """Save `fig` as PNG atomically and close it."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    pyplot().close(fig)
    return write_atomic(path, buf.getvalue())


VIEWS = ((0, 1, "xy"), (0, 2, "xz"))
"""The two projections of the tracking figures: (horizontal axis, vertical axis, name)."""


def tracking_grid(
    rows: list[str], payloads: list[float], draw: Callable[..., None], width: float = 3.2
) -> tuple[Any, Any]:
    """A figure with an xy and an xz panel per row label (stacked) and one column per payload.

    `draw(ax, row, payload, a, b)` fills one panel with coordinates a (horizontal) and b (vertical).
    """
    plt = pyplot()
    fig, axes = plt.subplots(
        2 * len(rows),
        len(payloads),
        figsize=(width * len(payloads), 3.0 * 2 * len(rows)),
        constrained_layout=True,
        squeeze=False,
    )
    for i, row in enumerate(rows):
        for j, m in enumerate(payloads):
            for k, (a, b, view) in enumerate(VIEWS):
                ax = axes[2 * i + k, j]
                draw(ax, row, m, a, b)
                ax.set_title(f"{row}, {to_g(m):g} g ({view})", fontsize=9)
                ax.set_xlabel(f"{view[0]} [mm]", fontsize=8)
                ax.set_ylabel(f"{view[1]} [mm]", fontsize=8)
                ax.tick_params(labelsize=7)
                ax.set_aspect("equal", adjustable="datalim")
    return fig, axes
