"""The result of a verification run (`VerificationReport`) and its JSON document."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from validation.studies.verification.cases import CaseResult
from validation.studies.verification.mesh import MeshConvergence
from validation.studies.verification.model_form import ModelFormRow


@dataclass
class VerificationReport:
    """All cases of a verification run."""

    cases: list[CaseResult]
    mesh_convergence: MeshConvergence | None
    quick: bool
    elapsed_s: float
    spec_hash: str
    model_form: list[ModelFormRow] = field(default_factory=list)  # the ground truth's modelling spread
    only: tuple[str, ...] | None = None  # the families a `--only` run was restricted to; None: every family

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.cases)

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of `softarm verify --json`: passed, quick, elapsed_s, spec_hash, cases (one dict per
        `CaseResult`), mesh_convergence and model_form (rows choice, payload_g, mean_mm, max_mm, poses, reason); and
        only (the families run) for a run restricted to some families."""

        def clean(x: object) -> object:
            if isinstance(x, float) and not math.isfinite(x):
                return None
            return x

        cases = [{k: clean(v) for k, v in asdict(c).items()} for c in self.cases]
        out: dict[str, Any] = {
            "passed": self.passed,
            "quick": self.quick,
            "elapsed_s": self.elapsed_s,
            "spec_hash": self.spec_hash,
        }
        out["cases"] = cases
        out["mesh_convergence"] = (
            {k: clean(v) for k, v in asdict(self.mesh_convergence).items()} if self.mesh_convergence else None
        )
        out["model_form"] = [{k: clean(v) for k, v in row.to_dict().items()} for row in self.model_form]
        if self.only is not None:
            out["only"] = list(self.only)
        return out

    @staticmethod
    def from_dict(data: dict[str, Any]) -> VerificationReport:
        """The report back from its JSON document (`to_dict`); the nulls that stood for NaN become NaN again."""
        cases = [CaseResult(**{k: _nan_if_none(k, v) for k, v in c.items()}) for c in data["cases"]]
        mc = data.get("mesh_convergence")
        mesh = MeshConvergence(**{k: _nan_if_null(v) for k, v in mc.items()}) if mc else None
        rows = [ModelFormRow(**{k: _nan_if_null(v) for k, v in r.items()}) for r in data["model_form"]]
        only = data.get("only")
        return VerificationReport(
            cases,
            mesh,
            data["quick"],
            data["elapsed_s"],
            data["spec_hash"],
            rows,
            None if only is None else tuple(only),
        )


_OPTIONAL_CASE_FIELDS = ("reference", "tolerance")  # None there means "informative", not NaN


def _nan_if_none(key: str, value: Any) -> Any:
    return math.nan if value is None and key not in _OPTIONAL_CASE_FIELDS else value


def _nan_if_null(value: Any) -> Any:
    """A JSON value back from `to_dict`, where NaN was written as null."""
    return math.nan if value is None else value
