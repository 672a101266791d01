"""The files an identification leaves in its folder (`softarm identify --out DIR`, `softarm pipeline --data`): the
identified arm with a comment block saying where it came from, the JSON report and the held-out residual figure."""

from __future__ import annotations

from pathlib import Path

from softarm_fem.provenance import package_versions, sha256_file, write_json
from softarm_fem.spec_io import write_arm
from validation.units import to_mm

from .figure import plot_residuals
from .result import IdentificationResult

ARM_FILE = "identified_arm.toml"
REPORT_FILE = "identify.json"
FIGURE_FILE = "residuals.png"


def write_identification(
    out: str | Path,
    result: IdentificationResult,
    data_path: str | Path,
    rows: int,
    start_label: str,
    holdout: float,
    seed: int,
) -> dict[str, Path]:
    """Write `ARM_FILE`, `REPORT_FILE` and `FIGURE_FILE` into folder `out` (created).

    Args:
        out: the folder.
        result: the identification.
        data_path: the measurement file it was fitted to (its SHA-256 goes into the arm file's comments).
        rows: measurements in the file [-].
        start_label: what the start arm was (its file, or "the embedded default arm").
        holdout, seed: the held-out fraction and the seed of the split.

    Returns:
        {"arm": path, "report": path, "figure": path}.
    """
    out = Path(out)
    comments = [
        "identified by softarm identify: the FE model's parameters fitted to measured tips",
        f"data: {data_path} (sha256 {sha256_file(data_path)}), {rows} samples",
        f"start arm: {start_label} (hash {result.start_spec.spec_hash})",
        f"fit: {result.n_fit} samples, {result.n_heldout} held out (fraction {holdout:g}, seed {seed}), "
        f"loss {result.loss}; residual RMS {to_mm(result.fit_rms):.4f} mm (fit), {to_mm(result.heldout_rms):.4f} mm "
        "(held out) per coordinate",
        *(
            [
                f"step responses: {result.series.n_fit} fitted, {result.series.n_heldout} held out; residual RMS "
                f"{to_mm(result.series.fit_rms):.4f} mm (fit), {to_mm(result.series.heldout_rms):.4f} mm (held out)"
            ]
            if result.series
            else []
        ),
        f"fitted: {', '.join(result.identifiable) or 'none'}",
        *[f"left at the start value (unidentifiable): {n}: {r}" for n, r in result.unidentifiable.items()],
        f"the fit {'stopped' if result.converged else 'stopped before converging'} ({result.jacobians} Jacobians): "
        f"{result.message}",
        *([] if result.residual_verdict is None else [f"NOT A RESULT TO TRUST: {result.residual_verdict}"]),
        "every other field is the start arm's",
        f"softarm version: {package_versions().get('softarm') or 'not installed'}",
    ]
    out.mkdir(parents=True, exist_ok=True)
    arm = write_arm(out / ARM_FILE, result.spec, comments)
    write_json(out / REPORT_FILE, result.to_json())
    figure = plot_residuals(result, out / FIGURE_FILE)
    return {"arm": Path(arm), "report": out / REPORT_FILE, "figure": Path(figure)}


__all__ = ["ARM_FILE", "FIGURE_FILE", "REPORT_FILE", "write_identification"]
