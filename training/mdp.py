"""The reaching MDP (paper section 4.1) as pure tensor functions over any fidelity level.

State (13), normalised: tip position / arm rest length (3), (target - tip) / error scale (3), payload / payload
scale (1), the six chamber pressures mapped from their bounds to [-1, 1] (6). The MDP in time (``control_period``
set; `training.time_env`) may extend it (``observation="extended"``, 23) with the previous applied action (6), the
measured tip's displacement over the last control period / error scale (3) and the fraction of the episode gone
(1), or (``observation="preview"``) with the previous action, the displacement, the reference over the next
``preview_steps`` control instants minus the current target / error scale (3 each) and, with a model-based prior,
that prior's command mapped to [-1, 1] (6); and it may move the target: a task then carries a pressure path, and the
target at episode fraction s is the plant's tip at the pressures s of the way along it (past the episode's end it
holds). Action (6) in [-1, 1]: a pressure change of ``action * action_scale`` per chamber, the result clipped to
the pressure bounds; with a model-based prior (``ff_reduced``) the action is a residual on that prior's command
instead (command = prior + action * action_scale, clipped). An episode starts from the PCC inverse-kinematics
pressures for its target (prior ``ik``, RRL), from the reduced model's inverse (prior ``ff_reduced``) or from a
random in-bound guess (prior ``none``, RL), and targets are the tips of random in-bound pressures through the
plant, so every target is reachable on the level being trained on.

`ReachMDP` holds only constants derived from the arm and the config; the environments (`SoftArmVecEnv`,
`SoftArmReachEnv`) and evaluation on other levels (`training.evaluation`) hold the state and call it, so all of
them run exactly the same MDP.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
import torch

from training.config import EnvConfig
from training.reward import reaching_reward

if TYPE_CHECKING:
    from softarm_fem.spec import ArmSpec
    from training.feedforward_prior import ModelBasedPrior

OBS_DIM = 13
"""Observation size of the paper's set: tip (3), target - tip (3), payload (1), pressures (6)."""
ACTION_DIM = 6
"""Action size: one pressure change per chamber (segment 1 chambers 1..3, segment 2 chambers 1..3)."""

TorchPlant = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""``plant(pressures (B, 6) [Pa], payload (B,) [kg]) -> tip (B, 3) [m]`` on tensors."""
TorchPrior = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""``prior(targets (B, 3) [m], payload (B,) [kg]) -> pressures (B, 6) [Pa]`` on tensors."""


@runtime_checkable
class TorchTipMap(Protocol):
    """A static tip map in torch: the part of a `fidelity_levels.protocol.TorchLevel` that `torch_plant` calls."""

    def tip_position_torch(self, pressures: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
        """Tip positions (B, 3) [m] for pressures (B, 6) [Pa] and payload (B,) [kg]."""
        ...


@runtime_checkable
class TipMap(Protocol):
    """A static tip map in numpy: the part of a `fidelity_levels.protocol.FidelityLevel` that `torch_plant` calls."""

    def tip_position(self, pressures: np.ndarray, payload: np.ndarray) -> np.ndarray:
        """Tip positions (B, 3) [m] for pressures (B, 6) [Pa] and payload (B,) [kg]."""
        ...


def torch_plant(level: TorchTipMap | TipMap) -> TorchPlant:
    """A tensor forward map for any fidelity level.

    Torch levels (`fidelity_levels.protocol.TorchLevel`: ``pcc``, ``reduced``) are used directly and stay on the
    input's device; numpy-only levels (``fem``) are called through numpy on the CPU and the result is moved back
    to the input's device and dtype.

    Args:
        level: A fidelity level, or any object with ``tip_position_torch`` or ``tip_position``.

    Returns:
        ``plant(pressures (B, 6) [Pa], payload (B,) [kg]) -> tip (B, 3) [m]``.
    """
    if isinstance(level, TorchTipMap):

        def torch_level_plant(pressures: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
            # Environments never differentiate through the plant; a level with trainable parameters (the reduced
            # model's residual MLP) would otherwise build an autograd graph on every step.
            with torch.no_grad():
                return level.tip_position_torch(pressures, payload)

        return torch_level_plant

    def plant(pressures: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
        tip = level.tip_position(pressures.detach().cpu().double().numpy(), payload.detach().cpu().double().numpy())
        return torch.as_tensor(np.asarray(tip), dtype=pressures.dtype, device=pressures.device)

    return plant


def pcc_prior(spec: ArmSpec) -> TorchPrior:
    """The RRL prior: batched, bounded PCC inverse kinematics (`fidelity_levels.PCCModel.inverse_torch`).

    The PCC model ignores the payload, which is exactly the model error the residual policy learns to correct.
    Failed IK solves (targets outside the PCC workspace) still return their bounded best pressures, which is
    what a controller would start from.
    """
    from fidelity_levels import PCCModel

    pcc = PCCModel(spec)

    def prior(targets: torch.Tensor, payload: torch.Tensor) -> torch.Tensor:
        # the PCC IK's Jacobian is analytic (no autograd graph), so it also runs inside rsl-rl's inference-mode rollout
        with torch.no_grad():
            p = pcc.inverse_torch(targets, payload).pressures
        return p.to(dtype=targets.dtype, device=targets.device)

    return prior


@dataclass(frozen=True)
class Tasks:
    """A batch of reaching tasks: where to go, with what load, and where each episode starts.

    Attributes:
        targets: Target tip positions at the episode start [m]. Shape: (batch, 3).
        payloads: Tip payloads [kg]. Shape: (batch,).
        start_pressures: Chamber pressures at the start of the episode [Pa]. Shape: (batch, 6).
        target_path: For a moving target: the pressures whose plant tips are the targets at the episode's start and
            end (the target in between: the tip of the pressures that far along the straight line) [Pa]. Shape:
            (batch, 2, 6). None: a fixed target.
    """

    targets: torch.Tensor
    payloads: torch.Tensor
    start_pressures: torch.Tensor
    target_path: torch.Tensor | None = None

    def __len__(self) -> int:
        return int(self.targets.shape[0])

    def subset(self, idx: torch.Tensor) -> Tasks:
        """The tasks at `idx`."""
        path = None if self.target_path is None else self.target_path[idx]
        return Tasks(self.targets[idx], self.payloads[idx], self.start_pressures[idx], path)

    def to(self, device: torch.device | str, dtype: torch.dtype) -> Tasks:
        """These tasks on `device` in `dtype`."""
        path = None if self.target_path is None else self.target_path.to(device, dtype)
        targets, payloads, start = (t.to(device, dtype) for t in (self.targets, self.payloads, self.start_pressures))
        return Tasks(targets, payloads, start, path)


@dataclass(frozen=True)
class TimeObservation:
    """What the observations in time add (`EnvConfig.observation` ``"extended"`` or ``"preview"``).

    Attributes:
        previous_action: The last applied (clipped) action, zero at the episode start [-]. Shape: (batch, 6).
        displacement: Measured tip now minus the measured tip one control period ago, zero at the start [m].
            Shape: (batch, 3).
        elapsed: Control steps taken / episode length [-]. Shape: (batch,).
        preview: The reference at this and the next ``preview_steps`` control instants [m] (``"preview"``).
            Shape: (batch, H + 1, 3).
        prior_command: The model-based prior's command for this instant [Pa] (``"preview"`` with prior
            ``ff_reduced``). Shape: (batch, 6).
    """

    previous_action: torch.Tensor
    displacement: torch.Tensor
    elapsed: torch.Tensor
    preview: torch.Tensor | None = None  # the reference at this and the next instants [m] (batch, H + 1, 3)
    prior_command: torch.Tensor | None = None  # the model-based prior's command for this instant [Pa] (batch, 6)

    @classmethod
    def start(cls, tip: torch.Tensor) -> TimeObservation:
        """At the episode start: no previous action, no motion, no time gone."""
        zeros = torch.zeros(tip.shape[0], dtype=tip.dtype, device=tip.device)
        return cls(tip.new_zeros((tip.shape[0], ACTION_DIM)), torch.zeros_like(tip), zeros)

    @classmethod
    def after(
        cls, applied: torch.Tensor, tip: torch.Tensor, previous_tip: torch.Tensor, steps: int, episode_length: int
    ) -> TimeObservation:
        """After `steps` control steps: the action applied last, the measured tip's motion over the last period
        (`tip` - `previous_tip`) and the fraction of the episode gone, at most 1 (an evaluation may run longer than
        the training episode)."""
        elapsed = torch.full((tip.shape[0],), min(steps / episode_length, 1.0), dtype=tip.dtype, device=tip.device)
        return cls(applied, tip - previous_tip, elapsed)


class ReachMDP:
    """Constants and pure functions of the reaching MDP for one arm and one `EnvConfig`.

    Args:
        spec: The arm (`softarm_fem.ArmSpec`): pressure bounds [Pa] and rest length [m].
        cfg: The MDP config (never modified).
        plant: The forward map episodes run on (see `torch_plant`).
        prior: The episode start for ``cfg.prior`` ``"ik"`` (defaults to `pcc_prior(spec)`) and ``"ff_reduced"``
            (defaults to the full inverse of `feedforward`). Unused for ``"none"``.
        device: Torch device of every tensor this MDP makes.
        dtype: Floating dtype of the physical state (pressures, tips, targets) and rewards; observations are
            always float32 (what the policy networks take).
        feedforward: The model-based prior of ``cfg.prior`` ``"ff_reduced"`` or ``"ff_integral"``
            (`training.feedforward_prior`; `training.time_env.TimeEpisodes` runs a fresh copy per batch of episodes).
    """

    def __init__(
        self,
        spec: ArmSpec,
        cfg: EnvConfig,
        plant: TorchPlant,
        prior: TorchPrior | None = None,
        device: torch.device | str = "cpu",
        dtype: torch.dtype | None = None,
        feedforward: ModelBasedPrior | None = None,
    ) -> None:
        dtype = getattr(torch, cfg.state_dtype) if dtype is None else dtype
        self.spec = spec
        self.cfg = cfg
        self.plant = plant
        self.device = torch.device(device)
        self.dtype = dtype
        lower, upper = spec.pressure_bounds
        self.lower = torch.as_tensor(np.asarray(lower), dtype=dtype, device=self.device)  # [Pa] (6,)
        self.upper = torch.as_tensor(np.asarray(upper), dtype=dtype, device=self.device)  # [Pa] (6,)
        self.tip_scale = float(spec.rest_length)  # [m]
        if cfg.prior == "ik" and prior is None:
            prior = pcc_prior(spec)
        self.feedforward = feedforward
        if cfg.residual_prior and prior is None and feedforward is not None:
            prior = feedforward.inverse
        self.prior = prior

    # ------------------------------------------------------------------------------------------------ state
    def observe(
        self,
        tip: torch.Tensor,
        targets: torch.Tensor,
        payloads: torch.Tensor,
        pressures: torch.Tensor,
        timing: TimeObservation | None = None,
    ) -> torch.Tensor:
        """The normalised state.

        Args:
            tip: Tip positions (measured, in time) [m]. Shape: (batch, 3).
            targets: Targets [m]. Shape: (batch, 3).
            payloads: Payloads [kg]. Shape: (batch,).
            pressures: Chamber pressures (commanded, in time) [Pa]. Shape: (batch, 6).
            timing: The values in time; needed for ``observation`` ``"extended"`` and ``"preview"`` (with its
                preview, and with a model-based prior its command), else ignored.

        Returns:
            Observations. Shape: (batch, ``cfg.obs_dim``), float32.

        Raises:
            ValueError: an observation in time without the values it needs.
        """
        parts = [
            tip / self.tip_scale,
            (targets - tip) / self.cfg.error_scale,
            (payloads / self.cfg.payload_scale).unsqueeze(-1),
            self.normalised_pressures(pressures),
        ]
        if self.cfg.observation == "extended":
            if timing is None:
                raise ValueError("the extended observation needs the previous action, tip motion and time (timing)")
            parts += [
                timing.previous_action.to(tip.dtype),
                timing.displacement.to(tip.dtype) / self.cfg.error_scale,
                timing.elapsed.to(tip.dtype).unsqueeze(-1),
            ]
        elif self.cfg.observation == "preview":
            parts += self._preview_parts(tip, targets, timing)
        return torch.cat(parts, dim=-1).to(torch.float32)

    def normalised_pressures(self, pressures: torch.Tensor) -> torch.Tensor:
        """Pressures [Pa] mapped from their bounds to [-1, 1] (0 for a chamber with no range). Shape: as given."""
        span = self.upper - self.lower
        return torch.where(span > 0, 2.0 * (pressures - self.lower) / span.clamp_min(1e-12) - 1.0, 0.0)

    def _preview_parts(
        self, tip: torch.Tensor, targets: torch.Tensor, timing: TimeObservation | None
    ) -> list[torch.Tensor]:
        h = self.cfg.preview_steps
        if timing is None or timing.preview is None or timing.preview.shape[1] < h + 1:
            raise ValueError(f"the preview observation needs the reference at the next {h} control instants (timing)")
        ahead = (timing.preview[:, 1 : h + 1].to(tip.dtype) - targets.unsqueeze(1)) / self.cfg.error_scale
        parts = [
            timing.previous_action.to(tip.dtype),
            timing.displacement.to(tip.dtype) / self.cfg.error_scale,
            ahead.reshape(tip.shape[0], 3 * h),
        ]
        if self.cfg.residual_prior:
            if timing.prior_command is None:
                raise ValueError(f"the preview observation with prior {self.cfg.prior!r} needs its command (timing)")
            parts.append(self.normalised_pressures(timing.prior_command.to(tip.dtype)))
        return parts

    def preview_at(self, tasks: Tasks, steps: int, horizon: int, payloads: torch.Tensor | None = None) -> torch.Tensor:
        """The targets at control instants ``steps .. steps + horizon`` of the episode [m], held at the episode's end
        (`targets_at` of each). Shape: (batch, horizon + 1, 3)."""
        length = self.cfg.episode_length
        rows = [self.targets_at(tasks, min((steps + j) / length, 1.0), payloads) for j in range(horizon + 1)]
        return torch.stack(rows, 1)

    def targets_at(self, tasks: Tasks, fraction: float, payloads: torch.Tensor | None = None) -> torch.Tensor:
        """The tasks' targets [m] (batch, 3) at `fraction` (0..1) of the episode (fixed targets: as they are).

        Args:
            tasks: The tasks.
            fraction: Control steps taken / episode length.
            payloads: The payloads the path is solved at [kg] (batch,); default the tasks' own (in a randomised
                MDP the true ones, so that every target is reachable by the arm that is really there).
        """
        if tasks.target_path is None:
            return tasks.targets
        m = tasks.payloads if payloads is None else payloads
        p = torch.lerp(tasks.target_path[:, 0], tasks.target_path[:, 1], float(fraction))
        return self.plant(p, m).to(self.dtype)

    def apply_action(
        self, pressures: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """One control step: clip the action to [-1, 1], add it as a pressure change, clip to the bounds.

        Args:
            pressures: Current pressures [Pa]. Shape: (batch, 6).
            actions: Raw policy actions (a Gaussian sample may leave [-1, 1]). Shape: (batch, 6).

        Returns:
            ``(new_pressures [Pa] (batch, 6), applied actions (batch, 6), action_clipped (batch, 6) bool,
            pressure_clipped (batch, 6) bool)``; the masks say where clipping changed a value, for logging.
        """
        actions = actions.to(self.dtype)
        applied = actions.clamp(-1.0, 1.0)
        action_clipped = applied != actions
        raw = pressures + applied * self.cfg.action_scale
        new = torch.minimum(torch.maximum(raw, self.lower), self.upper)
        return new, applied, action_clipped, new != raw

    def reward(
        self, tip: torch.Tensor, targets: torch.Tensor, prev_error: torch.Tensor, applied_actions: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """`training.reward.reaching_reward` with this MDP's reward config."""
        return reaching_reward(tip, targets, prev_error, applied_actions, self.cfg.reward)

    # ------------------------------------------------------------------------------------------------ tasks
    def random_pressures(self, n: int, generator: torch.Generator) -> torch.Tensor:
        """Uniform random in-bound pressures [Pa]. Shape: (n, 6)."""
        u = torch.rand((n, 6), generator=generator, device=generator.device, dtype=self.dtype).to(self.device)
        return self.lower + u * (self.upper - self.lower)

    def random_payloads(self, n: int, generator: torch.Generator) -> torch.Tensor:
        """Payloads [kg] uniform in ``cfg.payload_range``. Shape: (n,)."""
        lo, hi = self.cfg.payload_range
        u = torch.rand((n,), generator=generator, device=generator.device, dtype=self.dtype).to(self.device)
        return lo + u * (hi - lo)

    def start_pressures(
        self, targets: torch.Tensor, payloads: torch.Tensor, generator: torch.Generator
    ) -> torch.Tensor:
        """Episode start pressures [Pa] for the configured prior. Shape: (batch, 6)."""
        if self.cfg.prior != "none":
            if self.prior is None:
                raise ValueError(f"prior {self.cfg.prior!r} has no start here: give the MDP its prior or feedforward")
            p0 = self.prior(targets, payloads).to(self.dtype)
            return torch.minimum(torch.maximum(p0, self.lower), self.upper)
        return self.random_pressures(int(targets.shape[0]), generator)

    def sample_tasks(self, n: int, generator: torch.Generator, payloads: torch.Tensor | None = None) -> Tasks:
        """Reachable tasks: targets are plant tips of random in-bound pressures at the episode's payload.

        Args:
            n: Number of tasks.
            generator: Random source; draws are made on its device and moved to this MDP's device, so a CPU
                generator gives the same tasks on every device.
            payloads: Payloads [kg], shape (n,); sampled from ``cfg.payload_range`` when omitted.
        """
        m = self.random_payloads(n, generator) if payloads is None else payloads.to(self.device, self.dtype)
        p0 = self.random_pressures(n, generator)
        path = torch.stack([p0, self.random_pressures(n, generator)], 1) if self.cfg.moving_target else None
        targets = self.plant(p0, m).to(self.dtype)
        start = self.start_pressures(targets, m, generator)
        return Tasks(targets=targets, payloads=m, start_pressures=start, target_path=path)

    def tasks_for(
        self, targets: torch.Tensor, payloads: torch.Tensor, generator: torch.Generator | None = None
    ) -> Tasks:
        """Tasks for given targets (e.g. trajectory points), starting from this MDP's prior.

        Args:
            targets: Targets [m]. Shape: (batch, 3).
            payloads: Payloads [kg]. Shape: (batch,).
            generator: Random source for prior ``none`` (random starts); a CPU generator seeded 0 if omitted.
        """
        if generator is None:
            generator = torch.Generator(device="cpu")
            generator.manual_seed(0)
        targets = torch.as_tensor(targets, dtype=self.dtype, device=self.device)
        payloads = torch.as_tensor(payloads, dtype=self.dtype, device=self.device)
        return Tasks(
            targets=targets, payloads=payloads, start_pressures=self.start_pressures(targets, payloads, generator)
        )


class TaskPool:
    """Ready reachable tasks for resets: solving IK costs a roughly fixed ~0.1 s per batched call, far too much to pay
    at every step for the few environments that reset, so ``cfg.task_pool_size`` tasks are kept, of which
    ``cfg.task_pool_refresh`` are replaced (cyclically) every time `refresh` is called. Random starts (prior
    ``none``) are drawn fresh at every draw. ``task_pool_size == 0``: every draw solves fresh tasks.

    Args:
        mdp: The MDP whose tasks these are.
        generator: The random source of the first tasks.
    """

    def __init__(self, mdp: ReachMDP, generator: torch.Generator) -> None:
        self.mdp = mdp
        size = mdp.cfg.task_pool_size
        self.tasks: Tasks | None = mdp.sample_tasks(size, generator) if size > 0 else None
        self.cursor = 0

    def draw(self, n: int, generator: torch.Generator) -> Tasks:
        """`n` tasks: from the pool (start pressures re-drawn for prior ``none``), or freshly solved."""
        if self.tasks is None:
            return self.mdp.sample_tasks(n, generator)
        idx = torch.randint(len(self.tasks), (n,), generator=generator, device=generator.device).to(self.mdp.device)
        tasks = self.tasks.subset(idx)
        if self.mdp.cfg.prior == "none":
            tasks = dataclasses.replace(tasks, start_pressures=self.mdp.random_pressures(n, generator))
        return tasks

    def refresh(self, generator: torch.Generator) -> None:
        """Replace the next ``task_pool_refresh`` pool entries (cyclically) by fresh tasks."""
        k = self.mdp.cfg.task_pool_refresh
        if self.tasks is None or k == 0:
            return
        size = len(self.tasks)
        idx = (self.cursor + torch.arange(k, device=self.mdp.device)) % size
        fresh = self.mdp.sample_tasks(k, generator)
        for name in ("targets", "payloads", "start_pressures", "target_path"):
            old = getattr(self.tasks, name)
            if old is not None:
                old[idx] = getattr(fresh, name)
        self.cursor = (self.cursor + k) % size

    def state_dict(self) -> dict[str, Any]:
        """The pool's tensors and cursor (tensors and ints only)."""
        state: dict[str, Any] = {"cursor": self.cursor}
        if self.tasks is not None:
            names = ("targets", "payloads", "start_pressures", "target_path")
            state["pool"] = {k: getattr(self.tasks, k).clone() for k in names if getattr(self.tasks, k) is not None}
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a `state_dict` of a pool of the same config."""
        self.cursor = int(state["cursor"])
        if "pool" in state:
            pool = state["pool"]
            tasks = Tasks(pool["targets"], pool["payloads"], pool["start_pressures"], pool.get("target_path"))
            self.tasks = tasks.to(self.mdp.device, self.mdp.dtype)
