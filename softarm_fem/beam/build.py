"""The Exudyn items of a beam chain: nodes, elements, gravity, the clamp, point masses and material dampers.

Each function adds items to (or changes items of) an Exudyn `MainSystem`; the order in which `BeamChain` calls them
fixes the item numbers and the coordinate layout.
"""

from __future__ import annotations

from collections.abc import Sequence

import exudyn as exu
import numpy as np
from exudyn import itemInterface as ei

from .config import BeamSection, Formulation
from .rotations import euler_parameters, euler_parameters_batch


def add_node(mbs: exu.MainSystem, reference: Sequence[float], formulation: Formulation) -> int:
    """A node at the reference coordinates (GE beam: position [m] and Euler parameters; ANCF: position and slope)."""
    if formulation == "ge_beam":
        return mbs.AddNode(ei.NodeRigidBodyEP(referenceCoordinates=list(reference)))
    return mbs.AddNode(ei.NodePointSlope1(referenceCoordinates=list(reference)))


def add_element(
    mbs: exu.MainSystem, nodes: list[int], length: float, sec: BeamSection, formulation: Formulation
) -> int:
    """A beam element of the given length [m] and section between two nodes."""
    if formulation == "ge_beam":
        return mbs.AddObject(
            ei.ObjectBeamGeometricallyExact(nodeNumbers=nodes, length=length, sectionData=exudyn_section(sec))
        )
    return mbs.AddObject(
        ei.ObjectANCFCable(
            nodeNumbers=nodes,
            length=length,
            massPerLength=sec.mass_per_length,
            bendingStiffness=sec.EI,
            axialStiffness=sec.EA,
            bendingDamping=sec.damping_time * sec.EI,
            axialDamping=sec.damping_time * sec.EA,
            strainIsRelativeToReference=1.0,
        )
    )


def set_element_section(
    mbs: exu.MainSystem,
    element: int,
    sec: BeamSection,
    formulation: Formulation,
    built: dict[BeamSection, exu.BeamSection],
) -> None:
    """Give an element a new section in place; `built` keeps the Exudyn sections made so far (a chain has few)."""
    if formulation == "ge_beam":
        if sec not in built:
            built[sec] = exudyn_section(sec)
        mbs.SetObjectParameter(element, "sectionData", built[sec])
    else:
        mbs.SetObjectParameter(element, "massPerLength", sec.mass_per_length)
        mbs.SetObjectParameter(element, "bendingStiffness", sec.EI)
        mbs.SetObjectParameter(element, "axialStiffness", sec.EA)
        mbs.SetObjectParameter(element, "bendingDamping", sec.damping_time * sec.EI)
        mbs.SetObjectParameter(element, "axialDamping", sec.damping_time * sec.EA)


def exudyn_section(sec: BeamSection) -> exu.BeamSection:
    """The GE beam's Exudyn section: stiffness and inertia (no damping matrix: Exudyn 1.13.6 ignores it)."""
    bs = exu.BeamSection()
    # strains (axial, shear y, shear z) and curvatures (torsion, bending about y, bending about z)
    stiffness = np.diag([sec.EA, sec.GA, sec.GA, sec.GJ, sec.EI, sec.EI])
    bs.stiffnessMatrix = stiffness
    # no bs.dampingMatrix: Exudyn 1.13.6's GE beam ignores it; damping comes from `add_damper`
    bs.massPerLength = sec.mass_per_length
    j = sec.rotary_inertia_per_length
    bs.inertia = np.diag([2.0 * j, j, j])
    return bs


def add_gravity(mbs: exu.MainSystem, body: int, gravity: np.ndarray) -> None:
    """The weight of a body (element or point mass) under the gravitational acceleration (3,) [m/s^2]."""
    marker = mbs.AddMarker(ei.MarkerBodyMass(bodyNumber=body))
    mbs.AddLoad(ei.LoadMassProportional(markerNumber=marker, loadVector=list(gravity)))


def add_clamp(
    mbs: exu.MainSystem, node: int, formulation: Formulation, rotation: np.ndarray, target: np.ndarray
) -> None:
    """Clamp a node: its coordinates held at the displacement `target` (7 or 6,) from their reference.

    GE beam: the position and the three Euler parameters other than the largest of the node's reference frame
    `rotation` (3, 3) are fixed (its value then follows from the node's unit-norm constraint; fixing all four
    over-constrains the node). ANCF cable: position and slope.
    """
    ground = mbs.AddNode(ei.NodePointGround())
    ground_marker = mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))
    if formulation == "ge_beam":
        ep = euler_parameters(rotation)
        largest = int(np.argmax(np.abs(ep)))
        coords = [0, 1, 2] + [3 + k for k in range(4) if k != largest]
    else:
        coords = list(range(6))
    for c in coords:
        marker = mbs.AddMarker(ei.MarkerNodeCoordinate(nodeNumber=node, coordinate=c))
        mbs.AddObject(ei.CoordinateConstraint(markerNumbers=[ground_marker, marker], offset=float(target[c])))


def node_coordinates(pos: np.ndarray, rot: np.ndarray, formulation: Formulation) -> np.ndarray:
    """Node reference coordinates of nodes (..., N+1, 3) [m] and frames (..., N+1, 3, 3): shape (..., N+1, 7) (GE:
    position, Euler parameters) or (..., N+1, 6) (ANCF); leading axes are a batch of references."""
    if formulation == "ge_beam":
        ep = euler_parameters_batch(rot.reshape(-1, 3, 3)).reshape(*rot.shape[:-2], 4)
        return np.concatenate([pos, ep], axis=-1)
    # ANCF: unit slope along the tangent, consistent with element lengths equal to the arc length
    return np.concatenate([pos, rot[..., 0]], axis=-1)


def add_point_mass(mbs: exu.MainSystem, node: int, mass: float, formulation: Formulation) -> int:
    """A point mass [kg] on a node: GE beam, a rigid body sharing the node; ANCF cable, a mass point."""
    if formulation == "ge_beam":
        # a tiny isotropic inertia keeps the rotational mass block regular; physically a point mass
        j = mass * 1e-6
        return mbs.AddObject(ei.ObjectRigidBody(mass=mass, inertia=[j, j, j, 0.0, 0.0, 0.0], nodeNumber=node))
    return mbs.AddObject(ei.ObjectMassPoint(mass=mass, nodeNumber=node))


def damper_matrix(sec: BeamSection, length: float) -> np.ndarray:
    """Damping matrix (6, 6) of an element's rotational damper for its section and length [m]."""
    # Kelvin-Voigt on the curvature rates: m = tau (GJ, EI, EI) kappa_dot, kappa ~ relative rotation / L
    d = np.zeros((6, 6))
    d[3:, 3:] = np.diag([sec.GJ, sec.EI, sec.EI]) * sec.damping_time / length
    return d


def add_damper(mbs: exu.MainSystem, nodes: list[int], damping: np.ndarray) -> int:
    """Material damping of one GE beam element, a rotational damper between its two nodes.

    Exudyn 1.13.6's `ObjectBeamGeometricallyExact` ignores the section's damping matrix (measured: identical free
    vibration with and without it), so each element gets a parallel `ObjectConnectorRigidBodySpringDamper`
    (intrinsic SE(3) formulation: no stiffness, no damping of rigid motions) with the damping (6, 6) of
    `damper_matrix`. Only the bending and torsion rates are damped; axial and shear modes lie orders of magnitude
    higher and are left to the integrator's numerical damping. Verified: a cantilever's first mode decays with
    zeta = tau omega_1 / 2 (tests/softarm_fem/beam/test_chain.py).
    """
    m0 = mbs.AddMarker(ei.MarkerNodeRigid(nodeNumber=nodes[0]))
    m1 = mbs.AddMarker(ei.MarkerNodeRigid(nodeNumber=nodes[1]))
    return mbs.AddObject(
        ei.ObjectConnectorRigidBodySpringDamper(
            markerNumbers=[m0, m1],
            stiffness=np.zeros((6, 6)),
            damping=damping,
            useIntrinsicFormulation=True,
        )
    )


__all__ = [
    "add_clamp",
    "add_damper",
    "add_element",
    "add_gravity",
    "add_node",
    "add_point_mass",
    "damper_matrix",
    "exudyn_section",
    "set_element_section",
]
