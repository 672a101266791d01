"""Code and solution verification of the FE ground truth (ASME V&V 10 order; Roache's GCI for the mesh).

Every case solves a real Exudyn model and compares with a published or analytic reference; each tolerance is set
from the reference's precision and the discretisation's a-priori error, in the comment beside it, never from what
the code printed. Cases (their names start with the family names that `softarm verify --json` promises):

- ``mattiasson_*``: tip-loaded cantilever, k = P L^2 / EI = 1..10, GE beam and ANCF cable. Mattiasson (1981)
  tabulates k = 1, 2, 5, 10 (DESIGN.md); k = 3, 4, 6, 7, 8, 9 come from our own elastica solution (scipy shooting
  on EI theta'' + P cos theta = 0), which `mattiasson_elastica_*` checks against the published four first.
- ``rollup_*``: end moment M = f 2 pi EI / L, exact circular arcs (GE beam).
- ``bend45_*``: Bathe-Bolourchi 45 degree bend, against Simo & Vu-Quoc's 8-element values and against our own
  Richardson-extrapolated converged answer.
- ``small_deflection_*``: Timoshenko cantilever under a tip load and under a uniform load.
- ``eigenfrequency_*``: first three bending frequencies of a cantilever.
- ``objectivity_*``: rigidly rotated clamp and loads give a rigidly rotated answer (GE beam; the ANCF cable's
  failure is reported, as a documented limitation, with no pass/fail tolerance).
- ``pcc_limit_*``: arm with gravity and payload off reproduces the PCC tip.
- ``element_crosscheck_*``: GE beam vs ANCF cable on the arm, planar and out-of-plane poses.
- mesh convergence of the arm's tip under gravity + 300 g: observed order, GCI at the default mesh.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from softarm_fem.beam import BeamChain, BeamSection, StaticSolverSettings
from softarm_fem.fe_model import ArmFEModel, FESettings
from softarm_fem.kinematics import tip_position as pcc_tip_position
from softarm_fem.spec import ArmSpec, default_arm


@dataclass
class CaseResult:
    """One verified quantity.

    Attributes:
        name: case name, e.g. "mattiasson_ge_beam_k=5".
        quantity: what is compared, with its unit.
        reference: published/analytic value (None for an informative, unreferenced quantity).
        computed: the FE value.
        abs_error: |computed - reference| (for informative cases: the computed deviation itself).
        rel_error: abs_error / |reference| (NaN if the reference is 0 or None).
        tolerance: absolute tolerance on abs_error (None: informative, always "passed").
        passed: abs_error <= tolerance.
        note: where the reference and the tolerance come from.
    """

    name: str
    quantity: str
    reference: float | None
    computed: float
    abs_error: float
    rel_error: float
    tolerance: float | None
    passed: bool
    note: str = ""


def _case(name: str, quantity: str, reference: float, computed: float, tolerance: float, note: str = "") -> CaseResult:
    err = abs(float(computed) - float(reference))
    rel = err / abs(reference) if reference != 0 else float("nan")
    return CaseResult(
        name, quantity, float(reference), float(computed), err, rel, float(tolerance), bool(err <= tolerance), note
    )


def _info(name: str, quantity: str, computed: float, note: str) -> CaseResult:
    return CaseResult(name, quantity, None, float(computed), float(computed), float("nan"), None, True, note)


@dataclass
class MeshConvergence:
    """Tip of the default arm vs elements per active segment (gravity + payload)."""

    elements_per_segment: list[int]
    tip_mm: list[list[float]]  # tip position per mesh, world frame [mm]
    deflection_mm: list[float]  # |FE tip - PCC tip| per mesh [mm], the scalar the order and GCI are computed on
    observed_order: float  # p from the three meshes ending at the default one [-]
    gci_percent: float  # Roache's GCI of the default mesh (safety factor 1.25) [%]
    default_elements: int  # the default mesh [-]
    pose_kpa: list[float] = field(default_factory=list)  # chamber pressures of the pose [kPa]
    payload_kg: float = 0.3  # [kg]


@dataclass
class VerificationReport:
    """All cases of a verification run."""

    cases: list[CaseResult]
    mesh_convergence: MeshConvergence | None
    quick: bool
    elapsed_s: float
    spec_hash: str

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.cases)

    def to_dict(self) -> dict:
        """The JSON document of `softarm verify --json` (keys as in issue 3)."""

        def clean(x: object) -> object:
            if isinstance(x, float) and not math.isfinite(x):
                return None
            return x

        cases = [{k: clean(v) for k, v in asdict(c).items()} for c in self.cases]
        out: dict = {
            "passed": self.passed,
            "quick": self.quick,
            "elapsed_s": self.elapsed_s,
            "spec_hash": self.spec_hash,
        }
        out["cases"] = cases
        out["mesh_convergence"] = (
            {k: clean(v) for k, v in asdict(self.mesh_convergence).items()} if self.mesh_convergence else None
        )
        return out


# ------------------------------------------------------------------------------------------- beam builders
def _straight(n: int, length: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    pos = np.zeros((n + 1, 3))
    pos[:, 0] = np.linspace(0.0, length, n + 1)
    return pos, np.repeat(np.eye(3)[None], n + 1, axis=0)


def _tip_angle(chain_rot: np.ndarray) -> float:
    """Rotation of the tip tangent (local x) in the x-z plane, positive towards -z [rad]."""
    t = chain_rot[-1][:, 0]
    return math.atan2(-t[2], t[0])


# ---------------------------------------------------------------------------------------------- Mattiasson
MATTIASSON_PUBLISHED = {  # k: (u/L, w/L, theta) Mattiasson (1981), as quoted in DESIGN.md
    1: (0.05643, 0.30172, 0.46135),
    2: (0.16064, 0.49346, 0.78175),
    5: (0.38763, 0.71379, 1.21537),
    10: (0.55500, 0.81061, 1.43029),
}


def elastica_cantilever(k: float) -> tuple[float, float, float]:
    """Inextensible elastica of a cantilever under a dead tip load perpendicular to its axis.

    Solves EI theta'' + P cos(theta) = 0, theta(0) = 0, theta'(L) = 0 by shooting on the root curvature, in units
    L = EI = 1 (so P = k).

    Returns:
        (u/L, w/L, theta_tip): axial shortening, transverse deflection, tip rotation [rad].
    """

    def rhs(_s: float, y: np.ndarray) -> list[float]:
        th, dth = y[0], y[1]
        return [dth, -k * math.cos(th), math.cos(th), math.sin(th)]

    def shoot(c: float) -> np.ndarray:
        sol = solve_ivp(rhs, (0.0, 1.0), [0.0, c, 0.0, 0.0], rtol=1e-12, atol=1e-13, method="DOP853")
        return sol.y[:, -1]

    # first integral: theta'(0)^2 = 2 k sin(theta_tip) <= 2k, so the root curvature lies in (0, sqrt(2k)]
    c = brentq(lambda c: shoot(c)[1], 1e-9, math.sqrt(2.0 * k), xtol=1e-14, rtol=1e-14)
    th, _, x, z = shoot(c)
    return 1.0 - x, z, th


def mattiasson_cases(formulation: str, ks: tuple[int, ...], elements: int | None = None) -> list[CaseResult]:
    """Cantilever L = 1, EI = 1, tip load P = k along -z, solved with increasing k (each warm from the last)."""
    n = elements or (32 if formulation == "ge_beam" else 16)
    # inextensible reference: EA = GA = 1e6 EI/L^2 (GE) bounds the extension/shear error by P/EA <= 1e-5; the
    # ANCF cable's Newton residual floor grows with EA/h, so it uses 1e5 (error <= 1e-4 at k = 10)
    stiff = 1e6 if formulation == "ge_beam" else 1e5
    pos, rot = _straight(n)
    chain = BeamChain(pos, rot, BeamSection(EA=stiff, GA=stiff, EI=1.0, GJ=1.0, mass_per_length=0.0), formulation)
    load = chain.add_force(-1, [0.0, 0.0, 0.0])
    # tolerance: a 2-node element with N elements misplaces a curve of total turning theta by about its sagitta,
    # (theta/N)^2/8 per unit length; theta <= 1.43 rad gives <= 2.5e-4 (N=32) / 1e-3 (N=16) in u/L, w/L, and the
    # tip angle's error is of the same order; plus the extension bound above and the reference's 5e-6 rounding
    tol = 1e-3 if n >= 32 else 3e-3
    out: list[CaseResult] = []
    for k in sorted(ks):
        chain.set_load(load, [0.0, 0.0, -float(k)])
        res = chain.solve_static()
        computed = (1.0 - res.tip[0], -res.tip[2], _tip_angle(res.rotations))
        if k in MATTIASSON_PUBLISHED:
            ref, src = MATTIASSON_PUBLISHED[k], "Mattiasson (1981)"
        else:
            ref, src = elastica_cantilever(float(k)), "elastica (scipy shooting, rtol 1e-12)"
        for q, r, c in zip(("u/L [-]", "w/L [-]", "tip rotation [rad]"), ref, computed, strict=True):
            out.append(_case(f"mattiasson_{formulation}_k={k}", q, r, c, tol, f"{src}; N={n}"))
    return out


def elastica_reference_cases() -> list[CaseResult]:
    """Our elastica solver against the four published Mattiasson values (tolerance: their 5-digit rounding)."""
    out = []
    for k, ref in MATTIASSON_PUBLISHED.items():
        mine = elastica_cantilever(float(k))
        for q, r, c in zip(("u/L [-]", "w/L [-]", "tip rotation [rad]"), ref, mine, strict=True):
            # published to 5 decimals: rounding error <= 5e-6, plus a 1e-6 margin for their integration
            out.append(_case(f"mattiasson_elastica_k={k}", q, r, c, 6e-6, "scipy elastica vs Mattiasson (1981)"))
    return out


# ------------------------------------------------------------------------------------------------- roll-up
def rollup_cases(fractions: tuple[float, ...] = (0.25, 0.5, 1.0), elements: int = 16) -> list[CaseResult]:
    """Cantilever L = 1, EI = 1 under an end moment M = f 2 pi EI/L about z: the exact solution is an arc."""
    pos, rot = _straight(elements)
    sec = BeamSection(EA=1e4, GA=1e4, EI=1.0, GJ=1.0, mass_per_length=0.0)
    chain = BeamChain(pos, rot, sec, "ge_beam", settings=StaticSolverSettings(load_steps=20))
    load = chain.add_moment(-1, [0.0, 0.0, 0.0])
    out = []
    for f in fractions:
        chain.set_load(load, [0.0, 0.0, 2.0 * math.pi * f])
        res = chain.solve_static(warm=False)
        phi = 2.0 * math.pi * f
        # a pure moment gives constant curvature and zero axial force; SE(3) interpolation represents an arc
        # exactly, so only the Newton tolerance (1e-9 relative) remains: 1e-7 L leaves a wide margin
        out.append(_case(f"rollup_f={f:g}", "tip x / L [-]", math.sin(phi) / phi, res.tip[0], 1e-7, "exact arc"))
        out.append(_case(f"rollup_f={f:g}", "tip y / L [-]", (1 - math.cos(phi)) / phi, res.tip[1], 1e-7, "exact arc"))
    return out


# -------------------------------------------------------------------------------------------------- bend45
SIMO_VU_QUOC_BEND45 = {  # P: tip (x, y, z), Simo & Vu-Quoc (1986), 8 elements, as quoted in DESIGN.md
    300.0: (58.84, 22.33, 40.08),
    450.0: (52.32, 18.62, 48.39),
    600.0: (47.23, 15.79, 53.37),
}


def bend45_tip(
    elements: int, loads: tuple[float, ...] = (300.0, 450.0, 600.0), torsion: float = 1.0 / 6.0
) -> dict[float, np.ndarray]:
    """Bathe-Bolourchi bend: R = 100 arc of 45 deg in the x-y plane, 1x1 section, E = 1e7, nu = 0, load +z.

    Returns:
        {P: tip position (3,)} for each load, solved with increasing load.
    """
    radius, e_mod = 100.0, 1e7
    g_mod = e_mod / 2.0  # nu = 0
    area, inertia = 1.0, 1.0 / 12.0
    # torsion: the benchmark as Simo & Vu-Quoc pose it takes G J with J = Iy + Iz = 1/6 (the polar moment); the
    # Saint-Venant constant of a unit square, 0.1406, moves the tip by ~0.3 (measured; see bend45_tip(torsion=...))
    s = np.linspace(0.0, math.pi / 4.0, elements + 1)
    pos = np.stack([radius * np.sin(s), radius * (1.0 - np.cos(s)), np.zeros_like(s)], axis=1)
    rot = np.array([[[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0, 0, 1.0]] for a in s])
    sec = BeamSection(
        EA=e_mod * area, GA=5.0 / 6.0 * g_mod * area, EI=e_mod * inertia, GJ=g_mod * torsion, mass_per_length=0.0
    )
    chain = BeamChain(pos, rot, sec, "ge_beam", settings=StaticSolverSettings(load_steps=20))
    load = chain.add_force(-1, [0.0, 0.0, 0.0])
    out = {}
    for p in sorted(loads):
        chain.set_load(load, [0.0, 0.0, p])
        out[p] = chain.solve_static().tip.copy()
    return out


def bend45_cases(elements: int = 16, converged: tuple[int, int] | None = (32, 64)) -> list[CaseResult]:
    """Bend at `elements` vs Simo & Vu-Quoc and vs our Richardson-extrapolated answer from `converged` meshes."""
    tips = bend45_tip(elements)
    out = []
    for p, ref in SIMO_VU_QUOC_BEND45.items():
        for axis, r, c in zip("xyz", ref, tips[p], strict=True):
            # S&VQ's values are 8-element results: DESIGN.md puts the converged answer ~0.1 from them, and they are
            # rounded to 0.005; 0.3 (0.5 % of the 60-unit displacement) covers both with margin
            out.append(
                _case(f"bend45_svq_P={p:g}", f"tip {axis} [-]", r, c, 0.3, f"Simo & Vu-Quoc 8 el.; N={elements}")
            )
    if converged:
        n1, n2 = converged
        t1, t2 = bend45_tip(n1), bend45_tip(n2)
        for p in SIMO_VU_QUOC_BEND45:
            # second-order element: Richardson extrapolation f = f2 + (f2 - f1)/(2^2 - 1) from N = n1, n2
            ext = t2[p] + (t2[p] - t1[p]) / 3.0
            for axis, r, c in zip("xyz", ext, tips[p], strict=True):
                # the N-element error is ~ (n2/N)^2 times the n2-element one, i.e. ~16|t2 - t1|/3 at N = n2/4;
                # 0.05 bounds it for N >= 16 (a priori, from the element's h^2 error constant on this curve)
                out.append(
                    _case(
                        f"bend45_converged_P={p:g}",
                        f"tip {axis} [-]",
                        r,
                        c,
                        0.05,
                        f"Richardson N={n1},{n2}; N={elements}",
                    )
                )
    return out


# --------------------------------------------------------------------------------------- small deflection
def small_deflection_cases(elements: int = 32) -> list[CaseResult]:
    """Timoshenko cantilever, L = 1, EI = 1, GA = 1e3: tip load and uniform load (as self-weight)."""
    ei_, ga = 1.0, 1e3
    out = []
    pos, rot = _straight(elements)
    for form in ("ge_beam", "ancf_cable"):
        shear = form == "ge_beam"  # the ANCF cable has no shear: Euler-Bernoulli reference
        sec = BeamSection(EA=1e4, GA=ga, EI=ei_, GJ=1.0, mass_per_length=1.0)
        chain = BeamChain(pos, rot, sec, form)  # type: ignore[arg-type]
        p = 1e-4  # k = P L^2 / EI = 1e-4: geometric nonlinearity ~ k^2 = 1e-8 relative
        chain.add_force(-1, [0.0, 0.0, -p])
        ref = p / (3 * ei_) + (p / ga if shear else 0.0)  # delta = P L^3/3EI + P L/(k G A)
        # tolerance: second-order element, relative error ~ (1/N)^2 / 4 <= 3e-4 at N = 32; use 1e-3 relative
        out.append(
            _case(
                f"small_deflection_tip_{form}", "tip deflection / L [-]", ref, -chain.solve_static().tip[2], 1e-3 * ref
            )
        )
        q = 1e-4
        chain2 = BeamChain(pos, rot, replace(sec, mass_per_length=q), form, gravity=(0.0, 0.0, -1.0))  # type: ignore[arg-type]
        ref2 = q / (8 * ei_) + (q / (2 * ga) if shear else 0.0)  # delta = q L^4/8EI + q L^2/(2 k G A)
        out.append(
            _case(
                f"small_deflection_uniform_{form}",
                "tip deflection / L [-]",
                ref2,
                -chain2.solve_static().tip[2],
                1e-3 * ref2,
            )
        )
    return out


# ----------------------------------------------------------------------------------------- eigenfrequency
CANTILEVER_BETA_L = (1.875104, 4.694091, 7.854757)


def eigenfrequency_cases(elements: int = 32) -> list[CaseResult]:
    """Euler-Bernoulli cantilever, L = 1, EI = 1, rho A = 1 (rotary inertia and shear made negligible)."""
    pos, rot = _straight(elements)
    sec = BeamSection(EA=1e4, GA=1e6, EI=1.0, GJ=1.0, mass_per_length=1.0, rotary_inertia_per_length=1e-8)
    chain = BeamChain(pos, rot, sec, "ge_beam")
    freqs = chain.eigenfrequencies(8)
    distinct = _distinct(freqs)[:3]  # the two bending planes are degenerate (symmetric section)
    out = []
    for n, (beta, f) in enumerate(zip(CANTILEVER_BETA_L, distinct, strict=True), start=1):
        ref = beta**2 / (2 * math.pi)  # omega_n = (beta_n L)^2 sqrt(EI / (rho A L^4))
        # two-node element, second order: relative error C (beta_n L / N)^2 with C <= 1/6 for linear interpolation
        # (lumped or consistent mass); mode 3 at N = 32: <= 1.0e-2, so 1.5 % (modes 1-2 are far inside)
        out.append(_case(f"eigenfrequency_mode{n}", "frequency [Hz]", ref, f, 0.015 * ref, f"N={elements}"))
    return out


def _distinct(values: np.ndarray, rel: float = 1e-2) -> list[float]:
    out: list[float] = []
    for v in np.sort(values):
        if not out or v > out[-1] * (1 + rel):
            out.append(float(v))
    return out


# ------------------------------------------------------------------------------------------- objectivity
def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def _helix_reference(n: int) -> tuple[np.ndarray, np.ndarray]:
    """A curved, twisted (3D) stress-free reference: a helix of radius 0.5, pitch 0.4, one quarter turn."""
    r, c = 0.5, 0.4 / (2 * math.pi)
    t = np.linspace(0.0, math.pi / 2, n + 1)
    pos = np.stack([r * np.sin(t), r * (1 - np.cos(t)), c * t], axis=1)
    tangent = np.stack([r * np.cos(t), r * np.sin(t), c * np.ones_like(t)], axis=1)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.stack([-np.sin(t), np.cos(t), np.zeros_like(t)], axis=1)
    normal -= np.einsum("ij,ij->i", normal, tangent)[:, None] * tangent
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    rot = np.stack([tangent, normal, np.cross(tangent, normal)], axis=2)
    return pos, rot


def objectivity_cases(elements: int = 16) -> list[CaseResult]:
    """Rotated clamp: a helix (curved, twisted stress-free reference) clamped at a rigidly rotated pose, with
    gravity and a tip load rotated alike, must take the rigidly rotated equilibrium of the unrotated problem. The
    reference itself is not rotated, so the element has to carry a finite rigid rotation stress-free."""
    q = _rotation(np.array([1.0, 2.0, 3.0]), 1.1)
    pos, rot = _helix_reference(elements)
    sec = BeamSection(EA=1e3, GA=1e3, EI=1.0, GJ=0.8, mass_per_length=2.0)
    g = np.array([0.0, 0.0, -9.81])
    force = np.array([0.5, -1.0, -2.0])
    out = []
    for form in ("ge_beam", "ancf_cable"):
        plain = BeamChain(pos, rot, sec, form, gravity=g)  # type: ignore[arg-type]
        plain.add_force(-1, force)
        a = plain.solve_static().positions
        turned = BeamChain(pos, rot, sec, form, gravity=q @ g, clamp_rotation=q)  # type: ignore[arg-type]
        turned.add_force(-1, q @ force)
        b = turned.solve_static().positions
        dev = float(np.max(np.linalg.norm(b - ((a - pos[0]) @ q.T + pos[0]), axis=1)))
        disp = float(np.max(np.linalg.norm(a - pos, axis=1)))
        if form == "ge_beam":
            # an objective element rotates exactly; what remains is the Newton tolerance (1e-9 relative) on a
            # displacement of ~0.7 L: 1e-7 L bounds it with margin
            out.append(
                _case("objectivity_ge_beam", "max node deviation / L [-]", 0.0, dev, 1e-7, f"displacement {disp:.3f} L")
            )
        else:
            out.append(
                _info(
                    "objectivity_ancf_cable",
                    "max node deviation / L [-]",
                    dev,
                    "documented limitation: the ANCF cable subtracts the reference curvature as a global vector, so a "
                    f"rigidly rotated clamp stresses it (deviation {dev / disp:.0%} of the displacement); use it only "
                    "where the modules stay in one plane",
                )
            )
    return out


# --------------------------------------------------------------------------------------------- arm cases
def _pose_100mm(spec: ArmSpec) -> np.ndarray:
    """Pressures (6,) [Pa] with chamber 1 of both modules at the same pressure, putting the PCC tip 100 mm off axis."""

    def offset(p: float) -> float:
        t = pcc_tip_position(np.array([[p, 0, 0, p, 0, 0]], dtype=float), spec)[0]
        base = np.asarray(spec.mounting.base_position, dtype=float)
        axis = np.asarray(spec.mounting.rotation, dtype=float)[:, 2]
        d = t - base
        return float(np.linalg.norm(d - (d @ axis) * axis))

    hi = float(spec.pressure_bounds[1][0])
    p = brentq(lambda p: offset(p) - 0.1, 1.0, hi, xtol=1e-3)
    return np.array([p, 0, 0, p, 0, 0], dtype=float)


def pcc_limit_cases(spec: ArmSpec, samples: int = 20, seed: int = 0) -> list[CaseResult]:
    """Gravity and payload off: the FE tip must equal the PCC tip (the reference is stress-free)."""
    rng = np.random.default_rng(seed)
    lower, upper = spec.pressure_bounds
    p = rng.uniform(lower, upper, size=(samples, 6))
    out = []
    for form in ("ge_beam", "ancf_cable"):
        model = ArmFEModel(spec, FESettings(formulation=form, gravity=False, payload=False))
        sols = model.solve_sequence(p, np.full(samples, 0.3))
        fe = np.array([s.tip for s in sols])  # type: ignore[union-attr]
        dev = float(np.max(np.linalg.norm(fe - pcc_tip_position(p, spec), axis=1))) * 1e3
        # issue 3: < 0.01 mm; the reference is exactly the PCC arc, only Newton round-off can move it
        out.append(_case(f"pcc_limit_{form}", f"max |FE - PCC| tip over {samples} poses [mm]", 0.0, dev, 0.01))
    return out


def arm_objectivity_cases(spec: ArmSpec, payload: float = 0.3) -> list[CaseResult]:
    """The arm mounted with a rigidly rotated and shifted base (gravity rotated with it) must give the rigidly
    moved tip, under gravity and payload, for a planar and an out-of-plane pose (GE beam)."""
    q = _rotation(np.array([0.3, -1.0, 0.5]), 0.9)
    shift = np.array([0.1, -0.2, 0.05])
    m0 = spec.mounting
    r0 = np.asarray(m0.rotation, dtype=float)
    moved = replace(
        spec,
        mounting=replace(
            m0,
            base_position=tuple(q @ np.asarray(m0.base_position, dtype=float) + shift),
            base_rotation=tuple(tuple(row) for row in q @ r0),
            gravity=tuple(q @ np.asarray(m0.gravity, dtype=float)),
        ),
    )
    p = np.array([_pose_100mm(spec), [0, 80e3, 30e3, 150e3, 0, 20e3]], dtype=float)
    a = ArmFEModel(spec).solve_sequence(p, np.full(2, payload))
    b = ArmFEModel(moved).solve_sequence(p, np.full(2, payload))
    ta = np.array([s.tip for s in a])  # type: ignore[union-attr]
    tb = np.array([s.tip for s in b])  # type: ignore[union-attr]
    dev = float(np.max(np.linalg.norm(tb - (ta @ q.T + shift), axis=1))) * 1e3
    # Newton tolerance 1e-9 relative on ~0.1 m displacements, and the rotated PCC reference's round-off: 1e-4 mm
    return [_case("objectivity_arm_ge_beam", "max |tip moved - moved tip| [mm]", 0.0, dev, 1e-4, "2 poses, 300 g")]


def element_crosscheck_cases(spec: ArmSpec, payload: float = 0.3) -> list[CaseResult]:
    """GE beam vs ANCF cable on the arm under gravity + payload.

    Planar poses (both modules bend in one plane containing gravity): the formulations must agree once the GE
    beam's shear is made negligible (the ANCF cable has none). Out-of-plane poses: the difference is reported as
    the ground truth's formulation uncertainty, as is the full GE (with shear) vs ANCF difference on planar poses.
    """
    p100 = _pose_100mm(spec)
    planar = np.array([p100, [0, 0, 0, 120e3, 0, 0], [150e3, 0, 0, 0, 0, 0]], dtype=float)
    planar[1, 3] = 120e3
    out_of_plane = np.array([[100e3, 0, 0, 0, 100e3, 0], [0, 80e3, 30e3, 150e3, 0, 20e3]], dtype=float)
    ancf = ArmFEModel(spec, FESettings(formulation="ancf_cable"))
    ge = ArmFEModel(spec, FESettings())
    ge_rigid_shear = ArmFEModel(spec, FESettings(shear_stiffness_factor=1e3))

    def tips(model: ArmFEModel, p: np.ndarray) -> np.ndarray:
        return np.array([s.tip for s in model.solve_sequence(p, np.full(len(p), payload))])  # type: ignore[union-attr]

    a_pl, g_pl, gr_pl = tips(ancf, planar), tips(ge, planar), tips(ge_rigid_shear, planar)
    a_op, g_op = tips(ancf, out_of_plane), tips(ge, out_of_plane)
    dev_planar = float(np.max(np.linalg.norm(a_pl - gr_pl, axis=1))) * 1e3
    # both N = 8: GE discretisation error ~0.013 mm at the 100 mm pose (mesh study, order 2), the ANCF cable's
    # similar; the 1e3x shear stiffness leaves 1e-3 of the ~1.3 mm shear effect; and the two extensible strain
    # measures (ANCF |r'| - 1 and |r' x r''|/|r'|^3, GE Reissner strains) agree to O(eps^2) of the ~50 mm sag with
    # the axial strain eps <= 2 % under self-weight + 300 g: ~0.02 mm. Sum ~0.035 mm; tolerance 0.1 mm
    out = [
        _case(
            "element_crosscheck_planar",
            f"max |GE (shear-rigid) - ANCF| tip, {len(planar)} planar poses, {payload * 1e3:g} g [mm]",
            0.0,
            dev_planar,
            0.1,
        )
    ]
    out.append(
        _info(
            "element_crosscheck_planar_shear",
            "max |GE - ANCF| tip, planar poses [mm]",
            float(np.max(np.linalg.norm(a_pl - g_pl, axis=1))) * 1e3,
            "shear deformation (in the GE beam only): part of the ground truth's modelling spread",
        )
    )
    out.append(
        _info(
            "element_crosscheck_out_of_plane",
            f"max |GE - ANCF| tip, {len(out_of_plane)} out-of-plane poses [mm]",
            float(np.max(np.linalg.norm(a_op - g_op, axis=1))) * 1e3,
            "ANCF cable not objective / no torsion: its error where the modules bend in different planes",
        )
    )
    return out


def mesh_convergence(
    spec: ArmSpec, meshes: tuple[int, ...] = (2, 4, 8, 16, 32), payload: float = 0.3, default: int | None = None
) -> MeshConvergence:
    """Tip vs elements per active segment at the 100 mm pose with gravity and payload; order and GCI (Roache).

    The scalar is the tip deflection |FE tip - PCC tip| [mm]. The observed order p comes from the three meshes
    ending at the default one (refinement ratio 2), and GCI_default = 1.25 |f_N - f_{N/2}| / (2^p - 1) / |f_N|.
    """
    default = default or FESettings().elements_per_segment
    p = _pose_100mm(spec)
    pcc = pcc_tip_position(p[None], spec)[0]
    tips, defl = [], []
    for n in meshes:
        sol = ArmFEModel(spec, FESettings(elements_per_segment=n)).solve(p, payload)
        tips.append((sol.tip * 1e3).tolist())
        defl.append(float(np.linalg.norm(sol.tip - pcc)) * 1e3)
    i = meshes.index(default)
    if i < 2:
        raise ValueError(f"mesh study needs two coarser meshes than the default {default}: got {meshes}")
    f1, f2, f3 = defl[i], defl[i - 1], defl[i - 2]  # fine (default), medium, coarse
    e21, e32 = f1 - f2, f2 - f3
    order = math.log(abs(e32 / e21)) / math.log(2.0) if e21 != 0 and e32 != 0 else float("nan")
    gci = 1.25 * abs(e21) / (2.0**order - 1.0) / abs(f1) * 100.0
    return MeshConvergence(list(meshes), tips, defl, order, gci, default, (p / 1e3).tolist(), payload)


def mesh_convergence_cases(mc: MeshConvergence) -> list[CaseResult]:
    """The mesh study as cases: order near 2 (the GE element is second order) and a small GCI."""
    return [
        # asymptotic range: a 2-node GE element converges at order 2; 1.5..2.5 accepts pre-asymptotic meshes
        _case("mesh_convergence_order", "observed order of accuracy [-]", 2.0, mc.observed_order, 0.5),
        # the default mesh must carry < 0.1 % discretisation error on the tip deflection (0.05 mm of 50 mm)
        CaseResult(
            "mesh_convergence_gci",
            "GCI of the tip deflection at the default mesh [%]",
            0.0,
            mc.gci_percent,
            mc.gci_percent,
            float("nan"),
            0.1,
            bool(mc.gci_percent <= 0.1),
            f"N = {mc.default_elements} per segment",
        ),
    ]


# ------------------------------------------------------------------------------------------------- runner
def run_verification(
    quick: bool = False, spec: ArmSpec | None = None, progress: Callable[[str], None] | None = None
) -> VerificationReport:
    """Run the verification suite.

    Args:
        quick: a subset (< 1 min on 2 cores): Mattiasson k = 1, 2, 5, 10 (GE) and k = 10 (ANCF), roll-up, bend
            at N = 16 vs Simo & Vu-Quoc, small deflection, eigenfrequencies, objectivity, 5 PCC-limit poses,
            the crosscheck, and a 3-mesh convergence study.
        spec: the arm for the arm-level cases; default `default_arm()`.
        progress: called with each family's name before it runs.

    Returns:
        The `VerificationReport`.
    """
    spec = spec or default_arm()
    t0 = time.perf_counter()
    say = progress or (lambda _s: None)
    cases: list[CaseResult] = []
    say("mattiasson")
    if quick:
        cases += elastica_reference_cases()[:3]
        cases += mattiasson_cases("ge_beam", (1, 2, 5, 10))
        cases += mattiasson_cases("ancf_cable", (10,))
    else:
        cases += elastica_reference_cases()
        cases += mattiasson_cases("ge_beam", tuple(range(1, 11)))
        cases += mattiasson_cases("ancf_cable", tuple(range(1, 11)))
    say("rollup")
    cases += rollup_cases()
    say("bend45")
    cases += bend45_cases(16, None if quick else (32, 64))
    say("small_deflection")
    cases += small_deflection_cases()
    say("eigenfrequency")
    cases += eigenfrequency_cases()
    say("objectivity")
    cases += objectivity_cases()
    cases += arm_objectivity_cases(spec)
    say("pcc_limit")
    cases += pcc_limit_cases(spec, samples=5 if quick else 20)
    say("element_crosscheck")
    cases += element_crosscheck_cases(spec)
    say("mesh_convergence")
    default = FESettings().elements_per_segment
    meshes = (
        (default // 4, default // 2, default)
        if quick
        else (default // 4, default // 2, default, 2 * default, 4 * default)
    )
    mc = mesh_convergence(spec, meshes, default=default)
    cases += mesh_convergence_cases(mc)
    return VerificationReport(cases, mc, quick, time.perf_counter() - t0, spec.spec_hash)


__all__ = [
    "CaseResult",
    "MeshConvergence",
    "VerificationReport",
    "arm_objectivity_cases",
    "bend45_cases",
    "bend45_tip",
    "elastica_cantilever",
    "elastica_reference_cases",
    "element_crosscheck_cases",
    "eigenfrequency_cases",
    "mattiasson_cases",
    "mesh_convergence",
    "mesh_convergence_cases",
    "objectivity_cases",
    "pcc_limit_cases",
    "rollup_cases",
    "run_verification",
    "small_deflection_cases",
]
