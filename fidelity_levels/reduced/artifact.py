"""The reduced model's artifact directory: `weights.pt` and `metadata.json`, written atomically, refused on mismatch.

`metadata.json` holds the shared artifact header (`softarm_fem.provenance.ARTIFACT_KEYS`: kind "reduced", format,
arm-spec hash and name, `metadata_sha256`), the config, package versions, seed, physics parameters by name,
normalisation, the SHA-256 of `weights.pt` and whatever the caller adds (dataset manifest hash, fit report).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from softarm_fem.errors import DamagedFileError, SoftarmInputError
from softarm_fem.provenance import (
    ArtifactKind,
    artifact_header,
    check_artifact,
    check_finite_tensors,
    check_sha256,
    load_tensors,
    package_versions,
    read_json,
    save_tensors,
    with_digest,
    write_json,
)
from softarm_fem.schema import SHA256, array, integer, number, obj
from softarm_fem.spec import ArmSpec

from .config import ReducedConfig

if TYPE_CHECKING:
    from .model import ReducedModel

ARTIFACT_FORMAT = 3  # 3: the shared artifact header (kind, spec_hash, ...); 2: lambda-consistent tangent stiffness
SCHEMA = obj(
    {
        "config": obj(
            {
                "points_per_arc": integer(1, 64),
                "points_per_passive": integer(1, 64),
                "sag_iterations": integer(0, 100),
                "relaxation": number(exclusive_minimum=0.0, maximum=1.5),
                "physics_fit_samples": integer(1, 10**7),
                "hidden": array(integer(1, 4096), min_items=1, max_items=16),
                "steps": integer(0, 10**7),
                "batch_size": integer(1, 10**6),
                "learning_rate": number(exclusive_minimum=0.0),
                "weight_decay": number(minimum=0.0),
                "validation_fraction": number(exclusive_minimum=0.0, exclusive_maximum=1.0),
                "payload_scale": number(exclusive_minimum=0.0),
                "seed": integer(0),
                "residual": {"type": "boolean"},
            }
        ),
        "weights_sha256": SHA256,
    }
)
"""The fields `load_artifact` reads (`softarm_fem.schema`); `ReducedConfig` checks the config's finer rules again."""
REDUCED_ARTIFACT = ArtifactKind(
    kind="reduced",
    format=ARTIFACT_FORMAT,
    title="reduced-model artifact",
    made="calibrated",
    remedy="recalibrate with `softarm calibrate`",
    digest=True,
    schema=SCHEMA,
)
"""The header a reduced-model artifact's metadata.json carries (`softarm_fem.provenance.check_artifact`)."""
WEIGHTS = "weights.pt"
METADATA = "metadata.json"


def save_artifact(model: ReducedModel, path: str | Path, metadata: dict[str, Any] | None = None) -> Path:
    """Write `model` as the artifact directory `path` (created); returns `path`.

    Args:
        model: the reduced model.
        path: artifact directory.
        metadata: extra entries for metadata.json (dataset manifest hash, fit report, ...).
    """
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    weights_sha256 = save_tensors(path / WEIGHTS, state)
    meta = {
        **artifact_header(model.spec, REDUCED_ARTIFACT),
        "config": dataclasses.asdict(model.config),
        "versions": package_versions(),
        "seed": model.config.seed,
        "physics_parameters": model.physics_parameters.to_dict(),
        "normalisation": {
            "pressure_lower_pa": model.p_lower.tolist(),
            "pressure_span_pa": model.p_span.tolist(),
            "payload_scale_kg": model.config.payload_scale,
            "residual_scale_m": model.residual_scale.tolist(),
        },
        "weights_sha256": weights_sha256,
        "created_unix": time.time(),
        **(metadata or {}),
    }
    # the digest covers every entry (config, normalisation, physics, the weights' hash): an edited metadata.json
    # changes what the artifact computes, so it is refused on load like an edited weights file
    write_json(path / METADATA, with_digest(meta), sort_keys=True)  # last: it names the weights written above
    return path


def read_metadata(path: str | Path, spec: ArmSpec | None = None) -> dict[str, Any]:
    """The metadata.json of the artifact directory `path`, checked (`check_artifact`; the arm only if `spec`).

    Raises:
        SoftarmInputError: no artifact there, not a reduced-model artifact of this format, edited, or (with `spec`)
            for another arm.
        DamagedFileError: metadata.json is not valid JSON, or a field is missing, mistyped or out of range.
    """
    meta_path = Path(path) / METADATA
    if not meta_path.is_file():
        raise SoftarmInputError(f"no reduced-model artifact at {path} (expected {METADATA}; `softarm calibrate`)")
    meta = read_json(meta_path, REDUCED_ARTIFACT.remedy)
    check_artifact(meta, spec, REDUCED_ARTIFACT, meta_path)
    return meta


def load_artifact(
    cls: type[ReducedModel], path: str | Path, spec: ArmSpec, map_location: str | torch.device = "cpu"
) -> ReducedModel:
    """Load the artifact directory `path` written by `save_artifact` as a `cls` for the arm `spec`.

    Raises:
        SoftarmInputError: no artifact at `path`, not a reduced-model artifact of this format, or calibrated for
            another arm.
        DamagedFileError: the weights do not match their recorded SHA-256, or the artifact is otherwise damaged.
    """
    path = Path(path)
    meta_path, weights_path = path / METADATA, path / WEIGHTS
    if not meta_path.is_file() or not weights_path.is_file():
        raise SoftarmInputError(f"no reduced-model artifact at {path} (expected {METADATA} and {WEIGHTS})")
    meta = read_metadata(path, spec)
    weights_sha256 = check_sha256(meta.get("weights_sha256"), WEIGHTS, meta_path)
    # tensors only, and the bytes recorded in the metadata (a damaged or edited weights file is refused)
    state = load_tensors(weights_path, weights_sha256, map_location=map_location)
    check_finite_tensors(state, weights_path)
    try:
        config_dict = dict(meta["config"])
        config_dict["hidden"] = tuple(config_dict["hidden"])
        model = cls(spec, ReducedConfig(**config_dict))
        model.load_state_dict(state)
    except (KeyError, TypeError, RuntimeError, ValueError) as exc:  # torch raises several kinds
        raise DamagedFileError(f"reduced-model artifact {path} is corrupted or incompatible: {exc}") from None
    model.metadata = meta
    return model.to(map_location)
