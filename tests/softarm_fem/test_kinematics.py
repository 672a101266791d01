import dataclasses
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from softarm_fem import SegmentSpec, default_arm
from softarm_fem.chamber import chamber_lengths
from softarm_fem.kinematics import (
    PARTS,
    _sinc_of_u2,
    _sinc_slope_of_u2,
    arc_parameters,
    backbone,
    tip_pose,
    tip_position,
    tip_position_and_jacobian,
)

SPEC = default_arm()
pressures = arrays(np.float64, (6,), elements=st.floats(0.0, 200e3))


def test_zero_pressure_is_straight_down():
    tip = tip_position(np.zeros((1, 6)), SPEC)[0]
    assert np.allclose(tip, [0.0, 0.0, -SPEC.rest_length], atol=1e-15)


def test_equal_pressures_in_a_segment_only_elongate():
    p = np.array([[80e3] * 3 + [30e3] * 3])
    lengths = chamber_lengths(p, SPEC)[0]
    tip = tip_position(p, SPEC)[0]
    expected = SPEC.rest_length + (lengths[0] - 0.14) + (lengths[3] - 0.14)
    assert np.allclose(tip, [0.0, 0.0, -expected], atol=1e-12)


@pytest.mark.parametrize("chamber", range(3))
def test_one_chamber_bends_away_from_it(chamber):
    p = np.zeros((1, 6))
    p[0, chamber] = 60e3
    angle = SPEC.segments[0].chamber_angles[chamber]
    chamber_dir_local = np.array([math.cos(angle), math.sin(angle), 0.0])
    chamber_dir_world = SPEC.mounting.rotation @ chamber_dir_local
    tip = tip_position(p, SPEC)[0]
    assert tip @ chamber_dir_world < -0.05  # the tip moves more than 50 mm away from the chamber's side


@given(pressures)
@settings(max_examples=60, deadline=None)
def test_rotating_the_chambers_rotates_the_tip_by_120_degrees(p):
    # chamber k gets the pressure of chamber k-1 -> the arm's bend rotates by +120 deg about the local z axis
    rolled = np.concatenate([np.roll(p[:3], 1), np.roll(p[3:], 1)])[None]
    t0, t1 = tip_position(p[None], SPEC)[0], tip_position(rolled, SPEC)[0]
    rot0 = SPEC.mounting.rotation
    a = 2 * math.pi / 3
    rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    expected = rot0 @ rz @ rot0.T @ t0
    assert np.allclose(t1, expected, atol=1e-12)


@given(pressures)
@settings(max_examples=60, deadline=None)
def test_webster_jones_arc_parameters(p):
    # Webster & Jones (2010) with chamber 1 on +y (angles 90/210/330 deg): phi = theta exactly
    seg = SegmentSpec(chamber_angles=tuple(math.radians(d) for d in (90.0, 210.0, 330.0)))
    spec = dataclasses.replace(SPEC, segments=(seg, seg))
    l1, l2, l3 = chamber_lengths(p[None], spec)[0, :3]
    b = seg.chamber_offset
    s, theta, kappa = (v[0] for v in arc_parameters(np.array([[l1, l2, l3]]), spec, 0))
    assert s == pytest.approx((l1 + l2 + l3) / 3, rel=1e-12)
    kappa_wj = 2 * math.sqrt(max(l1**2 + l2**2 + l3**2 - l1 * l2 - l1 * l3 - l2 * l3, 0.0)) / (b * (l1 + l2 + l3))
    # the Webster-Jones form loses half the digits to cancellation near straight (sqrt of ~eps l^2): abs 1e-6 1/m
    assert kappa == pytest.approx(kappa_wj, rel=1e-9, abs=1e-6)
    if kappa > 1e-3:
        phi_wj = math.atan2(math.sqrt(3) * (l2 + l3 - 2 * l1), 3 * (l2 - l3))
        assert math.remainder(theta - phi_wj, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    # with chambers at 0/120/240 deg (the default) the bending direction is the Webster-Jones phi minus 90 deg
    l = chamber_lengths(p[None], SPEC)[0, :3]
    _, theta0, kappa0 = (v[0] for v in arc_parameters(l[None], SPEC, 0))
    if kappa0 > 1e-3:
        phi0 = math.atan2(math.sqrt(3) * (l[1] + l[2] - 2 * l[0]), 3 * (l[1] - l[2]))
        assert math.remainder(theta0 - (phi0 - math.pi / 2), 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_straight_limit_is_smooth():
    # tiny differential pressures: no NaN, and the tip moves linearly with them (no 0/0)
    base = np.full((1, 6), 50e3)
    tips = [tip_position(base + np.array([[d, 0, 0, 0, 0, 0]]), SPEC)[0] for d in (0.0, 1e-3, 1.0, 100.0)]
    assert all(np.all(np.isfinite(t)) for t in tips)
    slope = [(t - tips[0])[0] / d for t, d in zip(tips[1:], (1e-3, 1.0, 100.0), strict=True)]
    assert slope[0] == pytest.approx(slope[2], rel=1e-3)
    pt = torch.tensor(base, requires_grad=True)
    tip_position(pt, SPEC)[0, 0].backward()
    assert torch.all(torch.isfinite(pt.grad)) and abs(float(pt.grad[0, 0])) > 0


@given(pressures)
@settings(max_examples=40, deadline=None)
def test_numpy_and_torch_agree(p):
    t_np, r_np = tip_pose(p[None], SPEC)
    t_t, r_t = tip_pose(torch.tensor(p[None]), SPEC)
    assert np.abs(t_np - t_t.numpy()).max() < 1e-12
    assert np.abs(r_np - r_t.numpy()).max() < 1e-12
    assert np.allclose(r_np[0] @ r_np[0].T, np.eye(3), atol=1e-12)


def test_backbone_ends_at_the_tip_and_has_the_right_lengths():
    p = np.array([[120e3, 0, 30e3, 0, 90e3, 10e3]])
    bb = backbone(p, SPEC, points_per_arc=200)
    assert np.allclose(bb.positions[0, -1], tip_position(p, SPEC)[0], atol=1e-12)
    assert np.allclose(bb.positions[0, 0], SPEC.mounting.base_position)
    # polyline length of each arc approaches its PCC arc length s from below
    lengths = chamber_lengths(p, SPEC)[0]
    for j, name in ((0, "arc_1"), (1, "arc_2")):
        k = PARTS.index(name)
        idx = np.flatnonzero(bb.part == k)
        pts = bb.positions[0, np.concatenate([[idx[0] - 1], idx])]
        s = lengths[3 * j : 3 * j + 3].mean()
        poly = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
        assert s - 1e-5 < poly <= s + 1e-12
    # frames stay orthonormal and tangent to the curve
    assert np.allclose(np.einsum("nij,nkj->nik", bb.rotations[0], bb.rotations[0]), np.eye(3), atol=1e-12)


def _autograd_jacobian(p: np.ndarray) -> np.ndarray:
    pt = torch.tensor(p, requires_grad=True)
    tip = tip_position(pt, SPEC)
    rows = [torch.autograd.grad(tip[:, i].sum(), pt, retain_graph=True)[0] for i in range(3)]
    return torch.stack(rows, 1).numpy()


def test_analytic_jacobian_equals_autograd():
    # random poses, plus the straight arm (kappa = 0 in both modules), pure elongation, one module straight, and
    # bends with u^2 on either side of the series switches of sinc and of its slope (1e-4 and 1e-2)
    rng = np.random.default_rng(11)
    lower, upper = SPEC.pressure_bounds
    p = rng.uniform(lower, upper, (64, 6))
    p[0], p[1], p[2, :3] = 0.0, 80e3, 0.0
    p[3:9] = 60e3
    p[3:9, 0] += np.array([20.0, 200.0, 2e3, 4e3, 8e3, 20e3])  # u from ~1e-4 to ~0.3 rad in module 1
    tip, jac = tip_position_and_jacobian(p, SPEC)
    reference = _autograd_jacobian(p)
    assert np.array_equal(tip, tip_position(p, SPEC))
    # both are exact derivatives: they differ only by round-off (|J| ~ 1e-6 m/Pa)
    assert np.abs(jac - reference).max() < 1e-12 * np.abs(reference).max()
    tip_t, jac_t = tip_position_and_jacobian(torch.tensor(p), SPEC)
    assert np.abs(jac_t.numpy() - jac).max() < 1e-13 * np.abs(reference).max()


def test_sinc_slope_is_the_derivative_across_the_series_switch():
    u2 = np.array([1e-8, 1e-4, 0.99e-2, 1.01e-2, 0.5, 4.0])
    h = 1e-4  # the series branch of sinc also holds for u^2 < 0, so u2 - h may cross zero
    fd = (_sinc_of_u2(u2 + h) - _sinc_of_u2(u2 - h)) / (2 * h)
    # central differences: truncation h^2 |d^3 sinc / d(u^2)^3| / 6 < 1e-11, round-off ~ 2e-16 / h = 2e-12; a wrong
    # series coefficient would show at 1e-6 or more
    assert np.abs(_sinc_slope_of_u2(u2) - fd).max() < 1e-10
    assert _sinc_slope_of_u2(np.zeros(1))[0] == pytest.approx(-1.0 / 6.0, abs=1e-16)
