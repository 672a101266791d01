"""The tuning procedure of the model-based controllers in time, on the dynamic reduced model only.

Per control rate, at every tuning pose (each trajectory's tuning points at each payload, the arm at rest at the
reduced model's IK there):

1. **Linearise** the dynamic reduced model about the pose (`controllers.linear_model.identify_linear_arm`: ERA on its
   own step responses in chamber coordinates, the static reduced model's Jacobian as the output map).
2. **Lead** of the feedforwards: the arm's lags, T / 2 + dead time + actuation time constant
   (`controllers.feedforward.default_lead`), from the arm description.
3. **Filter** of the integral controller: a moving average over one period of the lowest first bending mode of the
   model's modal law over the poses (`controllers.margins.filter_length_for`).
4. **Integral gain**: k_max, the gain at which the closed loop of that controller on the linearised model first goes
   unstable (`controllers.margins.integral_gain_limit`, the sensor latency included), the smallest over the poses;
   k_i = k_max / gain_margin (2: 6 dB). The same for the Jacobian loop (no filter, the PCC Jacobian's inverse): its
   largest stable fraction of a full step, divided by the same margin.
5. **MPC horizon**: at least one period of the lowest first mode and at least 1 s.

Nothing here runs the FE.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controllers.feedforward import default_lead
from controllers.integral import DEFAULT_DAMPING, scaled_dls_inverse
from controllers.inverse import LevelInverse
from controllers.linear_model import first_mode, identify_linear_arm
from controllers.margins import filter_length_for, integral_gain_limit, margins_at
from controllers.tuning import RateTuning, Tuning
from fidelity_levels.reduced_time import read_metadata
from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError
from validation.paper import PAYLOADS_KG
from validation.studies.evaluation.in_time.models import pcc_model, reduced_time_model
from validation.trajectories import resolve_trajectories

MIN_HORIZON = 1.0  # [s] the MPC horizon's floor


@dataclass(frozen=True)
class TuneConfig:
    """What `tune_controllers` linearises at."""

    trajectories: tuple[str, ...] = ("circle", "viviani")
    points: int = 2  # [-] tuning points per trajectory (uniformly spaced)
    payloads: tuple[float, ...] = PAYLOADS_KG  # [kg]
    control_hz: tuple[float, ...] | None = None  # [Hz] None: the arm's rate and half of it
    gain_margin: float = 2.0  # [-] design gain margin on k_max (> 1)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gain_margin) and self.gain_margin > 1.0):
            raise SoftarmInputError(f"gain margin {self.gain_margin!r} [-] must be a finite number > 1")
        if isinstance(self.points, bool) or not isinstance(self.points, int) or not 1 <= self.points <= 50:
            raise SoftarmInputError(f"tuning points {self.points!r} must be an integer in [1, 50]")
        for hz in self.control_hz or ():
            if not (math.isfinite(hz) and 0.0 < hz <= 100.0):
                raise SoftarmInputError(f"control rate {hz!r} Hz is outside (0, 100] Hz")


def tune_controllers(
    spec: ArmSpec,
    reduced_time: str,
    config: TuneConfig = TuneConfig(),
    progress: Callable[[int, int], None] | None = None,
) -> Tuning:
    """Tune the model-based controllers on the dynamic reduced model in folder `reduced_time`.

    Args:
        spec: the arm.
        reduced_time: the dynamic reduced-model artifact folder (its static model is the one it records).
        config: poses, payloads, rates and the design margin.
        progress: called with (poses done, poses in all).

    Raises:
        SoftarmInputError: a bad setting, or a pose at which the loop is unstable at any gain.
    """
    rates = config.control_hz or (1.0 / spec.control.period, 0.5 / spec.control.period)
    targets = np.concatenate([r.points for r in resolve_trajectories(config.trajectories, config.points).values()])
    poses = [(t, m) for m in config.payloads for t in targets]
    done, total = 0, len(poses) * len(rates)
    out = []
    for hz in rates:
        period = 1.0 / hz
        model = reduced_time_model(reduced_time, spec, period)
        inverse = LevelInverse(model.static)
        pcc = LevelInverse(pcc_model(spec))
        starts = [(inverse.solve(t[None], m)[0], m) for t, m in poses]
        f1 = min(float(first_mode(model, u0, m)[0].min()) / (2.0 * math.pi) for u0, m in starts)
        m_len = filter_length_for(f1, period)
        latency = _latency(spec, period)
        k_int, k_jac, phase = math.inf, math.inf, math.inf
        limits = []
        for u0, m in starts:
            linear = identify_linear_arm(model, u0, m)
            pinv = scaled_dls_inverse(inverse.jacobian(u0[None], m)[1][0], DEFAULT_DAMPING)
            pinv_pcc = scaled_dls_inverse(pcc.jacobian(u0[None], m)[1][0], DEFAULT_DAMPING)
            limits.append((linear, pinv))
            k_int = min(k_int, integral_gain_limit(linear, pinv, m_len, latency=latency).k_max)
            k_jac = min(k_jac, integral_gain_limit(linear, pinv_pcc, 1, latency=latency).k_max)
            done += 1
            if progress:
                progress(done, total)
        if not (math.isfinite(k_int) and math.isfinite(k_jac)):
            raise SoftarmInputError(
                "the tuning found no finite stability limit: the linearised loop is stable at any gain"
            )
        gain = k_int / config.gain_margin
        for linear, pinv in limits:
            phase = min(phase, margins_at(linear, pinv, m_len, gain, latency=latency, k_max=k_int).phase_margin)
        out.append(
            RateTuning(
                control_hz=float(hz),
                lead=default_lead(spec, period),
                first_mode_hz=f1,
                filter_length=m_len,
                integral_gain_limit=k_int,
                integral_gain=gain,
                jacobian_gain_limit=k_jac * period,
                jacobian_gain=k_jac * period / config.gain_margin,
                gain_margin=config.gain_margin,
                phase_margin_deg=phase,
                mpc_horizon=max(MIN_HORIZON, 1.0 / f1),
            )
        )
    digest = str(read_metadata(reduced_time).get("metadata_sha256", ""))
    procedure = (
        "tuned on the dynamic reduced model only: lead = T/2 + dead time + time constant (arm description); "
        "moving average over one period of the lowest first mode of the modal law; integral and Jacobian-loop gains "
        f"= the smallest closed-loop stability limit on ERA linearisations at {len(poses)} poses, divided by a gain "
        f"margin of {config.gain_margin:g}; MPC horizon = max(1 s, one period of that mode)"
    )
    return Tuning(tuple(out), str(reduced_time), digest, len(poses), procedure)


def _latency(spec: ArmSpec, period: float) -> float:
    """The sensor latency [s] the margins model (at most one period)."""
    return min(float(spec.sensing.latency), period)


__all__ = ["MIN_HORIZON", "TuneConfig", "tune_controllers"]
