"""Tests of `softarm_fem.beam.rotations`: quaternion round trips and the arc-length formula."""

from __future__ import annotations

import math

import numpy as np

from softarm_fem.beam.rotations import (
    arc_lengths,
    euler_parameters,
    euler_parameters_batch,
    rotation_from_euler_parameters,
    rotvec_exp,
)


def test_euler_parameters_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(20):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        q *= np.sign(np.linalg.det(q))
        assert np.allclose(rotation_from_euler_parameters(euler_parameters(q)), q, atol=1e-12)


def test_euler_parameters_batch_equals_the_single_version():
    rng = np.random.default_rng(2)
    v = rng.normal(size=(200, 3))
    v *= rng.uniform(0.0, math.pi, (200, 1)) / np.linalg.norm(v, axis=1, keepdims=True)
    v[:5] *= (math.pi - 1e-9) / np.linalg.norm(v[:5], axis=1, keepdims=True)  # near 180 deg: e0 ~ 0
    r = rotvec_exp(v)
    batch = euler_parameters_batch(r)
    single = np.array([euler_parameters(x) for x in r])
    assert np.max(np.abs(batch - single)) < 1e-12
    assert np.max(np.abs(rotation_from_euler_parameters(batch) - r)) < 1e-12


def test_arc_lengths_exact_for_circle(arc):
    pos, rot = arc(5, kappa=2.0, length=1.3)
    assert np.allclose(arc_lengths(pos, rot), 1.3 / 5, rtol=1e-12)


def test_arc_lengths_of_a_batch_of_curves_are_each_curves_bit_for_bit(arc):
    """The time plant computes every integrator step's reference at once; it must be exactly the per-step one."""
    curves = [arc(6, kappa=k, length=0.17) for k in (0.5, 1.5, 4.0)]
    pos = np.stack([c[0] for c in curves])
    rot = np.stack([c[1] for c in curves])
    batch = arc_lengths(pos, rot)
    assert batch.shape == (3, 6)
    for k, (p, r) in enumerate(curves):
        np.testing.assert_array_equal(batch[k], arc_lengths(p, r))
