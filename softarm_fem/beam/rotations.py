"""Rotations and reference-curve geometry of a beam chain: Euler parameters, rotation vectors, arc lengths.

All functions are batched over the leading axis where their shapes say so; angles are in radians.
"""

from __future__ import annotations

import math

import numpy as np


def euler_parameters(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (e0, e1, e2, e3) of a rotation matrix, shape (3, 3) -> (4,), e0 >= 0."""
    r = np.asarray(rotation, dtype=float)
    # Shepperd's method: pivot on the largest of the four squared components for accuracy
    tr = np.trace(r)
    comps = np.array([tr, r[0, 0], r[1, 1], r[2, 2]])
    k = int(np.argmax(comps))
    if k == 0:
        e0 = 0.5 * math.sqrt(1.0 + tr)
        e = [e0, (r[2, 1] - r[1, 2]) / (4 * e0), (r[0, 2] - r[2, 0]) / (4 * e0), (r[1, 0] - r[0, 1]) / (4 * e0)]
    elif k == 1:
        e1 = 0.5 * math.sqrt(1.0 + 2 * r[0, 0] - tr)
        e = [(r[2, 1] - r[1, 2]) / (4 * e1), e1, (r[0, 1] + r[1, 0]) / (4 * e1), (r[0, 2] + r[2, 0]) / (4 * e1)]
    elif k == 2:
        e2 = 0.5 * math.sqrt(1.0 + 2 * r[1, 1] - tr)
        e = [(r[0, 2] - r[2, 0]) / (4 * e2), (r[0, 1] + r[1, 0]) / (4 * e2), e2, (r[1, 2] + r[2, 1]) / (4 * e2)]
    else:
        e3 = 0.5 * math.sqrt(1.0 + 2 * r[2, 2] - tr)
        e = [(r[1, 0] - r[0, 1]) / (4 * e3), (r[0, 2] + r[2, 0]) / (4 * e3), (r[1, 2] + r[2, 1]) / (4 * e3), e3]
    q = np.array(e)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def euler_parameters_batch(rotations: np.ndarray) -> np.ndarray:
    """Vectorised `euler_parameters`: rotation matrices (K, 3, 3) -> unit quaternions (K, 4), e0 >= 0."""
    r = np.asarray(rotations, dtype=float)
    tr = np.trace(r, axis1=1, axis2=2)
    # m = 4 e e^T from the matrix entries; Shepperd: take the row of the largest diagonal entry, for accuracy at
    # every angle (that row is 4 e_k e, so normalising it gives e up to the sign of e_k)
    m = np.empty((len(r), 4, 4))
    m[:, 0, 0] = 1.0 + tr
    for i in range(3):
        m[:, i + 1, i + 1] = 1.0 + 2.0 * r[:, i, i] - tr
    for i, j, k in ((0, 2, 1), (1, 0, 2), (2, 1, 0)):  # e0 e_(i+1) from the skew part
        m[:, 0, i + 1] = m[:, i + 1, 0] = r[:, j, k] - r[:, k, j]
    for i, j in ((0, 1), (0, 2), (1, 2)):  # e_(i+1) e_(j+1) from the symmetric part
        m[:, i + 1, j + 1] = m[:, j + 1, i + 1] = r[:, i, j] + r[:, j, i]
    pivot = np.argmax(np.diagonal(m, axis1=1, axis2=2), axis=1)
    q = m[np.arange(len(r)), pivot]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1.0
    return q


def rotation_from_euler_parameters(ep: np.ndarray) -> np.ndarray:
    """Rotation matrices of (not necessarily normalised) quaternions, shape (..., 4) -> (..., 3, 3)."""
    q = np.asarray(ep, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    e0, e1, e2, e3 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (e2**2 + e3**2)
    r[..., 0, 1] = 2 * (e1 * e2 - e0 * e3)
    r[..., 0, 2] = 2 * (e1 * e3 + e0 * e2)
    r[..., 1, 0] = 2 * (e1 * e2 + e0 * e3)
    r[..., 1, 1] = 1 - 2 * (e1**2 + e3**2)
    r[..., 1, 2] = 2 * (e2 * e3 - e0 * e1)
    r[..., 2, 0] = 2 * (e1 * e3 - e0 * e2)
    r[..., 2, 1] = 2 * (e2 * e3 + e0 * e1)
    r[..., 2, 2] = 1 - 2 * (e1**2 + e2**2)
    return r


def close(a: np.ndarray, b: np.ndarray, atol: float) -> bool:
    """`np.allclose(a, b, atol=atol)` for finite arrays (|a - b| <= atol + 1e-5 |b| everywhere), without its
    overhead (it runs at every integrator step of the arm in time)."""
    return bool((np.abs(a - b) <= atol + 1e-5 * np.abs(b)).all())


def arc_lengths(positions: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """Element lengths of a reference curve, exact for circular arcs between consecutive nodes.

    Args:
        positions: node positions, shape (..., N+1, 3) [m] (leading axes: a batch of curves).
        rotations: node frames with the tangent as local x, shape (..., N+1, 3, 3).

    Returns:
        Arc lengths, shape (..., N) [m]: chord * (theta/2) / sin(theta/2), theta the angle between the tangents.
    """
    chord = np.linalg.norm(np.diff(positions, axis=-2), axis=-1)
    t = rotations[..., 0]
    cos_t = np.clip(np.einsum("...ij,...ij->...i", t[..., :-1, :], t[..., 1:, :]), -1.0, 1.0)
    half = 0.5 * np.arccos(cos_t)
    factor = np.where(half > 1e-8, half / np.where(half > 1e-8, np.sin(half), 1.0), 1.0 + half**2 / 6.0)
    return chord * factor


def rotvec_exp(v: np.ndarray) -> np.ndarray:
    """Rotation matrices of rotation vectors, shape (K, 3) -> (K, 3, 3) (Rodrigues)."""
    th = np.linalg.norm(v, axis=1)
    small = th < 1e-8
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(th) / safe)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(th)) / safe**2)
    k = np.zeros((len(v), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return np.eye(3)[None] + a[:, None, None] * k + b[:, None, None] * np.einsum("kij,kjl->kil", k, k)


def rotvec_log(r: np.ndarray) -> np.ndarray:
    """Rotation vectors of rotation matrices with angles below pi, shape (K, 3, 3) -> (K, 3)."""
    c = np.clip((np.trace(r, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(c)
    w = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], axis=1)
    small = th < 1e-8
    f = np.where(small, 0.5 + th**2 / 12.0, th / (2.0 * np.sin(np.where(small, 1.0, th))))
    return f[:, None] * w


def minimal_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation matrices taking unit vectors a to b by the shortest rotation, shapes (K,3),(K,3) -> (K,3,3)."""
    v = np.cross(a, b)
    c = np.einsum("ij,ij->i", a, b)
    vx = np.zeros((len(a), 3, 3))
    vx[:, 0, 1], vx[:, 0, 2], vx[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    vx[:, 1, 0], vx[:, 2, 0], vx[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    scale = 1.0 / np.maximum(1.0 + c, 1e-12)
    return np.eye(3)[None] + vx + np.einsum("kij,kjl->kil", vx, vx) * scale[:, None, None]


def relative_transforms(positions: np.ndarray, rotations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Transforms from each node frame to the next: rotations R_k^T R_(k+1), shape (N, 3, 3), and translations
    R_k^T (p_(k+1) - p_k) in frame k, shape (N, 3) [m], for nodes (N+1, 3) and frames (N+1, 3, 3)."""
    rt = np.swapaxes(rotations[:-1], 1, 2)
    return rt @ rotations[1:], np.einsum("kij,kj->ki", rt, np.diff(positions, axis=0))


__all__ = [
    "arc_lengths",
    "close",
    "euler_parameters",
    "euler_parameters_batch",
    "minimal_rotation",
    "relative_transforms",
    "rotation_from_euler_parameters",
    "rotvec_exp",
    "rotvec_log",
]
