"""Tests of the arm FE model (`softarm_fem.fe_model`) on the default arm."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from softarm_fem import default_arm
from softarm_fem.beam import SolverNotConvergedError
from softarm_fem.errors import SoftarmInputError
from softarm_fem.fe_model import ArmFEModel, FESettings
from softarm_fem.kinematics import tip_position as pcc_tip

SPEC = default_arm()
POSE = np.array([54e3, 0.0, 0.0, 54e3, 0.0, 0.0])  # PCC tip ~100 mm off axis
OUT_OF_PLANE = np.array([0.0, 80e3, 30e3, 150e3, 0.0, 20e3])


@pytest.fixture(scope="module")
def model() -> ArmFEModel:
    return ArmFEModel(SPEC)


@pytest.mark.parametrize("formulation", ["ge_beam", "ancf_cable"])
def test_gravity_and_payload_off_reproduce_pcc(formulation):
    m = ArmFEModel(SPEC, FESettings(formulation=formulation, gravity=False, payload=False))
    rng = np.random.default_rng(3)
    lower, upper = SPEC.pressure_bounds
    p = rng.uniform(lower, upper, (4, 6))
    fe = np.array([s.tip for s in m.solve_sequence(p, np.full(4, 0.3))])
    # the reference is the PCC arc itself: only Newton round-off separates them (required: < 0.01 mm)
    assert np.max(np.linalg.norm(fe - pcc_tip(p, SPEC), axis=1)) < 1e-5


def test_payload_switch_and_gravity_switch():
    g_only = ArmFEModel(SPEC, FESettings(payload=False))
    assert np.allclose(g_only.solve(POSE, 0.3).tip, g_only.solve(POSE, 0.0).tip, atol=1e-9)
    p_only = ArmFEModel(SPEC, FESettings(gravity=False))
    base = p_only.solve(POSE, 0.0).tip
    assert np.allclose(base, pcc_tip(POSE[None], SPEC)[0], atol=1e-9)  # no gravity, no payload: PCC
    loaded = p_only.solve(POSE, 0.3).tip
    g = np.asarray(SPEC.mounting.gravity) / np.linalg.norm(SPEC.mounting.gravity)
    d = loaded - base
    assert np.linalg.norm(d) > 5e-3  # 300 g at ~100 mm offset deflects by centimetres on this soft arm
    assert d @ g > 0  # the payload pulls the tip down along gravity (towards the hanging axis)


def test_deflection_grows_with_payload(model):
    pcc = pcc_tip(POSE[None], SPEC)[0]
    dev = [np.linalg.norm(model.solve(POSE, m).tip - pcc) for m in (0.0, 0.1, 0.2, 0.3)]
    assert np.all(np.diff(dev) > 0)
    # docs/modelling.md (Cosserat check, no passive sections/connector): 28..53 mm; the paper's IK error 33..46 mm
    assert 0.015 < dev[0] < 0.06 and 0.03 < dev[-1] < 0.09


def test_warm_sequence_equals_fresh_solves(model):
    p = np.array([POSE, POSE * 1.1, OUT_OF_PLANE, POSE])
    seq = model.solve_sequence(p, np.array([0.3, 0.3, 0.2, 0.0]))
    for k, s in enumerate(seq):
        fresh = ArmFEModel(SPEC).solve(p[k], [0.3, 0.3, 0.2, 0.0][k])
        # both converged to 1e-9 relative on ~0.1 m: agree to well below a micrometre
        assert np.linalg.norm(s.tip - fresh.tip) < 1e-7


def test_fast_warm_path_gives_the_numerical_answer_on_a_loop():
    # a trajectory-like loop (both modules bending, the bending plane turning once): the default warm path (strain
    # predictor, analytic Jacobian first) against the numerical-Jacobian path with the node-wise secant predictor
    th = np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False)
    one = np.stack([0.5 * (1.0 + np.cos(th - 2.0 * np.pi * k / 3.0)) for k in range(3)], axis=1)
    p = np.concatenate([0.36 * one, 0.29 * one], axis=1) * SPEC.pressure_bounds[1]
    fast = ArmFEModel(SPEC)
    numerical = ArmFEModel(SPEC)
    numerical.chain.settings = replace(numerical.chain.settings, warm_predictor="secant", warm_analytic_jacobian=False)
    a = fast.solve_sequence(p, np.full(len(p), 0.3))
    b = numerical.solve_sequence(p, np.full(len(p), 0.3))
    assert all(s.warm for s in a[1:])  # type: ignore[union-attr]
    for x, y in zip(a, b, strict=True):
        # both converged to the same residual tolerance: the tips agree to well below a micrometre
        assert np.linalg.norm(x.tip - y.tip) < 1e-8  # type: ignore[union-attr]


def test_an_exact_repeat_returns_the_kept_solution():
    m = ArmFEModel(SPEC)
    first = m.solve(POSE, 0.3)
    first.tip[:] = 0.0  # the caller's arrays are its own
    m.solve(OUT_OF_PLANE, 0.2)  # moves the warm-start state elsewhere
    again = m.solve(POSE, 0.3)
    assert again.cached and again.iterations == 0
    fresh = ArmFEModel(SPEC).solve(POSE, 0.3)
    assert np.array_equal(again.tip, fresh.tip)  # bit for bit: the kept solution is the original (cold) one
    off = ArmFEModel(SPEC, FESettings(memo_size=1))
    off.solve(POSE, 0.3)
    off.solve(OUT_OF_PLANE, 0.2)  # evicts POSE
    resolved = off.solve(POSE, 0.3)
    assert not resolved.cached and resolved.warm and resolved.iterations > 0
    assert np.linalg.norm(resolved.tip - fresh.tip) < 1e-7  # within the Newton tolerance, not bit for bit
    m.reset()
    assert not m.solve(POSE, 0.3).cached  # reset forgets the kept solutions (cold timing)


def test_backbone_output(model):
    s = model.solve(OUT_OF_PLANE, 0.1)
    assert s.positions.shape[0] == s.rotations.shape[0] == s.part.shape[0]
    assert np.allclose(s.positions[0], SPEC.mounting.base_position)
    assert np.allclose(s.positions[-1], s.tip)
    # node frames are rotations whose local z is the tangent, as in the PCC backbone
    r = s.rotations
    assert np.allclose(np.einsum("kji,kjl->kil", r, r), np.eye(3), atol=1e-9)
    chord = np.diff(s.positions, axis=0)
    chord /= np.linalg.norm(chord, axis=1, keepdims=True)
    assert np.min(np.einsum("ij,ij->i", chord, r[1:, :, 2])) > 0.98
    assert s.iterations >= 1 and s.residual < 1e-6 and s.time_s > 0


@pytest.mark.parametrize(
    ("pressures", "payload", "message"),
    [
        (np.array([250e3, 0, 0, 0, 0, 0]), 0.1, r"250 kPa is outside \[0, 200\] kPa"),
        (np.array([-1e3, 0, 0, 0, 0, 0]), 0.1, "kPa is outside"),
        (np.array([np.nan, 0, 0, 0, 0, 0]), 0.1, "nan kPa"),
        (np.zeros(6), -0.1, r"payload -0.1 kg .* is outside \[0, 5\] kg"),
        (np.zeros(6), float("nan"), "payload nan kg"),
        (np.zeros(5), 0.1, r"shape \(batch, 6\) \[Pa\]"),
    ],
)
def test_bad_input_names_value_unit_and_range(model, pressures, payload, message):
    with pytest.raises(ValueError, match=message):
        model.solve(pressures, payload)


def test_non_convergence_raises():
    # an absurd payload (5 kg on a ~2.5 kg silicone arm at 100 mm offset) with a one-step budget
    budget = FESettings(load_steps=1, max_refinements=0, max_iterations=4, warm_start=False)
    m = ArmFEModel(SPEC, budget)
    with pytest.raises(SolverNotConvergedError) as info:
        m.solve(POSE, 5.0)
    assert info.value.iterations > 0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"formulation": "shell"}, r"FESettings.formulation = 'shell' is not one of \('ge_beam', 'ancf_cable'\)"),
        ({"tangent_modulus": "linear"}, r"FESettings.tangent_modulus = 'linear' is not one of"),
        ({"elements_per_segment": 0}, r"FESettings.elements_per_segment = 0 must be an integer in \[1, 1000\]"),
        ({"elements_per_passive": 2.5}, r"FESettings.elements_per_passive = 2.5 must be an integer"),
        ({"memo_size": -1}, r"FESettings.memo_size = -1 must be an integer in \[0, 100000\]"),
        ({"max_refinements": 11}, r"FESettings.max_refinements = 11 must be an integer in \[0, 10\]"),
        ({"relative_tolerance": 0.1}, r"FESettings.relative_tolerance = 0.1 \(dimensionless\) is outside"),
        ({"shear_stiffness_factor": 0.0}, r"FESettings.shear_stiffness_factor = 0.0 \(dimensionless\) is outside"),
        (
            {"connector_stiffness_factor": 0.5},
            r"FESettings.connector_stiffness_factor = 0.5 .* is outside \[1, 1e\+06\]",
        ),
        ({"max_payload": float("nan")}, r"FESettings.max_payload = nan kg must be finite and > 0 kg"),
    ],
)
def test_settings_are_checked_on_construction(change, message):
    with pytest.raises(SoftarmInputError, match=message):
        FESettings(**change)
    with pytest.raises(SoftarmInputError, match=message):
        replace(FESettings(), **change)  # a variant is checked too


def test_connector_is_rigid_and_its_mass_counts():
    stiff = ArmFEModel(SPEC, FESettings(connector_stiffness_factor=1e4)).solve(POSE, 0.3).tip
    default = ArmFEModel(SPEC).solve(POSE, 0.3).tip
    # the connector's compliance share is ~ L_c/(factor L): 10x stiffer moves the tip by micrometres only
    assert np.linalg.norm(stiff - default) < 1e-5
    massless = ArmFEModel(SPEC, FESettings(connector=False)).solve(POSE, 0.3).tip
    assert np.linalg.norm(massless - default) > 1e-4  # 30 g at mid-arm is visible


def test_mounting_rotation_moves_the_arm_rigidly():
    spec2 = replace(SPEC, mounting=replace(SPEC.mounting, base_position=(0.0, 0.0, 1.0)))
    a = ArmFEModel(SPEC).solve(POSE, 0.2).tip
    b = ArmFEModel(spec2).solve(POSE, 0.2).tip
    assert np.allclose(b - a, [0.0, 0.0, 1.0], atol=1e-9)


def test_step_response_settles_towards_static_and_eigenfrequencies():
    m = ArmFEModel(SPEC)
    f = m.eigenfrequencies(POSE, 0.3, count=2)
    assert 0.3 < f[0] < 5.0 and abs(f[1] - f[0]) / f[0] < 0.05  # near-degenerate pair of first bending modes
    res = m.step_response([(0.0, np.zeros(6)), (0.05, POSE)], 0.3, duration=0.6, step_size=2.5e-3)
    assert res.positions.shape == (len(res.time), 1, 3)
    assert np.all(np.diff(res.time) > 0) and res.time[-1] == pytest.approx(0.6, abs=1e-9)
    static = m.solve(POSE, 0.3).tip
    start = res.positions[0, 0]
    # the tip starts at the straight equilibrium and swings towards (and past) the new static tip
    swing = res.positions[:, 0] - start
    assert np.max(swing @ (static - start)) / np.linalg.norm(static - start) ** 2 > 0.8
    assert np.max(np.abs(res.positions[:, 0, 1])) < 1e-6  # a planar step stays in its plane
    with pytest.raises(ValueError, match="step size 50 ms"):
        m.step_response([(0.0, POSE)], 0.3, duration=0.1, step_size=5e-2)


def test_continuation_path_runs_when_the_warm_re_solve_fails_and_gives_the_same_answer():
    """The direct warm re-solve is made to fail, so each new input is reached by the continuation walk (counted);
    it must land on the equilibrium a fresh cold solve finds (within 1e-7 m, the solver's displacement accuracy)."""
    from softarm_fem.beam import SolverNotConvergedError

    m = ArmFEModel(SPEC, FESettings(continuation_steps=4))
    state = {"fail_direct": False, "walks": 0}
    real_solve, real_continue = m._set_and_solve, m._continue

    def set_and_solve(*args, cold):
        if not cold and state["fail_direct"]:
            state["fail_direct"] = False  # only the direct attempt; the walk's own warm steps run for real
            raise SolverNotConvergedError("direct warm re-solve refused by the test", float("nan"))
        return real_solve(*args, cold=cold)

    def walk(*args):
        result = real_continue(*args)
        state["walks"] += 1
        return result

    m._set_and_solve, m._continue = set_and_solve, walk
    p = np.array([np.zeros(6), [150e3, 0, 0, 0, 150e3, 40e3], [0, 180e3, 0, 20e3, 0, 160e3]])
    mass = [0.0, 0.3, 0.1]
    m.solve(p[0], mass[0])  # cold: nothing to continue from
    for k in (1, 2):
        state["fail_direct"] = True
        sol = m.solve(p[k], mass[k])
        assert state["walks"] == k and sol.warm
        assert np.linalg.norm(sol.tip - ArmFEModel(SPEC).solve(p[k], mass[k]).tip) < 1e-7


def test_force_residual_means_what_it_says():
    """Each solution carries its equilibrium residual relative to the weight it carries: an imbalance of 1e-5 of
    the load moves the tip by ~1e-5 of its ~50 mm sag, i.e. 0.5 um, so converged solutions must be below that."""
    m = ArmFEModel(SPEC)
    rng = np.random.default_rng(11)
    lower, upper = SPEC.pressure_bounds
    sols = m.solve_sequence(rng.uniform(lower, upper, (8, 6)), np.full(8, 0.2))
    assert all(0.0 <= s.force_residual < 1e-5 and s.tolerance == m.settings.relative_tolerance for s in sols)


def test_build_chain_is_the_arm_the_model_solves():
    """`build_chain` (the seam of the arm in time, `fe_dynamics`): the arm's weight plus the payload and tip mass
    hanging at the tip, the model's equilibrium once solved, damping only when asked, the model's own chain alone."""
    m = ArmFEModel(SPEC)
    chain = m.build_chain(POSE, 0.3)
    g = np.asarray(SPEC.mounting.gravity)
    # the same Exudyn assembly as `weight`, plus the point mass: equal up to summation round-off (~1e-16 of 10 N)
    np.testing.assert_allclose(chain.gravity_load(), m.weight(POSE) + (0.3 + SPEC.tip_mass) * g, rtol=0, atol=1e-13)
    tip = chain.solve_static().tip
    own = m.solve(POSE, 0.3).tip
    assert np.array_equal(own, ArmFEModel(SPEC).solve(POSE, 0.3).tip)  # its own chain untouched: a fresh model's
    # a point mass instead of the model's tip force: the same dead load on the same cold Newton path (observed:
    # identical bits; 1e-12 m leaves room for round-off only, a missing payload would sag by centimetres)
    assert np.linalg.norm(tip - own) < 1e-12
    no_payload = ArmFEModel(SPEC, FESettings(payload=False))
    np.testing.assert_allclose(no_payload.build_chain(POSE, 0.3).gravity_load(), no_payload.weight(POSE), atol=1e-13)
    assert {s.damping_time for s in chain.sections} == {0.0}
    assert {s.damping_time for s in m.build_chain(POSE, 0.3, damping_time=0.01).sections} == {0.01}
    with pytest.raises(SoftarmInputError, match="payload 9 kg"):
        m.build_chain(POSE, 9.0)


def test_sections_take_the_damping_and_precomputed_stretches(model):
    stretch = model.references(POSE[None, :])[2][0]
    assert model.sections(POSE, 0.02, stretch=stretch) == model.sections(POSE, 0.02)
    assert [replace(s, damping_time=0.0) for s in model.sections(POSE, 0.02)] == model.sections(POSE)
