"""Tests of `validation/studies/identification/`: parameters, the identifiability statistics against the textbook
linear-regression formulas, and identification of a perturbed arm from its own FE tips (real FE solves, workers=1).

Noise and tolerances. The data are FE tips of a "true" arm plus Gaussian noise of std sigma per coordinate, and the
fit uses the same FE model, so the only error is the noise: a fitted parameter is within 3 standard errors of the
truth (99.7 % for a Gaussian estimate), and the held-out residual of the identified arm is noise plus an error of
the order sqrt(p / m) sigma from the parameters' uncertainty (p parameters, m fit coordinates; < 5 % here). The
held-out RMS per coordinate over k = 3 N_h coordinates is then sigma sqrt(chi^2_k / k): with N_h = 16 held-out
samples (k = 48), its 99.9 % interval is [0.69, 1.32] sigma; that interval is the "within ~30 % of the noise" bound.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import chi2

from fidelity_levels.fem import FEModel
from fidelity_levels.pcc import PCCModel
from fidelity_levels.time_fe import replay
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import default_arm
from validation.studies.identification import (
    DEFAULT_PARAMETERS,
    NULL_RATIO,
    PARAMETERS,
    SE_THRESHOLD,
    STEP_SE,
    IdentifyConfig,
    apply_values,
    gauss_newton_step,
    identify,
    resolve_parameters,
    rotation_angles,
    select,
    statistics,
)
from validation.studies.measurements.experiment import simulate_measurements
from validation.studies.measurements.format import Measurements
from validation.trajectories import trajectory

NOISE = 1e-4  # [m] 0.1 mm per coordinate


def _chi_bounds(n_coordinates: int, p: float = 1e-3) -> tuple[float, float]:
    """The (p/2, 1 - p/2) interval of RMS / sigma for n_coordinates of pure Gaussian noise."""
    k = n_coordinates
    return math.sqrt(chi2.ppf(p / 2, k) / k), math.sqrt(chi2.ppf(1 - p / 2, k) / k)


# ------------------------------------------------------------------------------------------------- parameters
@pytest.mark.parametrize("name", sorted(PARAMETERS))
def test_every_parameter_sets_what_it_gets(name):
    p, start = PARAMETERS[name], default_arm()
    s0 = p.get(start, start)
    lo, hi = p.bounds(s0)
    assert lo <= s0 <= hi and lo < hi
    value = p.from_x(0.7, s0)
    assert p.to_x(value, s0) == pytest.approx(0.7, abs=1e-12)
    spec = p.set(start, value, start)
    assert p.get(spec, start) == pytest.approx(value, rel=1e-12, abs=1e-15)
    others = [q for q in PARAMETERS.values() if q.name != name]
    assert all(q.get(spec, start) == pytest.approx(q.get(start, start), abs=1e-15) for q in others)


def test_the_start_values_give_the_start_arm_bit_for_bit():
    start = _tilted_start()
    params = resolve_parameters(DEFAULT_PARAMETERS)
    spec = apply_values(start, params, [p.from_x(0.0, p.get(start, start)) for p in params])
    assert spec.spec_hash == start.spec_hash  # an unidentifiable parameter kept at its start changes nothing


def test_mounting_angles_compose_with_the_start_rotation():
    from scipy.spatial.transform import Rotation

    start = _tilted_start()
    spec = apply_values(start, resolve_parameters("base_rotation"), [0.01, -0.02, 0.3])
    expected = Rotation.from_rotvec([0.01, -0.02, 0.3]).as_matrix() @ start.mounting.rotation
    np.testing.assert_allclose(spec.mounting.rotation, expected, atol=1e-15)
    np.testing.assert_allclose(rotation_angles(spec, start), [0.01, -0.02, 0.3], atol=1e-14)


def test_names_and_groups():
    assert [p.name for p in resolve_parameters("shear_modulus,area_scale")] == [
        "shear_modulus",
        *(f"area_scale[{k}]" for k in range(6)),
    ]
    assert len(resolve_parameters(DEFAULT_PARAMETERS)) == 21
    with pytest.raises(SoftarmInputError, match=r"unknown parameter 'stiffness'; valid: shear_modulus, density"):
        resolve_parameters(["stiffness"])
    with pytest.raises(SoftarmInputError, match="named twice"):
        resolve_parameters("area_scale,area_scale[2]")


def _tilted_start():
    from scipy.spatial.transform import Rotation

    base = default_arm()
    rot = Rotation.from_rotvec([0.05, 0.0, 0.2]).as_matrix() @ base.mounting.rotation
    rows = tuple(tuple(float(v) for v in r) for r in rot)
    return dataclasses.replace(base, mounting=dataclasses.replace(base.mounting, base_rotation=rows))


# --------------------------------------------------------------------------------- statistics (no FE needed)
def test_standard_errors_are_those_of_linear_regression():
    # y = A theta + e: the textbook covariance is s^2 (A^T A)^-1 with s^2 = |r|^2 / (m - n), r the OLS residual
    rng = np.random.default_rng(3)
    a = rng.normal(size=(60, 3)) * [1.0, 1e-3, 50.0]  # badly scaled columns: the column scaling must not matter
    y = a @ [0.5, -2.0, 0.01] + 0.1 * rng.normal(size=60)
    theta, *_ = np.linalg.lstsq(a, y, rcond=None)
    r = y - a @ theta
    cov = np.dot(r, r) / 57 * np.linalg.inv(a.T @ a)
    st = statistics(a, r, ["a", "b", "c"])
    np.testing.assert_allclose(st.std_x, np.sqrt(np.diag(cov)), rtol=1e-10)
    np.testing.assert_allclose(st.correlation, cov / np.sqrt(np.outer(np.diag(cov), np.diag(cov))), atol=1e-12)
    assert st.singular_values[0] == 1.0 and st.dof == 57


def test_the_gauss_newton_step_is_measured_in_standard_errors():
    # linear y = A theta + e: from the OLS optimum the step is 0; from theta_hat + k std_i e_i it is -k std_i e_i
    # exactly, and the standard errors there carry the residual's growth: s'^2 = s^2 + k^2 std_i^2 |A e_i|^2 / dof
    rng = np.random.default_rng(6)
    a = rng.normal(size=(60, 3)) * [1.0, 1e-3, 50.0]
    y = a @ [0.5, -2.0, 0.01] + 0.1 * rng.normal(size=60)
    theta, *_ = np.linalg.lstsq(a, y, rcond=None)
    r = y - a @ theta
    st = statistics(a, r, ["a", "b", "c"])
    assert gauss_newton_step(a, r) < 1e-9
    for i, k in ((0, 0.3), (1, 2.0), (2, 0.04)):
        moved = theta.copy()
        moved[i] += k * st.std_x[i]
        r_moved = y - a @ moved
        inflation = math.sqrt(1.0 + k**2 * st.std_x[i] ** 2 * np.dot(a[:, i], a[:, i]) / np.dot(r, r))
        assert gauss_newton_step(a, r_moved) == pytest.approx(k / inflation, rel=1e-8)
        # with the declared noise the misfit does not inflate the standard errors: the step is k of them exactly
        assert gauss_newton_step(a, r_moved, st.s2) == pytest.approx(k, rel=1e-8)
    # far from the optimum (here 40 standard errors) the estimate alone would call the start converged
    far = theta.copy()
    far[0] += 40.0 * st.std_x[0]
    assert gauss_newton_step(a, y - a @ far, st.s2) == pytest.approx(40.0, rel=1e-8)
    # a column the residual does not depend on neither moves nor blocks the verdict
    assert gauss_newton_step(np.column_stack([a, np.zeros(60)]), r) < 1e-9


def test_an_exactly_degenerate_pair_loses_one_member_and_keeps_the_combination():
    rng = np.random.default_rng(4)
    a = rng.normal(size=(40, 3))
    a[:, 2] = -2.0 * a[:, 1]  # parameter 2 does what parameter 1 does: only their combination is seen
    r = 1e-4 * rng.normal(size=40)
    params = resolve_parameters("tip_mass,density,shear_modulus")
    keep, removed = select(a * 1e-3, r, params, [0.0, 1070.0, 1e5])
    assert len(removed) == 1 and "null direction" in removed[0].reason
    assert removed[0].name in ("density", "shear_modulus") and len(keep) == 2


def test_a_parameter_the_data_barely_see_is_unidentifiable_by_its_standard_error():
    rng = np.random.default_rng(5)
    a = rng.normal(size=(40, 2)) * [1e-2, 1e-5]  # [m per unit of x]; 1e-4 m noise: x_2 known to ~+-1
    r = 1e-4 * rng.normal(size=40)
    keep, removed = select(a, r, resolve_parameters("shear_modulus,tip_mass"), [1e5, 0.0])
    assert keep == [0] and removed[0].name == "tip_mass" and "plausible deviation" in removed[0].reason


# ------------------------------------------------------------------------------------------------ bad inputs
def _fake_data(n: int = 8) -> Measurements:
    return Measurements(np.zeros((n, 6)), np.zeros(n), np.zeros((n, 3)) + [0.0, 0.0, -0.34])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"parameters": ("youngs_modulus",)}, "unknown parameter 'youngs_modulus'; valid: shear_modulus"),
        ({"holdout_fraction": 0.0}, r"holdout fraction 0.0 must be in \(0, 0.9\]"),
        ({"holdout_fraction": 0.95}, r"must be in \(0, 0.9\]"),
        ({"loss": "l1"}, "loss 'l1' is not one of linear, soft_l1"),
        ({"noise": 0.0}, "noise 0 mm must be a finite number > 0 mm"),
        ({"parameters": DEFAULT_PARAMETERS}, "6 fit samples .18 coordinates. cannot determine 21 parameters"),
    ],
)
def test_bad_inputs_are_refused_before_any_fe_solve(kwargs, match):
    with pytest.raises(SoftarmInputError, match=match):
        identify(default_arm(), _fake_data(), IdentifyConfig(**{"parameters": ("tip_mass",), **kwargs}), workers=1)


def test_the_config_defaults_are_the_former_keyword_defaults():
    """The defaults `identify` had as keyword arguments, now `IdentifyConfig()`'s."""
    assert dataclasses.asdict(IdentifyConfig()) == {
        "parameters": None,
        "holdout_fraction": 0.2,
        "seed": 0,
        "loss": "linear",
        "noise": None,
        "settings": None,
        "max_nfev": 30,
        "se_threshold": SE_THRESHOLD,
        "null_ratio": NULL_RATIO,
        "screen": True,
    }


@pytest.mark.parametrize("config", [None, IdentifyConfig(), IdentifyConfig(parameters=None, holdout_fraction=0.2)])
def test_without_a_config_identify_takes_the_default_parameters_and_split(config):
    # 8 samples, 0.2 held out: 6 fitted, too few for the 21 default parameters; refused before any FE solve
    with pytest.raises(SoftarmInputError, match="6 fit samples .18 coordinates. cannot determine 21 parameters"):
        identify(default_arm(), _fake_data(), config, workers=1)


def test_pressures_outside_the_arm_are_refused():
    data = _fake_data()
    data.pressures[3, 2] = 250e3
    with pytest.raises(SoftarmInputError, match="chamber pressure 250 kPa is outside"):
        identify(default_arm(), data, IdentifyConfig(parameters=("tip_mass",)), workers=1)


# --------------------------------------------------------------------------------------------- with real FE
def test_a_perturbed_arm_is_identified_from_its_tips():
    """shear modulus +10 %, tip mass +50 g; 32 Sobol pressure sets at 0 and 200 g, 0.1 mm noise; half held out."""
    start = default_arm()
    true = dataclasses.replace(start, tip_mass=0.05, material=dataclasses.replace(start.material, shear_modulus=110e3))
    data = simulate_measurements(true, 32, NOISE, seed=11, payloads=(0.0, 0.2), workers=1)
    result = identify(
        start, data, IdentifyConfig(("shear_modulus", "tip_mass"), holdout_fraction=0.5, noise=NOISE), workers=1
    )
    print(f"FE solves {result.fe_solves}, Jacobians {result.jacobians}, {result.wall_s:.1f} s, {result.message}")
    assert result.identifiable == ("shear_modulus", "tip_mass") and not result.unidentifiable
    assert result.converged and result.message.startswith("converged: the Gauss-Newton step")
    assert float(result.message.split(" step is ")[1].split()[0]) < STEP_SE
    for name, truth in (("shear_modulus", 110e3), ("tip_mass", 0.05)):
        e = result.estimate(name)
        assert e.std_error is not None and abs(e.value - truth) < 3 * e.std_error, (name, e)
    assert result.spec.material.shear_modulus == result.estimate("shear_modulus").value
    assert result.spec.tip_mass == result.estimate("tip_mass").value
    lo, hi = _chi_bounds(3 * result.n_heldout)
    assert result.n_heldout == 16 and lo * NOISE < result.heldout_rms < hi * NOISE
    # the bound can fail: the start arm misses the same held-out tips by millimetres
    _, held = data.split(0.5, 0)
    start_rms = np.sqrt(np.mean((held.tips - FEModel(start).tip_position(held.pressures, held.payloads)) ** 2))
    assert start_rms > 10 * hi * NOISE
    assert result.to_json()["fe_solves"] == result.fe_solves
    # a fit that explains its data to the noise is a result; one that leaves 11 times the noise is not
    assert result.residual_verdict is None and result.to_json()["residual_verdict"] is None
    unexplained = dataclasses.replace(result, fit_rms=11 * NOISE)
    assert "is 11 times the noise 0.1 mm (at most 10)" in unexplained.residual_verdict


def test_at_a_single_payload_the_load_to_stiffness_scale_is_unidentifiable():
    """At one payload the tips fix only load / stiffness and area / modulus: scaling mu, the area scales and the
    density together changes nothing but the connector's (known, 30 g) share of the load. One of them is reported
    unidentifiable and kept at its start value; the rest are then determined (the true arm has mu + 10 %)."""
    start = default_arm()
    true = dataclasses.replace(start, material=dataclasses.replace(start.material, shear_modulus=110e3))
    group = ("shear_modulus", "density", *(f"area_scale[{k}]" for k in range(6)))
    data = simulate_measurements(true, 16, NOISE, seed=1, payloads=(0.0,), workers=1)
    result = identify(
        start,
        data,
        IdentifyConfig(("shear_modulus", "density", "area_scale"), holdout_fraction=0.25, noise=NOISE),
        workers=1,
    )
    print(f"FE solves {result.fe_solves}, Jacobians {result.jacobians}, {result.wall_s:.1f} s")
    assert len(result.unidentifiable) == 1
    ((name, reason),) = result.unidentifiable.items()
    assert name in group and ("plausible deviation" in reason or "null direction" in reason)
    e = result.estimate(name)
    assert e.value == e.start and e.std_error is None and not e.identifiable
    assert PARAMETERS[name].get(result.spec, start) == PARAMETERS[name].get(start, start)  # the spec keeps it
    assert result.singular_values[-1] < 1e-3  # the near-null direction, seen at the result
    for e in result.estimates:  # the others, fitted with it fixed at its (here true) value, hit the truth
        if e.identifiable:
            truth = PARAMETERS[e.name].get(true, true)
            assert e.std_error is not None and abs(e.value - truth) < 3 * e.std_error, e
    assert result.to_json()["unidentifiable"] == [{"name": name, "reason": reason}]


def test_with_two_payloads_the_same_parameters_are_identifiable():
    """The control of the test above: the known 200 g payload difference fixes the absolute stiffness."""
    start = default_arm()
    true = dataclasses.replace(start, material=dataclasses.replace(start.material, shear_modulus=110e3))
    data = simulate_measurements(true, 16, NOISE, seed=1, payloads=(0.0, 0.2), workers=1)
    result = identify(
        start,
        data,
        IdentifyConfig(("shear_modulus", "density", "area_scale"), holdout_fraction=0.25, noise=NOISE),
        workers=1,
    )
    print(f"FE solves {result.fe_solves}, Jacobians {result.jacobians}, {result.wall_s:.1f} s")
    assert not result.unidentifiable and result.singular_values[-1] > 1e-2
    for e in result.estimates:
        truth = PARAMETERS[e.name].get(true, true)
        assert e.std_error is not None and abs(e.value - truth) < 3 * e.std_error, e


def test_parameters_of_the_arm_in_time_need_step_responses():
    with pytest.raises(SoftarmInputError, match="damping_ratio act on the arm in time only: the data hold no step"):
        identify(default_arm(), _fake_data(), IdentifyConfig(("tip_mass", "damping_ratio")), workers=1)


def test_a_step_response_at_two_payloads_is_refused():
    data = _fake_data(6)
    data = dataclasses.replace(
        data,
        payloads=np.array([0.0, 0.0, 0.1, 0.2, 0.2, 0.2]),
        times=np.array([0.0, 0.0, 0.1, 0.0, 0.1, 0.2]),
        sample_ids=np.array([0, 5, 5, 7, 7, 7]),
    )
    with pytest.raises(SoftarmInputError, match="sample_id 5 changes its payload from 0 g to 100 g"):
        identify(default_arm(), data, IdentifyConfig(("damping_ratio",)), workers=1)


@pytest.mark.slow
def test_damping_and_pneumatic_lag_are_identified_from_step_responses():
    """Tip mass 0 -> 40 g, damping ratio 0.05 -> 0.065 and time constant 50 -> 60 ms: 12 static tips at 0 and 200 g
    and four 1 s step responses at 25 Hz, 0.3 mm noise, a quarter of each held out. The statics come first (tip
    mass), then the two dynamic parameters on the series, whose standard errors also carry the tip mass's: each
    within 3 of them of the truth, and the held-out response's residual is the noise (chi interval over its rows)."""
    start = default_arm()
    true = dataclasses.replace(
        start,
        tip_mass=0.04,
        material=dataclasses.replace(start.material, damping_ratio=0.065),
        actuation=dataclasses.replace(start.actuation, time_constant=0.06),
    )
    noise = 3e-4
    data = simulate_measurements(
        true, 12, noise, seed=3, payloads=(0.0, 0.2), workers=1, steps=4, duration=1.0, rate=25
    )
    params = ("tip_mass", "damping_ratio", "time_constant")
    result = identify(start, data, IdentifyConfig(params, holdout_fraction=0.25, noise=noise), workers=1)
    s = result.series
    assert s is not None and (s.n_fit, s.n_heldout) == (3, 1)
    print(f"simulated {s.simulated_s:.0f} s, Jacobians {result.jacobians}, {result.wall_s:.1f} s")
    assert result.identifiable == tuple(params)
    for name, truth in (("tip_mass", 0.04), ("damping_ratio", 0.065), ("time_constant", 0.06)):
        e = result.estimate(name)
        print(e, s.conditional_std_errors.get(name))
        assert e.std_error is not None and abs(e.value - truth) < 3 * e.std_error, (name, e)
    for name in ("damping_ratio", "time_constant"):  # the statics' uncertainty adds to the conditional one
        assert result.estimate(name).std_error >= s.conditional_std_errors[name] > 0.0
    assert result.spec.material.damping_ratio == result.estimate("damping_ratio").value
    assert result.spec.actuation.time_constant == result.estimate("time_constant").value
    assert result.spec.tip_mass == result.estimate("tip_mass").value
    # the identified arm predicts every response (fitted or held out) to better than the sensor's noise: its replay
    # against the true arm's, and the held-out residual is then the noise plus that (the start arm misses by mm)
    gaps, start_gaps = [], []
    for rows in data.series_rows():
        args = (data.pressures[rows], data.times[rows], float(data.payloads[rows[0]]))
        truth = replay(true, *args)
        gaps.append(np.sqrt(np.mean((replay(result.spec, *args) - truth) ** 2)))
        start_gaps.append(np.sqrt(np.mean((replay(start, *args) - truth) ** 2)))
    print(f"replay vs the true arm: identified {np.max(gaps) * 1e3:.3f} mm, start {np.min(start_gaps) * 1e3:.2f} mm")
    assert max(gaps) < noise < min(start_gaps) / 3
    _, hi = _chi_bounds(3 * 25)  # the held-out response's rows after its first: 25 samples
    assert s.heldout_rms < math.hypot(hi * noise, max(gaps))
    assert result.to_json()["series"]["n_heldout"] == 1


@pytest.mark.slow
def test_the_target_experiment_300_samples():
    """The target: +-15 % on the shear modulus, the six area scales and the tip mass; 300 samples at 0-300 g with
    0.3 mm noise. Every identifiable parameter within 3 standard errors; held-out RMS within 10 % of the noise (60
    held-out samples, 180 coordinates: the RMS of pure noise scatters by 1 / sqrt(2 * 180) = 5 %)."""
    rng = np.random.default_rng(15)
    start = dataclasses.replace(default_arm(), tip_mass=0.1)
    signs = rng.choice([-1.0, 1.0], size=8)
    true = dataclasses.replace(
        start,
        material=dataclasses.replace(start.material, shear_modulus=100e3 * (1 + 0.15 * signs[0])),
        area_scale=tuple(1.0 + 0.15 * s for s in signs[1:7]),
        tip_mass=0.1 * (1 + 0.15 * signs[7]),
    )
    noise = 0.3e-3
    data = simulate_measurements(true, 300, noise, seed=15)
    result = identify(start, data, IdentifyConfig(("shear_modulus", "area_scale", "tip_mass"), noise=noise), log=print)
    print(f"wall {result.wall_s:.0f} s, FE solves {result.fe_solves}, Jacobians {result.jacobians}")
    assert result.identifiable
    for e in result.estimates:
        if e.identifiable:
            truth = PARAMETERS[e.name].get(true, true)
            assert e.std_error is not None and abs(e.value - truth) < 3 * e.std_error, e
    assert abs(result.heldout_rms / noise - 1.0) < 0.10
    # what the identified arm is for: on the paper's trajectories (the start arm's PCC IK pressures), at 0-300 g,
    # its FE tips are the true arm's to 0.5 mm
    targets = np.vstack([trajectory("circle"), trajectory("viviani")])
    pressures = PCCModel(start).inverse(targets, np.zeros(len(targets))).pressures
    p = np.tile(pressures, (4, 1))
    m = np.repeat([0.0, 0.1, 0.2, 0.3], len(targets))
    gap = np.linalg.norm(FEModel(result.spec).tip_position(p, m) - FEModel(true).tip_position(p, m), axis=1)
    print(f"identified vs true arm on the trajectories: max {gap.max() * 1e3:.3f} mm, mean {gap.mean() * 1e3:.3f} mm")
    assert gap.max() < 0.5e-3
