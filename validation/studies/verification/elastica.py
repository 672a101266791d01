"""Large-deflection straight cantilevers against exact or published solutions.

- ``mattiasson_*``: tip-loaded cantilever, k = P L^2 / EI = 1..10, GE beam and ANCF cable. Mattiasson (1981)
  tabulates k = 1, 2, 5, 10; k = 3, 4, 6, 7, 8, 9 come from our own elastica solution (scipy shooting
  on EI theta'' + P cos theta = 0), which `mattiasson_elastica_*` checks against the published four first.
- ``elastica_extensible_*``: the same cantilever with finite EA and GA against the exact Simo-Reissner rod.
- ``rollup_*``: end moment M = f 2 pi EI / L, exact circular arcs (GE beam).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from softarm_fem.beam import BeamChain, BeamSection, Formulation, StaticSolverSettings
from validation.studies.verification.beam_builders import straight, tip_angle
from validation.studies.verification.cases import CaseResult, check
from validation.studies.verification.cosserat_rod import X_ALONG_BASE, RodPiece, solve_rod

MATTIASSON_PUBLISHED = {  # k: (u/L, w/L, theta) from Mattiasson (1981)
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


ELEMENT_ORDER = {"ge_beam": 2, "ancf_cable": 4}
"""Formal order of accuracy of the tip quantities: the GE beam's 2-node SE(3) interpolation is second order; the ANCF
cable's cubic Hermite interpolation fourth (observed on the elastica: 2.0 and 4.1-4.9)."""


def _mattiasson_tips(
    formulation: Formulation, ks: tuple[int, ...], n: int, stiff: float, ei: float
) -> dict[int, tuple[float, float, float]]:
    """(u/L, w/L, tip rotation) of the cantilever L = 1, EI = `ei`, tip load P = k along -z, per k."""
    pos, rot = straight(n)
    chain = BeamChain(pos, rot, BeamSection(EA=stiff, GA=stiff, EI=ei, GJ=1.0, mass_per_length=0.0), formulation)
    load = chain.add_force(-1, [0.0, 0.0, 0.0])
    out = {}
    for k in sorted(ks):
        chain.set_load(load, [0.0, 0.0, -float(k)])
        res = chain.solve_static()
        out[k] = (1.0 - res.tip[0], -res.tip[2], tip_angle(res.rotations))
    return out


def mattiasson_cases(
    formulation: Formulation, ks: tuple[int, ...], elements: int | None = None, ei_scale: float = 1.0
) -> list[CaseResult]:
    """Cantilever L = 1, EI = 1, tip load P = k along -z, solved with increasing k (each warm from the last).

    The tolerance of each quantity is its discretisation-error estimate (Roache's GCI at the formal order, from the
    N and N/2 meshes), plus the reference's rounding and the bound on the rod's extension: tight enough that an EI
    error of 0.5 % (`ei_scale`, for the tests that show this) fails it.
    """
    n = elements or (32 if formulation == "ge_beam" else 16)
    # inextensible reference: EA = GA = 1e6 EI/L^2 (GE) bounds the extension/shear error by P/EA <= 1e-5; the
    # ANCF cable's Newton residual floor grows with EA/h, so it uses 1e5 (error <= 1e-4 at k = 10)
    stiff = 1e6 if formulation == "ge_beam" else 1e5
    fine = _mattiasson_tips(formulation, ks, n, stiff, ei_scale)
    coarse = _mattiasson_tips(formulation, ks, n // 2, stiff, ei_scale)
    ratio = 2.0 ** ELEMENT_ORDER[formulation] - 1.0
    out: list[CaseResult] = []
    for k in sorted(ks):
        if k in MATTIASSON_PUBLISHED:
            ref, src = MATTIASSON_PUBLISHED[k], "Mattiasson (1981)"
        else:
            ref, src = elastica_cantilever(float(k)), "elastica (scipy shooting, rtol 1e-12)"
        for q, r, c, c2 in zip(("u/L [-]", "w/L [-]", "tip rotation [rad]"), ref, fine[k], coarse[k], strict=True):
            # GCI (safety 1.25) + published 5-decimal rounding 5e-6 + the extension bound k / EA
            tol = 1.25 * abs(c - c2) / ratio + 6e-6 + k / stiff
            out.append(check(f"mattiasson_{formulation}_k={k}", q, r, c, tol, f"{src}; N={n}, GCI from N={n // 2}"))
    return out


def elastica_reference_cases() -> list[CaseResult]:
    """Our elastica solver against the four published Mattiasson values (tolerance: their 5-digit rounding)."""
    out = []
    for k, ref in MATTIASSON_PUBLISHED.items():
        mine = elastica_cantilever(float(k))
        for q, r, c in zip(("u/L [-]", "w/L [-]", "tip rotation [rad]"), ref, mine, strict=True):
            # published to 5 decimals: rounding error <= 5e-6, plus a 1e-6 margin for their integration
            out.append(check(f"mattiasson_elastica_k={k}", q, r, c, 6e-6, "scipy elastica vs Mattiasson (1981)"))
    return out


EXTENSIBLE_CANTILEVERS = ((5.0, 50.0, 20.0), (10.0, 100.0, 25.0))
"""(k = P L^2 / EI, EA, GA) of the extensible, shearable cantilevers (L = EI = 1): strains of 5-40 %, so extension
and shear move the tip by 0.05-0.3 L against the inextensible elastica."""


def extensible_cantilever_cases(elements: int = 32, scale: dict[str, float] | None = None) -> list[CaseResult]:
    """Tip-loaded cantilever with finite EA and GA at large deflection vs the exact Simo-Reissner rod (shooting).

    The inextensible Mattiasson cases cannot see an extension or shear error; here both carry a large share of the
    deflection. Tolerance per quantity: Roache's GCI at order 2 from the N and N/2 meshes, plus the rod solver's
    integration tolerance (1e-9). `scale` makes deliberately wrong stiffnesses ({"GA": 0.9}) for tests.
    """
    k_ = {"EA": 1.0, "GA": 1.0, "EI": 1.0, **(scale or {})}
    out = []
    for k, ea, ga in EXTENSIBLE_CANTILEVERS:
        ref = planar_cantilever_reference(k, ea, ga)
        tips = []
        for n in (elements, elements // 2):
            pos, rot = straight(n)
            sec = BeamSection(EA=k_["EA"] * ea, GA=k_["GA"] * ga, EI=k_["EI"], GJ=1.0, mass_per_length=0.0)
            chain = BeamChain(pos, rot, sec, "ge_beam", settings=StaticSolverSettings(load_steps=20))
            chain.add_force(-1, [0.0, 0.0, k])
            res = chain.solve_static()
            t = res.rotations[-1][:, 0]  # the section normal (local x of the GE frame)
            tips.append((1.0 - res.tip[0], res.tip[2], math.atan2(t[2], t[0])))
        for q, r, c, c2 in zip(("u/L [-]", "w/L [-]", "section rotation [rad]"), ref, *tips, strict=True):
            tol = 1.25 * abs(c - c2) / 3.0 + 1e-9
            out.append(
                check(
                    f"elastica_extensible_k={k:g}_EA={ea:g}_GA={ga:g}",
                    q,
                    r,
                    c,
                    tol,
                    f"exact rod (shooting); N={elements}, GCI from N={elements // 2}",
                )
            )
    return out


# ------------------------------------------------------------------------------------------------- roll-up
def rollup_cases(fractions: tuple[float, ...] = (0.25, 0.5, 1.0), elements: int = 16) -> list[CaseResult]:
    """Cantilever L = 1, EI = 1 under an end moment M = f 2 pi EI/L about z: the exact solution is an arc."""
    pos, rot = straight(elements)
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
        out.append(check(f"rollup_f={f:g}", "tip x / L [-]", math.sin(phi) / phi, res.tip[0], 1e-7, "exact arc"))
        out.append(check(f"rollup_f={f:g}", "tip y / L [-]", (1 - math.cos(phi)) / phi, res.tip[1], 1e-7, "exact arc"))
    return out


__all__ = [
    "ELEMENT_ORDER",
    "EXTENSIBLE_CANTILEVERS",
    "MATTIASSON_PUBLISHED",
    "elastica_cantilever",
    "elastica_reference_cases",
    "extensible_cantilever_cases",
    "mattiasson_cases",
    "rollup_cases",
]


def planar_cantilever_reference(
    k: float, EA: float, GA: float, L: float = 1.0, EI: float = 1.0, rtol: float = 1e-12
) -> tuple[float, float, float]:
    """Extensible, shearable cantilever under a dead tip load P = k EI / L^2 perpendicular to its axis.

    The rod starts along +x at the origin and P acts along +z (Mattiasson's problem, with finite EA and GA).

    Args:
        k: load parameter P L^2 / EI [-].
        EA: axial stiffness [N]; GA: shear stiffness [N]; L: length [m]; EI: bending stiffness [N m^2] (GJ = EI).
        rtol: integration tolerance.

    Returns:
        (u / L, w / L, theta): u = L - x_tip the horizontal shortening, w = z_tip the deflection, theta [rad] the
        rotation of the tip cross-section (of d3, which with shear is not the centreline tangent).
    """
    piece = RodPiece(L, (0.0, 0.0, 0.0), EA, GA, EI, EI)
    sol = solve_rod(
        [piece],
        base_rotation=X_ALONG_BASE,
        tip_force=(0.0, 0.0, k * EI / L**2),
        rtol=rtol,
        tol=1e-12,
        load_steps=max(1, math.ceil(k / 2)),
    )
    d3 = sol.tip_rotation[:, 2]
    return 1.0 - sol.tip_position[0] / L, sol.tip_position[2] / L, math.atan2(d3[2], d3[0])
