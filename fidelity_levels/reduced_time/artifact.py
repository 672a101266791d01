"""The dynamic reduced model's artifact: one `metadata.json` beside (not inside) the static artifact it builds on.

It holds the shared artifact header (`softarm_fem.provenance.ARTIFACT_KEYS`: kind "reduced_time", format, arm-spec
hash and name, `metadata_sha256`), the modal law, the model's structure, the path of the static reduced-model
artifact and that artifact's own `metadata_sha256` (which covers its weights' SHA-256), package versions and
whatever the caller adds (the fit report). The static artifact's path is recorded relative to this artifact's folder,
and at load a static artifact with the recorded digest beside it is found too: a calibration folder moved or copied
whole still loads. Loading refuses an artifact made for another arm, an edited one, and one whose static artifact is
missing or is no longer the one it was calibrated on.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from softarm_fem.errors import DamagedFileError, SoftarmInputError
from softarm_fem.provenance import (
    ArtifactKind,
    artifact_header,
    check_artifact,
    package_versions,
    read_json,
    with_digest,
    write_json,
)
from softarm_fem.schema import SHA256, array, integer, number, obj
from softarm_fem.spec import ArmSpec

from ..reduced import ReducedModel
from ..reduced import read_metadata as read_static_metadata
from ..time_fe import Effects
from .config import FORMS, SWING_AXES, ReducedTimeConfig
from .modes import N_DAMPING, N_FEATURES, ModalLaw

if TYPE_CHECKING:
    from .model import ReducedTimeModel

ARTIFACT_FORMAT = 1


def _matrix(rows: int, cols: int) -> dict[str, Any]:
    return array(array(number(), cols), rows)


SCHEMA = obj(
    {
        "static_artifact": {"type": "string", "minLength": 1, "maxLength": 4096},
        "static_metadata_sha256": SHA256,
        "form": {"enum": list(FORMS)},
        "swing_axes": {"enum": list(SWING_AXES)},
        "substeps": integer(1, 1000) | {"type": ["integer", "null"]},  # null: the FE plant's
        "control_period_s": number(exclusive_minimum=0.0, maximum=10.0) | {"type": ["number", "null"]},
        "law": obj(
            {
                "pressure_scale_pa": number(exclusive_minimum=0.0),
                "modes": integer(1, 2),
                "eig_log_hz": _matrix(2, N_FEATURES),
                "log_scale": array(number(), 2),
                "damping_log_s": _matrix(2, N_DAMPING),
                "shape": array(number(), 2),
                "log_ratio2": array(number(), 2),
                "damping2_log_s": _matrix(2, N_DAMPING),
            }
        ),
    },
    optional=("swing_axes",),  # artifacts before the option had the bending axes
)
"""The fields `load_artifact` reads (`softarm_fem.schema`): a law with NaN or of another shape is refused at load."""
REDUCED_TIME_ARTIFACT = ArtifactKind(
    kind="reduced_time",
    format=ARTIFACT_FORMAT,
    title="dynamic reduced-model artifact",
    made="calibrated",
    remedy="recalibrate with `softarm calibrate --in-time`",
    digest=True,
    schema=SCHEMA,
)
"""The header a dynamic reduced-model artifact's metadata.json carries (`softarm_fem.provenance.check_artifact`)."""
METADATA = "metadata.json"


@dataclass(frozen=True)
class ArtifactParts:
    """What an artifact holds, checked: `ReducedTimeModel(static, law, config)` is the model it describes."""

    static: ReducedModel  # the static reduced model it builds on
    law: ModalLaw  # the modal law, on the requested device
    config: ReducedTimeConfig  # form, substeps and control period of the artifact; the caller's effects
    metadata: dict[str, Any]  # the artifact's metadata.json


def save_artifact(
    model: ReducedTimeModel, path: str | Path, static_path: str | Path, metadata: dict[str, Any] | None = None
) -> Path:
    """Write `model` as the artifact directory `path` (created); returns `path`.

    Args:
        model: the calibrated model.
        path: artifact directory.
        static_path: the static reduced-model artifact the model was calibrated on (recorded with its digest).
        metadata: extra entries (the fit report, ...).
    """
    path = Path(path)
    static_path = Path(static_path).resolve()
    static_meta = read_static_metadata(static_path, model.spec)
    cfg = model.config
    meta = {
        **artifact_header(model.spec, REDUCED_TIME_ARTIFACT),
        "static_artifact": os.path.relpath(static_path, path.resolve()),  # relative to this artifact's folder
        "static_metadata_sha256": static_meta["metadata_sha256"],
        "form": cfg.form,
        "swing_axes": cfg.swing_axes,
        "substeps": cfg.substeps,
        "control_period_s": cfg.control_period,
        "law": model.law.to_dict(),
        "versions": package_versions(),
        "created_unix": time.time(),
        **(metadata or {}),
    }
    path.mkdir(parents=True, exist_ok=True)
    write_json(path / METADATA, with_digest(meta), sort_keys=True)
    return path


def read_metadata(path: str | Path, spec: ArmSpec | None = None) -> dict[str, Any]:
    """The checked metadata.json of the artifact directory `path` (the arm only if `spec` is given).

    Raises:
        SoftarmInputError: no artifact there, not a dynamic reduced-model artifact of this format, edited, or (with
            `spec`) for another arm.
        DamagedFileError: metadata.json is not valid JSON.
    """
    meta_path = Path(path) / METADATA
    if not meta_path.is_file():
        raise SoftarmInputError(f"no dynamic reduced-model artifact at {path} (expected {METADATA})")
    meta = read_json(meta_path, REDUCED_TIME_ARTIFACT.remedy)
    check_artifact(meta, spec, REDUCED_TIME_ARTIFACT, meta_path)
    return meta


def load_artifact(
    path: str | Path,
    spec: ArmSpec,
    config: ReducedTimeConfig | None = None,
    map_location: str = "cpu",
    static_path: str | Path | None = None,
) -> ArtifactParts:
    """The checked parts of the artifact `path` for the arm `spec` (`ReducedTimeModel.load` builds the model).

    Args:
        path: artifact directory.
        spec: the arm in use.
        config: effects (and nothing else: form, swing axes, substeps and control period are the artifact's); None:
            all on.
        map_location: torch device.
        static_path: the static artifact, if it moved (it must still be the one recorded).

    Raises:
        SoftarmInputError: another arm, an edited artifact, or a static artifact that is missing or differs from the
            one the model was calibrated on.
    """
    meta = read_metadata(path, spec)
    static_dir = _static_dir(Path(path), meta, spec, static_path)
    try:
        law = ModalLaw.from_dict(meta["law"])
        effects = config.effects if config is not None else Effects()
        cfg = ReducedTimeConfig(
            form=meta["form"],
            effects=effects,
            substeps=meta["substeps"],
            control_period=meta["control_period_s"],
            swing_axes=meta.get("swing_axes", "bending"),  # the only axes before artifacts recorded them
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise DamagedFileError(f"dynamic reduced-model artifact {path} is incomplete: {exc}") from None
    static = ReducedModel.load(static_dir, spec, map_location)
    return ArtifactParts(static, law.to(map_location), cfg, meta)


def _static_dir(path: Path, meta: dict[str, Any], spec: ArmSpec, given: str | Path | None) -> Path:
    """The static artifact that the dynamic artifact `path` (its metadata `meta`) was calibrated on: `given`, else
    the recorded path (relative to `path`; an absolute one from an older artifact as it is), else a folder beside
    `path` holding a static artifact with the recorded digest (a calibration folder moved or copied whole).

    Raises:
        SoftarmInputError: none of them holds the static artifact with the recorded digest.
    """
    want = meta["static_metadata_sha256"]
    recorded = Path(given) if given is not None else path / str(meta["static_artifact"])  # an absolute one wins
    beside = [] if given is not None else sorted(p for p in path.resolve().parent.iterdir() if p.is_dir())
    held: dict[Path, object] = {}  # candidate -> the digest it holds
    for candidate in (recorded, *beside):
        if (candidate / METADATA).is_file() and candidate.resolve() != path.resolve():
            try:
                held[candidate] = read_static_metadata(candidate, spec).get("metadata_sha256")
            except (SoftarmInputError, DamagedFileError):
                if candidate is recorded:
                    raise
                continue
            if held[candidate] == want:
                return candidate
    if recorded in held:
        raise SoftarmInputError(
            f"{path / METADATA} was calibrated on the static artifact with 'metadata_sha256' {want!r}, but "
            f"{recorded} holds {held[recorded]!r}; {REDUCED_TIME_ARTIFACT.remedy} on this static model"
        )
    raise SoftarmInputError(
        f"{path / METADATA}: its static reduced-model artifact ('metadata_sha256' {want!r}) is neither at {recorded} "
        f"nor in a folder beside it; pass the static artifact's folder, or {REDUCED_TIME_ARTIFACT.remedy}"
    )


__all__ = [
    "ARTIFACT_FORMAT",
    "METADATA",
    "REDUCED_TIME_ARTIFACT",
    "ArtifactParts",
    "load_artifact",
    "read_metadata",
    "save_artifact",
]
