"""Piecewise-constant-curvature (PCC) geometry (paper §2.2, second and third mappings).

Per module, the three chamber lengths fix an arc: length s, bending direction theta (the direction, in the module's
xy-plane, towards which the tip moves: away from the longest chamber) and curvature kappa. A chamber at angle
alpha_i and radius b has length l_i = s (1 - kappa b cos(alpha_i - theta)), which is linear in the *bend state*
(s, a, c) = (s, s kappa cos theta, s kappa sin theta):

    l_i = s - b (a cos alpha_i + c sin alpha_i)

so any three non-degenerate chamber angles are inverted exactly by one 3x3 solve (for 0/120/240 deg this is Webster
& Jones 2010, eq. 3-5). The arc's pose is written in (s, a, c) through sinc(u) and (1 - cos u)/u^2 with u = s kappa,
which are smooth at u = 0: the straight arm needs no special case, and autograd gradients stay finite there.

Frames: the arm's local frame has z along the rest axis from the base; the world pose is the mounting pose times the
local one. The chain is base section -> arc 1 -> cap -> connector -> base -> arc 2 -> cap -> tip.
Every function takes numpy arrays or torch tensors and returns the same kind.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _backend as B
from ._backend import Array
from .chamber import chamber_lengths, chamber_lengths_and_slopes
from .layout import length_matrix
from .spec import CHAMBERS_PER_SEGMENT, ArmSpec

PARTS = ("base_1", "arc_1", "cap_1", "connector", "base_2", "arc_2", "cap_2")
"""Names of the backbone pieces, in order from the mounting to the tip."""

_SERIES_U2 = 1e-4  # below u^2 = 1e-4 the 3-term sinc series is exact to ~2e-16 (next term u^6/5040)
_SLOPE_SERIES_U2 = 1e-2  # below u^2 = 1e-2 the 4-term series of d sinc / d u^2 is exact to ~1e-14 relative (next
# term u^8/7983360); above, the closed form's cancellation (cos u - sinc u ~ -u^2/3) costs at most ~3e-14 relative


def bend_state(lengths: Array, spec: ArmSpec, segment: int) -> tuple[Array, Array, Array]:
    """(s, a, c) of module `segment` from its chamber lengths (B, 3) [m]; each (B,). s [m], a and c [-]."""
    minv_t = B.asarray_like(np.linalg.inv(length_matrix(spec, segment)).T, lengths)
    sac = lengths @ minv_t
    return sac[..., 0], sac[..., 1], sac[..., 2]


def arc_parameters(lengths: Array, spec: ArmSpec, segment: int) -> tuple[Array, Array, Array]:
    """Arc length s [m], bending direction theta [rad] and curvature kappa [1/m] from chamber lengths (B, 3).

    theta is measured in the module's xy-plane from its +x axis: the direction towards which the tip moves.
    For a straight module theta is 0 by convention (atan2(0, 0)); use `bend_state` where gradients matter.
    """
    xp = B.namespace(lengths)
    s, a, c = bend_state(lengths, spec, segment)
    return s, B.atan2(c, a), xp.sqrt(a * a + c * c) / s


def _sinc_of_u2(u2: Array) -> Array:
    """sin(u)/u as a function of u^2, smooth (and with finite gradients) at u = 0."""
    xp = B.namespace(u2)
    small = u2 < _SERIES_U2
    u = xp.sqrt(xp.where(small, xp.ones_like(u2), u2))
    return xp.where(small, 1.0 - u2 / 6.0 + u2 * u2 / 120.0, xp.sin(u) / u)


def _sinc_slope_of_u2(u2: Array) -> Array:
    """d sinc(u) / d(u^2) = (cos u - sinc u) / (2 u^2), smooth at u = 0 (value -1/6)."""
    xp = B.namespace(u2)
    small = u2 < _SLOPE_SERIES_U2
    safe = xp.where(small, xp.ones_like(u2), u2)
    u = xp.sqrt(safe)
    series = -1.0 / 6.0 + u2 / 60.0 - u2 * u2 / 1680.0 + u2 * u2 * u2 / 90720.0
    return xp.where(small, series, (xp.cos(u) - xp.sin(u) / u) / (2.0 * safe))


def arc_pose(s: Array, a: Array, c: Array) -> tuple[Array, Array]:
    """Pose of an arc's end in its start frame: position (B, 3) [m] and rotation (B, 3, 3).

    The arc bends about the axis (-sin theta, cos theta, 0) by the angle u = s kappa; with a = u cos theta and
    c = u sin theta, R = I + sinc(u) K + g(u) K^2 (Rodrigues, K = [(-c, a, 0)]x, g(u) = (1 - cos u)/u^2 =
    sinc(u/2)^2 / 2) and the end position is s (g a, g c, sinc(u)).
    """
    xp = B.namespace(s)
    u2 = a * a + c * c
    sinc = _sinc_of_u2(u2)
    g = 0.5 * _sinc_of_u2(0.25 * u2) ** 2
    pos = xp.stack([s * g * a, s * g * c, s * sinc], -1)
    rot = xp.stack(
        [
            xp.stack([1.0 - g * a * a, -g * a * c, sinc * a], -1),
            xp.stack([-g * a * c, 1.0 - g * c * c, sinc * c], -1),
            xp.stack([-sinc * a, -sinc * c, 1.0 - g * u2], -1),
        ],
        -2,
    )
    return pos, rot


def arc_point_jacobian(s: Array, a: Array, c: Array, r: Array) -> Array:
    """d v / d(s, a, c), shape (B, 3, 3), of the point v = pos + R r that sits at r (B, 3) in the arc's end frame,
    expressed in its start frame (`arc_pose`: pos, R).

    With w = s - a r_x - c r_y and h = g w + sinc r_z the point is v = (a h + r_x, c h + r_y, sinc w + r_z (1 - g u^2)),
    whose derivatives need only sinc, g and their slopes in u^2 (smooth at u = 0, like `arc_pose`).
    """
    xp = B.namespace(s)
    rx, ry, rz = r[..., 0], r[..., 1], r[..., 2]
    u2 = a * a + c * c
    sinc, sinc_u2 = _sinc_of_u2(u2), _sinc_slope_of_u2(u2)
    half = _sinc_of_u2(0.25 * u2)
    g = 0.5 * half * half  # (1 - cos u) / u^2
    g_u2 = 0.25 * half * _sinc_slope_of_u2(0.25 * u2)  # d g / d u^2
    w = s - a * rx - c * ry
    h = g * w + sinc * rz
    # d/da of any f(u^2) is 2 a f'(u^2); likewise for c
    h_a = 2.0 * a * (g_u2 * w + sinc_u2 * rz) - g * rx
    h_c = 2.0 * c * (g_u2 * w + sinc_u2 * rz) - g * ry
    z_u2 = sinc_u2 * w - rz * (g + u2 * g_u2)  # d v_z / d u^2 at fixed w
    rows = [
        xp.stack([a * g, h + a * h_a, a * h_c], -1),
        xp.stack([c * g, c * h_a, h + c * h_c], -1),
        xp.stack([sinc, 2.0 * a * z_u2 - sinc * rx, 2.0 * c * z_u2 - sinc * ry], -1),
    ]
    return xp.stack(rows, -2)


@dataclass(frozen=True)
class Backbone:
    """Points along the arm centreline, world frame.

    Attributes:
        positions: (B, N, 3) [m].
        rotations: (B, N, 3, 3) section frames (column 3 is the backbone tangent).
        rest_arclength: (N,) [m] material coordinate of each point in the unactuated arm.
        part: (N,) index into `PARTS` of the piece each point ends (point 0, the base, is labelled base_1).
        fraction: (N,) [-] fraction of its piece at which each point sits (1.0 at the piece's end).
    """

    positions: Array
    rotations: Array
    rest_arclength: np.ndarray
    part: np.ndarray
    fraction: np.ndarray


_BendState = tuple[Array, Array, Array]  # (s, a, c) of an arc, each (B,)
_Piece = tuple[str, float, _BendState | None]  # (name, rest length [m], bend state or None)
_Arc = tuple[Array | None, _BendState, Array, Array]  # (frame at its start or None, bend state, d_pos, d_rot)


def _pieces(lengths: Array, spec: ArmSpec) -> list[_Piece]:
    """The chain's pieces: (name, rest length [m], bend state or None for a straight rigid/passive piece)."""
    pieces: list[_Piece] = []
    for j, seg in enumerate(spec.segments):
        sac = bend_state(lengths[..., CHAMBERS_PER_SEGMENT * j : CHAMBERS_PER_SEGMENT * (j + 1)], spec, j)
        pieces += [(f"base_{j + 1}", seg.base_length, None), (f"arc_{j + 1}", seg.active_length, sac)]
        pieces.append((f"cap_{j + 1}", seg.cap_length, None))
        if j == 0:
            pieces.append(("connector", spec.connector.length, None))
    return pieces


def backbone(pressures: Array, spec: ArmSpec, points_per_arc: int = 8, points_per_passive: int = 1) -> Backbone:
    """Backbone of the PCC arm for gauge pressures (B, 6) [Pa].

    Args:
        pressures: (B, 6) [Pa], numpy or torch.
        spec: the arm.
        points_per_arc: points placed uniformly (in arc length) along each active arc, its end included.
        points_per_passive: points along each passive section and along the connector, its end included.
    """
    return backbone_from_lengths(chamber_lengths(pressures, spec), spec, points_per_arc, points_per_passive)


def backbone_from_lengths(
    lengths: Array, spec: ArmSpec, points_per_arc: int = 8, points_per_passive: int = 1
) -> Backbone:
    """Backbone of the PCC arm for chamber lengths (B, 6) [m] (see `backbone`)."""
    if points_per_arc < 1 or points_per_passive < 1:
        raise ValueError(
            f"points_per_arc ({points_per_arc}) and points_per_passive ({points_per_passive}) must be >= 1"
        )
    xp = B.namespace(lengths)
    batch = lengths.shape[:-1]
    rot = B.eye_like(3, batch, lengths) @ B.asarray_like(spec.mounting.rotation, lengths)
    pos = B.asarray_like(spec.mounting.base_position, lengths) + B.zeros_like(lengths[..., :3])
    positions, rotations = [pos[..., None, :]], [rot[..., None, :, :]]
    rest_s, parts, fracs = [np.zeros(1)], [np.zeros(1, dtype=int)], [np.zeros(1)]
    s_at = 0.0
    # all points of a piece at once: the arc pose is elementwise in (s, a, c), so fractions t broadcast as (..., n)
    for k, (_name, rest_len, sac) in enumerate(_pieces(lengths, spec)):
        if rest_len == 0.0:
            continue
        n = points_per_arc if sac is not None else points_per_passive
        t_np = np.arange(1, n + 1) / n
        t = B.asarray_like(t_np, lengths)
        if sac is None:  # straight: along the piece's start tangent, frame unchanged
            pts = pos[..., None, :] + (t * rest_len)[:, None] * rot[..., None, :, 2]
            rots = xp.broadcast_to(rot[..., None, :, :], (*batch, n, 3, 3))
        else:
            s, a, c = (v[..., None] * t for v in sac)
            d_pos, d_rot = arc_pose(s, a, c)  # (..., n, 3), (..., n, 3, 3)
            pts = pos[..., None, :] + (rot[..., None, :, :] @ d_pos[..., None])[..., 0]
            rots = rot[..., None, :, :] @ d_rot
        positions.append(pts)
        rotations.append(rots)
        pos, rot = pts[..., -1, :], rots[..., -1, :, :]
        rest_s.append(s_at + t_np * rest_len)
        parts.append(np.full(n, k))
        fracs.append(t_np)
        s_at += rest_len
    return Backbone(
        positions=xp.concatenate(positions, -2),
        rotations=xp.concatenate(rotations, -3),
        rest_arclength=np.concatenate(rest_s),
        part=np.concatenate(parts),
        fraction=np.concatenate(fracs),
    )


def _walk(lengths: Array, spec: ArmSpec) -> tuple[Array, Array | None, list[_Arc], list[_Piece]]:
    """Walk the chain from the base in the arm's local frame.

    Returns the tip position (B, 3) [m], the tip frame (B, 3, 3) (None while it is still the identity: the straight
    pieces before the first arc do not turn it, and skipping those products saves batched 3x3 matmuls, the costliest
    kernels here), per arc (frame at its start or None, its (s, a, c), its end pose (d_pos, d_rot)), and the
    pieces (`_pieces`).
    """
    pieces = _pieces(lengths, spec)
    pos = B.zeros_like(lengths[..., :3])
    rot = None
    arcs: list[_Arc] = []
    for _name, rest_len, sac in pieces:
        if sac is None:  # straight piece along the current axis
            pos = pos + rest_len * (B.asarray_like([0.0, 0.0, 1.0], pos) if rot is None else rot[..., :, 2])
        else:
            d_pos, d_rot = arc_pose(*sac)
            arcs.append((rot, sac, d_pos, d_rot))
            pos = pos + (d_pos if rot is None else (rot @ d_pos[..., None])[..., 0])
            rot = d_rot if rot is None else rot @ d_rot
    return pos, rot, arcs, pieces


def tip_pose(pressures: Array, spec: ArmSpec) -> tuple[Array, Array]:
    """Tip position (B, 3) [m] and tip frame (B, 3, 3) in the world frame, for gauge pressures (B, 6) [Pa]."""
    pos, rot, _, _ = _walk(chamber_lengths(pressures, spec), spec)
    rot0 = B.asarray_like(spec.mounting.rotation, pos)
    base = B.asarray_like(spec.mounting.base_position, pos)
    if rot is None:  # no active arc at all
        rot = B.eye_like(3, pos.shape[:-1], pos)
    return base + pos @ rot0.T, B.namespace(pos).einsum("ij,...jk->...ik", rot0, rot)


def tip_position(pressures: Array, spec: ArmSpec) -> Array:
    """PCC tip position (B, 3) [m] in the world frame for gauge pressures (B, 6) [Pa]."""
    return tip_pose(pressures, spec)[0]


def tip_position_and_jacobian(pressures: Array, spec: ArmSpec) -> tuple[Array, Array]:
    """PCC tip position (B, 3) [m] and its analytic Jacobian d tip / d p (B, 3, 6) [m/Pa] (world frame).

    Chain rule through the three mappings: the chamber law is per chamber (diagonal slopes), the bend state is
    linear in the chamber lengths ((s, a, c) = M^-1 l), and the tip moves with module j's bend state as
    R_0 R_j d v_j / d(s, a, c), where R_j is the frame at the start of arc j and v_j the tip seen from there
    (`arc_point_jacobian`). About 3x cheaper than three reverse-mode passes, and exact (no autograd graph).
    """
    lengths, slopes = chamber_lengths_and_slopes(pressures, spec)
    pos, _, arcs, pieces = _walk(lengths, spec)
    # the tip seen from the end of each arc, accumulated from the tip backwards
    r = B.zeros_like(pos)
    after: list[Array] = []
    k = len(arcs)
    for _name, rest_len, sac in reversed(pieces):
        if sac is None:
            r = r + B.asarray_like([0.0, 0.0, rest_len], r)
        else:
            k -= 1
            after.append(r)
            _, _, d_pos, d_rot = arcs[k]
            r = d_pos + (d_rot @ r[..., None])[..., 0]
    after.reverse()
    xp = B.namespace(pos)
    blocks = []
    for j, ((frame, sac, _, _), r_j) in enumerate(zip(arcs, after, strict=True)):
        minv = B.asarray_like(np.linalg.inv(length_matrix(spec, j)), pos)
        d_tip = arc_point_jacobian(*sac, r_j) @ minv  # d tip / d l_j (B, 3, 3) in the frame at the arc's start
        if frame is not None:
            d_tip = frame @ d_tip
        blocks.append(d_tip * slopes[..., None, CHAMBERS_PER_SEGMENT * j : CHAMBERS_PER_SEGMENT * (j + 1)])
    rot0 = B.asarray_like(spec.mounting.rotation, pos)
    base = B.asarray_like(spec.mounting.base_position, pos)
    return base + pos @ rot0.T, xp.einsum("ij,...jk->...ik", rot0, xp.concatenate(blocks, -1))
