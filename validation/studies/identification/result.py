"""What `identify` returns: the identified arm, every parameter with its standard error or the reason it was left at
its start value, the residuals on the fit and the held-out split, and the identifiability statistics."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from softarm_fem.spec import ArmSpec
from validation.units import to_mm


@dataclass(frozen=True)
class ParameterEstimate:
    """One parameter after identification.

    An unidentifiable parameter keeps its start value and has no standard error; `reason` says why.
    """

    name: str
    unit: str  # SI unit of start, value and std_error
    start: float  # [unit] in the start arm
    value: float  # [unit] in the identified arm
    std_error: float | None  # [unit] linearised standard error; None where unidentifiable
    identifiable: bool
    reason: str = ""  # why it is unidentifiable ("" otherwise)

    def to_json(self) -> dict[str, Any]:
        """`{name, value, std_error, start, unit}` (SI, in `unit`; std_error null where unidentifiable)."""
        return {
            "name": self.name,
            "value": self.value,
            "std_error": self.std_error,
            "start": self.start,
            "unit": self.unit,
        }


@dataclass(frozen=True)
class PayloadResidual:
    """Held-out residual of the identified arm at one payload."""

    payload: float  # [kg]
    n: int  # [-] held-out samples at this payload
    rms: float  # [m] RMS over the samples' coordinates (pure noise of std sigma per coordinate gives sigma)
    max: float  # [m] largest residual norm |measured - FE| of a sample
    failed: int = 0  # [-] samples whose FE solve did not converge on the identified arm (not in rms and max)

    def to_json(self) -> dict[str, Any]:
        return {
            "payload_kg": self.payload,
            "n": self.n,
            "rms_mm": float(to_mm(self.rms)),
            "max_mm": float(to_mm(self.max)),
            "failed": self.failed,
        }


@dataclass(frozen=True, eq=False)
class SeriesFit:
    """The stage of the arm in time: the dynamic parameters fitted to step responses (rows after each series' first)."""

    n_fit: int  # [-] step responses fitted
    n_heldout: int  # [-] step responses held out
    fit_rms: float  # [m] RMS residual per coordinate over the fitted responses' rows
    heldout_rms: float  # [m] the same over the held-out responses, on the identified arm (NaN: none held out)
    singular_values: np.ndarray  # of the column-scaled Jacobian of the dynamic parameters, relative, descending [-]
    simulated_s: float  # [s] simulated time on the time-domain FE plant spent by the fit
    conditional_std_errors: dict[str, float] = field(default_factory=dict)
    """[unit] the dynamic parameters' standard errors with the statics held at their identified values; the
    estimates' `std_error` also counts the statics' uncertainty (empty: no statics were identified alongside)."""

    def to_json(self) -> dict[str, Any]:
        return {
            "conditional_std_errors": self.conditional_std_errors,
            "n_fit": self.n_fit,
            "n_heldout": self.n_heldout,
            "residual_rms_mm": float(to_mm(self.fit_rms)),
            "heldout_rms_mm": None if not np.isfinite(self.heldout_rms) else float(to_mm(self.heldout_rms)),
            "singular_values": [float(v) for v in self.singular_values],
            "simulated_s": self.simulated_s,
        }


RESIDUAL_MULTIPLE = 10.0
"""[-] A fit whose RMS residual per coordinate exceeds this many times the noise is not a result: pure noise of std
sigma gives sigma, and a model that explains the data leaves a few sigma at most."""


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """The outcome of `identify`.

    Attributes:
        spec: the identified arm (unidentifiable parameters at their start values).
        start_spec: the arm the fit started from.
        estimates: every requested parameter, in the order requested.
        fit_rms: RMS residual per coordinate on the static poses of the fit split [m] (NaN: no static parameter).
        heldout_rms: RMS residual per coordinate on the held-out static poses [m] (converged samples).
        heldout_by_payload: per payload, ascending.
        heldout_residuals: measured - FE tips of the held-out samples, (N_h, 3) [m] (NaN where not converged).
        heldout_payloads: (N_h,) [kg].
        singular_values: of the column-scaled Jacobian of all requested parameters at the first optimum, relative
            to the largest, descending [-] (the near-zero ones are the combinations the data do not see).
        correlation: (k, k) [-] between the identified parameters `correlation_names`, at the final optimum.
        correlation_names: the k identified parameters, in the order of `correlation`.
        noise: the residual scale of the fit [m] (the sensor noise; sets where a robust loss turns linear).
        loss: the least-squares loss ("linear", "soft_l1", ...).
        n_fit: fit samples [-].
        n_heldout: held-out samples [-].
        fe_solves: static FE solves spent [-] (every sample of every evaluated parameter vector).
        jacobians: finite-difference Jacobians computed [-].
        wall_s: wall time [s].
        message: the optimiser's last termination message.
        converged: whether every stage's last least-squares fit met its tolerances (False: it stopped at
            `max_nfev`).
        series: the stage of the arm in time, when the data hold step responses and dynamic parameters were fitted.
    """

    spec: ArmSpec
    start_spec: ArmSpec
    estimates: tuple[ParameterEstimate, ...]
    fit_rms: float
    heldout_rms: float
    heldout_by_payload: tuple[PayloadResidual, ...]
    heldout_residuals: np.ndarray
    heldout_payloads: np.ndarray
    singular_values: np.ndarray
    correlation: np.ndarray
    correlation_names: tuple[str, ...]
    noise: float
    loss: str
    n_fit: int
    n_heldout: int
    fe_solves: int
    jacobians: int
    wall_s: float
    message: str = ""
    converged: bool = True
    series: SeriesFit | None = None

    @property
    def identifiable(self) -> tuple[str, ...]:
        """Names of the parameters the data determine (fitted)."""
        return tuple(e.name for e in self.estimates if e.identifiable)

    @property
    def unidentifiable(self) -> dict[str, str]:
        """Name -> reason of the parameters left at their start values."""
        return {e.name: e.reason for e in self.estimates if not e.identifiable}

    @property
    def residual_verdict(self) -> str | None:
        """Why the fit is not a result (its RMS residual, static or of the step responses, above
        `RESIDUAL_MULTIPLE` times the noise: the model does not explain the measurements), or None."""
        worst = max((v for v in (self.fit_rms, self.series.fit_rms if self.series else math.nan) if v == v),
                    default=math.nan)  # fmt: skip
        if not (worst > RESIDUAL_MULTIPLE * self.noise):
            return None
        return (
            f"the fit's RMS residual {to_mm(worst):.4g} mm is {worst / self.noise:.0f} times the noise "
            f"{to_mm(self.noise):.3g} mm (at most {RESIDUAL_MULTIPLE:g}): the model does not explain these "
            "measurements (tips in another unit or frame, another arm, a loose mount?)"
        )

    def estimate(self, name: str) -> ParameterEstimate:
        """The estimate of parameter `name` (KeyError if it was not fitted)."""
        for e in self.estimates:
            if e.name == name:
                return e
        raise KeyError(f"parameter {name!r} was not part of this identification")

    def to_json(self) -> dict[str, Any]:
        """The report: SI values with their units, residuals in mm (names ending `_mm`)."""
        return {
            "parameters": [e.to_json() for e in self.estimates],
            "residual_rms_mm": float(to_mm(self.fit_rms)),
            "heldout_rms_mm": float(to_mm(self.heldout_rms)),
            "heldout_by_payload": [r.to_json() for r in self.heldout_by_payload],
            "identifiable": list(self.identifiable),
            "unidentifiable": [{"name": n, "reason": r} for n, r in self.unidentifiable.items()],
            "singular_values": [float(v) for v in self.singular_values],
            "fe_solves": self.fe_solves,
            "wall_s": self.wall_s,
            "series": None if self.series is None else self.series.to_json(),
            "residual_verdict": self.residual_verdict,
            "jacobians": self.jacobians,
            "stopping": self.message,
        }


def summary_line(result: IdentificationResult) -> str:
    """The residuals and the cost of an identification, in one line."""
    static = (
        f"fit RMS {to_mm(result.fit_rms):.3f} mm on {result.n_fit} static poses, held-out RMS "
        f"{to_mm(result.heldout_rms):.3f} mm on {result.n_heldout}"
        if np.isfinite(result.fit_rms)
        else f"statics not fitted, held-out RMS {to_mm(result.heldout_rms):.3f} mm on {result.n_heldout} static poses"
    )
    s = result.series
    series = (
        ""
        if s is None
        else f"; step responses: fit RMS {to_mm(s.fit_rms):.3f} mm on {s.n_fit}, held-out RMS "
        f"{to_mm(s.heldout_rms):.3f} mm on {s.n_heldout} ({s.simulated_s:.0f} s simulated)"
    )
    return f"{static}{series}; {result.fe_solves} static FE solves, {result.wall_s:.0f} s"


def payload_residuals(residuals: np.ndarray, payloads: np.ndarray) -> tuple[PayloadResidual, ...]:
    """Per-payload RMS and max of held-out residuals (N, 3) [m] (NaN rows: samples that did not converge)."""
    out = []
    for m in np.unique(payloads):
        rows = residuals[payloads == m]
        ok = np.isfinite(rows).all(axis=1)
        good = rows[ok]
        out.append(
            PayloadResidual(
                payload=float(m),
                n=int(ok.sum()),
                rms=rms(good),
                max=float(np.linalg.norm(good, axis=1).max()) if len(good) else float("nan"),
                failed=int((~ok).sum()),
            )
        )
    return tuple(out)


def rms(residuals: np.ndarray) -> float:
    """RMS over all coordinates [m] of residuals (N, 3) [m]; NaN for none."""
    r = np.asarray(residuals, dtype=float)
    return float(np.sqrt(np.mean(r**2))) if r.size else float("nan")


__all__ = [
    "IdentificationResult",
    "ParameterEstimate",
    "PayloadResidual",
    "SeriesFit",
    "payload_residuals",
    "rms",
    "summary_line",
]
