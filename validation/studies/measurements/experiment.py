"""A simulated experiment on the FE ground truth (`softarm measure`): static tips at scrambled-Sobol pressure sets and,
optionally, step responses on the time-domain FE plant, with Gaussian measurement noise, as `Measurements` in the
measurement CSV's conventions (validation.studies.measurements.format, docs/measurements.md)."""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from softarm_fem.errors import SoftarmInputError
from softarm_fem.plausibility import PLAUSIBLE
from softarm_fem.spec import NUM_CHAMBERS, ArmSpec
from validation.studies.measurements.format import Measurements, concatenate
from validation.units import to_g, to_mm

STEP_DURATION = 3.0
"""[s] default length of a simulated step response: ~4 periods of the default arm's first modes (1.1-1.5 Hz)."""
STEP_RATE = 50.0
"""[Hz] default sampling rate of a simulated step response: ~40 samples per period of the first modes."""
MAX_STEP_DURATION = 60.0  # [s] longest simulated step response
MAX_STEP_RATE = 1000.0  # [Hz] fastest sampling of a simulated step response (a motion-capture system's range)

FE_CHUNK = 16
"""[-] FE samples per task of `simulate_measurements`: each chunk is solved on a plant of its own (warm-started
along the chunk), so the tips do not depend on how many workers there are."""


def simulate_measurements(
    spec: ArmSpec,
    samples: int,
    noise: float,
    seed: int = 0,
    payloads: Sequence[float] = (0.0, 0.1, 0.2, 0.3),
    workers: int | None = None,
    scheduler: str | None = None,
    steps: int = 0,
    duration: float = STEP_DURATION,
    rate: float = STEP_RATE,
) -> Measurements:
    """A simulated experiment: static FE tips at scrambled-Sobol pressure sets, plus Gaussian measurement noise, and
    optionally step responses in time.

    Sample i has pressures `lower + u_i (upper - lower)`, u the scrambled Sobol sequence in 6 dimensions, and
    payload `payloads[i % len(payloads)]`. Its tip is the FE ground truth's (`fidelity_levels.fem.FEModel` with
    default settings) plus `noise * e_i`, where e = `default_rng(noise_seed).standard_normal((samples, 3))`, row i
    for sample i; `design_seed, noise_seed = np.random.SeedSequence(seed).spawn(2)` (independent streams: the
    design and the noise do not share random bits), and the Sobol scramble draws from `default_rng(design_seed)`.

    The FE samples are solved in chunks of `FE_CHUNK` on `fidelity_levels.sweep.make_executor(scheduler, workers)`
    (a local process pool, serially in this process with `workers=1`, or a Dask cluster), each chunk on a plant
    of its own, so the tips are the same whatever the workers. A sample whose FE solve does not converge has no
    ground truth: it is left out (its noise draw is not reused), and `source` says how many.

    With `steps` > 0 the experiment also holds that many step responses on the time-domain FE plant
    (`fidelity_levels.time_fe.replay`: inertia, pneumatic lag and creep): series k rests at pressure set a_k, is
    commanded b_k at t = 0, and is sampled at `rate` for `duration` (rows at t = 0, 1/rate, ...); a_k, b_k are
    points 2k, 2k+1 of a second scrambled-Sobol design (from a third seed stream, so the static samples do not
    change), the payload cycles through `payloads`, and the noise of its rows is drawn from a fourth stream. Every
    row then carries a `sample_id` and a `time_s`: each static sample is a series of one row at t = 0 (ids 0 ..
    samples - 1, a sample that did not converge leaving a gap), the step responses follow (ids after them). A step
    response that does not converge is left out whole.

    Args:
        spec: the arm.
        samples: pressure sets [-], >= 1.
        noise: std of the noise per coordinate [m], >= 0.
        seed: seeds the design and the noise.
        payloads: the payloads the samples cycle through [kg], each in the plausible range of a soft arm.
        workers: local FE worker processes (default one per core).
        scheduler: a Dask scheduler address, or None.
        steps: step responses [-], >= 0.
        duration: [s] of each step response, in (0, `MAX_STEP_DURATION`].
        rate: [Hz] sampling rate of the step responses, in (0, `MAX_STEP_RATE`].

    Returns:
        `Measurements` (with times and sample ids if `steps` > 0), `source` naming the arm hash, samples, payloads,
        noise, steps and seed.

    Raises:
        SoftarmInputError: samples < 1, noise negative or not finite, payloads empty or implausible, steps < 0, a
            duration or rate outside its range.
    """
    from fidelity_levels.sweep import default_plant_factory, make_executor, solve_chunk

    if not (isinstance(samples, int | np.integer) and samples >= 1):
        raise SoftarmInputError(f"samples = {samples!r} [-] must be an integer >= 1")
    if not (math.isfinite(noise) and noise >= 0.0):
        raise SoftarmInputError(f"noise = {to_mm(noise):g} mm must be a finite number >= 0 mm")
    m_set = np.asarray(payloads, dtype=float).reshape(-1)
    plausible = PLAUSIBLE["mass"]
    if not len(m_set):
        raise SoftarmInputError("payloads is empty; give at least one payload [kg]")
    for m in m_set:
        if not (math.isfinite(m) and plausible.contains(m)):
            raise SoftarmInputError(
                f"payload {to_g(m):g} g is outside the plausible range [{to_g(plausible.lo):g}, "
                f"{to_g(plausible.hi):g}] g for a soft arm"
            )
    if not (isinstance(steps, int | np.integer) and not isinstance(steps, bool) and steps >= 0):
        raise SoftarmInputError(f"steps = {steps!r} [-] must be an integer >= 0")
    if not (isinstance(duration, int | float) and math.isfinite(duration) and 0.0 < duration <= MAX_STEP_DURATION):
        raise SoftarmInputError(f"step duration {duration!r} s is outside (0, {MAX_STEP_DURATION:g}] s")
    if not (isinstance(rate, int | float) and math.isfinite(rate) and 0.0 < rate <= MAX_STEP_RATE):
        raise SoftarmInputError(f"step sampling rate {rate!r} Hz is outside (0, {MAX_STEP_RATE:g}] Hz")
    design_seed, noise_seed, step_design_seed, step_noise_seed = np.random.SeedSequence(seed).spawn(4)
    pressures = sobol_pressures(spec, samples, design_seed)
    payload = m_set[np.arange(samples) % len(m_set)]
    e = np.random.default_rng(noise_seed).standard_normal((samples, 3))
    chunks = [slice(a, a + FE_CHUNK) for a in range(0, samples, FE_CHUNK)]
    with make_executor(scheduler, workers) as ex:
        futures = [ex.submit(solve_chunk, spec, None, default_plant_factory, pressures[c], payload[c]) for c in chunks]
        results = [f.result() for f in futures]
        series = (
            _step_responses(ex, spec, steps, duration, rate, noise, m_set, step_design_seed, step_noise_seed)
            if steps
            else None
        )
    tips = np.concatenate([r["tip"] for r in results])
    ok = np.concatenate([r["converged"] for r in results])
    failed = "" if ok.all() else f"; {int((~ok).sum())} FE solves did not converge and were left out"
    static = Measurements(
        pressures=pressures[ok],
        payloads=payload[ok],
        tips=(tips + noise * e)[ok],
        times=np.zeros(int(ok.sum())) if steps else None,
        sample_ids=np.flatnonzero(ok) if steps else None,
    )
    steps_text = ""
    if series is not None:
        static = concatenate(static, series[0])
        steps_text = (
            f", {steps} step responses of {duration:g} s sampled at {rate:g} Hz on the time-domain FE plant "
            f"(inertia, pneumatic lag, creep){series[1]}"
        )
    source = (
        f"simulated on the FE ground truth of arm '{spec.name}' (hash {spec.spec_hash}): {samples} scrambled-Sobol "
        f"pressure sets at payloads {', '.join(f'{to_g(m):g}' for m in m_set)} g{failed}{steps_text}, Gaussian "
        f"noise {to_mm(noise):g} mm per coordinate, seed {seed}"
    )
    return dataclasses.replace(static, source=source)


def _step_responses(
    ex: Any,
    spec: ArmSpec,
    steps: int,
    duration: float,
    rate: float,
    noise: float,
    payloads: np.ndarray,
    design_seed: np.random.SeedSequence,
    noise_seed: np.random.SeedSequence,
) -> tuple[Measurements, str]:
    """The step responses of `simulate_measurements` (ids from `samples` of the caller are assigned later), and a
    note on the ones left out."""
    ends = sobol_pressures(spec, 2 * steps, design_seed)
    times = np.arange(int(math.floor(duration * rate + 1e-9)) + 1) / rate
    commands = [
        np.vstack([ends[2 * k], np.repeat(ends[2 * k + 1][None, :], len(times) - 1, axis=0)]) for k in range(steps)
    ]
    payload = payloads[np.arange(steps) % len(payloads)]
    futures = [ex.submit(replay_series, spec, None, commands[k], times, float(payload[k])) for k in range(steps)]
    tips = [f.result() for f in futures]
    e = np.random.default_rng(noise_seed).standard_normal((steps, len(times), 3))
    ok = [k for k in range(steps) if np.isfinite(tips[k]).all()]
    n = len(times)
    m = Measurements(
        pressures=np.concatenate([commands[k] for k in ok]) if ok else np.zeros((0, NUM_CHAMBERS)),
        payloads=np.repeat(payload[ok], n),
        tips=np.concatenate([tips[k] + noise * e[k] for k in ok]) if ok else np.zeros((0, 3)),
        times=np.tile(times, len(ok)),
        sample_ids=np.repeat(np.asarray(ok, dtype=int), n),
    )
    note = "" if len(ok) == steps else f" ({steps - len(ok)} did not converge and were left out)"
    return m, note


def sobol_pressures(spec: ArmSpec, n: int, seed: np.random.SeedSequence) -> np.ndarray:
    """n pressure sets (n, 6) [Pa] within the arm's bounds: `lower + u (upper - lower)`, u the first n points of the
    scrambled Sobol sequence in 6 dimensions, scrambled from `default_rng(seed)`."""
    from scipy.stats import qmc

    lower, upper = spec.pressure_bounds
    with warnings.catch_warnings():  # balance properties need n = 2^k; any n is still a low-discrepancy design
        warnings.filterwarnings("ignore", message=".*balance properties of Sobol.*")
        u = qmc.Sobol(d=NUM_CHAMBERS, scramble=True, seed=np.random.default_rng(seed)).random(n)
    return lower + u * (upper - lower)


def replay_series(spec: ArmSpec, settings: Any, pressures: np.ndarray, times: np.ndarray, payload: float) -> np.ndarray:
    """`fidelity_levels.time_fe.replay` of one series as an executor task: its tips (K, 3) [m], NaN throughout if the
    FE did not converge (a task must not raise for one bad parameter vector)."""
    from fidelity_levels.time_fe import replay
    from softarm_fem.beam import SolverNotConvergedError

    try:
        return replay(spec, pressures, times, payload, settings)
    except SolverNotConvergedError:
        return np.full((len(times), 3), np.nan)


__all__ = [
    "FE_CHUNK",
    "MAX_STEP_DURATION",
    "MAX_STEP_RATE",
    "STEP_DURATION",
    "STEP_RATE",
    "replay_series",
    "simulate_measurements",
    "sobol_pressures",
]
