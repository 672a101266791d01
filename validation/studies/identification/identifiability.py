"""How well tip data determine each fitted parameter: the linearised least-squares statistics at the optimum, and
which parameters they cannot determine.

At the optimum x* of the residual r(x) = tips_measured - tips_FE(x) (m = 3 N numbers) with Jacobian J = dr/dx
(m x n, in the dimensionless variables of `parameters.Parameter`):

- the singular values of the column-scaled Jacobian J D^-1 (D = diag of the column norms), relative to the largest,
  say which combinations of parameters the data see (a column scaling makes them independent of the units);
- the covariance of x is (J^T J)^-1 s^2 with s^2 = |r|^2 / (m - n) (noise estimated from the fit residual), computed
  from the SVD of J D^-1 so that a near-singular J does not lose accuracy in a matrix inverse; its square-rooted
  diagonal gives the standard errors, its normalisation the correlations.

A parameter is *unidentifiable* when

1. its column is zero (the tips do not depend on it), or
2. it dominates a near-null direction: a singular value below `NULL_RATIO` of the largest (the data see only a
   combination of it with other parameters; its standard error is then numerically meaningless), or
3. its standard error in x exceeds `SE_THRESHOLD`: the data pin it to no better than half of its plausible
   deviation from the description (`Parameter.span`: 20 % for a modulus, density or chamber scale, 0.1 kg for the
   tip mass, 0.05 rad for a mounting angle, 10 mm for the base position), so a fitted value would mostly be noise.

With a robust loss the same linearised statistics are taken at the robust optimum (an outlier then inflates s^2,
so the standard errors err on the large side).

`select` removes such parameters one at a time, the worst first, and recomputes the statistics of the rest from the
same Jacobian (removing a column is exact for the linearised problem), so of a degenerate pair only one is removed
and the other keeps the combination the data do see.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .parameters import Parameter

SE_THRESHOLD = 0.5
"""[-] largest standard error in x (in units of the parameter's plausible deviation `span`) of an identifiable
parameter."""

NULL_RATIO = 1e-6
"""[-] a singular value of the column-scaled Jacobian below this fraction of the largest is a null direction (an
exact degeneracy, up to the finite-difference accuracy ~1e-5 of the columns the statistics test catches)."""

NULL_MEMBER = 0.2
"""[-] a parameter whose component in a null singular vector exceeds this is named as part of the combination."""

STEP_SE = 0.05
"""[standard errors] a least-squares fit is converged when its Gauss-Newton step moves every parameter by less than
this fraction of the parameter's standard error (`gauss_newton_step`). Measured on the 300-sample identification of
docs/measurements.md: the step falls by ~1/3 per Jacobian to a floor of 0.03-0.05 (the finite-difference Jacobian
and the FE solves' tolerance), and the stop at 0.033 lay 0.087 standard errors from the fully converged fit; a lower
threshold would wait on that floor for nothing."""


@dataclass(frozen=True)
class Statistics:
    """Linearised least-squares statistics at an optimum, for the parameters `names` (Jacobian columns, in order).

    Attributes:
        names: the parameters, (n,).
        singular_values: of the column-scaled Jacobian, relative to the largest, descending, (n,) [-].
        singular_vectors: right singular vectors (rows), (n, n) [-], in the column-scaled variables.
        std_x: standard errors of the x variables, (n,) [-] (inf for a zero column).
        column_norms: |dr/dx_i|, (n,) [m per unit of x]; 0 where the tips do not depend on a parameter.
        correlation: (n, n) [-].
        s2: residual variance per coordinate [m^2], |r|^2 / (m - n).
        dof: m - n [-].
    """

    names: tuple[str, ...]
    singular_values: np.ndarray
    singular_vectors: np.ndarray
    std_x: np.ndarray
    column_norms: np.ndarray
    correlation: np.ndarray
    s2: float
    dof: int


def statistics(
    jac: np.ndarray, residual: np.ndarray, names: Sequence[str], noise_variance: float | None = None
) -> Statistics:
    """The statistics of the module docstring.

    Args:
        jac: dr/dx, shape (m, n) [m per unit of x].
        residual: r at the optimum, shape (m,) [m].
        names: the n parameter names.
        noise_variance: s^2 [m^2] to use instead of the estimate |r|^2 / (m - n) (a prediction before the fit,
            from the declared measurement noise).

    Raises:
        ValueError: m <= n (no degrees of freedom left to estimate the noise).
    """
    jac = np.asarray(jac, dtype=float)
    m, n = jac.shape
    if m <= n:
        raise ValueError(f"{m} residuals cannot determine {n} parameters and the noise; need more than {n}")
    dof = m - n
    s2 = float(np.dot(residual, residual)) / dof if noise_variance is None else float(noise_variance)
    norms = np.linalg.norm(jac, axis=0)
    live = norms > 0.0
    scaled = jac[:, live] / norms[live]
    _, sv, vt = np.linalg.svd(scaled, full_matrices=False)
    singular = np.zeros(n)
    vectors = np.zeros((n, n))
    singular[: len(sv)] = sv / sv[0] if len(sv) and sv[0] > 0 else sv
    vectors[: len(sv)][:, live] = vt
    # cov(x) = D^-1 V S^-2 V^T D^-1 s^2
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(sv > 0, 1.0 / sv, np.inf)
        weighted = vt.T * inv  # V S^-1
        cov_scaled = weighted @ weighted.T
        cov = np.full((n, n), np.nan)
        cov[np.ix_(live, live)] = cov_scaled / np.outer(norms[live], norms[live]) * s2
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        std[~live] = np.inf
        corr = cov / np.outer(std, std)
    np.fill_diagonal(corr, 1.0)
    return Statistics(tuple(names), singular, vectors, std, norms, corr, s2, dof)


def gauss_newton_step(jac: np.ndarray, residual: np.ndarray, noise_variance: float | None = None) -> float:
    """The largest |dx_i| / std_x_i of the Gauss-Newton step dx = -J^+ r from the current point, in units of each
    parameter's standard error (`statistics`): how far the linearised least squares would still move the least
    determined estimate, relative to what the data can tell; 0 for a zero column.

    The standard errors take the smaller of the noise estimated from r and `noise_variance`: far from the optimum
    the residual holds the misfit too, and standard errors inflated by it would call a fit converged at its start.

    Args:
        jac: dr/dx at the current point, (m, n) [m per unit of x].
        residual: r at the current point, (m,) [m].
        noise_variance: the declared measurement noise's variance per coordinate [m^2], or None (the estimate only).
    """
    jac = np.asarray(jac, dtype=float)
    names = [str(i) for i in range(jac.shape[1])]
    estimated = statistics(jac, residual, names).s2
    s2 = estimated if noise_variance is None else min(estimated, float(noise_variance))
    st = statistics(jac, residual, names, s2)
    live = st.column_norms > 0.0
    scaled = jac[:, live] / st.column_norms[live]
    step = np.zeros(jac.shape[1])
    step[live] = np.linalg.lstsq(scaled, -np.asarray(residual, dtype=float), rcond=None)[0] / st.column_norms[live]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(np.isfinite(st.std_x) & (st.std_x > 0), np.abs(step) / st.std_x, 0.0)
    return float(ratio.max()) if ratio.size else 0.0


@dataclass(frozen=True)
class Verdict:
    """Why one parameter was found unidentifiable."""

    name: str
    reason: str


def select(
    jac: np.ndarray,
    residual: np.ndarray,
    parameters: Sequence[Parameter],
    values: Sequence[float] | np.ndarray,
    se_threshold: float = SE_THRESHOLD,
    null_ratio: float = NULL_RATIO,
    noise_variance: float | None = None,
) -> tuple[list[int], list[Verdict]]:
    """The parameters the data determine, removing the unidentifiable ones one at a time (module docstring).

    Args:
        jac: dr/dx at the optimum, (m, n) [m per unit of x].
        residual: r at the optimum, (m,) [m].
        parameters: the n parameters (columns of `jac`).
        values: their fitted values [unit] (for the messages).
        se_threshold: `SE_THRESHOLD`.
        null_ratio: `NULL_RATIO`.
        noise_variance: see `statistics`.

    Returns:
        (indices of the identifiable parameters, in order; a `Verdict` for each removed one, in removal order).
    """
    keep = list(range(len(parameters)))
    removed: list[Verdict] = []
    while keep:
        names = [parameters[i].name for i in keep]
        st = statistics(jac[:, keep], residual, names, noise_variance)
        found = _worst(st, [parameters[i] for i in keep], [values[i] for i in keep], se_threshold, null_ratio)
        if found is None:
            break
        k, reason = found
        removed.append(Verdict(names[k], reason))
        del keep[k]
    return keep, removed


def _worst(
    st: Statistics,
    parameters: Sequence[Parameter],
    values: Sequence[float] | np.ndarray,
    se_threshold: float,
    null_ratio: float,
) -> tuple[int, str] | None:
    """(index, reason) of the least determined parameter if any is unidentifiable, else None."""
    zero = np.flatnonzero(st.column_norms == 0.0)
    if len(zero):
        return int(zero[0]), "the tips do not depend on it (zero Jacobian column)"
    smallest = int(np.argmin(st.singular_values))
    ratio = float(st.singular_values[smallest])
    if ratio < null_ratio:
        v = st.singular_vectors[smallest]
        k = int(np.argmax(np.abs(v)))
        with_ = [st.names[j] for j in np.flatnonzero(np.abs(v) > NULL_MEMBER * np.abs(v).max()) if j != k]
        combo = f" together with {', '.join(with_)}" if with_ else ""
        return k, (
            f"lies in a null direction of the column-scaled Jacobian{combo} (singular value {ratio:.1e} of the "
            f"largest < {null_ratio:.0e}): the tips see only a combination"
        )
    k = int(np.argmax(st.std_x))
    if not st.std_x[k] > se_threshold:
        return None
    p, value = parameters[k], values[k]
    se = p.std_error(value, float(st.std_x[k]))
    partner = ""
    if len(st.names) > 1:
        r = st.correlation[k].copy()
        r[k] = 0.0
        j = int(np.argmax(np.abs(r)))
        partner = f"; most correlated with {st.names[j]} (r = {r[j]:+.2f})"
    return k, (
        f"standard error {se:.3g} {p.unit} is {st.std_x[k]:.2f} of its plausible deviation "
        f"{p.span_at(value):.3g} {p.unit} (threshold {se_threshold:g}){partner}"
    )


__all__ = [
    "NULL_RATIO",
    "SE_THRESHOLD",
    "STEP_SE",
    "Statistics",
    "Verdict",
    "gauss_newton_step",
    "select",
    "statistics",
]
