"""Tests of `softarm_fem.beam.stepping`: the start of every time integration and the persistent `TimeStepper`."""

from __future__ import annotations

import exudyn as exu
import numpy as np
import pytest

from softarm_fem.beam import BeamChain, BeamSection
from softarm_fem.beam.stepping import TimeStepper, start_time_integration

SECTION = BeamSection(EA=1e4, GA=1e4, EI=1.0, GJ=1.0, mass_per_length=1.0, rotary_inertia_per_length=1e-5)
CURRENT, INITIAL = exu.ConfigurationType.Current, exu.ConfigurationType.Initial


def _state(chain: BeamChain, configuration: exu.ConfigurationType) -> tuple[np.ndarray, np.ndarray]:
    sd = chain.mbs.systemData
    q = np.asarray(sd.GetODE2Coordinates(configuration=configuration))
    return q, np.asarray(sd.GetODE2Coordinates_t(configuration=configuration))


def test_start_time_integration_starts_from_the_current_state_at_rest_only_when_asked(straight):
    pos, rot = straight(8)
    chain = BeamChain(pos, rot, SECTION, gravity=(0.0, 0.0, -0.01))
    chain.run_dynamic(0.05, 0.005, from_rest=True)  # released from the straight reference: moving now
    q, v = _state(chain, CURRENT)
    assert np.abs(v).max() > 1e-6
    ss = start_time_integration(chain, 0.1, 0.004, spectral_radius=0.6)
    q0, v0 = _state(chain, INITIAL)
    assert np.array_equal(q0, q) and np.array_equal(v0, v)  # keeps its velocities
    ti = ss.timeIntegration
    assert ti.numberOfSteps == 25 and ti.endTime == pytest.approx(0.1, rel=1e-12)
    assert ti.generalizedAlpha.spectralRadius == pytest.approx(0.6)
    start_time_integration(chain, 0.1, 0.004, from_rest=True)
    q0, v0 = _state(chain, INITIAL)
    assert np.array_equal(q0, q) and not v0.any()


def test_a_stepper_started_at_a_static_equilibrium_stays_there(straight):
    # from rest at the static sag under gravity nothing drives the rod: it stays put to round-off (observed: 1e-15 m
    # and 2e-12 m/s; the bounds leave ~100x for other BLAS builds). A start from the stress-free reference instead, or
    # with the velocities of a moving state, swings the tip by about the sag, 1.25 mm
    pos, rot = straight(8)
    chain = BeamChain(pos, rot, SECTION, gravity=(0.0, 0.0, -0.01))
    static = chain.solve_static().tip
    stepper = TimeStepper(chain, 0.01)
    for _ in range(5):
        stepper.advance(0.01)
    assert stepper.time == pytest.approx(0.05)
    assert np.linalg.norm(chain.node_position(-1) - static) < 1e-13
    assert np.abs(stepper.velocities()).max() < 1e-10


def test_assembly_is_public_and_closes_the_chain_to_new_loads(straight):
    pos, rot = straight(4)
    chain = BeamChain(pos, rot, SECTION)
    chain.assemble()
    chain.assemble()  # once only: a second call changes nothing
    with pytest.raises(RuntimeError, match="before the first solve"):
        chain.add_force(-1, [0.0, 0.0, 1.0])
    ss = chain.simulation_settings()
    assert ss.staticSolver.numberOfLoadSteps == 1 and not ss.staticSolver.adaptiveStep
