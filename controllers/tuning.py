"""The tuning of the model-based controllers in time: what `softarm tune` chose on the dynamic reduced model, per
control rate, and the file `softarm evaluate --time` reads it from.

A `Tuning` is an artifact like the calibrated models: it records the arm it was made for, the dynamic reduced model
it was tuned on (its folder's metadata digest) and, per rate, each controller's setting beside the number it came
from (the gain limit, the modal period). The procedure that fills it is `validation.studies.tuning`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import (
    ArtifactKind,
    artifact_header,
    check_artifact,
    package_versions,
    read_json,
    with_digest,
    write_json,
)
from softarm_fem.schema import NAME, SHA256, array, integer, number, obj

TUNING_FILE = "tuning.json"
_RATE = obj(
    {
        "control_hz": number(exclusive_minimum=0.0, maximum=1000.0),
        "lead": number(minimum=0.0, maximum=10.0),
        "first_mode_hz": number(exclusive_minimum=0.0),
        "filter_length": integer(1, 10**4),
        "integral_gain_limit": number(minimum=0.0),
        "integral_gain": number(minimum=0.0),
        "jacobian_gain_limit": number(minimum=0.0),
        "jacobian_gain": number(minimum=0.0),
        "gain_margin": number(exclusive_minimum=0.0),
        "phase_margin_deg": number(minimum=-360.0, maximum=360.0),
        "mpc_horizon": number(exclusive_minimum=0.0, maximum=60.0),
    }
)
SCHEMA = obj(
    {
        "rates": array(_RATE, min_items=1, max_items=100),
        "model": NAME | {"maxLength": 4096},
        "model_digest": SHA256,
        "poses": integer(1),
        "procedure": {"type": "string"},
    }
)
"""The fields `Tuning.load` reads (`softarm_fem.schema`)."""
TUNING_ARTIFACT = ArtifactKind(
    "tuning", 1, "controller tuning", "tuned", "tune again with `softarm tune`", digest=True, schema=SCHEMA
)


@dataclass(frozen=True)
class RateTuning:
    """The settings of the model-based controllers at one control rate, and where each came from."""

    control_hz: float  # [Hz] the loop's rate
    lead: float  # [s] the feedforward's lead (the arm's lags: T / 2 + dead time + time constant)
    first_mode_hz: float  # [Hz] lowest first bending frequency of the dynamic reduced model over the tuning poses
    filter_length: int  # [-] M, the integral controller's moving average: one period of that mode in control steps
    integral_gain_limit: float  # [1/s] smallest k_max (closed loop on the linearised model unstable) over the poses
    integral_gain: float  # [1/s] k_i = integral_gain_limit / gain_margin
    jacobian_gain_limit: float  # [-] largest stable fraction of the Jacobian loop's full step, smallest over poses
    jacobian_gain: float  # [-] jacobian_gain_limit / gain_margin
    gain_margin: float  # [-] the design gain margin (2: 6 dB)
    phase_margin_deg: float  # [deg] smallest phase margin of the integral loop at its gain over the poses
    mpc_horizon: float  # [s] MPC horizon: at least one period of the lowest first mode, at least 1 s

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise SoftarmInputError(f"tuning {name} {value!r} must be a finite number")


@dataclass(frozen=True)
class Tuning:
    """The tuning at each control rate, for one arm and one dynamic reduced model."""

    rates: tuple[RateTuning, ...]
    model: str  # the dynamic reduced model it was tuned on (its artifact folder, as given)
    model_digest: str  # that model's metadata digest (`metadata_sha256`)
    poses: int  # [-] linearisation points (targets x payloads) the limits are the smallest over
    procedure: str  # one paragraph: what was tuned on what

    def at(self, control_hz: float) -> RateTuning:
        """The tuning at `control_hz` [Hz].

        Raises:
            SoftarmInputError: no entry at that rate (the message lists the rates tuned).
        """
        for r in self.rates:
            if abs(r.control_hz - control_hz) <= 1e-9 * max(1.0, control_hz):
                return r
        tuned = ", ".join(f"{r.control_hz:g}" for r in self.rates)
        raise SoftarmInputError(
            f"no tuning at {control_hz:g} Hz (tuned at {tuned} Hz): run `softarm tune --control-hz {control_hz:g}`"
        )

    def save(self, path: str | Path, spec: ArmSpec) -> Path:
        """Write the tuning as JSON to `path` atomically, with the arm's header, the versions and a digest."""
        meta: dict[str, Any] = {**artifact_header(spec, TUNING_ARTIFACT), "versions": package_versions()}
        meta.update({"rates": [asdict(r) for r in self.rates], "model": self.model, "model_digest": self.model_digest})
        meta.update({"poses": self.poses, "procedure": self.procedure})
        return write_json(path, with_digest(meta))

    @classmethod
    def load(cls, path: str | Path, spec: ArmSpec) -> Tuning:
        """The tuning in `path`, checked against the arm.

        Raises:
            SoftarmInputError: no such file, not a tuning file, edited, or made for another arm.
            DamagedFileError: not JSON, or a field missing, mistyped or out of range.
        """
        p = Path(path)
        if not p.is_file():
            raise SoftarmInputError(f"tuning file {p} does not exist: run `softarm tune`")
        meta = read_json(p, TUNING_ARTIFACT.remedy)
        check_artifact(meta, spec, TUNING_ARTIFACT, p)  # every field typed and in range (SCHEMA)
        fields = {f.name for f in dataclasses.fields(RateTuning)}
        rates = tuple(RateTuning(**{k: v for k, v in r.items() if k in fields}) for r in meta["rates"])
        return cls(rates, str(meta["model"]), str(meta["model_digest"]), int(meta["poses"]), str(meta["procedure"]))


__all__ = ["TUNING_ARTIFACT", "TUNING_FILE", "RateTuning", "Tuning"]
