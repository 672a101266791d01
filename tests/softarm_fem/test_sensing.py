"""Tests of `softarm_fem/sensing.py`: the motion-capture tip sensor's sampling, latency, noise and determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.stats import chi2, norm

from softarm_fem.errors import SoftarmInputError
from softarm_fem.sensing import TipSensor
from softarm_fem.spec_time import SensingSpec

SPEC = SensingSpec()  # 0.2 mm noise, 10 ms latency, 120 Hz
PLANT = np.cumsum(np.random.default_rng(0).uniform(1e-3, 4e-3, 400))  # ~1 s of irregular integrator steps
READS = np.sort(np.random.default_rng(1).uniform(0.0, PLANT[-1], 150))


def _trajectory(t: np.ndarray, batch: int = 2) -> np.ndarray:
    """A smooth, non-linear true tip path [m], shape (len(t), batch, 3)."""
    phase = np.arange(batch)[None, :, None] + np.arange(3)[None, None, :]
    return 0.1 * np.sin(2.0 * t[:, None, None] + phase)


def _run(sensor: TipSensor, plant_steps: np.ndarray, read_times: np.ndarray, chunk: int) -> np.ndarray:
    """Record the trajectory at `plant_steps` in chunks of `chunk` steps, reading whenever the history allows."""
    out, k = [], 0
    for start in range(0, plant_steps.size, chunk):
        steps = plant_steps[start : start + chunk]
        sensor.record(steps, _trajectory(steps, sensor.batch))
        while k < read_times.size and read_times[k] <= steps[-1]:
            out.append(sensor.read(read_times[k]))
            k += 1
    return np.stack(out)


def _interpolant(times: np.ndarray) -> np.ndarray:
    """The true tip linearly interpolated between the plant's steps (and the reset at t = 0), shape (K, 2, 3)."""
    knots = np.r_[0.0, PLANT]
    path = _trajectory(knots).reshape(knots.size, -1)
    return np.stack([np.interp(times, knots, path[:, j]) for j in range(path.shape[1])], axis=-1).reshape(-1, 2, 3)


def _sensor(spec: SensingSpec = SPEC, seed: int | None = None, batch: int = 2, **kw) -> TipSensor:
    sensor = TipSensor(spec, batch, seed, **kw)
    sensor.reset(0.0, _trajectory(np.zeros(1), batch)[0])
    return sensor


def test_same_seed_same_readings_other_seed_other_readings():
    a = _run(_sensor(seed=3), PLANT, READS, 50)
    assert (a == _run(_sensor(seed=3), PLANT, READS, 50)).all()
    assert (a == _run(_sensor(dataclasses.replace(SPEC, seed=3)), PLANT, READS, 50)).all()  # None: the spec's seed
    assert np.abs(a - _run(_sensor(seed=4), PLANT, READS, 50)).min() > 0.0


def test_readings_do_not_depend_on_how_time_is_chunked():
    reference = _run(_sensor(), PLANT, READS, 1)
    # the plant's history recorded in other chunks
    assert (_run(_sensor(), PLANT, READS, 97) == reference).all()
    # reads at every tick besides: the noise of a tick is its own draw, whoever reads it and however often
    ticks = np.arange(1, int(PLANT[-1] * SPEC.rate)) / SPEC.rate + SPEC.latency
    every = np.union1d(READS, ticks[ticks <= PLANT[-1]])
    assert (_run(_sensor(), PLANT, every, 13)[np.searchsorted(every, READS)] == reference).all()
    # a plant on another time grid changes the interpolated true tip, not the noise
    other = np.linspace(PLANT[0], PLANT[-1], 123)
    noise = _run(_sensor(), other, READS, 7) - _run(_sensor(SensingSpec(noise=0.0)), other, READS, 7)
    assert noise == pytest.approx(reference - _run(_sensor(SensingSpec(noise=0.0)), PLANT, READS, 1), rel=0, abs=1e-15)


def test_noise_statistics_match_the_spec():
    n_ticks, batch = 5000, 4
    spec = SensingSpec(noise=0.5e-3, latency=0.0, rate=100.0)
    sensor = TipSensor(spec, batch)
    tip = np.full((batch, 3), 0.05)
    sensor.reset(0.0, tip)
    sensor.record(np.array([n_ticks / spec.rate]), tip[None])
    noise = np.stack([sensor.read(k / spec.rate) for k in range(n_ticks)]) - tip
    x = noise.ravel()  # 60000 draws, independent N(0, sigma^2) if the sensor is right
    n, alpha = x.size, 1e-9  # a correct sensor fails this test with probability ~1e-9 per bound
    # (n - 1) s^2 / sigma^2 ~ chi^2(n - 1); the mean ~ N(0, sigma^2 / n)
    lo, hi = chi2.ppf(alpha / 2, n - 1), chi2.ppf(1 - alpha / 2, n - 1)
    assert lo <= (n - 1) * x.var(ddof=1) / spec.noise**2 <= hi  # +-1.8 % on the std: 1.05 sigma fails
    assert abs(x.mean()) <= norm.ppf(1 - alpha / 2) * spec.noise / np.sqrt(n)
    # successive ticks are independent: the lag-1 correlation of each coordinate is ~N(0, 1/n)
    per = noise.reshape(n_ticks, -1)
    lag1 = (per[1:] * per[:-1]).mean() / spec.noise**2
    assert abs(lag1) <= norm.ppf(1 - alpha / 2) / np.sqrt(per[1:].size)


def test_a_ramp_lags_by_the_latency_plus_at_most_one_tick():
    spec = SensingSpec(noise=0.0, latency=0.013, rate=50.0)
    speed = 0.2  # [m/s] along x
    sensor = TipSensor(spec, 1)
    sensor.reset(0.0, np.zeros((1, 3)))
    steps = np.linspace(0.001, 2.0, 700)
    sensor.record(steps, speed * steps[:, None, None] * np.array([1.0, 0.0, 0.0]))
    reads = np.sort(np.random.default_rng(2).uniform(0.1, 2.0, 300))
    lag = reads - np.array([sensor.read(t)[0, 0] for t in reads]) / speed
    assert (lag >= spec.latency - 1e-12).all() and (lag < spec.latency + 1.0 / spec.rate + 1e-12).all()
    assert lag.max() - lag.min() > 0.9 / spec.rate  # the tick phase does show: the sampling is not continuous


def test_a_perfect_fast_sensor_reads_the_interpolated_true_tip():
    spec = SensingSpec(noise=0.0, latency=0.0, rate=1e5)
    sensor = _sensor(spec)
    got = _run(sensor, PLANT, READS, 40)
    tick_times = np.floor(READS * spec.rate + 1e-9) / spec.rate
    # the reading is the plant's linear interpolant at the tick, exactly ...
    want = _interpolant(tick_times)
    assert got == pytest.approx(want, rel=0, abs=1e-15)
    # ... and within one tick of motion (|d tip / dt| <= 0.2 m/s) of the interpolant at the read time
    at_read = _interpolant(READS)
    assert np.abs(got - at_read).max() <= 0.2 / spec.rate


def test_the_ideal_sensor_reads_the_true_tip_at_the_read_time():
    got = _run(_sensor(enabled=False), PLANT, READS, 40)
    want = _interpolant(READS)
    assert got == pytest.approx(want, rel=0, abs=1e-15)


def test_before_the_first_sample_the_arm_is_at_rest():
    sensor = TipSensor(SensingSpec(noise=0.0), 1)
    sensor.reset(5.0, np.array([[0.1, 0.2, -0.3]]))
    # at t0 the newest available sample was taken 10 ms before t0: the tip held at its reset value
    assert (sensor.read(5.0) == np.array([[0.1, 0.2, -0.3]])).all()


def test_misuse_is_refused():
    sensor = _sensor()
    sensor.record(np.array([0.1]), _trajectory(np.array([0.1])))
    sensor.read(0.1)
    with pytest.raises(SoftarmInputError, match="read time 0.05 s is before the previous read"):
        sensor.read(0.05)
    with pytest.raises(SoftarmInputError, match="needs the true tip at 0.4 s, but it is recorded only up to 0.1 s"):
        sensor.read(0.41)
    with pytest.raises(SoftarmInputError, match="times must increase strictly, starting after the last recorded"):
        sensor.record(np.array([0.1]), _trajectory(np.array([0.1])))
    with pytest.raises(SoftarmInputError, match=r"tip positions must have shape \(1, 2, 3\) \[m\], got \(2, 3\)"):
        sensor.record(np.array([0.2]), np.zeros((2, 3)))
    with pytest.raises(SoftarmInputError, match="seed = True is a boolean; it must be an integer >= 0"):
        TipSensor(SPEC, 1, seed=True)


def test_a_long_gap_between_reads_draws_the_skipped_ticks():
    # 20000 ticks between two reads are drawn in chunks; the reading must be the one a tick-by-tick reader sees
    spec = SensingSpec(noise=1e-3, latency=0.0, rate=1e4)
    tip = np.zeros((1, 3))
    gap, every = TipSensor(spec, 1), TipSensor(spec, 1)
    for sensor in (gap, every):
        sensor.reset(0.0, tip)
        sensor.record(np.array([2.0]), tip[None])
    readings = [every.read(k / spec.rate) for k in range(20001)]
    assert (gap.read(2.0) == readings[-1]).all()


def test_a_reset_with_a_seed_restarts_the_noise_sequence():
    fresh = _run(_sensor(seed=9), PLANT, READS, 50)
    used = _sensor(seed=1)
    _run(used, PLANT, READS, 50)
    used.reset(0.0, _trajectory(np.zeros(1))[0], seed=9)
    assert (_run(used, PLANT, READS, 50) == fresh).all()
    used.reset(0.0, _trajectory(np.zeros(1))[0])  # no seed: the sequence goes on
    assert np.abs(_run(used, PLANT, READS, 50) - fresh).min() > 0.0
