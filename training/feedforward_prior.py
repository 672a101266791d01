"""The model-based priors of residual RL in time, batched in torch: the reduced model's feedforward with preview
(`FeedforwardPrior`) and that plus the filtered integral feedback (`IntegralPrior`); `with_prior` sets a prior and
its tuned settings on an `EnvConfig`.

`FeedforwardPrior` is `controllers.feedforward.Feedforward` on `controllers.inverse.LevelInverse` (with continuation)
for a batch of environments, each with its own payload: at the first decision of an episode the full bounded inverse
(`fidelity_levels.ik.solve_ik` from the start table) of the target `lead` ahead; after that, where that target moved,
the same bounded Gauss-Newton continuation from the last command (the minimum-norm change, `CONTINUATION_STEPS`
steps, each row stopping once within the IK tolerance) and the full bounded solve from there for the rows it leaves
short; where the target did not move, the last command. The evaluation runs the `Feedforward` object itself under
the learned residual (so a residual of zero is exactly the evaluated ff_reduced); this twin exists because training
runs hundreds of environments at once. Both compute in float64.

Training turns the full-solve fallback off (``fallback=False``): on 512 moving-target episodes of the default arm
the continuation leaves 1.3 % of the decisions short of the 1 um tolerance and 0.5 % by more than 0.1 mm, but the
full solve of those few rows costs ~0.4 s per control step, four times the rest of the prior; they keep the
continuation's pressures. With the fallback on (the default) this class decides as `Feedforward` does.
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace
from typing import Protocol

import numpy as np
import torch

from controllers.feedforward import default_lead
from controllers.integral import DEFAULT_DAMPING, PRESSURE_SCALE
from controllers.inverse import CONTINUATION_STEPS, STEP_DAMPING, STEP_SCALE
from controllers.protocol import preview_needed
from fidelity_levels.ik import IKSettings, LastJacobian, StartTable, solve_ik
from fidelity_levels.protocol import TorchLevel
from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError
from training.config import MODEL_BASED_PRIORS, EnvConfig


def lead_targets(preview: torch.Tensor, period: float, lead: float) -> torch.Tensor:
    """The reference `lead` [s] after the current instant, linear between the preview's instants (batched
    `controllers.protocol.lead_target`). `preview`: (B, H + 1, 3) [m]. Shape: (B, 3)."""
    horizon = preview.shape[1] - 1
    x = min(lead / period, float(horizon))
    i = min(int(math.floor(x)), horizon)
    if i >= horizon:
        return preview[:, -1].clone()
    f = x - i
    return (1.0 - f) * preview[:, i] + f * preview[:, i + 1]


class FeedforwardPrior:
    """The reduced model's feedforward with preview for a batch of episodes (see the module docstring).

    Args:
        level: the static reduced model (a `fidelity_levels.protocol.TorchLevel`); used in float64.
        spec: the arm (its bounds; its lags give the default lead).
        period: the control period T [s].
        lead: [s] how far ahead it inverts the reference; None: `controllers.feedforward.default_lead`.
        settings: the IK settings (those of `LevelInverse`'s default).
        fallback: solve the rows the continuation leaves short by the full bounded inverse (as `Feedforward`).
    """

    def __init__(
        self,
        level: TorchLevel,
        spec: ArmSpec,
        period: float,
        lead: float | None = None,
        settings: IKSettings | None = None,
        fallback: bool = True,
    ) -> None:
        self.fallback = fallback
        # a float64 copy: the evaluation's ff_reduced inverts the reduced model in float64 (made outside inference
        # mode, whoever builds it: above 256 rows its Jacobians are autograd passes)
        with torch.inference_mode(False):
            self.level = copy.deepcopy(level).double() if hasattr(level, "double") else level
        self.period = float(period)
        self.lead = default_lead(spec, self.period) if lead is None else float(lead)
        self.preview = preview_needed(self.period, self.lead)  # instants of the reference it reads
        self.settings = settings or IKSettings()
        params = getattr(self.level, "parameters", None)
        first = next(iter(params()), None) if params is not None else None
        self.device = torch.device("cpu") if first is None else first.device
        lower, upper = spec.pressure_bounds
        self.lower = torch.as_tensor(np.asarray(lower), dtype=torch.float64, device=self.device)
        self.upper = torch.as_tensor(np.asarray(upper), dtype=torch.float64, device=self.device)
        with torch.inference_mode(False):
            table = StartTable(self._tip, self.lower, self.upper, self.settings) if self.settings.table_size else None
        self._table = table
        self._last: torch.Tensor | None = None
        self._last_target: torch.Tensor | None = None
        self.short = 0  # rows the continuation left short of the tolerance (a counter; solved again with fallback)
        # asked again for the same batch (the continuation's warm start is where the integral prior linearised
        # last), the same answer without another pass through the model
        self._jacobians = LastJacobian(self.level)

    def fresh(self) -> FeedforwardPrior:
        """A copy for another batch of episodes: the same model and start table, no episode state of its own yet."""
        other = copy.copy(self)
        other._last, other._last_target, other.short = None, None, 0
        other._jacobians = LastJacobian(other.level)
        return other

    def _here(self, x: torch.Tensor) -> torch.Tensor:
        return x.to(device=self.device, dtype=torch.float64)

    def _tip(self, p: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        return self.level.tip_position_torch(p, m).double()

    def _jacobian(self, p: torch.Tensor, m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        tip, jac = self._jacobians(p, m)
        return tip.double(), jac.double()

    def inverse(self, targets: torch.Tensor, payloads: torch.Tensor) -> torch.Tensor:
        """The full bounded inverse of `targets` (B, 3) [m] at `payloads` (B,) [kg] from the start table, as
        `fidelity_levels.ik.level_inverse`: where an episode starts at rest (the evaluation's start "reduced") and
        every episode's first decision. Shape: (B, 6) [Pa], float64."""
        with torch.no_grad():
            t, m = self._here(targets), self._here(payloads)
            return solve_ik(self._tip, t, m, self.lower, self.upper, self.settings, table=self._table).pressures

    def start(
        self, preview: torch.Tensor, payloads: torch.Tensor, measured: torch.Tensor | None = None
    ) -> torch.Tensor:
        """The first decision of every episode: the full inverse of the target `lead` ahead. `preview`: (B, H + 1, 3)
        [m] with H >= `self.preview`; `payloads` (B,) [kg] the stated ones; `measured` unused (a feedforward sees
        nothing). Shape: (B, 6) [Pa], float64."""
        target = lead_targets(self._here(preview), self.period, self.lead)
        self._payloads = self._here(payloads)
        self._last = self.inverse(target, self._payloads)
        self._last_target = target
        return self._last.clone()

    @property
    def payloads(self) -> torch.Tensor:
        """The payloads [kg] it inverts at in this batch of episodes (B,)."""
        return self._payloads

    @torch.no_grad()
    def step(self, preview: torch.Tensor, measured: torch.Tensor | None = None) -> torch.Tensor:
        """The next decision of every episode (see the module docstring); `measured` unused. Shape: (B, 6) [Pa],
        float64."""
        if self._last is None or self._last_target is None:
            raise RuntimeError("call start() before step()")
        target = lead_targets(self._here(preview), self.period, self.lead)
        moved = torch.nonzero((target != self._last_target).any(dim=1)).flatten()
        if moved.numel():
            p, residual = self._continue(target[moved], self._payloads[moved], self._last[moved])
            bad = residual >= self.settings.tolerance
            self.short += int(bad.sum())
            if self.fallback and bad.any():
                rows = torch.nonzero(bad).flatten()
                solved = solve_ik(
                    self._tip,
                    target[moved][rows],
                    self._payloads[moved][rows],
                    self.lower,
                    self.upper,
                    self.settings,
                    initial=p[rows],
                )
                better = solved.residual < residual[rows]
                p[rows[better]] = solved.pressures[better]
            self._last[moved] = p
            self._last_target = target
        return self._last.clone()

    def _continue(
        self, targets: torch.Tensor, payloads: torch.Tensor, initial: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """`LevelInverse.continue_from`, row by row: bounded Gauss-Newton steps from `initial` until each row is
        within the tolerance. Returns (pressures (K, 6) [Pa], residuals (K,) [m])."""
        p = torch.minimum(torch.maximum(initial, self.lower), self.upper)
        residual = torch.full((len(p),), math.inf, dtype=torch.float64, device=self.device)
        active = torch.arange(len(p), device=self.device)
        eye = torch.eye(3, dtype=torch.float64, device=self.device)
        for _ in range(CONTINUATION_STEPS):
            tip, jac = self._jacobian(p[active], payloads[active])
            err = targets[active] - tip
            residual[active] = torch.linalg.vector_norm(err, dim=1)
            going = residual[active] >= self.settings.tolerance
            active, err, jac = active[going], err[going], jac[going]
            if active.numel() == 0:
                return p, residual
            js = jac * STEP_SCALE
            jjt = js @ js.transpose(1, 2) + STEP_DAMPING**2 * eye
            step = (js.transpose(1, 2) @ torch.linalg.solve(jjt, err[..., None]))[..., 0] * STEP_SCALE
            p[active] = torch.minimum(torch.maximum(p[active] + step, self.lower), self.upper)
        tip = self._tip(p[active], payloads[active])
        residual[active] = torch.linalg.vector_norm(targets[active] - tip, dim=1)
        return p, residual


class IntegralPrior:
    """`controllers.integral.FeedforwardIntegral` for a batch of episodes: the feedforward (`FeedforwardPrior`) plus
    an integrator on the measured error averaged over the last M periods (full windows only), through the damped
    least-squares inverse of the reduced model's Jacobian at the feedforward's command, with anti-windup at the
    pressure bounds.

    Args:
        feedforward: the feedforward it corrects.
        gain: k_i [1/s] (`softarm tune`).
        filter_length: M [control periods] (`softarm tune`).
        damping: lambda [m] of the damped least squares on J per `controllers.integral.PRESSURE_SCALE`.
    """

    def __init__(
        self, feedforward: FeedforwardPrior, gain: float, filter_length: int, damping: float = DEFAULT_DAMPING
    ) -> None:
        self.feedforward = feedforward
        self.gain, self.filter_length, self.damping = float(gain), int(filter_length), float(damping)
        self.period, self.lead, self.preview = feedforward.period, feedforward.lead, feedforward.preview
        self.device = feedforward.device
        self._errors: torch.Tensor | None = None
        self._count = 0
        self._delta: torch.Tensor | None = None

    def fresh(self) -> IntegralPrior:
        """A copy for another batch of episodes (see `FeedforwardPrior.fresh`)."""
        return IntegralPrior(self.feedforward.fresh(), self.gain, self.filter_length, self.damping)

    @property
    def short(self) -> int:
        """The feedforward's continuation rows left short of the tolerance (a counter)."""
        return self.feedforward.short

    def inverse(self, targets: torch.Tensor, payloads: torch.Tensor) -> torch.Tensor:
        """Where an episode starts at rest: the feedforward's full inverse (see `FeedforwardPrior.inverse`)."""
        return self.feedforward.inverse(targets, payloads)

    def start(
        self, preview: torch.Tensor, payloads: torch.Tensor, measured: torch.Tensor | None = None
    ) -> torch.Tensor:
        """The first decision of every episode (`measured` (B, 3) [m] the sensor's tips). Shape: (B, 6) [Pa]."""
        u_ff = self.feedforward.start(preview, payloads)
        self._errors = torch.zeros(len(u_ff), self.filter_length, 3, dtype=torch.float64, device=self.device)
        self._count = 0
        self._delta = torch.zeros_like(u_ff)
        return self._correct(u_ff, preview, measured)

    @torch.no_grad()
    def step(self, preview: torch.Tensor, measured: torch.Tensor | None = None) -> torch.Tensor:
        """The next decision of every episode (`measured` (B, 3) [m]). Shape: (B, 6) [Pa], float64."""
        return self._correct(self.feedforward.step(preview), preview, measured)

    def _correct(self, u_ff: torch.Tensor, preview: torch.Tensor, measured: torch.Tensor | None) -> torch.Tensor:
        if measured is None or self._errors is None or self._delta is None:
            raise ValueError("the integral prior needs the measured tips at every decision (start() first)")
        ff = self.feedforward
        error = ff._here(preview[:, 0]) - ff._here(measured)  # the current target minus the measured tip
        self._errors = torch.cat([self._errors[:, 1:], error[:, None]], 1)
        self._count += 1
        if self._count >= self.filter_length and self.gain > 0.0:
            _, jac = ff._jacobian(u_ff, ff.payloads)
            js = jac * PRESSURE_SCALE
            eye = torch.eye(3, dtype=torch.float64, device=self.device)
            pinv = js.transpose(1, 2) @ torch.linalg.inv(js @ js.transpose(1, 2) + self.damping**2 * eye)
            ebar = self._errors.mean(dim=1)
            self._delta = self._delta + self.gain * self.period * (pinv @ ebar[..., None])[..., 0] * PRESSURE_SCALE
        u = torch.minimum(torch.maximum(u_ff + self._delta, ff.lower), ff.upper)
        self._delta = u - u_ff  # anti-windup
        return u


class PriorTuning(Protocol):
    """What a model-based prior takes from the tuning at the loop's rate (`controllers.tuning.RateTuning`)."""

    @property
    def lead(self) -> float:
        """[s] the feedforward's lead."""
        ...

    @property
    def integral_gain(self) -> float:
        """[1/s] the integral gain k_i."""
        ...

    @property
    def filter_length(self) -> int:
        """[control periods] the moving-average length M."""
        ...


def with_prior(env: EnvConfig, prior: str, rate: PriorTuning | None = None) -> EnvConfig:
    """`env` with `prior`, and for a model-based prior its settings from the tuning at the loop's rate `rate`: the
    lead, and for ``ff_integral`` its integral gain and filter length (`env` in time already, for those priors).

    Raises:
        SoftarmInputError: ``ff_integral`` without a tuning (and whatever `EnvConfig` refuses).
    """
    if prior not in MODEL_BASED_PRIORS or rate is None:
        if prior == "ff_integral":
            raise SoftarmInputError("prior 'ff_integral' needs its gain and filter length from softarm tune")
        return replace(env, prior=prior)  # type: ignore[arg-type]  # checked by EnvConfig
    integral = prior == "ff_integral"
    return replace(
        env,
        prior=prior,  # type: ignore[arg-type]
        prior_lead=float(rate.lead),
        prior_gain=float(rate.integral_gain) if integral else None,
        prior_filter_length=int(rate.filter_length) if integral else 1,
    )


ModelBasedPrior = FeedforwardPrior | IntegralPrior
"""A batched model-based prior in time."""


__all__ = ["FeedforwardPrior", "IntegralPrior", "ModelBasedPrior", "PriorTuning", "lead_targets", "with_prior"]
