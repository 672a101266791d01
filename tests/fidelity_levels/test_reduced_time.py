"""Tests for `fidelity_levels.reduced_time`: the torch ports against the numpy models, the reductions to the static
reduced model, the analytic step response of a mode, the sensor, the artifact and a tiny real calibration."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil

import numpy as np
import pytest
import torch

from fidelity_levels.reduced import ReducedModel
from fidelity_levels.reduced_time import (
    SWING_AXES,
    ModalLaw,
    ReducedTimeConfig,
    ReducedTimeFitConfig,
    ReducedTimeModel,
    TorchActuation,
    TorchCreep,
    TorchTipSensor,
    TransientDesign,
    fit_reduced_time,
)
from fidelity_levels.reduced_time.modes import bending_matrix, features
from fidelity_levels.sweep import SerialExecutor
from fidelity_levels.time_fe import Effects
from softarm_fem.actuation import Actuation
from softarm_fem.creep import Creep
from softarm_fem.errors import DamagedFileError, SoftarmInputError
from softarm_fem.provenance import with_digest
from softarm_fem.sensing import TipSensor
from softarm_fem.spec import default_arm

SPEC = default_arm()
STATIC = ReducedModel(SPEC)  # the nominal physics: a valid static map without any FE fit
ROUND_OFF = 1e-9  # [Pa] the ports' observed differences are ~1e-10 Pa (float64 round-off on ~1e5 Pa)


def _law(f_low: float = 1.2, f_high: float = 1.4, zeta: float = 0.05, modes: int = 1) -> ModalLaw:
    """A law with constant frequencies [Hz] and damping ratio of the first mode (only the features' intercept set;
    a second mode, if any, at its initial ratio ~3.5 and damping time)."""
    law = ModalLaw(float(SPEC.pressure_bounds[1].max()), modes)
    with torch.no_grad():
        law.eig[:, 0] = torch.tensor([math.log(f_low), math.log(f_high)], dtype=torch.float64)
        # zeta = omega tau / 2 with tau constant: a constant zeta needs one law per frequency; here both share one
        taus = [2 * zeta / (2 * math.pi * f_high), 2 * zeta / (2 * math.pi * f_low)]
        law.damping[:, 0] = torch.log(torch.tensor(taus, dtype=torch.float64))
    return law


def _pressures(n: int, rng: np.random.Generator) -> torch.Tensor:
    lower, upper = SPEC.pressure_bounds
    return torch.as_tensor(rng.uniform(lower, upper, (n, 6)))


def _times(t0: float, period: float, n: int) -> list[float]:
    # as fidelity_levels.time_fe.TimeFEPlant.step splits a control period
    ts = [t0 + period * (k + 1) / n for k in range(n)]
    ts[-1] = t0 + period
    return ts


@pytest.mark.parametrize(
    "changes", [{}, {"dead_time": 0.25}, {"dead_time": 0.0}, {"time_constant": 0.0}, {"max_rate": 2e5}]
)
@pytest.mark.parametrize("substeps", [10, 3])
def test_torch_actuation_and_creep_equal_the_numpy_models(changes, substeps):
    rng = np.random.default_rng(1)
    spec = dataclasses.replace(SPEC.actuation, **changes)
    batch, period = 4, 0.1
    start = _pressures(batch, rng)
    act, act_t = Actuation(spec, batch), TorchActuation(spec)
    creep, creep_t = Creep(SPEC.material, batch), TorchCreep(SPEC.material)
    act.reset(start.numpy())
    act_t.reset(start)
    creep.reset(start.numpy())
    creep_t.reset(start)
    t0 = 0.0
    for _ in range(30):
        u = _pressures(batch, rng)
        ts = _times(t0, period, substeps)
        act.command(t0, u.numpy())
        act_t.command(t0, u)
        p, p_t = act.advance(np.array(ts)), act_t.advance(ts)
        np.testing.assert_allclose(p_t.numpy(), p, rtol=0, atol=ROUND_OFF)
        np.testing.assert_allclose(
            creep_t.advance(ts, p_t).numpy(), creep.advance(np.array(ts), p), rtol=0, atol=ROUND_OFF
        )
        t0 = ts[-1]


def test_the_port_comparison_sees_a_wrong_dead_time():
    # the tolerance above is not vacuous: a dead time 1 ms off moves the chamber pressure by far more than it
    rng = np.random.default_rng(2)
    act, act_t = Actuation(SPEC.actuation, 1), TorchActuation(dataclasses.replace(SPEC.actuation, dead_time=0.021))
    start, u = _pressures(1, rng), _pressures(1, rng)
    act.reset(start.numpy())
    act_t.reset(start)
    act.command(0.0, u.numpy())
    act_t.command(0.0, u)
    ts = _times(0.0, 0.1, 10)
    assert np.abs(act_t.advance(ts).numpy() - act.advance(np.array(ts))).max() > 1e3 * ROUND_OFF


def test_torch_sensor_without_noise_reads_what_the_numpy_sensor_reads():
    spec = dataclasses.replace(SPEC.sensing, noise=0.0)
    rng = np.random.default_rng(3)
    sensor, sensor_t = TipSensor(spec, 2), TorchTipSensor(spec)
    tip = rng.normal(size=(2, 3))
    sensor.reset(0.0, tip)
    sensor_t.reset(0.0, torch.as_tensor(tip))
    t0 = 0.0
    for _ in range(20):
        ts = _times(t0, 0.1, 10)
        tips = rng.normal(size=(10, 2, 3))
        sensor.record(np.array(ts), tips)
        sensor_t.record(ts, torch.as_tensor(tips))
        np.testing.assert_allclose(sensor_t.read(ts[-1]).numpy(), sensor.read(ts[-1]), rtol=0, atol=1e-15)
        t0 = ts[-1]


@pytest.mark.parametrize("form", ["pressure", "tip"])
def test_every_effect_off_is_the_static_reduced_model_exactly(form):
    rng = np.random.default_rng(4)
    model = ReducedTimeModel(STATIC, _law(modes=2), ReducedTimeConfig(form=form, effects=Effects.none()))
    payload = torch.as_tensor(rng.uniform(0.0, 0.3, 5))
    start = _pressures(5, rng)
    with torch.no_grad():
        assert torch.equal(model.reset(start, payload), STATIC.tip_position_torch(start, payload))
        for _ in range(3):
            u = _pressures(5, rng)
            measured, tip = model.step(u)
            assert torch.equal(tip, STATIC.tip_position_torch(u, payload))
            assert torch.equal(measured, tip)
    assert model.time == pytest.approx(0.3)


@pytest.mark.parametrize(("form", "modes"), [("pressure", 1), ("pressure", 2), ("tip", 1)])
def test_inertia_alone_settles_to_the_static_reduced_model(form, modes):
    # zeta 0.05 at >= 1.2 Hz over 20 s: the start deviation (~0.1 m) decays by exp(-7.5) ~ 5e-4 (and less than that
    # at the higher frequency); factor 2 for the static map's curvature between the pose and the tip (pressure form)
    effects = Effects(inertia=True, lag=False, creep=False, sensing=False)
    law = _law(modes=modes)
    model = ReducedTimeModel(STATIC, law, ReducedTimeConfig(form=form, effects=effects, control_period=20.0))
    start = torch.zeros(1, 6, dtype=torch.float64)
    u = torch.tensor([[150e3, 0.0, 0.0, 150e3, 0.0, 0.0]], dtype=torch.float64)
    payload = torch.tensor([0.2], dtype=torch.float64)
    with torch.no_grad():
        x0 = model.reset(start, payload)
        xs = STATIC.tip_position_torch(u, payload)
        tip = model.step(u)[1]
    bound = 2.0 * float((x0 - xs).norm()) * math.exp(-0.05 * 2 * math.pi * 1.2 * 20.0)
    assert float((tip - xs).norm()) < bound
    assert float((x0 - xs).norm()) > 0.1  # the step is large: the settling is a real test


def test_tip_form_step_follows_the_analytic_second_order_response():
    # lag and creep off: x_s jumps at t = 0; with equal in/out-of-plane frequencies every axis follows
    # e(t) = e(0) exp(-sigma t) (cos w_d t + sigma / w_d sin w_d t); the exact propagator leaves only round-off
    f, zeta = 1.3, 0.04
    effects = Effects(inertia=True, lag=False, creep=False, sensing=False)
    model = ReducedTimeModel(STATIC, _law(f, f, zeta), ReducedTimeConfig(form="tip", effects=effects))
    start = torch.zeros(1, 6, dtype=torch.float64)
    u = torch.tensor([[0.0, 120e3, 40e3, 60e3, 0.0, 0.0]], dtype=torch.float64)
    payload = torch.tensor([0.1], dtype=torch.float64)
    with torch.no_grad():
        e0 = model.reset(start, payload) - STATIC.tip_position_torch(u, payload)
        xs = STATIC.tip_position_torch(u, payload)
        w = 2 * math.pi * f
        sigma, wd = zeta * w, w * math.sqrt(1 - zeta**2)
        for k in range(1, 21):
            t = 0.1 * k
            expected = xs + e0 * math.exp(-sigma * t) * (math.cos(wd * t) + sigma / wd * math.sin(wd * t))
            tip = model.step(u)[1]
            # observed 4e-16 m (round-off)
            np.testing.assert_allclose(tip.numpy(), expected.numpy(), rtol=0, atol=5e-15)


def test_pressure_form_modes_follow_their_analytic_step_responses():
    # lag and creep off, a bend along the local x axis (chamber 1 of each module): the in-plane direction is x, so
    # each modal coordinate eta = V^-1 q_x follows the second-order step response at the in-plane frequencies
    # (first mode 1.4 Hz, second 3.5 x that), and the out-of-plane coordinates q_y stay at zero
    law = _law(1.2, 1.4, 0.05, modes=2)
    effects = Effects(inertia=True, lag=False, creep=False, sensing=False)
    model = ReducedTimeModel(STATIC, law, ReducedTimeConfig(effects=effects))
    u = torch.tensor([[90e3, 0.0, 0.0, 60e3, 0.0, 0.0]], dtype=torch.float64)
    with torch.no_grad():
        model.reset(torch.zeros(1, 6, dtype=torch.float64), torch.tensor([0.1], dtype=torch.float64))
        v, v_inv = (m.numpy() for m in law.shapes(torch.float64))
        eta_end = v_inv @ np.array([60e3, 40e3])  # bending x of modules 1 and 2 at u: (2/3) 90 kPa, (2/3) 60 kPa
        w1 = 2 * math.pi * 1.4
        omega = np.array([w1, w1 * math.exp(float(law.log_ratio2[0]))])
        zeta = np.array([0.05, 0.5 * omega[1] * math.exp(float(law.damping2[0, 0]))])
        sigma, wd = zeta * omega, omega * np.sqrt(1 - zeta**2)
        for k in range(1, 16):
            model.step(u)
            t = 0.1 * k
            eta = eta_end * (1.0 - np.exp(-sigma * t) * (np.cos(wd * t) + sigma / wd * np.sin(wd * t)))
            pose = model.pose[0].numpy()
            # observed 1e-10 Pa (round-off on ~5e4 Pa)
            np.testing.assert_allclose(pose[[1, 4]], v @ eta, rtol=0, atol=1e-9)
            np.testing.assert_allclose(pose[[2, 5]], 0.0, rtol=0, atol=1e-9)
            np.testing.assert_allclose(pose[[0, 3]], [30e3, 20e3], rtol=0, atol=1e-9)


def test_same_generator_seed_gives_the_same_noisy_measurements():
    rng = np.random.default_rng(5)
    start, payload = _pressures(256, rng), torch.full((256,), 0.1, dtype=torch.float64)
    commands = [_pressures(256, rng) for _ in range(3)]

    def run(seed: int) -> list[torch.Tensor]:
        model = ReducedTimeModel(STATIC, _law())
        with torch.no_grad():
            out = [model.reset(start, payload, torch.Generator().manual_seed(seed))]
            out += [model.step(u)[0] for u in commands]
        return out

    a, b, c = run(7), run(7), run(8)
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    assert not torch.equal(a[-1], c[-1])


def test_sensor_noise_has_the_specified_standard_deviation():
    # at rest the reading is the tip plus noise: the sample std of 4096 x 3 draws is within 3 % of sigma (its
    # relative standard error is 1/sqrt(2 n) = 0.6 %)
    model = ReducedTimeModel(STATIC, _law())
    start = torch.full((4096, 6), 50e3, dtype=torch.float64)
    payload = torch.zeros(4096, dtype=torch.float64)
    with torch.no_grad():
        model.reset(start, payload, torch.Generator().manual_seed(0))
        measured, tip = model.step(start)
    std = float((measured - tip).std())
    assert abs(std / SPEC.sensing.noise - 1.0) < 0.03


def test_runs_in_float32_and_rejects_out_of_bounds_commands():
    model = ReducedTimeModel(STATIC, _law())
    start = torch.zeros(3, 6)
    with torch.no_grad():
        model.reset(start, torch.zeros(3))
        measured, tip = model.step(torch.full((3, 6), 100e3))
    assert measured.dtype == torch.float32 and torch.isfinite(tip).all()
    with pytest.raises(ValueError, match="250 kPa is outside"):
        model.step(torch.full((3, 6), 250e3))


def test_law_regresses_eigenfrequencies_that_are_a_quadratic_in_its_features():
    rng = np.random.default_rng(6)
    p, m = _pressures(64, rng).numpy(), rng.uniform(0.0, 0.3, 64)
    q = p @ bending_matrix(SPEC).numpy().T
    x = features(torch.as_tensor(q), torch.as_tensor(m), 2e5).numpy()
    coef = rng.normal(scale=0.02, size=(x.shape[1], 2))
    coef[0] = np.log([1.2, 1.4])
    law = ModalLaw(2e5)
    rel = law.fit_eigen(q, m, np.exp(x @ coef), ridge=1e-12)
    assert np.abs(rel).max() < 1e-8


def test_artifact_round_trip_and_refusals(tmp_path):
    static_dir = STATIC.save(tmp_path / "static")
    model = ReducedTimeModel(STATIC, _law(1.1, 1.5, 0.03, modes=2))
    model.save(tmp_path / "dyn", static_dir, {"report": {"heldout_max_mm": 1.0}})
    loaded = ReducedTimeModel.load(tmp_path / "dyn", SPEC)
    assert loaded.law.to_dict() == model.law.to_dict() and loaded.metadata["report"] == {"heldout_max_mm": 1.0}
    start, u, payload = torch.zeros(2, 6, dtype=torch.float64), torch.full((2, 6), 80e3), torch.tensor([0.0, 0.2])
    with torch.no_grad():
        outs = []
        for m in (model, loaded):
            m.reset(start, payload.double(), torch.Generator().manual_seed(1))
            outs.append(m.step(u.double()))
    assert torch.equal(outs[0][0], outs[1][0]) and torch.equal(outs[0][1], outs[1][1])
    other = dataclasses.replace(SPEC, tip_mass=0.01)
    with pytest.raises(SoftarmInputError, match="was calibrated for arm"):
        ReducedTimeModel.load(tmp_path / "dyn", other)
    # an edited law is refused (the digest covers it)
    meta_path = tmp_path / "dyn" / "metadata.json"
    meta = json.loads(meta_path.read_text())
    meta["law"]["log_scale"] = [0.1, 0.1]
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(SoftarmInputError, match="digest"):
        ReducedTimeModel.load(tmp_path / "dyn", SPEC)
    # a law written wrong (its digest matches): NaN, another shape, an unknown form; each names its field
    for field, value, expected in (
        ("damping_log_s", [[float("nan")] * 3] * 2, r"\$.law.damping_log_s\[\d\]\[\d\] is wrong \(expected a finite"),
        ("shape", [0.8], r"\$.law.shape is wrong \(expected at least this many items: 2"),
        ("modes", 3, r"\$.law.modes is wrong \(expected <= 2"),
    ):
        meta_path.write_text(json.dumps(with_digest({**meta, "law": {**meta["law"], field: value}})))
        with pytest.raises(DamagedFileError, match=expected):
            ReducedTimeModel.load(tmp_path / "dyn", SPEC)
    meta_path.write_text(json.dumps(with_digest({**meta, "form": "modal"})))
    with pytest.raises(DamagedFileError, match=r"\$.form is wrong \(expected one of 'pressure', 'tip'"):
        ReducedTimeModel.load(tmp_path / "dyn", SPEC)


def test_the_artifact_keeps_its_swing_axes_and_an_older_one_without_them_loads_with_the_bending_axes(tmp_path):
    static_dir = STATIC.save(tmp_path / "static")
    radial = ReducedTimeModel(STATIC, _law(1.1, 1.5, 0.03, modes=2), ReducedTimeConfig(swing_axes="radial"))
    radial.save(tmp_path / "dyn", static_dir)
    assert ReducedTimeModel.load(tmp_path / "dyn", SPEC).config.swing_axes == "radial"
    meta_path = tmp_path / "dyn" / "metadata.json"
    meta = json.loads(meta_path.read_text())
    del meta["swing_axes"]  # as written before artifacts recorded them, with its digest
    meta_path.write_text(json.dumps(with_digest(meta)))
    assert ReducedTimeModel.load(tmp_path / "dyn", SPEC).config.swing_axes == "bending"
    # the two axes differ where the modules bend different ways, and so do the models' steps
    start = torch.zeros(1, 6, dtype=torch.float64)
    u = torch.tensor([[150e3, 0.0, 0.0, 0.0, 150e3, 0.0]], dtype=torch.float64)
    tips = []
    with torch.no_grad():
        for axes in SWING_AXES:
            model = ReducedTimeModel(STATIC, radial.law, ReducedTimeConfig(swing_axes=axes))
            model.reset(start, torch.zeros(1, dtype=torch.float64))
            tips.append(torch.stack([model.step(u)[1] for _ in range(5)]))
    assert not torch.allclose(tips[0], tips[1], atol=1e-4)
    with pytest.raises(SoftarmInputError, match="swing_axes = 'tip'; swing axes are bending, radial"):
        ReducedTimeConfig(swing_axes="tip")


def test_artifact_refuses_a_replaced_static_model(tmp_path):
    static_dir = STATIC.save(tmp_path / "static")
    ReducedTimeModel(STATIC, _law()).save(tmp_path / "dyn", static_dir)
    changed = ReducedModel(SPEC)
    with torch.no_grad():
        changed.physics[0] = 0.1
    changed.save(tmp_path / "static")
    with pytest.raises(SoftarmInputError, match="static artifact"):
        ReducedTimeModel.load(tmp_path / "dyn", SPEC)


@pytest.mark.slow
def test_a_tiny_calibration_runs_end_to_end_and_beats_the_quasi_static_model():
    design = TransientDesign(n=2, duration=0.8, seed=3)
    cfg = ReducedTimeFitConfig(
        train=design,
        holdout=dataclasses.replace(design, n=1, seed=4, payload_levels=(0.1,)),
        eigen_poses=8,
        iterations=3,
    )
    model, report, data = fit_reduced_time(SPEC, STATIC, cfg, executor=SerialExecutor())
    assert set(report.heldout_mae) == {0.1} and report.fe_transients == 3 and report.eigen_poses == 12
    assert data["train"].tips.shape == (9, 2, 3)
    # the nominal static map is ~mm off the FE, but the swing after a step is tens of mm: the modes must help
    assert report.heldout_mae[0.1] < report.quasi_static_mae[0.1]
    assert isinstance(model, ReducedTimeModel) and math.isfinite(report.heldout_max)


def test_a_calibration_folder_moved_or_copied_whole_still_loads(tmp_path):
    first = tmp_path / "lab" / "cal"
    static_dir = STATIC.save(first / "reduced")
    model = ReducedTimeModel(STATIC, _law(1.1, 1.5, 0.03, modes=2))
    model.save(first / "reduced_time", static_dir)
    assert json.loads((first / "reduced_time" / "metadata.json").read_text())["static_artifact"] == "../reduced"
    moved = tmp_path / "colleague" / "calibration"
    moved.parent.mkdir()
    shutil.copytree(first, moved)
    shutil.rmtree(tmp_path / "lab")
    assert ReducedTimeModel.load(moved / "reduced_time", SPEC).law.to_dict() == model.law.to_dict()
    # the static folder renamed: found beside by its digest
    (moved / "reduced").rename(moved / "static_v1")
    assert ReducedTimeModel.load(moved / "reduced_time", SPEC).law.to_dict() == model.law.to_dict()
    # gone: one line naming what is missing
    shutil.rmtree(moved / "static_v1")
    with pytest.raises(SoftarmInputError, match="neither at .* nor in a folder beside it"):
        ReducedTimeModel.load(moved / "reduced_time", SPEC)
