"""Chamber mechanics (paper §2.2, first mapping): pressure -> axial stretch -> chamber length.

Fibres hold the circumferential stretch at 1, so an incompressible Neo-Hookean wall in equilibrium with the chamber
pressure gives, per chamber, `p A_c = mu A_w (lambda - lambda^-3)`. The left side is monotone in lambda
(d/d lambda = 1 + 3 lambda^-4 > 0), so the stretch is the unique root, found by Newton's method from lambda = 1.
Works on numpy arrays and torch tensors (differentiable: the last Newton step carries the exact implicit gradient).
"""

from __future__ import annotations

import numpy as np
import torch

from ._backend import Array, asarray_like
from .sections import chamber_area, wall_area_per_chamber
from .spec import CHAMBERS_PER_SEGMENT, NUM_CHAMBERS, ArmSpec

NEWTON_ITERATIONS = 7  # from lambda = 1 + q the residual is at round-off after 5 steps for q <= 3; 2 spare


def load_ratio(spec: ArmSpec) -> np.ndarray:
    """Per-chamber factor c_i [1/Pa] with q_i = c_i p_i = p_i A_c,i / (mu_i A_w), shape (6,)."""
    c = np.empty(NUM_CHAMBERS)
    for k in range(NUM_CHAMBERS):
        seg = k // CHAMBERS_PER_SEGMENT
        a_c = chamber_area(spec, seg) * spec.area_scale[k]
        mu = spec.material.shear_modulus * spec.modulus_scale[k]
        c[k] = a_c / (mu * wall_area_per_chamber(spec, seg))
    return c


def stretch_from_load(q: Array) -> Array:
    """Solve lambda - lambda^-3 = q for lambda > 0 (elementwise; q >= 0 in practice).

    Args:
        q: dimensionless load p A_c / (mu A_w), any shape, numpy or torch.
    """
    if isinstance(q, torch.Tensor):
        with torch.no_grad():
            lam = _newton(q.detach(), torch.ones_like(q))
        # one differentiable Newton step at the converged root: value unchanged, d lambda/dq = 1/f'(lambda) exact
        inv = 1.0 / lam
        inv3 = inv * inv * inv
        return lam - (lam - inv3 - q) / (1.0 + 3.0 * inv3 * inv)
    return _newton(np.asarray(q, dtype=float), np.ones_like(q, dtype=float))


def _newton(q: Array, lam: Array) -> Array:
    # f(lambda) = lambda - lambda^-3 is increasing and concave, so from any start the first Newton step lands at or
    # below the root and the iterates then rise monotonically to it; lambda = 1 + q is a close start (f(1+q) >= q)
    lam = lam + q.clip(min=0) if isinstance(q, torch.Tensor) else lam + np.clip(q, 0, None)
    for _ in range(NEWTON_ITERATIONS):
        inv = 1.0 / lam
        inv3 = inv * inv * inv  # products, not pow: the cheaper kernel in torch
        lam = lam - (lam - inv3 - q) / (1.0 + 3.0 * inv3 * inv)
    return lam


def chamber_stretches(pressures: Array, spec: ArmSpec) -> Array:
    """Axial stretch of every chamber, shape (B, 6) [-], from gauge pressures (B, 6) [Pa]."""
    return stretch_from_load(pressures * asarray_like(load_ratio(spec), pressures))


def chamber_lengths(pressures: Array, spec: ArmSpec) -> Array:
    """Chamber lengths l_i = lambda_i L_0 [m], shape (B, 6), from gauge pressures (B, 6) [Pa].

    Numpy in, numpy out; torch in, torch out (same dtype and device, differentiable).
    """
    return chamber_stretches(pressures, spec) * _rest_lengths(spec, pressures)


def _rest_lengths(spec: ArmSpec, like: Array) -> Array:
    """Unpressurised chamber lengths L_0 [m], shape (6,), on the backend of `like`."""
    return asarray_like([s.active_length for s in spec.segments for _ in range(CHAMBERS_PER_SEGMENT)], like)


def chamber_lengths_and_slopes(pressures: Array, spec: ArmSpec) -> tuple[Array, Array]:
    """Chamber lengths (B, 6) [m] and their slopes d l_i / d p_i (B, 6) [m/Pa] (the law is per chamber, so the
    Jacobian is diagonal): from lambda - lambda^-3 = c p, d lambda / d p = c / (1 + 3 lambda^-4)."""
    ratio = asarray_like(load_ratio(spec), pressures)
    rest = _rest_lengths(spec, pressures)
    lam = stretch_from_load(pressures * ratio)
    inv2 = 1.0 / (lam * lam)
    return lam * rest, rest * ratio / (1.0 + 3.0 * inv2 * inv2)


def pressures_from_stretches(stretches: Array, spec: ArmSpec) -> Array:
    """Inverse of the chamber law: gauge pressure [Pa] (B, 6) that holds each chamber at `stretches` (B, 6)."""
    return (stretches - stretches**-3) / asarray_like(load_ratio(spec), stretches)
