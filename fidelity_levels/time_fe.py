"""The time-domain FE plant: the arm in the control loop, with inertia, pneumatic lag, creep and a real sensor.

One control step holds the controller's command for one control period (`ArmSpec.control.period`). Inside it the
plant integrates, per integrator step of about `step_size`:

    command u --(dead time, rate limit, first-order lag: softarm_fem.actuation)--> chamber pressure p
    p --(Prony creep of the chamber law: softarm_fem.creep)--> effective pressure P_e (the actuated reference)
    P_e --(Exudyn implicit integration of the beam model: softarm_fem.fe_dynamics)--> true tip
    true tip --(noise, latency, sample rate: softarm_fem.sensing)--> measured tip

and returns the measured and the true tip at the end of the period. Every effect can be switched off (`Effects`):
without inertia each integrator step is a static FE solve (quasi-static), without lag the chambers follow the
command at once, without creep the chamber law is elastic, without sensing the controller reads the true tip. With
every effect off a step is the static FE solve at the command, so the time plant reduces to today's static ground
truth (tests/fidelity_levels/test_time_fe.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from softarm_fem.actuation import Actuation
from softarm_fem.creep import Creep
from softarm_fem.errors import SoftarmInputError
from softarm_fem.fe_dynamics import DEFAULT_TIME_STEP, ArmDynamics
from softarm_fem.fe_model import ArmFEModel, FESettings
from softarm_fem.sensing import TipSensor
from softarm_fem.spec import ArmSpec, validate_payload

EFFECT_NAMES = ("inertia", "lag", "creep", "sensing")


@dataclass(frozen=True)
class Effects:
    """Which of the arm's behaviours in time the plant simulates (each one switchable, for the error budget)."""

    inertia: bool = True  # the rod's mass and damping (False: quasi-static, a static FE solve per integrator step)
    lag: bool = True  # valve + tube: dead time, rate limit, first-order lag (False: chamber pressure = command)
    creep: bool = True  # Prony creep of the chamber law (False: the elastic chamber law)
    sensing: bool = True  # sensor noise, latency and sample rate (False: the true tip, at once)

    def __post_init__(self) -> None:
        for f in fields(self):
            if not isinstance(getattr(self, f.name), bool):
                raise SoftarmInputError(f"Effects.{f.name} = {getattr(self, f.name)!r} must be True or False")

    @classmethod
    def none(cls) -> Effects:
        """Every effect off: the static FE plant."""
        return cls(inertia=False, lag=False, creep=False, sensing=False)

    def without(self, name: str) -> Effects:
        """These effects with `name` switched off."""
        if name not in EFFECT_NAMES:
            raise SoftarmInputError(f"unknown effect {name!r}; effects are {', '.join(EFFECT_NAMES)}")
        return replace(self, **{name: False})

    @property
    def on(self) -> tuple[str, ...]:
        """Names of the effects switched on."""
        return tuple(n for n in EFFECT_NAMES if getattr(self, n))

    @property
    def label(self) -> str:
        """'all', 'none', or the effects on joined by '+'."""
        on = self.on
        return "all" if len(on) == len(EFFECT_NAMES) else ("none" if not on else "+".join(on))


@dataclass
class TimeStep:
    """What one control step of the time plant returns.

    Attributes:
        time: simulated time at the end of the step [s].
        measured: tip as the sensor reports it at that time, shape (3,) [m].
        tip: true tip at that time, shape (3,) [m].
        pressures: chamber pressures at that time, shape (6,) [Pa].
        effective: effective (creep-filtered) pressures, the actuated reference, shape (6,) [Pa].
    """

    time: float
    measured: np.ndarray
    tip: np.ndarray
    pressures: np.ndarray
    effective: np.ndarray


class TimeFEPlant:
    """One arm in time: the FE model with the actuation, creep and sensor of its arm description.

    Args:
        spec: the arm (its `actuation`, `material` Prony series, `sensing` and `control` tables).
        settings: FE settings; default `FESettings()`.
        effects: which effects are simulated.
        step_size: largest integrator step [s]; each control period is split into equal steps no longer than it.
        control_period: seconds per control step; default `spec.control.period`.
    """

    def __init__(
        self,
        spec: ArmSpec,
        settings: FESettings | None = None,
        effects: Effects | None = None,
        step_size: float = DEFAULT_TIME_STEP,
        control_period: float | None = None,
    ) -> None:
        self.spec = spec
        self.effects = effects or Effects()
        self.control_period = _control_period(spec, control_period)
        if isinstance(step_size, bool) or not isinstance(step_size, int | float) or not 0 < step_size < math.inf:
            raise SoftarmInputError(f"integrator step {step_size!r} s must be a finite number > 0 s")
        self.substeps = max(1, math.ceil(self.control_period / step_size - 1e-9))
        self.step_size = float(step_size)
        e = self.effects
        self._dynamics = ArmDynamics(spec, settings, step_size=step_size) if e.inertia else None
        self._static = ArmFEModel(spec, settings) if not e.inertia else None
        self._actuation = Actuation(spec.actuation, 1, ideal=not e.lag)
        self._creep = Creep(spec.material, 1, enabled=e.creep)
        self._sensor = TipSensor(spec.sensing, 1, enabled=e.sensing)
        self._payload = 0.0
        self._time = 0.0
        self._started = False

    @property
    def time(self) -> float:
        """Simulated time since the last reset [s]."""
        return self._time

    def reset(self, pressures: np.ndarray, payload: float, seed: int | None = None) -> np.ndarray:
        """Start at rest in static equilibrium under `pressures` (6,) [Pa] (chambers, creep state relaxed) with a
        payload [kg]; the sensor's noise restarts from `seed` (default: the arm's `sensing.seed`). Returns the
        measured tip (3,) [m] at t = 0.

        Raises:
            SoftarmInputError: pressures or payload out of range.
            SolverNotConvergedError: the static equilibrium did not converge.
        """
        p = self.spec.validate_pressures(np.asarray(pressures, dtype=float).reshape(1, -1))
        m = float(validate_payload(np.array([payload], dtype=float), 1)[0])
        self._payload = m
        self._time = 0.0
        self._actuation.reset(p)
        self._creep.reset(p)
        tip = self._dynamics.reset(p[0], m) if self._dynamics is not None else self._solve_static(p[0])
        self._sensor.reset(0.0, tip[None, :], seed=seed)
        self._started = True
        self._last = TimeStep(0.0, self._sensor.read(0.0)[0], tip, p[0].copy(), p[0].copy())
        return self._last.measured.copy()

    def step(self, command: np.ndarray, duration: float | None = None) -> TimeStep:
        """Hold `command` (6,) [Pa] (within the pressure bounds) for one control period, or for `duration` [s].

        Raises:
            RuntimeError: before `reset`.
            SoftarmInputError: command out of bounds, or a duration that is not a finite number > 0 s.
            SolverNotConvergedError: the integrator (or a quasi-static solve) failed.
        """
        if not self._started:
            raise RuntimeError("call reset() before step()")
        u = self.spec.validate_pressures(np.asarray(command, dtype=float).reshape(1, -1))
        period = self.control_period if duration is None else duration
        if isinstance(period, bool) or not isinstance(period, int | float) or not 0 < period < math.inf:
            raise SoftarmInputError(f"step duration {period!r} s must be a finite number > 0 s")
        t0 = self._time
        n = self.substeps if duration is None else max(1, math.ceil(period / self.step_size - 1e-9))
        times = t0 + period * np.arange(1, n + 1) / n
        times[-1] = t0 + period
        self._actuation.command(t0, u)
        chamber = self._actuation.advance(times)  # (n, 1, 6)
        effective = self._creep.advance(times, chamber)  # (n, 1, 6)
        lower, upper = self.spec.pressure_bounds
        effective = np.clip(effective, lower, upper)  # round-off only: the creep filter stays within the history
        if self._dynamics is not None:
            tips = self._dynamics.advance(effective[:, 0, :], times)
        else:
            tips = np.stack([self._solve_static(effective[k, 0]) for k in range(n)])
        self._sensor.record(times, tips[:, None, :])
        self._time = float(times[-1])
        self._last = TimeStep(
            self._time, self._sensor.read(self._time)[0], tips[-1].copy(), chamber[-1, 0].copy(), effective[-1, 0]
        )
        return self._last

    def backbone(self) -> np.ndarray:
        """FE node positions (N + 1, 3) [m], base to tip, at the current time (after the last reset or step).

        Raises:
            RuntimeError: before `reset`.
        """
        if not self._started:
            raise RuntimeError("call reset() before backbone()")
        if self._dynamics is not None:
            return self._dynamics.backbone()
        assert self._static is not None  # the quasi-static solve of the last effective pressures (a kept solution)
        return self._static.solve(self._last.effective, self._payload).positions.copy()

    @property
    def last(self) -> TimeStep:
        """The result of the last reset or step."""
        return self._last

    def _solve_static(self, pressures: np.ndarray) -> np.ndarray:
        assert self._static is not None
        return self._static.solve(pressures, self._payload).tip


class TimeFEBatch:
    """The time plant for a batch of rollouts: row i is always its own `TimeFEPlant` (as `TaskwiseFE` for statics).

    The FE level in time (`fidelity_levels.protocol.TimePlant` on numpy arrays, `name = "fem_time"`).

    Args:
        spec, settings, effects, step_size, control_period: as `TimeFEPlant`.

    Attributes:
        spec: the arm.
        control_period: seconds per control step [s].
        plants: one `TimeFEPlant` per row of the last reset.
    """

    name = "fem_time"  # the level's name (`fidelity_levels.make_level`, reports)

    def __init__(
        self,
        spec: ArmSpec,
        settings: FESettings | None = None,
        effects: Effects | None = None,
        step_size: float = DEFAULT_TIME_STEP,
        control_period: float | None = None,
    ) -> None:
        self.control_period = _control_period(spec, control_period)
        self._make = lambda: TimeFEPlant(spec, settings, effects, step_size, control_period)
        self.plants: list[TimeFEPlant] = []
        self.spec = spec

    def reset(self, pressures: np.ndarray, payload: np.ndarray, seeds: np.ndarray | None = None) -> np.ndarray:
        """Reset every row: pressures (B, 6) [Pa], payloads (B,) [kg], sensor seeds (B,) (default: the arm's seed
        plus the row index, so rows get independent noise). Returns measured tips (B, 3) [m]."""
        p = np.asarray(pressures, dtype=float)
        m = validate_payload(payload, len(p))
        while len(self.plants) < len(p):
            self.plants.append(self._make())
        del self.plants[len(p) :]
        base = self.spec.sensing.seed
        s = np.arange(len(p)) + base if seeds is None else np.asarray(seeds)
        return np.stack([pl.reset(p[i], float(m[i]), int(s[i])) for i, pl in enumerate(self.plants)])

    def step(self, commands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One control period for every row: commands (B, 6) [Pa] -> (measured (B, 3), true tips (B, 3)) [m]."""
        u = np.asarray(commands, dtype=float)
        if u.shape != (len(self.plants), 6):
            raise SoftarmInputError(f"commands must have shape ({len(self.plants)}, 6) [Pa], got {u.shape}")
        out = [pl.step(u[i]) for i, pl in enumerate(self.plants)]
        return np.stack([o.measured for o in out]), np.stack([o.tip for o in out])


def _control_period(spec: ArmSpec, control_period: float | None) -> float:
    """`control_period` [s], or the arm's `control.period` for None, checked."""
    period = spec.control.period if control_period is None else control_period
    if isinstance(period, bool) or not isinstance(period, int | float) or not 0 < period < math.inf:
        raise SoftarmInputError(f"control period {period!r} s must be a finite number > 0 s")
    return float(period)


def replay(
    spec: ArmSpec,
    pressures: np.ndarray,
    times: np.ndarray,
    payload: float,
    settings: FESettings | None = None,
    effects: Effects | None = None,
    step_size: float = DEFAULT_TIME_STEP,
) -> np.ndarray:
    """The true tips of a logged experiment in time: a series of commands, as a measurement file holds a step
    response (validation.studies.measurements.format).

    The arm starts at rest in static equilibrium under the first row's pressures (its tip is that static pose, the
    creep relaxed); row i > 0's pressures are the command held from row i - 1's time until row i's. The sensor is
    not simulated (`effects.sensing` is ignored): the rows are the instants the tip was sampled.

    Args:
        spec: the arm.
        pressures: (K, 6) [Pa] commanded pressures, within the arm's bounds.
        times: (K,) [s] increasing sample times (the first may be any value: only differences count).
        payload: [kg].
        settings, step_size: as `TimeFEPlant`.
        effects: the effects simulated (default: inertia, lag and creep).

    Returns:
        tips (K, 3) [m].

    Raises:
        SoftarmInputError: shapes that do not match, times that do not increase, pressures out of bounds.
        SolverNotConvergedError: the static start or the integrator failed.
    """
    p = np.asarray(pressures, dtype=float)
    t = np.asarray(times, dtype=float).reshape(-1)
    if p.ndim != 2 or p.shape != (len(t), 6) or len(t) < 1:
        raise SoftarmInputError(
            f"replay needs pressures (K, 6) [Pa] and times (K,) [s], K >= 1; got {p.shape}, {t.shape}"
        )
    dt = np.diff(t)
    if not (np.isfinite(t).all() and (dt > 0.0).all()):
        raise SoftarmInputError(f"replay times must be finite and increasing [s]; got {t.tolist()[:6]}...")
    plant = TimeFEPlant(spec, settings, replace(effects or Effects(), sensing=False), step_size)
    tips = np.empty((len(t), 3))
    plant.reset(p[0], payload)
    tips[0] = plant.last.tip
    for i in range(1, len(t)):
        tips[i] = plant.step(p[i], float(dt[i - 1])).tip
    return tips


__all__ = ["EFFECT_NAMES", "Effects", "TimeFEBatch", "TimeFEPlant", "TimeStep", "replay"]
