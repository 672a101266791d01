import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from softarm_fem import default_arm
from softarm_fem.chamber import (
    chamber_lengths,
    chamber_stretches,
    load_ratio,
    pressures_from_stretches,
    stretch_from_load,
)


@given(st.floats(min_value=0.0, max_value=3.0))
@settings(max_examples=200, deadline=None)
def test_stretch_solves_the_neo_hookean_law(q):
    lam = stretch_from_load(np.array([q]))[0]
    # lambda - lambda^-3 = q, to round-off
    assert abs(lam - lam**-3 - q) < 1e-12
    assert lam >= 1.0


def test_zero_pressure_is_rest_length_and_law_round_trips():
    spec = default_arm()
    assert np.allclose(chamber_lengths(np.zeros((1, 6)), spec), 0.140, atol=1e-15)
    rng = np.random.default_rng(1)
    p = rng.uniform(0, 200e3, (100, 6))
    assert np.allclose(pressures_from_stretches(chamber_stretches(p, spec), spec), p, rtol=0, atol=1e-6)


def test_small_strain_modulus_is_four_mu():
    # lambda - lambda^-3 = 4 e - 6 e^2 + O(e^3) for lambda = 1 + e, so e = q/4 + 1.5 e^2 + O(e^3)
    spec = default_arm()
    p = np.full((1, 6), 10.0)  # 10 Pa: strain ~1e-5
    strain = chamber_stretches(p, spec)[0, 0] - 1.0
    q = load_ratio(spec)[0] * 10.0
    assert strain - q / 4.0 == pytest.approx(1.5 * strain**2, rel=1e-3)


def test_numpy_and_torch_agree_and_gradient_is_exact():
    spec = default_arm()
    rng = np.random.default_rng(2)
    p = rng.uniform(0, 200e3, (64, 6))
    pt = torch.tensor(p, requires_grad=True)
    lt = chamber_lengths(pt, spec)
    assert np.abs(lt.detach().numpy() - chamber_lengths(p, spec)).max() < 1e-9 * 0.14
    lt.sum().backward()
    h = 1.0  # [Pa]
    fd = (chamber_lengths(p + h, spec) - chamber_lengths(p - h, spec)) / (2 * h)
    assert np.allclose(pt.grad.numpy(), fd, rtol=1e-6)


def test_per_chamber_deviation_changes_only_that_chamber():
    import dataclasses

    spec = default_arm()
    soft = dataclasses.replace(spec, modulus_scale=(1.0, 0.8, 1.0, 1.0, 1.0, 1.0))
    p = np.full((1, 6), 100e3)
    d = chamber_lengths(p, soft) - chamber_lengths(p, spec)
    assert d[0, 1] > 1e-3 and np.all(np.abs(np.delete(d[0], 1)) < 1e-15)
