"""`softarm tune` on a dynamic reduced model built in code: each setting is the number it says it came from (the lead
from the arm's lags, the filter from the first mode, the gains from the closed-loop stability limit of the
linearised model divided by the margin), the integral gain is stable on that model and its double is not, and the
tuning file round-trips and refuses another arm or an edited copy."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import torch

from controllers.feedforward import default_lead
from controllers.integral import DEFAULT_DAMPING, scaled_dls_inverse
from controllers.inverse import LevelInverse
from controllers.linear_model import first_mode, identify_linear_arm
from controllers.margins import closed_loop_matrix, filter_length_for, spectral_radius
from controllers.tuning import Tuning
from fidelity_levels.reduced import ReducedModel
from fidelity_levels.reduced_time import ModalLaw, ReducedTimeModel
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import default_arm
from validation.studies.tuning import TuneConfig, tune_controllers
from validation.trajectories import resolve_trajectories

SPEC = default_arm()
PERIOD = 0.1  # [s]
CONFIG = TuneConfig(trajectories=("circle",), points=1, payloads=(0.1,), control_hz=(1.0 / PERIOD,))


def _law() -> ModalLaw:
    law = ModalLaw(float(SPEC.pressure_bounds[1].max()), modes=2)
    with torch.no_grad():  # first mode 1.2 / 1.4 Hz, damping ratio 0.03
        law.eig[:, 0] = torch.tensor([math.log(1.2), math.log(1.4)], dtype=torch.float64)
        taus = [2 * 0.03 / (2 * math.pi * 1.4), 2 * 0.03 / (2 * math.pi * 1.2)]
        law.damping[:, 0] = torch.log(torch.tensor(taus, dtype=torch.float64))
    return law


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tune")
    static = ReducedModel(SPEC)
    static.save(folder / "reduced")
    ReducedTimeModel(static, _law()).save(folder / "reduced_time", folder / "reduced")
    return folder, tune_controllers(SPEC, str(folder / "reduced_time"), CONFIG)


def test_every_setting_is_the_number_it_came_from(tuned):
    folder, tuning = tuned
    (rate,) = tuning.rates
    assert rate.lead == default_lead(SPEC, PERIOD)
    model = ReducedTimeModel.load(folder / "reduced_time", SPEC)
    model = ReducedTimeModel(model.static.double(), model.law.double(), dataclasses.replace(model.config))
    target = resolve_trajectories(("circle",), 1)["circle"].points[0]
    u0 = LevelInverse(model.static).solve(target[None], 0.1)[0]
    f1 = float(first_mode(model, u0, 0.1)[0].min()) / (2 * math.pi)
    assert rate.first_mode_hz == pytest.approx(f1, rel=1e-9)
    assert rate.filter_length == filter_length_for(f1, PERIOD)
    assert rate.integral_gain == pytest.approx(rate.integral_gain_limit / CONFIG.gain_margin, rel=1e-12)
    assert rate.jacobian_gain == pytest.approx(rate.jacobian_gain_limit / CONFIG.gain_margin, rel=1e-12)
    assert rate.mpc_horizon == pytest.approx(max(1.0, 1.0 / f1))
    assert 0.0 < rate.phase_margin_deg < 180.0 and tuning.poses == 1
    # the gain is stable on the linearised model and twice the limit is not
    linear = identify_linear_arm(model, u0, 0.1)
    pinv = scaled_dls_inverse(LevelInverse(model.static).jacobian(u0[None], 0.1)[1][0], DEFAULT_DAMPING)
    latency = min(SPEC.sensing.latency, PERIOD)

    def rho(k: float) -> float:
        return spectral_radius(closed_loop_matrix(linear, pinv, rate.filter_length, k, latency=latency))

    assert rho(rate.integral_gain) < 1.0 <= rho(2.0 * rate.integral_gain_limit)


def test_the_tuning_file_round_trips_and_refuses_another_arm_or_an_edit(tuned, tmp_path):
    _, tuning = tuned
    path = tuning.save(tmp_path / "tuning.json", SPEC)
    assert Tuning.load(path, SPEC) == tuning
    other = dataclasses.replace(SPEC, name="other arm")
    with pytest.raises(SoftarmInputError, match="tuned for arm"):
        Tuning.load(path, other)
    data = json.loads(path.read_text())
    data["rates"][0]["integral_gain"] *= 10.0
    path.write_text(json.dumps(data))
    with pytest.raises(SoftarmInputError, match="does not match its recorded digest"):
        Tuning.load(path, SPEC)
    # written wrong (the digest matches): a negative lead, a missing rate field, no rates; each names its field
    from softarm_fem.errors import DamagedFileError
    from softarm_fem.provenance import with_digest

    first = json.loads(tuning.save(tmp_path / "fresh.json", SPEC).read_text())["rates"][0]
    lacking = {k: v for k, v in first.items() if k != "mpc_horizon"}
    for rates, expected in (
        ([{**first, "lead": -0.1}], r"\$.rates\[0\].lead is wrong \(expected >= 0.0; it holds -0.1\)"),
        ([lacking], r"\$.rates\[0\].mpc_horizon is missing"),
        ([], r"\$.rates is wrong \(expected at least this many items: 1"),
    ):
        path.write_text(json.dumps(with_digest({**data, "rates": rates})))
        with pytest.raises(DamagedFileError, match=expected):
            Tuning.load(path, SPEC)
    with pytest.raises(SoftarmInputError, match="no tuning at 7 Hz"):
        tuning.at(7.0)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"gain_margin": 1.0}, "gain margin 1.0"),
        ({"points": 0}, "tuning points 0"),
        ({"control_hz": (0.0,)}, "control rate 0.0 Hz"),
    ],
)
def test_bad_tuning_settings_are_refused(change, message):
    with pytest.raises(SoftarmInputError, match=message):
        TuneConfig(**change)


def test_the_tuning_needs_a_dynamic_model(tmp_path):
    with pytest.raises(SoftarmInputError):
        tune_controllers(SPEC, str(tmp_path / "nowhere"), CONFIG)
    assert np.isfinite(default_lead(SPEC, PERIOD))
