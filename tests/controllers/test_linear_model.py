"""Tests for `controllers.linear_model`: ERA on the dynamic reduced model's step responses against the model itself,
the creep law's DC gain and the modal law's poles."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from controllers.linear_model import (
    LinearArm,
    first_mode,
    identify_linear_arm,
    modal_frequencies,
    physical_order,
    pose_in_chambers,
)
from fidelity_levels.reduced import ReducedModel
from fidelity_levels.reduced_time import ModalLaw, ReducedTimeConfig, ReducedTimeModel
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import default_arm

SPEC = default_arm()
STATIC = ReducedModel(SPEC)  # the nominal physics: a valid static map without any FE fit
U0 = np.array([60e3, 20e3, 20e3, 50e3, 30e3, 20e3])  # [Pa] a bent pose (~40 kPa of bending), mid-range
PAYLOAD = 0.1  # [kg]


def _law(f_low: float, f_high: float, zeta: float = 0.05) -> ModalLaw:
    """Two modes per direction; the first at constant frequencies [Hz] and damping ratio (the features' intercept)."""
    law = ModalLaw(float(SPEC.pressure_bounds[1].max()), modes=2)
    with torch.no_grad():
        law.eig[:, 0] = torch.tensor([math.log(f_low), math.log(f_high)], dtype=torch.float64)
        taus = [2 * zeta / (2 * math.pi * f_high), 2 * zeta / (2 * math.pi * f_low)]
        law.damping[:, 0] = torch.log(torch.tensor(taus, dtype=torch.float64))
    return law


# isotropic: in-plane = out-of-plane, so the modal frame's rotation has no effect and, below the rate limit, the model
# is exactly linear; split: a 15 % split of the first pair, so the frame's rotation is a second-order nonlinearity
ISOTROPIC = ReducedTimeModel(STATIC, _law(1.4, 1.4))
SPLIT = ReducedTimeModel(STATIC, _law(1.2, 1.4))


@pytest.fixture(scope="module")
def isotropic() -> LinearArm:
    return identify_linear_arm(ISOTROPIC, U0, PAYLOAD, record=20.0)


@pytest.fixture(scope="module")
def split() -> LinearArm:
    return identify_linear_arm(SPLIT, U0, PAYLOAD)  # the default record and amplitude


def _run(model: ReducedTimeModel, commands: np.ndarray) -> np.ndarray:
    """q (K, 6) [Pa] of the model from rest at U0 under commands (K, 6) [Pa]."""
    with torch.no_grad():
        model.reset(torch.as_tensor(U0[None]), torch.tensor([PAYLOAD], dtype=torch.float64))
        out = []
        for u in commands:
            model.step(torch.as_tensor(u[None]))
            out.append(pose_in_chambers(model)[0].numpy())
    return np.array(out)


def _sequence(steps: int = 60) -> np.ndarray:
    """A random input pattern (steps, 6) in [-1, 1], not the identification's steps."""
    return np.random.default_rng(7).uniform(-1.0, 1.0, (steps, 6))


def test_the_identified_order_is_the_physical_one(isotropic, split):
    # valve lag + one command in the 20 ms dead time + 2 Prony terms, per chamber, and 4 bending coordinates x 2
    assert physical_order(ISOTROPIC) == 6 * 4 + 8
    assert isotropic.order == split.order == 32
    # the exact linear part has rank 32: the 33rd Hankel singular value is round-off
    sv = isotropic.hankel_singular_values
    assert sv[32] < 1e-9 * sv[0] < sv[31]


def test_an_exactly_linear_arm_is_reproduced_to_round_off(isotropic):
    commands = U0 + 5e3 * _sequence()  # 5 kPa: the rate limit (50 kPa) stays inactive
    q = _run(ISOTROPIC, commands)
    scale = float(np.abs(q - U0).max())
    # observed 7e-12 of the response: the round-off of the 10 Pa steps (1e-11 Pa on ~1e5 Pa, 1e-12 relative)
    # through the realization; B off by 1e-6 misses by ~1e-6
    tol = 1e-10 * scale
    assert float(np.abs(isotropic.simulate(commands) - q).max()) < tol
    wrong = dataclasses.replace(isotropic, b=isotropic.b * (1.0 + 1e-6))
    assert float(np.abs(wrong.simulate(commands) - q).max()) > tol


def test_the_residual_on_a_nonlinear_arm_is_of_second_order_in_the_input(split):
    # the frame's rotation ~ dq / |b| times the swing ~ dq: the residual of a correct linearisation is quadratic, so
    # halving the input quarters it (the identification's own error, third order in its 10 Pa steps, is ~1e-8 of
    # the response: negligible); a wrong gain leaves a first-order residual, which only halves
    v = _sequence()
    ratios = {}
    for name, linear in (("identified", split), ("wrong", dataclasses.replace(split, b=split.b * 1.05))):
        err = [float(np.abs(linear.simulate(U0 + a * v) - _run(SPLIT, U0 + a * v)).max()) for a in (1e3, 0.5e3)]
        ratios[name] = err[0] / err[1]
    assert 3.5 < ratios["identified"] < 4.5
    assert ratios["wrong"] < 2.5


@pytest.mark.parametrize("which", ["isotropic", "split"])
def test_the_dc_gain_is_the_creep_laws_identity(which, request):
    # at constant pressure the creep relaxes to P_e = p (softarm_fem.creep), the valve to the command and the modes
    # to their static targets: dq/du = I. The 20 s creep term holds 4 % of it but ~1e-11 of the Hankel energy, so
    # this is the test that the order keeps it. Observed 5e-11 (isotropic: round-off) and 2e-8 (split: the
    # identification's third-order residual, kappa (a / |b|)^2 ~ 0.27 (6.7 Pa / 40 kPa)^2 ~ 1e-8, kappa the relative
    # split of omega^2, a the bending step)
    linear = request.getfixturevalue(which)
    tol = 1e-9 if which == "isotropic" else 2e-7
    assert float(np.abs(linear.dc_gain() - np.eye(6)).max()) < tol
    # without the slowest creep states the gain is a percent off
    short = _truncated(linear, linear.order - 6)
    assert float(np.abs(short.dc_gain() - np.eye(6)).max()) > 1e-3


@pytest.mark.parametrize("which", ["isotropic", "split"])
def test_the_first_mode_poles_are_the_modal_laws(which, request):
    # the modes are integrated exactly over each sub-interval, so the sampled poles are exactly z = exp(s T), and
    # s = log(z) / T is unique below the Nyquist frequency (omega_d T = 0.88 < pi): only the identification's residual
    # is left (round-off, isotropic; ~1e-8, split: see the DC gain test); observed 1e-12 and 5e-9
    linear = request.getfixturevalue(which)
    tol = 1e-10 if which == "isotropic" else 1e-7
    model = ISOTROPIC if which == "isotropic" else SPLIT
    omega, zeta = modal_frequencies(linear)
    law_omega, law_zeta = first_mode(model, U0, PAYLOAD)
    for w, z in zip(law_omega, law_zeta, strict=True):
        i = int(np.argmin(np.abs(omega - w)))
        assert omega[i] == pytest.approx(w, rel=tol)
        assert zeta[i] == pytest.approx(z, rel=tol)


def test_a_chamber_at_its_upper_bound_is_stepped_down():
    # one-sided steps carry the second-order terms, but the isotropic arm has none: still exact, up to the round-off
    # of the 10 Pa steps extrapolated over a record of half the slowest creep time (observed 1.2e-9)
    upper = SPEC.pressure_bounds[1]
    u0 = U0.copy()
    u0[3] = upper[3]
    linear = identify_linear_arm(ISOTROPIC, u0, PAYLOAD, record=10.0)
    assert float(np.abs(linear.dc_gain() - np.eye(6)).max()) < 1e-8
    np.testing.assert_allclose(linear.u0, u0)


def test_refusals():
    tip_form = ReducedTimeModel(STATIC, _law(1.4, 1.4), ReducedTimeConfig(form="tip"))
    with pytest.raises(SoftarmInputError, match="form"):
        identify_linear_arm(tip_form, U0, PAYLOAD)
    with pytest.raises(SoftarmInputError, match="kPa"):
        identify_linear_arm(ISOTROPIC, U0 + 300e3, PAYLOAD)
    with pytest.raises(SoftarmInputError, match="shape"):
        identify_linear_arm(ISOTROPIC, U0[:5], PAYLOAD)
    with pytest.raises(SoftarmInputError, match="payload"):
        identify_linear_arm(ISOTROPIC, U0, -0.1)
    with pytest.raises(SoftarmInputError, match="amplitude"):
        identify_linear_arm(ISOTROPIC, U0, PAYLOAD, amplitude=0.0)
    with pytest.raises(SoftarmInputError, match="record"):
        identify_linear_arm(ISOTROPIC, U0, PAYLOAD, record=0.3)
    with pytest.raises(SoftarmInputError, match="order"):
        identify_linear_arm(ISOTROPIC, U0, PAYLOAD, record=1.0, order=10_000)


def _truncated(linear: LinearArm, n: int) -> LinearArm:
    """The balanced realization's first n states (ERA orders them by Hankel singular value)."""
    return dataclasses.replace(linear, a=linear.a[:n, :n], b=linear.b[:n], c=linear.c[:, :n])
