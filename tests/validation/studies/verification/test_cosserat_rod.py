"""Verification of the independent Simo-Reissner rod solver (validation/cosserat_rod.py) against closed forms,
published benchmarks and an independent planar formulation.

Every tolerance is the reference's own precision (its rounding, or the truncation error of a closed form) plus the
solver's error budget: DOP853 at rtol = 1e-11 (absolute tolerances rtol x L on positions, rtol x moment scale on
moments; the measured global error on the arm and on the 45 degree bend is <= 1e-10 relative, checked against
rtol = 1e-13 and against 5-8x subdivided pieces) and Newton stopped at |m(L) - M_tip| < 1e-10 x moment scale.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_bvp, solve_ivp
from scipy.linalg import expm
from scipy.optimize import root
from scipy.spatial.transform import Rotation

from validation.studies.verification.cosserat_rod import (
    RodNotConvergedError,
    RodPiece,
    RodSolution,
    solve_rod,
)
from validation.studies.verification.elastica import planar_cantilever_reference

# base frame d1 = world y, d2 = world z, d3 = world x: the rod starts along +x
X_ALONG = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
HANGING = np.diag([1.0, -1.0, -1.0])  # arm local z -> world -z
GRAVITY = (0.0, 0.0, -9.81)
RIGID = 1e8  # EA = GA = 1e8 EI / L^2: "inextensible" (strain <= k * 1e-8)


# --- the two-module arm (hard-coded here so the test shares nothing with softarm_fem) ------------------------------
MU, RHO = 1e5, 1070.0  # [Pa], [kg/m^3]
A_SOLID = math.pi * 0.03**2
I_SOLID = math.pi * 0.03**4 / 4
A_CHAMBERED = math.pi * (0.03**2 - 3 * 0.009**2)
I_CHAMBERED = I_SOLID - 3 * (math.pi * 0.009**4 / 4 + math.pi * 0.009**2 * 0.017**2 / 2)


def _section(area: float, inertia: float, stiffen: float = 1.0, mass_per_length: float | None = None) -> dict:
    return {
        "EA": stiffen * 4 * MU * area,
        "GA": stiffen * 0.9 * MU * area,
        "EI": stiffen * 4 * MU * inertia,
        "GJ": stiffen * MU * 2 * inertia,
        "mass_per_length": RHO * area if mass_per_length is None else mass_per_length,
    }


def arm(kappa_1=(7.0, 3.0), kappa_2=(-4.0, 6.0), arc_length: float = 0.15) -> list[RodPiece]:
    """base_1, arc_1, cap_1, connector (1000x stiffer, 30 g), base_2, arc_2, cap_2; curvatures [1/m] in (d1, d2)."""
    solid = _section(A_SOLID, I_SOLID)
    chambered = _section(A_CHAMBERED, I_CHAMBERED)
    connector = _section(A_SOLID, I_SOLID, 1000.0, 0.030 / 0.020)
    straight = (0.0, 0.0, 0.0)
    return [
        RodPiece(0.010, straight, **solid),
        RodPiece(arc_length, (*kappa_1, 0.0), **chambered),
        RodPiece(0.010, straight, **solid),
        RodPiece(0.020, straight, **connector),
        RodPiece(0.010, straight, **solid),
        RodPiece(arc_length, (*kappa_2, 0.0), **chambered),
        RodPiece(0.010, straight, **solid),
    ]


def cantilever(EA: float, GA: float, L: float = 1.0, EI: float = 1.0, GJ: float = 1.0) -> list[RodPiece]:
    return [RodPiece(L, (0.0, 0.0, 0.0), EA, GA, EI, GJ)]


# --- Mattiasson (1981) -------------------------------------------------------------------------------------------
MATTIASSON = {  # k = P L^2 / EI: (u/L, w/L, theta_tip), published to 5 decimals
    1: (0.05643, 0.30172, 0.46135),
    2: (0.16064, 0.49346, 0.78175),
    5: (0.38763, 0.71379, 1.21537),
    10: (0.55500, 0.81061, 1.43029),
}


@pytest.mark.parametrize("k", sorted(MATTIASSON))
def test_mattiasson_inextensible_elastica(k):
    computed = planar_cantilever_reference(k, RIGID, RIGID)
    # 5e-6: half a unit of the 5th decimal; + 1e-7: the inextensible limit missed by strains <= k P / EA = 1e-7;
    # + 1e-9: integration and Newton
    np.testing.assert_allclose(computed, MATTIASSON[k], rtol=0, atol=5e-6 + 1e-7 + 1e-9)


# --- roll-up under an end moment ------------------------------------------------------------------------------------
@pytest.mark.parametrize("f", [0.25, 0.5])
@pytest.mark.parametrize(("EA", "GA"), [(RIGID, RIGID), (10.0, 5.0)])
def test_rollup_end_moment_is_a_circular_arc(f, EA, GA):
    L, EI = 2.0, 3.0
    phi = 2 * math.pi * f
    sol = solve_rod(
        cantilever(EA, GA, L=L, EI=EI), base_rotation=X_ALONG, tip_moment=(0.0, 0.0, phi * EI / L), samples_per_piece=9
    )
    # exact: a pure moment leaves n = 0, so v = e3 for any EA, GA, and u = M / EI is constant
    exact_tip = (L * math.sin(phi) / phi, L * (1 - math.cos(phi)) / phi, 0.0)
    np.testing.assert_allclose(sol.tip_position, exact_tip, rtol=0, atol=1e-9 * L)  # integration (rtol 1e-11) x 100
    np.testing.assert_allclose(sol.tip_rotation[:, 2], (math.cos(phi), math.sin(phi), 0.0), rtol=0, atol=1e-9)
    # the sampled shape lies on the circle of radius L / phi centred at (0, L / phi)
    radius = np.hypot(sol.positions[:, 0], sol.positions[:, 1] - L / phi)
    np.testing.assert_allclose(radius, L / phi, rtol=0, atol=1e-9 * L)
    np.testing.assert_allclose(sol.base_force, 0.0, atol=0)


# --- small deflections: Timoshenko ---------------------------------------------------------------------------------
# P L^2 / EI = 1e-3: the geometric nonlinearity changes w by ~0.1 k^2 = 1e-7 relative (Mattiasson k = 1 is 9.5 %
# below the linear P L^3 / 3EI), the integration by ~1e-11 L / w = 2e-8; the tolerance 1e-6 relative is 10x both.
# With GA = 10 EI / L^2 the shear term is 23 % of the deflection, so a missing or wrong shear term fails by far.
SMALL = 1e-3


def test_small_deflection_tip_load_with_shear():
    L, EI, GA = 1.0, 1.0, 10.0
    sol = solve_rod(cantilever(100.0, GA, L=L, EI=EI), base_rotation=X_ALONG, tip_force=(0.0, 0.0, SMALL))
    timoshenko = SMALL * L**3 / (3 * EI) + SMALL * L / GA
    assert sol.tip_position[2] == pytest.approx(timoshenko, rel=1e-6)


def test_small_deflection_uniform_load_with_shear():
    L, EI, GA = 1.0, 1.0, 10.0
    pieces = [RodPiece(L, (0.0, 0.0, 0.0), 100.0, GA, EI, 1.0, mass_per_length=1.0)]
    sol = solve_rod(pieces, base_rotation=X_ALONG, gravity=(0.0, 0.0, SMALL))  # q = 1 kg/m x SMALL m/s^2
    timoshenko = SMALL * L**4 / (8 * EI) + SMALL * L**2 / (2 * GA)
    assert sol.tip_position[2] == pytest.approx(timoshenko, rel=1e-6)
    np.testing.assert_allclose(sol.base_force, (0.0, 0.0, SMALL * L), rtol=1e-14)  # statics


def test_junction_force_acts_at_the_end_of_its_piece():
    # a point force P at s = a on a cantilever of length L: tip deflection P a^2 (3 L - a) / (6 EI) + P a / GA
    a, L, EI, GA = 0.4, 1.0, 1.0, 10.0
    pieces = [RodPiece(a, (0.0, 0.0, 0.0), 100.0, GA, EI, 1.0), RodPiece(L - a, (0.0, 0.0, 0.0), 100.0, GA, EI, 1.0)]
    sol = solve_rod(pieces, base_rotation=X_ALONG, junction_forces={0: (0.0, 0.0, SMALL)})
    timoshenko = SMALL * a**2 * (3 * L - a) / (6 * EI) + SMALL * a / GA
    assert sol.tip_position[2] == pytest.approx(timoshenko, rel=1e-6)  # same budget as above


def test_axial_stretch_is_linear_in_the_force():
    L, EA = 2.0, 50.0
    for force in (0.3 * EA, 2.0 * EA):  # v3 = 1 + F / EA exactly, even at 200 % strain
        sol = solve_rod(cantilever(EA, 7.0, L=L), base_rotation=X_ALONG, tip_force=(force, 0.0, 0.0))
        np.testing.assert_allclose(sol.tip_position, (L + force * L / EA, 0.0, 0.0), rtol=0, atol=1e-10 * L)


def test_pure_torsion_twists_by_TL_over_GJ():
    # an axial end torque T keeps the rod straight and twists it uniformly: R(L) = R0 Rz(T L / GJ), exact
    L, GJ, T = 1.5, 0.7, 0.9
    pieces = [RodPiece(L, (0.0, 0.0, 0.0), EA=10.0, GA=4.0, EI=2.0, GJ=GJ)]
    sol = solve_rod(pieces, base_rotation=X_ALONG, tip_moment=(T, 0.0, 0.0))
    twist = Rotation.from_rotvec((0.0, 0.0, T * L / GJ)).as_matrix()  # 1.93 rad
    np.testing.assert_allclose(sol.tip_rotation, X_ALONG @ twist, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.tip_position, (L, 0.0, 0.0), rtol=0, atol=1e-9 * L)


def test_unloaded_helix_with_reference_twist():
    # constant u0 with all three components: R(s) = R0 expm(s [u0]x), r(L) = R0 int_0^L expm(s [u0]x) e3 ds (exact,
    # from the block exponential); checks the curvature sign convention and the frame update, with twist
    u0 = np.array([3.0, -2.0, 5.0])
    L = 1.3
    rot0 = Rotation.from_rotvec([0.3, -0.7, 1.1]).as_matrix()
    skew = np.array([[0.0, -u0[2], u0[1]], [u0[2], 0.0, -u0[0]], [-u0[1], u0[0], 0.0]])
    block = np.zeros((4, 4))
    block[:3, :3], block[:3, 3] = skew, (0.0, 0.0, 1.0)
    ex = expm(L * block)
    sol = solve_rod([RodPiece(L, tuple(u0), 1.0, 1.0, 1.0, 1.0)], base_position=(1.0, 2.0, 3.0), base_rotation=rot0)
    np.testing.assert_allclose(sol.tip_position, (1.0, 2.0, 3.0) + rot0 @ ex[:3, 3], rtol=0, atol=1e-9 * L)
    np.testing.assert_allclose(sol.tip_rotation, rot0 @ ex[:3, :3], rtol=0, atol=1e-9)
    # bending about d2 curves towards +d1 (RodPiece docstring): u0 = (0, kappa, 0) from X_ALONG curves towards +y
    bent = solve_rod([RodPiece(0.1, (0.0, 2.0, 0.0), 1.0, 1.0, 1.0, 1.0)], base_rotation=X_ALONG)
    assert bent.tip_position[1] > 0 and abs(bent.tip_position[2]) < 1e-14


# --- Bathe-Bolourchi 45 degree bend ---------------------------------------------------------------------------------
def bend45(P: float) -> RodSolution:
    E, G = 1e7, 0.5e7  # nu = 0; 1 x 1 square section
    arc = RodPiece(100 * math.pi / 4, (0.0, 1.0 / 100, 0.0), EA=E, GA=5 / 6 * G, EI=E / 12, GJ=G / 6)
    return solve_rod([arc], base_rotation=X_ALONG, tip_force=(0.0, 0.0, P))  # arc from +x towards +y, P along +z


# exact Simo-Reissner tip (x, y, z), from an independent audit's shooting solver, rounded to 3 decimals
BEND45_AUDIT = {300: (58.779, 22.245, 40.192), 600: (47.150, 15.685, 53.476)}
# 5e-4: half a unit of the 3rd decimal; + 1e-6: our error (values identical to 1e-7 at rtol 1e-13 and 8 pieces)
BEND45_TOL = 5e-4 + 1e-6


@pytest.mark.parametrize("P", [300, 600])
def test_bend45_in_plane_coordinates_match_the_audit(P):
    sol = bend45(P)
    ref = BEND45_AUDIT[P]
    checked = (0, 1, 2) if P == 300 else (0, 1)  # z at P = 600: see the next test
    for i in checked:
        assert abs(sol.tip_position[i] - ref[i]) <= BEND45_TOL, (i, sol.tip_position[i], ref[i])


def body_frame_tip(P: float, start: RodSolution) -> np.ndarray:
    """The bend in a second formulation: balance laws in the body frame (N' = -u x N, M' = -u x M - v x N for
    N = R^T n, M = R^T m), R integrated as 9 numbers, the 6 unknowns (N(0), M(0)) found by `root` (hybrid Powell,
    finite differences) from `start`, the tip condition R(L) (N, M)(L) = (P e_z, 0)."""
    E, G = 1e7, 0.5e7
    cn = np.array([5 / 6 * G, 5 / 6 * G, E])
    cm = np.array([E / 12, E / 12, G / 6])
    u0 = np.array([0.0, 0.01, 0.0])
    L = 100 * math.pi / 4

    def ode(_s, y):
        rot = y[3:12].reshape(3, 3)
        v = y[12:15] / cn + (0.0, 0.0, 1.0)
        u = y[15:18] / cm + u0
        u_cross = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
        return np.concatenate(
            [rot @ v, (rot @ u_cross).ravel(), -np.cross(u, y[12:15]), -np.cross(u, y[15:18]) - np.cross(v, y[12:15])]
        )

    def tip(x):
        y0 = np.concatenate([np.zeros(3), X_ALONG.ravel(), x[:3] * P, x[3:] * P * L])
        return solve_ivp(ode, (0.0, L), y0, method="DOP853", rtol=1e-12, atol=1e-12 * L).y[:, -1]

    def residual(x):
        y = tip(x)
        rot = y[3:12].reshape(3, 3)
        return np.concatenate([(rot @ y[12:15] - (0.0, 0.0, P)) / P, rot @ y[15:18] / (P * L)])

    x0 = np.concatenate([X_ALONG.T @ start.base_force / P, X_ALONG.T @ start.base_moment / (P * L)])
    found = root(residual, x0, method="hybr", options={"xtol": 1e-13})
    assert found.success and np.max(np.abs(residual(found.x))) < 1e-11, found.message
    return tip(found.x)[0:3]


def test_bend45_agrees_with_a_body_frame_formulation():
    for P in (300, 600):
        ours = bend45(P)
        # 1e-7 on a tip 80 from the clamp: both integrations at <= 1e-11 relative, Newton/root at 1e-10 / 1e-11
        np.testing.assert_allclose(body_frame_tip(P, ours), ours.tip_position, rtol=0, atol=1e-7)


def test_bend45_z_at_600_is_half_a_thousandth_below_the_audit():
    """The audit quotes z = 53.476 at P = 600; this solver and the body-frame one agree on 53.475478 (stable at
    rtol 1e-13 and with the arc in 8 pieces), which rounds to 53.475. The verification suite uses our 4-decimal
    values; this pins the difference so that a change of either is noticed."""
    z = bend45(600).tip_position[2]
    assert abs(z - 53.475478) < 1e-5
    assert 5e-4 < BEND45_AUDIT[600][2] - z < 6e-4


# --- extensible, shearable cantilever at large deflection: two independent formulations ---------------------------
def planar_bvp(k: float, EA: float, GA: float, L: float = 1.0, EI: float = 1.0) -> tuple[float, float, float]:
    """The planar problem as a 4-state BVP (x, z, theta, M) with n = (0, P) known: solve_bvp, not shooting.

    N = P sin(theta), V = P cos(theta) (axial and shear components of n on the section frame), x' = (1 + N/EA)
    cos(theta) - (V/GA) sin(theta), z' = (1 + N/EA) sin(theta) + (V/GA) cos(theta), theta' = M / EI, M' = -x' P;
    x = z = theta = 0 at s = 0, M = 0 at s = L.
    """

    def bc(ya, yb):
        return np.array([ya[0], ya[1], ya[2], yb[3]])

    s = np.linspace(0.0, L, 41)
    y = np.zeros((4, s.size))
    y[0] = s
    for lam in np.linspace(0.2, 1.0, 5):
        P = lam * k * EI / L**2

        def ode(_s, yy, P=P):
            c, sn = np.cos(yy[2]), np.sin(yy[2])
            axial, shear = 1.0 + P * sn / EA, P * c / GA
            xp = axial * c - shear * sn
            return np.vstack([xp, axial * sn + shear * c, yy[3] / EI, -xp * P])

        sol = solve_bvp(ode, bc, s, y, tol=1e-10, bc_tol=1e-13, max_nodes=100_000)
        assert sol.status == 0, sol.message
        s, y = sol.x, sol.y
    return 1.0 - y[0, -1] / L, y[1, -1] / L, y[2, -1]


@pytest.mark.parametrize(("k", "EA", "GA"), [(5.0, 50.0, 20.0), (10.0, 100.0, 25.0)])
def test_extensible_shearable_cantilever_two_codes_agree(k, EA, GA):
    ours = planar_cantilever_reference(k, EA, GA)
    other = planar_bvp(k, EA, GA)
    # 1e-8: solve_bvp's collocation tolerance 1e-10 (its tip error measured <= 1e-12) plus our 1e-10; the
    # extensibility and shear move the tip by 0.03-0.17 from the inextensible values, 1e7 x this tolerance
    np.testing.assert_allclose(ours, other, rtol=0, atol=1e-8)
    assert abs(ours[1] - planar_cantilever_reference(k, RIGID, RIGID)[1]) > 0.03


# --- objectivity ------------------------------------------------------------------------------------------------
def test_objectivity_rigid_rotation_of_base_and_loads():
    rng = np.random.default_rng(7)
    q = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    shift = rng.normal(size=3)
    loads = {
        "gravity": np.array(GRAVITY),
        "tip_force": np.array([0.4, -0.3, -2.9]),
        "tip_moment": np.array([0.02, 0.05, -0.01]),
    }
    junction = {3: np.array([0.1, 0.2, -0.3])}
    pieces = arm()
    base = solve_rod(pieces, base_rotation=HANGING, junction_forces=junction, **loads)
    moved = solve_rod(
        pieces,
        base_position=shift,
        base_rotation=q @ HANGING,
        junction_forces={j: q @ f for j, f in junction.items()},
        **{name: q @ v for name, v in loads.items()},
    )
    # 1e-9 [m] on a 0.36 m arm: integration 4e-12 plus Newton 1e-10 x moment scale, with margin
    np.testing.assert_allclose(moved.tip_position, q @ base.tip_position + shift, rtol=0, atol=1e-9)
    np.testing.assert_allclose(moved.tip_rotation, q @ base.tip_rotation, rtol=0, atol=1e-9)
    np.testing.assert_allclose(moved.base_force, q @ base.base_force, rtol=0, atol=1e-12)
    np.testing.assert_allclose(moved.base_moment, q @ base.base_moment, rtol=0, atol=1e-9)
    deflection = np.linalg.norm(base.tip_position - solve_rod(pieces, base_rotation=HANGING).tip_position)
    assert deflection > 0.01  # the loads do deform the arm


# --- the arm: invariants, warm start ----------------------------------------------------------------------------
def test_arm_rotation_stays_orthonormal_and_statics_hold():
    sol = solve_rod(arm(), base_rotation=HANGING, gravity=GRAVITY, tip_force=(0.0, 0.0, -9.81 * 0.5))
    assert sol.quaternion_drift < 1e-9  # |q| is conserved by the flow; DOP853 at rtol 1e-11 drifts ~1e-12
    assert sol.orthogonality_error < 1e-14
    mass = sum(p.mass_per_length * p.length for p in arm()) + 0.5
    np.testing.assert_allclose(sol.base_force, (0.0, 0.0, -9.81 * mass), rtol=1e-13, atol=1e-13)
    assert np.max(np.abs(sol.residual)) < 1e-10 * 9.81 * mass * 0.36
    assert sol.s[0] == 0.0 and sol.s[-1] == pytest.approx(sum(p.length for p in arm()), abs=1e-15)
    np.testing.assert_allclose(sol.positions[-1], sol.tip_position, atol=0)


def test_warm_start_reaches_the_same_answer():
    kwargs = {"base_rotation": HANGING, "gravity": GRAVITY}
    unloaded = solve_rod(arm(), **kwargs)
    cold = solve_rod(arm(), tip_force=(0.0, 0.0, -9.81 * 0.3), **kwargs)
    warm = solve_rod(arm(), tip_force=(0.0, 0.0, -9.81 * 0.3), guess=unloaded, **kwargs)
    again = solve_rod(arm(), tip_force=(0.0, 0.0, -9.81 * 0.3), guess=cold.base_moment, **kwargs)
    for sol in (warm, again):
        np.testing.assert_allclose(sol.tip_position, cold.tip_position, rtol=0, atol=1e-9)  # Newton tolerance
    assert again.iterations <= 1 and warm.iterations <= cold.iterations


# --- failures are raised, never returned --------------------------------------------------------------------------
def test_unconverged_solve_raises():
    pieces = cantilever(RIGID, RIGID)
    with pytest.raises(RodNotConvergedError) as info:
        solve_rod(pieces, base_rotation=X_ALONG, tip_force=(0.0, 0.0, 10.0), max_iterations=1, min_load_step=1.0)
    assert info.value.residual > 1e-10 and info.value.load_factor == 0.0
    with pytest.raises(RodNotConvergedError):
        solve_rod(pieces, base_rotation=X_ALONG, tip_force=(0.0, 0.0, 10.0), max_load_steps=1)


def test_bad_input_is_rejected():
    with pytest.raises(ValueError):
        RodPiece(1.0, (0.0, 0.0, 0.0), EA=1.0, GA=0.0, EI=1.0, GJ=1.0)
    with pytest.raises(ValueError):
        solve_rod(cantilever(1.0, 1.0), base_rotation=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError):
        solve_rod(cantilever(1.0, 1.0), junction_forces={1: (0.0, 0.0, 1.0)})
