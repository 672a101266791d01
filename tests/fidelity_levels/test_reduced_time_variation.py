"""Tests for the per-row domain randomisation of `fidelity_levels.reduced_time` (`RowVariation`): the nominal
variation is no variation, each varied effect against the numpy model of an arm with that value, the noise scaling
of the same draws, and the refusals."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from fidelity_levels.reduced import ReducedModel
from fidelity_levels.reduced_time import (
    ModalLaw,
    ReducedTimeModel,
    RowVariation,
    TorchActuation,
    TorchCreep,
)
from softarm_fem.actuation import Actuation
from softarm_fem.creep import Creep
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import default_arm

SPEC = default_arm()
STATIC = ReducedModel(SPEC)  # the nominal physics: a valid static map without any FE fit
ROUND_OFF = 1e-9  # [Pa] as in test_reduced_time.py: float64 round-off on ~1e5 Pa is ~1e-10 Pa
TAU = SPEC.actuation.time_constant  # [s]
NOISE = SPEC.sensing.noise  # [m]


def _law() -> ModalLaw:
    """Constant frequencies 1.2 / 1.4 Hz of the first mode, damping ratio ~0.05, a second mode at its initial ratio."""
    law = ModalLaw(float(SPEC.pressure_bounds[1].max()), 2)
    with torch.no_grad():
        law.eig[:, 0] = torch.tensor([math.log(1.2), math.log(1.4)], dtype=torch.float64)
        taus = [2 * 0.05 / (2 * math.pi * 1.4), 2 * 0.05 / (2 * math.pi * 1.2)]
        law.damping[:, 0] = torch.log(torch.tensor(taus, dtype=torch.float64))
    return law


def _pressures(n: int, rng: np.random.Generator) -> torch.Tensor:
    lower, upper = SPEC.pressure_bounds
    return torch.as_tensor(rng.uniform(lower, upper, (n, 6)))


def _times(t0: float, period: float, n: int) -> list[float]:
    # as ReducedTimeModel.step splits a control period
    ts = [t0 + period * (k + 1) / n for k in range(n)]
    ts[-1] = t0 + period
    return ts


def _rollout(
    model: ReducedTimeModel,
    start: torch.Tensor,
    payload: torch.Tensor,
    commands: list[torch.Tensor],
    variation: RowVariation | None = None,
    seed: int = 3,
) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """(measured, true) tips [m] at the reset and after each command."""
    with torch.no_grad():
        x0 = model.reset(start, payload, torch.Generator().manual_seed(seed), variation=variation)
        return [(x0, model.tip)] + [model.step(u) for u in commands]


def test_the_nominal_variation_is_no_variation():
    rng = np.random.default_rng(10)
    batch = 5
    start, payload = _pressures(batch, rng), torch.as_tensor(rng.uniform(0.0, 0.3, batch))
    commands = [_pressures(batch, rng) for _ in range(6)]
    model = ReducedTimeModel(STATIC, _law())  # every effect on
    assert model.effects.lag and model.effects.creep and model.effects.sensing and model.effects.inertia
    plain = _rollout(model, start, payload, commands)
    nominal = RowVariation(
        time_constant=torch.full((batch,), TAU, dtype=torch.float64),
        creep_scale=torch.ones(batch, dtype=torch.float64),
        noise=torch.full((batch,), NOISE, dtype=torch.float64),
    )
    varied = _rollout(model, start, payload, commands, nominal)
    for (m0, x0), (m1, x1) in zip(plain, varied, strict=True):
        # observed 2e-16 m: the per-row creep propagator and the broadcast tensors differ from the scalars in round-off
        np.testing.assert_allclose(x1.numpy(), x0.numpy(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(m1.numpy(), m0.numpy(), rtol=0, atol=1e-12)
    # an all-None variation takes the scalar paths: bit-identical
    empty = _rollout(model, start, payload, commands, RowVariation())
    assert all(torch.equal(a[0], b[0]) and torch.equal(a[1], b[1]) for a, b in zip(plain, empty, strict=True))
    # the comparison is not vacuous: each field moved off nominal moves the tips by far more than the tolerance
    for change in ({"time_constant": 1.2 * TAU}, {"creep_scale": 1.2}, {"noise": 1.2 * NOISE}):
        ((name, value),) = change.items()
        other = dataclasses.replace(nominal, **{name: torch.full((batch,), value, dtype=torch.float64)})
        moved = _rollout(model, start, payload, commands, other)
        column = 0 if name == "noise" else 1  # the noise moves the measured tips only
        assert max(float((a[column] - b[column]).abs().max()) for a, b in zip(plain, moved, strict=True)) > 1e-6
    # the variation holds until the next reset only: a reset without one is the plain model again, exactly
    again = _rollout(model, start, payload, commands)
    assert model.variation is None
    assert all(torch.equal(a[0], b[0]) and torch.equal(a[1], b[1]) for a, b in zip(plain, again, strict=True))


@pytest.mark.parametrize("changes", [{}, {"max_rate": 2e5}, {"dead_time": 0.0}])
def test_per_row_time_constants_equal_the_numpy_actuation_with_those_time_constants(changes):
    rng = np.random.default_rng(11)
    spec = dataclasses.replace(SPEC.actuation, **changes)
    taus = [0.02, 0.05, 0.12]
    start = _pressures(len(taus), rng)
    act_t = TorchActuation(spec)
    act_t.reset(start, time_constant=torch.tensor(taus, dtype=torch.float64)[:, None])
    rows = [Actuation(dataclasses.replace(spec, time_constant=tau), 1) for tau in taus]
    for b, act in enumerate(rows):
        act.reset(start[b : b + 1].numpy())
    t0 = 0.0
    for _ in range(20):
        u = _pressures(len(taus), rng)
        ts = _times(t0, 0.1, 10)
        act_t.command(t0, u)
        p_t = act_t.advance(ts).numpy()
        for b, act in enumerate(rows):
            act.command(t0, u[b : b + 1].numpy())
            np.testing.assert_allclose(p_t[:, b : b + 1], act.advance(np.array(ts)), rtol=0, atol=ROUND_OFF)
        t0 = ts[-1]
    # the rows really differ: the nominal time constant everywhere is far off for the first and the last row
    nominal = Actuation(spec, len(taus))
    nominal.reset(start.numpy())
    nominal.command(0.0, u.numpy())
    act_t.reset(start, time_constant=torch.tensor(taus, dtype=torch.float64)[:, None])
    act_t.command(0.0, u)
    ts = _times(0.0, 0.1, 10)
    gap = np.abs(act_t.advance(ts).numpy() - nominal.advance(np.array(ts))).max(axis=(0, 2))
    assert gap[1] < ROUND_OFF and gap[0] > 1e3 and gap[2] > 1e3


def test_per_row_creep_scales_equal_the_numpy_creep_with_scaled_moduli():
    # the moduli also set the creep's time scales (A = diag(1/tau) (g 1^T - I)): a rescaled nominal creep would fail
    rng = np.random.default_rng(12)
    scales = [0.0, 0.5, 1.5]
    start = _pressures(len(scales), rng)
    creep_t = TorchCreep(SPEC.material)
    creep_t.reset(start, scale=torch.tensor(scales, dtype=torch.float64)[:, None])
    rows = []
    for b, c in enumerate(scales):
        material = dataclasses.replace(SPEC.material, prony_moduli=tuple(c * g for g in SPEC.material.prony_moduli))
        rows.append(Creep(material, 1))
        rows[-1].reset(start[b : b + 1].numpy())
    act = Actuation(SPEC.actuation, len(scales))  # a realistic chamber history: steps through the valve + tube
    act.reset(start.numpy())
    t0 = 0.0
    for k in range(40):
        if k % 8 == 0:
            act.command(t0, _pressures(len(scales), rng).numpy())
        ts = _times(t0, 0.1, 10)
        p = act.advance(np.array(ts))
        pe_t = creep_t.advance(ts, torch.as_tensor(p)).numpy()
        for b, creep in enumerate(rows):
            np.testing.assert_allclose(
                pe_t[:, b : b + 1], creep.advance(np.array(ts), p[:, b : b + 1]), rtol=0, atol=ROUND_OFF
            )
        t0 = ts[-1]
    np.testing.assert_array_equal(pe_t[:, 0], p[:, 0])  # scale 0: no creep at all


def test_the_model_passes_the_variation_to_the_actuation_and_the_creep():
    rng = np.random.default_rng(13)
    taus, scales = [0.03, 0.09], [1.4, 0.2]
    start, payload = _pressures(2, rng), torch.full((2,), 0.1, dtype=torch.float64)
    model = ReducedTimeModel(STATIC, _law())
    variation = RowVariation(
        time_constant=torch.tensor(taus, dtype=torch.float64), creep_scale=torch.tensor(scales, dtype=torch.float64)
    )
    acts, creeps = [], []
    for b in range(2):
        acts.append(Actuation(dataclasses.replace(SPEC.actuation, time_constant=taus[b]), 1))
        g = tuple(scales[b] * v for v in SPEC.material.prony_moduli)
        creeps.append(Creep(dataclasses.replace(SPEC.material, prony_moduli=g), 1))
        acts[-1].reset(start[b : b + 1].numpy())
        creeps[-1].reset(start[b : b + 1].numpy())
    with torch.no_grad():
        model.reset(start, payload, variation=variation)
        t0 = 0.0
        for _ in range(8):
            u = _pressures(2, rng)
            model.step(u)
            ts = np.array(_times(t0, model.control_period, model.substeps))
            for b in range(2):
                acts[b].command(t0, u[b : b + 1].numpy())
                pe = creeps[b].advance(ts, acts[b].advance(ts))
                np.testing.assert_allclose(
                    model.chamber_pressures[b].numpy(), acts[b].pressures[0], rtol=0, atol=ROUND_OFF
                )
                np.testing.assert_allclose(model.effective[b].numpy(), pe[-1, 0], rtol=0, atol=ROUND_OFF)
            t0 = float(ts[-1])


def test_per_row_noise_scales_the_same_standard_normal_draws():
    # identical rows: the true tips agree, so the sensor's noise-free reading (latency, sample rate, interpolation)
    # is the same in every row; an arm whose sensor has no noise gives it, and the draws (one per row and tick) are
    # the same with and without the variation, only scaled by each row's standard deviation
    batch = 3
    start = torch.full((batch, 6), 40e3, dtype=torch.float64)
    payload = torch.full((batch,), 0.15, dtype=torch.float64)
    rng = np.random.default_rng(14)
    commands = [_pressures(1, rng).expand(batch, 6).clone() for _ in range(6)]
    quiet = dataclasses.replace(SPEC, sensing=dataclasses.replace(SPEC.sensing, noise=0.0))
    clean = _rollout(ReducedTimeModel(ReducedModel(quiet), _law()), start, payload, commands)
    model = ReducedTimeModel(STATIC, _law())
    plain = _rollout(model, start, payload, commands)
    noise = torch.tensor([0.0, NOISE, 2.0 * NOISE], dtype=torch.float64)
    varied = _rollout(model, start, payload, commands, RowVariation(noise=noise))
    for (m_c, x_c), (m_p, x_p), (m_v, x_v) in zip(clean, plain, varied, strict=True):
        assert torch.equal(x_c, x_p) and torch.equal(x_c, x_v) and torch.equal(x_c[0], x_c[2])
        draw = (m_p - m_c) / NOISE  # the standard-normal draws of the unvaried model
        assert float(draw.abs().min()) > 1e-6  # real noise in every row and coordinate
        assert torch.equal(m_v[0], m_c[0])  # noise 0: the noise-free reading exactly
        assert torch.equal(m_v[1], m_p[1])  # the nominal noise: the unvaried reading exactly
        np.testing.assert_allclose((m_v[2] - m_c[2]).numpy(), 2.0 * NOISE * draw[2].numpy(), rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("time_constant", [0.05, -0.01, 0.05], r"RowVariation\.time_constant = -0\.01 s \(row 1\) must be .*> 0 s"),
        ("time_constant", [0.05, 0.0, 0.05], r"RowVariation\.time_constant = 0 s \(row 1\)"),
        ("time_constant", [0.05, 0.05], r"RowVariation\.time_constant must have shape \(3,\) \[s\].*got \(2,\)"),
        ("time_constant", [[0.05], [0.05], [0.05]], r"RowVariation\.time_constant must have shape \(3,\)"),
        ("creep_scale", [1.0, 10.0, 1.0], r"RowVariation\.creep_scale = 10 \[-\] \(row 1\) must be .*\[0, 10\)"),
        ("creep_scale", [-0.5, 1.0, 1.0], r"RowVariation\.creep_scale = -0\.5 \[-\] \(row 0\)"),
        ("creep_scale", [1.0, 1.0, math.nan], r"RowVariation\.creep_scale = nan \[-\] \(row 2\)"),
        ("noise", [0.0, 1e-3, -1e-4], r"RowVariation\.noise = -0\.0001 m \(row 2\) must be .*>= 0 m"),
        ("noise", [0.0, 1e-3, 1e-3, 1e-3], r"RowVariation\.noise must have shape \(3,\) \[m\]"),
    ],
)
def test_bad_variations_are_refused(field, value, match):
    model = ReducedTimeModel(STATIC, _law())
    start, payload = torch.zeros(3, 6, dtype=torch.float64), torch.zeros(3, dtype=torch.float64)
    bad = RowVariation(**{field: torch.tensor(value, dtype=torch.float64)})
    with pytest.raises(SoftarmInputError, match=match):
        model.reset(start, payload, variation=bad)


def test_a_variation_runs_in_float32():
    model = ReducedTimeModel(STATIC, _law())
    variation = RowVariation(
        time_constant=torch.tensor([0.02, 0.1]), creep_scale=torch.tensor([0.0, 2.0]), noise=torch.tensor([0.0, 1e-3])
    )
    with torch.no_grad():
        model.reset(torch.zeros(2, 6), torch.zeros(2), variation=variation)
        measured, tip = model.step(torch.full((2, 6), 100e3))
    assert measured.dtype == torch.float32 and bool(torch.isfinite(measured).all())
    with pytest.raises(SoftarmInputError, match="must be a RowVariation"):
        model.reset(torch.zeros(2, 6), torch.zeros(2), variation={"noise": torch.zeros(2)})  # type: ignore[arg-type]
