"""`softarm pipeline --data`: identification of the arm from a lab's measurements, before the whole study.

The stage fits the FE model's parameters to the measurement file (`validation.studies.identification.identify`,
default parameters: the 21 static ones, plus the damping ratio and the actuation time constant when the file holds
step responses), writes `identify/` (the identified arm, its report, the residual figure; as `softarm identify
--out`), and hands the identified arm to every later stage, whose keys then carry its hash. Its own key is the start
arm's hash and the data file's bytes, so a rerun with the same file reuses it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import write_json
from softarm_fem.spec import load_arm
from validation.pipeline.cache import cached_stage, file_hash, stage_hash, with_key

IDENTIFY_SUBDIR = "identify"
HOLDOUT = 0.2  # [-] held-out share of the samples (as `softarm identify`)
SEED = 0  # [-] seed of the split (as `softarm identify`)


def identify_stage(
    out: Path,
    start: ArmSpec,
    data_path: str | Path,
    start_label: str,
    log: Callable[[str], object] = print,
    workers: int | None = None,
    parameters: Sequence[str] | None = None,
) -> tuple[ArmSpec, dict[str, Any]]:
    """The identified arm and the stage's summary (`identification` in summary.json), reused when finished.

    `parameters` (default: `identify`'s) and `workers` are `identify`'s.

    Raises:
        SoftarmInputError: the data file is missing or malformed (before any FE work).
    """
    from validation.studies.identification import IdentifyConfig, identify
    from validation.studies.identification.output import ARM_FILE, write_identification
    from validation.studies.identification.result import summary_line
    from validation.studies.measurements.format import read_measurements

    data_path = Path(data_path)
    if not data_path.is_file():
        raise SoftarmInputError(f"--data {data_path} is not a file; give a measurement CSV (docs/measurements.md)")
    folder = out / IDENTIFY_SUBDIR
    key = stage_hash(start, "identify", file_hash(data_path), HOLDOUT, SEED, parameters)
    path = out / "identify_stage.json"
    if (hit := cached_stage(path, key)) is not None and (folder / ARM_FILE).is_file():
        log(f"[identify] reusing the arm identified from {data_path}")
        return load_arm(folder / ARM_FILE), {k: v for k, v in hit.items() if k != "stage_key"}
    data = read_measurements(data_path, start)
    log(f"[identify] fitting the FE model to {len(data)} measurements in {data_path} ...")
    config = IdentifyConfig(
        parameters=None if parameters is None else tuple(parameters), holdout_fraction=HOLDOUT, seed=SEED
    )
    result = identify(start, data, config, workers=workers, log=lambda s: log(f"  {s}"))
    paths = write_identification(folder, result, data_path, len(data), start_label, HOLDOUT, SEED)
    spec = load_arm(paths["arm"])  # what every later stage and command reads: the file, not the object
    summary = {
        "data": str(data_path),
        "arm_file": str(paths["arm"]),
        "start_spec_hash": start.spec_hash,
        "identified_spec_hash": spec.spec_hash,
        "converged": result.converged,
        "summary": summary_line(result),
        **result.to_json(),
    }
    write_json(path, with_key(summary, key))
    if not result.converged:
        log(f"  the identification stopped before converging ({result.message}); the study runs on its last arm")
    return spec, summary


__all__ = ["IDENTIFY_SUBDIR", "identify_stage"]
