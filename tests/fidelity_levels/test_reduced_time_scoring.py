"""Tests for `fidelity_levels.reduced_time.scoring` and the transient designs the score adds: the swing estimator on
exact damped sines, the horizon table's pooling, the rows' units, the substituted law, chirps, the swing axis; and
the law's eigenfrequencies and the swing axis against the FE's eigen-analysis at three poses (slow: real FE
eigen-analyses)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from fidelity_levels.reduced import ReducedModel
from fidelity_levels.reduced_time import (
    ModalLaw,
    ReducedTimeConfig,
    ReducedTimeModel,
    TransientData,
    TransientDesign,
    design_transients,
    solve_eigen,
)
from fidelity_levels.reduced_time.modes import bending_matrix
from fidelity_levels.reduced_time.scoring import (
    SubstitutedLaw,
    heldout_rows,
    horizon_errors,
    swing_fit,
)
from fidelity_levels.reduced_time.transients import sobol, solve_modes
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import default_arm
from validation.studies.calibration.model_causes import swing_axis_errors

SPEC = default_arm()
PERIOD = 0.1  # [s] the default arm's control period


def _damped_sine(f: float, zeta: float, amplitude: float, n: int, direction: np.ndarray) -> np.ndarray:
    t = PERIOD * np.arange(n)
    w = 2.0 * math.pi * f
    wd = w * math.sqrt(1.0 - zeta * zeta)
    x = amplitude * np.exp(-zeta * w * t) * np.cos(wd * t + 0.3)
    return x[:, None] * direction[None, :]


@pytest.mark.parametrize(("f", "zeta"), [(1.3, 0.03), (1.1, 0.015), (1.6, 0.05)])
def test_swing_fit_recovers_frequency_and_damping_of_an_exact_damped_sine(f, zeta):
    direction = np.array([0.6, -0.8, 0.0])
    swing = _damped_sine(f, zeta, 0.02, 51, direction)
    fit = swing_fit(swing, PERIOD, skip_s=1.2)
    # noise-free samples of the fitted form itself: only the optimiser's tolerance remains
    assert fit.frequency == pytest.approx(f, rel=1e-6)
    assert fit.zeta == pytest.approx(zeta, rel=1e-5)
    assert fit.rms < 1e-9


def test_swing_fit_refuses_too_few_samples():
    with pytest.raises(ValueError, match="needs >= 8 samples"):
        swing_fit(np.zeros((15, 3)), PERIOD, skip_s=1.0)


def _data(tips: np.ndarray, payload: np.ndarray, kinds: tuple[str, ...]) -> TransientData:
    b = tips.shape[1]
    return TransientData(np.zeros((b, 6)), np.zeros((b, tips.shape[0] - 1, 6)), payload, kinds, tips, 0.0)


def test_heldout_rows_are_per_transient_in_mm_and_g():
    tips = np.zeros((11, 2, 3))
    pred = tips.copy()
    pred[:, 0, 0] = 1e-3  # 1 mm at every instant
    pred[5, 1, 2] = -4e-3  # one instant 4 mm off
    rows = heldout_rows(pred, _data(tips, np.array([0.0, 0.2]), ("step", "ramp")), 10.0)
    assert [r.to_json() for r in rows] == [
        {"kind": "step", "trajectory_or_step": "step 0", "payload_g": 0.0, "control_hz": 10.0,
         "mae_mm": pytest.approx(1.0), "max_mm": 1.0},
        {"kind": "ramp", "trajectory_or_step": "ramp 1", "payload_g": 200.0, "control_hz": 10.0,
         "mae_mm": pytest.approx(4.0 / 11), "max_mm": 4.0},
    ]  # fmt: skip


def test_horizon_pools_the_sets_that_last_that_long_and_leaves_out_longer_horizons():
    short = np.ones((11, 2))  # 1 s at 10 Hz, 1 m everywhere
    long = np.vstack([np.zeros((11, 1)), np.full((10, 1), 3.0)])  # 2 s: 0 up to 1 s, 3 after
    out = horizon_errors([short, long], PERIOD, (0.5, 1.0, 2.0, 5.0))
    assert set(out) == {0.5, 1.0, 2.0}
    assert out[0.5] == pytest.approx((6 * 2 * 1.0 + 6 * 0.0) / 18)
    assert out[1.0] == pytest.approx(22.0 / 33)
    assert out[2.0] == pytest.approx(30.0 / 21)  # only the 2 s set lasts 2 s


def _law() -> ModalLaw:
    law = ModalLaw(2e5, 2)
    with torch.no_grad():
        law.eig[:, 0] = torch.tensor([math.log(1.2), math.log(1.4)], dtype=torch.float64)
        law.eig[:, 3] = torch.tensor([0.05, -0.02], dtype=torch.float64)  # a payload dependence
    return law


def test_substituted_law_with_its_own_values_is_the_law_and_otherwise_returns_the_fe_values():
    law = _law()
    rng = np.random.default_rng(3)
    lower, upper = SPEC.pressure_bounds
    q = torch.as_tensor(rng.uniform(lower, upper, (5, 6))) @ bending_matrix(SPEC).T
    m = torch.as_tensor(rng.uniform(0.0, 0.3, 5))
    with torch.no_grad():
        own = SubstitutedLaw(law, frequencies=law.eigenfrequencies(q, m))
        for a, b in zip(own(q, m), law(q, m), strict=True):
            assert torch.allclose(a, b, rtol=1e-14, atol=0.0)
        first = torch.stack([torch.full((5, 2), 8.0), torch.full((5, 2), 0.02)], 2)
        omega, zeta = SubstitutedLaw(law, first_mode=first)(q, m)
        lo, lz = law(q, m)
    assert torch.equal(omega[:, :, 0], first[:, :, 0]) and torch.equal(zeta[:, :, 0], first[:, :, 1])
    assert torch.equal(omega[:, :, 1], lo[:, :, 1]) and torch.equal(zeta[:, :, 1], lz[:, :, 1])


def test_chirps_stay_between_their_poses_and_sweep_faster_over_time():
    design = TransientDesign(n=2, duration=5.0, ramp_share=0.0, chirp_share=1.0, chirp_band=(0.2, 2.0), seed=5)
    lower, upper = SPEC.pressure_bounds
    for t in design_transients(SPEC, design, PERIOD):
        assert t.kind == "chirp" and t.name.startswith("chirp ") and t.commands.shape == (50, 6)
        assert np.all(t.commands >= lower) and np.all(t.commands <= upper)
        # p = start + s (end - start): every command on one segment from the start pose
        d = t.commands - t.start
        axis = np.linalg.svd(d, full_matrices=False)[2][0]
        s = d @ axis
        s = s if s.max() > -s.min() else -s
        assert np.abs(d - np.outer(d @ axis, axis)).max() < 1e-6 and s.min() > -1e-6
        # the time between successive returns towards the start pose shrinks as the frequency rises
        lows = [k for k in range(1, len(s) - 1) if s[k] < s[k - 1] and s[k] <= s[k + 1]]
        assert len(lows) >= 3 and np.diff(lows)[-1] < np.diff(lows)[0]


def test_steps_and_ramps_of_the_design_are_as_before_and_bad_shares_are_refused():
    design = TransientDesign(n=4, duration=1.0, seed=0)
    for t in design_transients(SPEC, design, PERIOD):
        if t.kind == "step":
            assert np.array_equal(t.commands, np.repeat(t.commands[-1:], 10, 0))
        assert t.kind in ("step", "ramp") and t.period == PERIOD
    with pytest.raises(SoftarmInputError, match="sum <= 1"):
        TransientDesign(ramp_share=0.6, chirp_share=0.5)
    with pytest.raises(SoftarmInputError, match="chirp_band"):
        TransientDesign(chirp_band=(2.0, 1.0))


@pytest.mark.slow
def test_the_eigen_regression_matches_the_fe_eigen_analysis_at_three_new_poses_within_two_percent():
    lower, upper = SPEC.pressure_bounds
    u = sobol(7, 48, 11)
    p, m = lower + u[:, :6] * (upper - lower), 0.3 * u[:, 6]
    law = ModalLaw(float(upper.max()), 1)
    law.fit_eigen(p @ bending_matrix(SPEC).numpy().T, m, solve_eigen(SPEC, p, m))
    new = sobol(7, 3, 12)
    pn, mn = lower + new[:, :6] * (upper - lower), 0.3 * new[:, 6]
    fe = np.sort(solve_eigen(SPEC, pn, mn), axis=1)
    with torch.no_grad():
        model = law.eigenfrequencies(torch.as_tensor(pn) @ bending_matrix(SPEC).T, torch.as_tensor(mn)).numpy()
    assert np.abs(model / fe - 1.0).max() <= 0.02  # the first-mode frequency target (docs/modelling.md)


def test_the_damped_eigen_analysis_of_the_straight_arm_has_the_damping_of_its_description():
    analysis = solve_modes(SPEC, np.zeros((1, 6)), np.zeros(1))[0]  # [f, f_d, zeta, tip x, y, z] x the first pair
    modes = analysis[:, 1:3]
    undamped = solve_eigen(SPEC, np.zeros((1, 6)), np.zeros(1))[0]
    # one static solve for both analyses: the dampers act on rates only, so the undamped ones are the same
    assert np.array_equal(analysis[:, 0], undamped)
    zeta = SPEC.material.damping_ratio
    # the Kelvin-Voigt time is set so that the gravity-free first mode has the spec's ratio; hanging under gravity
    # part of the stiffness is the undamped pendulum's, which lowers it (never raises it)
    assert np.all(modes[:, 1] > 0.5 * zeta) and np.all(modes[:, 1] <= zeta * 1.001)
    assert np.all(modes[:, 0] < np.sort(undamped)) and np.allclose(
        modes[:, 0], np.sort(undamped) * np.sqrt(1 - modes[:, 1] ** 2), rtol=0.01
    )
    # the straight hanging arm's bending pair swings the tip level (the bottom of a pendulum's arc), unit vectors
    tip = analysis[:, 3:]
    assert np.allclose(np.linalg.norm(tip, axis=1), 1.0) and np.all(np.abs(tip[:, 2]) < 1e-6)


def _bent(phi1: float, phi2: float, share: float) -> np.ndarray:
    """Pressures [Pa] that bend module 1 towards chamber angle phi1 and module 2 towards phi2 [rad] at `share` of the
    bending range, about half the mean pressure."""
    upper = float(SPEC.pressure_bounds[1].max())
    q = np.zeros(6)
    q[[0, 3]] = 0.5 * upper
    q[1:3] = share * upper * np.array([math.cos(phi1), math.sin(phi1)])
    q[4:6] = share * upper * np.array([math.cos(phi2), math.sin(phi2)])
    p = q @ np.linalg.inv(bending_matrix(SPEC).numpy()).T
    return np.clip(p, *SPEC.pressure_bounds)


def _model(axes: str) -> ReducedTimeModel:
    law = ModalLaw(float(SPEC.pressure_bounds[1].max()), 2)
    return ReducedTimeModel(ReducedModel(SPEC), law, ReducedTimeConfig(swing_axes=axes))


def test_the_swing_axis_is_along_a_single_module_bend_in_the_base_frame():
    # both modules bent towards (or away from) one chamber: by symmetry the arm stays in that chamber's plane, so
    # the in-plane axis in the base frame (where the bending coordinates live) is (cos phi, sin phi), up to sign
    model = _model("radial")
    angles = np.asarray(SPEC.segments[0].chamber_angles, dtype=float)
    for phi in np.concatenate([angles, angles + math.pi]):
        p = torch.as_tensor(_bent(phi, phi, 0.3)[None])
        axis = model.swing_axis(p)[0].numpy() @ SPEC.mounting.rotation  # world -> base frame
        assert axis[2] == pytest.approx(0.0, abs=1e-12)
        assert abs(abs(axis[:2] @ np.array([math.cos(phi), math.sin(phi)])) - 1.0) < 1e-9


@pytest.mark.slow
def test_the_swing_axis_follows_the_fe_eigenvectors_of_the_first_pair():
    # the modules bent different ways: the sum of their bending vectors is far from the tip's azimuth, the FE's
    # higher mode still swings the tip radially; 10 deg: the sagless PCC tip's azimuth under gravity (95th
    # percentile over the workspace 7 deg, docs/modelling.md) plus the eigenvectors' spread about the radial line
    p = np.stack([_bent(0.3, 2.4, 0.35), _bent(-1.0, 0.9, 0.4), _bent(2.0, -2.5, 0.4)])
    modes = solve_modes(SPEC, p, np.array([0.0, 0.1, 0.3]))
    split, angle = swing_axis_errors(_model("radial"), p, modes[:, :, 0], modes[:, :, 3:])
    assert split.all() and np.all(angle <= 10.0), angle
    # the sum of the bending vectors misses them by more than the tolerance at every pose
    assert np.all(swing_axis_errors(_model("bending"), p, modes[:, :, 0], modes[:, :, 3:])[1] > 10.0)
