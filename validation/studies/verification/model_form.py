"""The ground truth's own uncertainty: how far the tip moves between modelling choices a researcher could defend.

A sim-to-sim gap below this spread says nothing about a real arm. Each row changes one choice of the default FE
model (`FESettings()`) and reports the tip difference to the default over random poses, per payload:

- ``no_shear``: GA x 100 (an unshearable rod: 1 % of the shear compliance is left). Default: shear on; the chambered
  silicone section is short and soft (L/R ~ 5 per module), so a shear-rigid rod overstates its stiffness.
- ``shear_coefficient_solid_disc``: k = 0.9 (a solid circle) instead of the holed section's Saint-Venant value.
  Default: the real section's constant.
- ``shear_coefficient_cowper``: Cowper's k of the same flexure solution (0.644 on the default arm) instead of the
  energy-equivalent one (0.611). Default: the energy definition, since the GE beam stores shear energy V^2 / 2 GA.
- ``torsion_polar``: J = Ip = 2 I instead of the holed section's Saint-Venant J (Ip is exact only for solid or
  concentric sections). Default: the real section's constant.
- ``tangent_modulus_rest``: EA, EI with 4 mu at every pressure, ignoring the chambers' pre-stretch. Default: the chamber
  law's tangent lambda E_t(lambda), per actuated length, which is what gravity and payload perturb.
- ``ancf_cable``: Exudyn's ANCF cable (no shear, no torsion, not objective out of plane) instead of the GE beam.
  Default: the GE beam, objective with shear and torsion.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, replace

import numpy as np
from scipy.stats import qmc

from softarm_fem.fe_model import ArmFEModel, FESettings
from softarm_fem.spec import NUM_CHAMBERS, ArmSpec
from validation.paper import PAYLOADS_G

MODEL_FORM_CHOICES: dict[str, tuple[dict, str]] = {
    "no_shear": ({"shear_stiffness_factor": 1e2}, "default keeps shear: a short, soft chambered section"),
    "shear_coefficient_solid_disc": (
        {"shear_coefficient": "solid_disc"},
        "default: Saint-Venant k of the holed section",
    ),
    "shear_coefficient_cowper": (
        {"shear_coefficient": "cowper"},
        "default: energy-equivalent k (the rod's shear energy); Cowper's matches mean displacements",
    ),
    "torsion_polar": ({"torsion_constant": "polar"}, "default: Saint-Venant J of the holed section (J < Ip)"),
    "tangent_modulus_rest": (
        {"tangent_modulus": "rest"},
        "default: the chamber law's tangent lambda E_t(lambda) about the actuated state",
    ),
    "ancf_cable": ({"formulation": "ancf_cable"}, "default: GE beam (objective, shear, torsion)"),
}
"""name -> (the `FESettings` fields it changes, why the default is what it is)."""


@dataclass(frozen=True)
class ModelFormRow:
    """Tip difference between one alternative choice and the default FE model."""

    choice: str
    payload_g: float  # [g]
    mean_mm: float  # [mm] mean |tip(choice) - tip(default)| over the poses
    max_mm: float  # [mm]
    poses: int  # [-] poses that both models solved
    reason: str  # why the default is the default

    def to_dict(self) -> dict[str, str | float | int]:
        return asdict(self)


def random_poses(spec: ArmSpec, count: int, seed: int = 0) -> np.ndarray:
    """Scrambled-Sobol pressure sets (count, 6) [Pa] inside the spec's bounds."""
    lower, upper = spec.pressure_bounds
    # the first `count` points of a power-of-two Sobol sample (scipy warns on other sizes)
    unit = qmc.Sobol(NUM_CHAMBERS, scramble=True, seed=seed).random_base2(max(count - 1, 0).bit_length())[:count]
    return lower + unit * (upper - lower)


def model_form_table(
    spec: ArmSpec,
    payloads_g: tuple[float, ...] = PAYLOADS_G,
    poses: int = 16,
    seed: int = 0,
    choices: tuple[str, ...] | None = None,
    base: FESettings | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[ModelFormRow]:
    """Tip spread over the modelling choices (`MODEL_FORM_CHOICES`), per payload, on `poses` random poses.

    A pose that one of the two models fails to solve is left out of that row and the row says how many remained.
    """
    base = base or FESettings()
    say = progress or (lambda _s: None)
    p = random_poses(spec, poses, seed)
    names = choices or tuple(MODEL_FORM_CHOICES)
    default = ArmFEModel(spec, base)
    reference = {g: _tips(default, p, g) for g in payloads_g}
    rows = []
    for name in names:
        changes, reason = MODEL_FORM_CHOICES[name]
        say(name)
        model = ArmFEModel(spec, replace(base, **changes))
        for g in payloads_g:
            tips = _tips(model, p, g)
            ok = np.isfinite(tips[:, 0]) & np.isfinite(reference[g][:, 0])
            d = np.linalg.norm(tips[ok] - reference[g][ok], axis=1) * 1e3
            rows.append(
                ModelFormRow(
                    name,
                    float(g),
                    float(d.mean()) if d.size else float("nan"),
                    float(d.max()) if d.size else float("nan"),
                    int(ok.sum()),
                    reason,
                )
            )
    return rows


def _tips(model: ArmFEModel, pressures: np.ndarray, payload_g: float) -> np.ndarray:
    """FE tips (B, 3) [m], NaN rows where the solve did not converge."""
    sols = model.solve_sequence(pressures, np.full(len(pressures), payload_g * 1e-3))
    return np.array([s.tip if not isinstance(s, Exception) else np.full(3, np.nan) for s in sols])


__all__ = ["MODEL_FORM_CHOICES", "ModelFormRow", "model_form_table", "random_poses"]
