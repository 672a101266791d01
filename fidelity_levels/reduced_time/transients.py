"""FE transients and eigen-analyses that calibrate the dynamic reduced model: their design and their task functions.

A transient starts at rest in static equilibrium under its start pressures and then holds one command per control
period: a step (the end pressures from t = 0 on), a ramp (linear from the start to the end pressures over a few
periods, then held) or a chirp (between the start and the end pressures and back, p = start + (end - start) (1 - cos
phi(t)) / 2, its frequency swept linearly over `chirp_band` across the first modes). The start/end pressures (and,
for training, the payload and the ramp length) come from a scrambled Sobol design; a held-out design crosses every
pressure pair with each evaluation payload.

`simulate_transient` and `solve_eigen` are the task functions the executors run (`fidelity_levels.sweep.
make_executor`): module-level, with picklable arguments, and a fresh FE plant per task, so a result depends on its
task alone, whichever worker ran it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import qmc

from softarm_fem.errors import SoftarmInputError
from softarm_fem.fe_dynamics import DEFAULT_TIME_STEP
from softarm_fem.spec import NUM_CHAMBERS, ArmSpec

from ..time_fe import Effects

TRANSIENT_EFFECTS = Effects(sensing=False)
"""What the FE transients simulate: everything but the sensor (known exactly, nothing to fit)."""


@dataclass(frozen=True)
class Transient:
    """One FE transient: rest at `start`, then `commands[k]` held over control period k.

    Attributes:
        start: pressures at rest before t = 0 [Pa]. Shape: (6,).
        commands: one command per control period [Pa]. Shape: (N, 6).
        payload: tip payload [kg].
        kind: "step", "ramp", "chirp" (`design_transients`) or "trajectory" (a reference driven open loop).
        name: what it is among its design's transients ("step 3": the design's pressure pair 3; a trajectory's
            name), for the score's rows.
        period: the control period each command is held [s] (None: the arm's).
    """

    start: np.ndarray
    commands: np.ndarray
    payload: float
    kind: str
    name: str = ""
    period: float | None = None


@dataclass(frozen=True)
class TransientDesign:
    """Which transients a calibration simulates.

    Raises:
        SoftarmInputError: a field outside its range (the message names it, its unit and the range).
    """

    n: int = 48  # [-] pressure pairs (Sobol points); with `payload_levels` each is run at every level
    duration: float = 3.0  # [s] simulated time of each transient
    payload_range: tuple[float, float] = (0.0, 0.3)  # [kg] Sobol range of the payload (without `payload_levels`)
    payload_levels: tuple[float, ...] | None = None  # [kg] cross every pressure pair with each of these
    ramp_share: float = 0.5  # [-] fraction of the transients that are ramps
    ramp_time: tuple[float, float] = (0.2, 1.0)  # [s] range of the ramps' durations
    chirp_share: float = 0.0  # [-] fraction that are chirps (the rest, 1 - ramp_share - chirp_share, are steps)
    chirp_band: tuple[float, float] = (0.2, 2.0)  # [Hz] start and end frequency of the chirps' linear sweep
    seed: int = 0  # [-] Sobol scramble

    def __post_init__(self) -> None:
        if not (isinstance(self.n, int) and self.n >= 1):
            raise SoftarmInputError(f"TransientDesign.n = {self.n!r} [-] must be an integer >= 1")
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise SoftarmInputError(f"TransientDesign.duration = {self.duration!r} s must be finite and > 0 s")
        lo, hi = self.payload_range
        if not (0.0 <= lo <= hi < math.inf):
            raise SoftarmInputError(f"TransientDesign.payload_range = ({lo}, {hi}) kg must satisfy 0 <= low <= high")
        shares = (self.ramp_share, self.chirp_share)
        if not (all(0.0 <= v <= 1.0 for v in shares) and sum(shares) <= 1.0):
            raise SoftarmInputError(
                f"TransientDesign.ramp_share = {self.ramp_share!r} and chirp_share = {self.chirp_share!r} [-] must "
                "each be in [0, 1] with a sum <= 1"
            )
        f0, f1 = self.chirp_band
        if not (0.0 < f0 <= f1 < math.inf):
            raise SoftarmInputError(f"TransientDesign.chirp_band = ({f0}, {f1}) Hz must satisfy 0 Hz < start <= end")
        r0, r1 = self.ramp_time
        if not (0.0 < r0 <= r1 < math.inf):
            raise SoftarmInputError(f"TransientDesign.ramp_time = ({r0}, {r1}) s must satisfy 0 s < low <= high")


def design_transients(spec: ArmSpec, design: TransientDesign, period: float) -> list[Transient]:
    """The transients of `design` for an arm controlled every `period` [s].

    Sobol dimensions: start and end pressures (12), payload, ramp time and the kind's draw (ramp below
    `ramp_share`, chirp up to `ramp_share + chirp_share`, step above).
    """
    steps = max(1, round(design.duration / period))
    u = sobol(2 * NUM_CHAMBERS + 3, design.n, design.seed)
    lower, upper = spec.pressure_bounds
    starts = lower + u[:, :NUM_CHAMBERS] * (upper - lower)
    ends = lower + u[:, NUM_CHAMBERS : 2 * NUM_CHAMBERS] * (upper - lower)
    lo, hi = design.payload_range
    payloads = lo + u[:, -3] * (hi - lo)
    r0, r1 = design.ramp_time
    ramp_steps = np.maximum(1, np.round((r0 + u[:, -2] * (r1 - r0)) / period)).astype(int)
    draw = u[:, -1]
    t = period * np.arange(1, steps + 1)
    f0, f1 = design.chirp_band
    chirp = (0.5 * (1.0 - np.cos(2.0 * np.pi * (f0 * t + 0.5 * (f1 - f0) * t**2 / t[-1]))))[:, None]
    levels = design.payload_levels
    out = []
    for i in range(design.n):
        if draw[i] < design.ramp_share:
            kind, share = "ramp", np.minimum(np.arange(1, steps + 1) / ramp_steps[i], 1.0)[:, None]
        elif draw[i] < design.ramp_share + design.chirp_share:
            kind, share = "chirp", chirp
        else:
            kind, share = "step", None
        commands = (
            np.repeat(ends[i][None], steps, axis=0) if share is None else starts[i] + share * (ends[i] - starts[i])
        )
        for m in (float(payloads[i]),) if levels is None else levels:
            out.append(Transient(starts[i].copy(), commands.copy(), float(m), kind, f"{kind} {i}", period))
    return out


def sobol(d: int, n: int, seed: int) -> np.ndarray:
    """The first n points (n, d) in [0, 1) of a scrambled Sobol sequence."""
    import warnings

    with warnings.catch_warnings():
        # the balance properties need n = 2^k; any prefix is still a valid low-discrepancy design
        warnings.filterwarnings("ignore", message=".*balance properties of Sobol.*")
        return qmc.Sobol(d=d, scramble=True, seed=seed).random(n)


def simulate_transient(
    spec: ArmSpec, transient: Transient, settings: Any = None, step_size: float = DEFAULT_TIME_STEP
) -> dict[str, np.ndarray]:
    """Run one transient on a fresh FE plant in time (every effect but sensing); task function.

    Returns:
        `tip` (N + 1, 3) [m] (rest, then the end of each period), `effective` (N + 1, 6) [Pa] the creep-filtered
        pressures at the same times, `seconds` (1,) wall time [s].
    """
    from ..time_fe import TimeFEPlant

    t0 = time.perf_counter()
    plant = TimeFEPlant(spec, settings, TRANSIENT_EFFECTS, step_size, transient.period)
    plant.reset(transient.start, transient.payload)
    tips, effective = [plant.last.tip], [plant.last.effective]
    for u in transient.commands:
        out = plant.step(u)
        tips.append(out.tip)
        effective.append(out.effective)
    return {"tip": np.stack(tips), "effective": np.stack(effective), "seconds": np.array([time.perf_counter() - t0])}


def solve_eigen(spec: ArmSpec, pressures: np.ndarray, payload: np.ndarray, settings: Any = None) -> np.ndarray:
    """The two lowest eigenfrequencies [Hz] (n, 2) at each pose (pressures (n, 6) [Pa], payload (n,) [kg]) on a
    fresh FE model (the near-degenerate first bending pair); task function."""
    from softarm_fem.fe_model import ArmFEModel

    model = ArmFEModel(spec, settings)
    return np.stack([model.eigenfrequencies(p, float(m), count=2) for p, m in zip(pressures, payload, strict=True)])


def solve_modes(spec: ArmSpec, pressures: np.ndarray, payload: np.ndarray, settings: Any = None) -> np.ndarray:
    """The eigen-analyses (n, 2, 6) at each pose, one static solve each: [undamped frequency [Hz], damped frequency
    [Hz], damping ratio [-], the tip's unit direction of motion (x, y, z) in the world frame] of the two lowest modes
    (the first bending pair), the arm's Kelvin-Voigt damping on; task function."""
    from softarm_fem.fe_model import ArmFEModel

    model = ArmFEModel(spec, settings)
    tau = model.damping_time()
    out = [model.modes(p, float(m), 2, tau) for p, m in zip(pressures, payload, strict=True)]
    return np.stack([np.concatenate([np.stack(mode[:3], 1), mode[3]], 1) for mode in out])


def solve_static(spec: ArmSpec, pressures: np.ndarray, payload: np.ndarray, settings: Any = None) -> np.ndarray:
    """Static FE tips (n, 3) [m] at pressures (n, 6) [Pa] with payloads (n,) [kg], NaN where a solve did not
    converge; task function."""
    from ..fem import FEModel

    result = FEModel(spec, settings).solve_batch(np.asarray(pressures, dtype=float), np.asarray(payload, dtype=float))
    tips = np.array(result.tip, dtype=float)
    tips[~result.converged] = np.nan
    return tips


def run_tasks(
    executor: Executor, fn: Callable[..., Any], tasks: Sequence[tuple[Any, ...]], log: Callable[[str], None] | None
) -> list[Any]:
    """Submit `fn(*task)` for every task and return the results in task order (logging progress every ~10 %)."""
    futures = [executor.submit(fn, *task) for task in tasks]
    out, every = [], max(1, len(futures) // 10)
    for k, fut in enumerate(futures):
        out.append(fut.result())
        if log is not None and ((k + 1) % every == 0 or k + 1 == len(futures)):
            log(f"  {fn.__name__}: {k + 1}/{len(futures)} done")
    return out


__all__ = [
    "TRANSIENT_EFFECTS",
    "Transient",
    "TransientDesign",
    "design_transients",
    "run_tasks",
    "simulate_transient",
    "sobol",
    "solve_eigen",
    "solve_modes",
    "solve_static",
]
