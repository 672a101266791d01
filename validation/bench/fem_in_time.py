"""`softarm bench` entry of the FE ground truth in time: the real-time factor of the time-domain plant."""

from __future__ import annotations

import time

from fidelity_levels.time_fe import Effects, TimeFEPlant
from softarm_fem import default_arm
from softarm_fem.fe_dynamics import DEFAULT_TIME_STEP
from validation.bench.fem import trajectory_pressures


def bench_fem_in_time(quick: bool) -> dict[str, float]:
    """Simulated seconds per wall second of one arm on one core (`fem_dynamic_rtf`), default arm, 300 g, every
    effect on, at the default integrator step and control period.

    The commands walk the closed trajectory-like pressure loop of `bench_fem` once in 4 s (quick) or 8 s, so the arm
    moves the whole time (a resting arm needs fewer Newton iterations per step). CPU time is reported too: on a
    shared machine the wall time also counts the other processes' share of the cores.
    """
    spec = default_arm()
    plant = TimeFEPlant(spec, effects=Effects())
    duration = 4.0 if quick else 8.0
    steps = int(round(duration / plant.control_period))
    commands = trajectory_pressures(steps, spec)
    plant.reset(commands[0], 0.3)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for u in commands:
        plant.step(u)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    simulated = plant.time
    return {
        "fem_dynamic_rtf": simulated / wall,
        "fem_dynamic_rtf_cpu": simulated / cpu,
        "fem_dynamic_step_ms": DEFAULT_TIME_STEP * 1e3,
        "fem_dynamic_substeps_per_control_step": float(plant.substeps),
        "fem_dynamic_wall_ms_per_control_step": wall / steps * 1e3,
    }


__all__ = ["bench_fem_in_time"]
