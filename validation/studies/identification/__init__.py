"""Identification of the FE ground truth's physical parameters from measured tips (`softarm identify`).

A lab's arm differs from its description by 5-20 % (silicone modulus, chamber areas, tip mass, mounting). `identify`
fits the FE model's parameters to measured static tips by nonlinear least squares and reports, for each parameter,
its standard error or why the data cannot determine it (the parameter then keeps its start value).

What static tips can and cannot separate (the chamber law p A_c = mu A_w (lambda - lambda^-3), softarm_fem.chamber;
the beam stiffnesses ~ mu, softarm_fem.sections; loads m g):

- The actuation sees each chamber's area_scale / (mu modulus_scale) only; the modulus scale is separated from the area
  scale only by the bending stiffness, a module's stretch-weighted mean of its three wall moduli (weakly).
- Statics depend on the loads only through load / stiffness: scaling mu, every area scale, the density and the
  tip load (payload + tip_mass) by one factor leaves every tip unchanged (the actuation keeps area / mu, the sag keeps
  load / stiffness). Only a known mass breaks the symmetry: the connector (30 g of ~0.8 kg) and, above all, the
  payload. With data at two or more payloads the known payload difference fixes the absolute stiffness; at a single
  payload mu, the density and the area scales are determined only through the connector mass, poorly.
- The base position is a plain offset of every tip, the mounting angles a rotation about the base (which, unlike a
  rigid rotation, also tilts gravity relative to the arm): both separable.

Step responses (a sample_id series of two or more rows) add what the statics cannot see: the damping ratio and the
actuation time constant (and, when named, the dead time), fitted in a second stage on the time-domain FE plant.

Modules: `parameters` (what can be fitted, and the least-squares variables), `identifiability` (standard errors,
correlations, singular values; which parameters are unidentifiable; when a fit is converged), `fit` (`identify`
and its `IdentifyConfig`), `stages` (one least-squares stage: screen, fit, refit; the propagation of the statics'
uncertainty), `evaluator` (the FE side: observations, residual, finite-difference Jacobian), `result`
(`IdentificationResult`), `output` (the files of an identification), `figure` (the held-out residual plot).
"""

from .figure import plot_residuals
from .fit import FD_STEP, LOSSES, MAX_HOLDOUT, IdentifyConfig, identify
from .identifiability import (
    NULL_RATIO,
    SE_THRESHOLD,
    STEP_SE,
    Statistics,
    Verdict,
    gauss_newton_step,
    select,
    statistics,
)
from .parameters import (
    DEFAULT_DYNAMIC_PARAMETERS,
    DEFAULT_PARAMETERS,
    GROUPS,
    PARAMETERS,
    Parameter,
    apply_values,
    resolve_parameters,
    rotation_angles,
    valid_names,
)
from .result import IdentificationResult, ParameterEstimate, PayloadResidual, SeriesFit

__all__ = [
    "DEFAULT_DYNAMIC_PARAMETERS",
    "DEFAULT_PARAMETERS",
    "FD_STEP",
    "GROUPS",
    "LOSSES",
    "MAX_HOLDOUT",
    "NULL_RATIO",
    "PARAMETERS",
    "SE_THRESHOLD",
    "STEP_SE",
    "IdentificationResult",
    "IdentifyConfig",
    "Parameter",
    "ParameterEstimate",
    "PayloadResidual",
    "SeriesFit",
    "Statistics",
    "Verdict",
    "apply_values",
    "gauss_newton_step",
    "identify",
    "plot_residuals",
    "resolve_parameters",
    "rotation_angles",
    "select",
    "statistics",
    "valid_names",
]
