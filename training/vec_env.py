"""`SoftArmVecEnv`: the batched reaching MDP as an rsl-rl (rsl-rl-lib 5.5.x) `VecEnv`.

Thousands of independent episodes step at once on the CPU or a GPU over any torch fidelity level (``pcc``,
``reduced``). The contract followed (checked against rsl-rl-lib 5.5.1's source):

- `get_observations` returns ``TensorDict({"policy": obs (num_envs, 13)})`` and never resets;
- `step(actions (num_envs, 6))` returns ``(obs, rewards (num_envs,), dones (num_envs,), extras)``; episodes that
  end are reset inside `step` and their returned observation is the first of the next episode;
- episodes end only by their time limit, counted in ``episode_length_buf`` (which
  ``OnPolicyRunner.learn(init_at_random_ep_len=True)`` randomises), so ``dones == extras["time_outs"]`` and PPO
  bootstraps every end;
- ``extras["log"]`` holds the reward terms and diagnostics, every key starting with ``"/"``.

Tasks (target, payload, IK start pressures) come from a `training.mdp.TaskPool`, refreshed every
``cfg.task_pool_refresh_interval`` steps. The MDP in time (a control period, a plant with inertia, lag, creep and
a sensor) is `training.time_env.SoftArmTimeVecEnv`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from softarm_fem.errors import SoftarmInputError
from training.config import EnvConfig
from training.evaluation import PolicyFn, RolloutResult, rollout
from training.mdp import ACTION_DIM, ReachMDP, TaskPool, Tasks, TorchPrior, torch_plant
from training.reward import REWARD_TERMS

if TYPE_CHECKING:  # the levels are imported by whoever builds one
    from fidelity_levels.protocol import FidelityLevel
    from softarm_fem.spec import ArmSpec


def _move_level(level: FidelityLevel, device: torch.device) -> FidelityLevel:
    """`level.to(device)` where the level supports it (it may return itself or a copy)."""
    if hasattr(level, "to"):
        moved = level.to(device)
        return level if moved is None else moved
    return level


class SoftArmVecEnv(VecEnv):
    """Batched reaching environment for rsl-rl.

    Args:
        level: A torch fidelity level (`fidelity_levels.protocol.TorchLevel`); numpy-only levels work through
            `training.mdp.torch_plant` but are slow.
        cfg: The MDP config; ``cfg.num_envs`` environments are simulated.
        spec: The arm; defaults to ``level.spec``.
        prior: IK prior for ``cfg.prior == "ik"``; defaults to the PCC IK of ``spec``.
        device: Torch device for every buffer and for the level.
        dtype: Floating dtype of the physical state (pressures, tips) and of the level's inputs; default
            ``cfg.state_dtype``. Observations and rewards are float32 whatever it is.
        seed: Seeds this environment's own random generator (task sampling, random starts).
    """

    def __init__(
        self,
        level: FidelityLevel,
        cfg: EnvConfig,
        *,
        spec: ArmSpec | None = None,
        prior: TorchPrior | None = None,
        device: torch.device | str = "cpu",
        dtype: torch.dtype | None = None,
        seed: int = 0,
    ) -> None:
        if cfg.in_time:
            raise SoftarmInputError(
                f"EnvConfig.control_period = {cfg.control_period:g} s is the MDP in time: use "
                "training.time_env.SoftArmTimeVecEnv on a level in time (reduced_time)"
            )
        self.device = torch.device(device)
        self.level = _move_level(level, self.device)
        self.spec = level.spec if spec is None else spec
        self.cfg = cfg
        self.mdp = ReachMDP(self.spec, cfg, torch_plant(self.level), prior, self.device, dtype)
        self.num_envs = cfg.num_envs
        self.num_actions = ACTION_DIM
        self.max_episode_length = cfg.episode_length
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(int(seed))

        n, dt = self.num_envs, self.mdp.dtype
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=self.device)
        self.targets = torch.zeros((n, 3), dtype=dt, device=self.device)  # [m]
        self.payloads = torch.zeros(n, dtype=dt, device=self.device)  # [kg]
        self.pressures = torch.zeros((n, 6), dtype=dt, device=self.device)  # [Pa]
        self.tip = torch.zeros((n, 3), dtype=dt, device=self.device)  # [m]
        self.error = torch.zeros(n, dtype=dt, device=self.device)  # [m] |target - tip|
        self.start_error = torch.zeros(n, dtype=dt, device=self.device)  # [m] error at the episode start
        # Cumulative clipping counts (chamber-steps), so clipping is never hidden: see `clipping_fractions`.
        self.num_chamber_steps = 0
        self.num_action_clipped = torch.zeros((), dtype=torch.long, device=self.device)
        self.num_pressure_clipped = torch.zeros((), dtype=torch.long, device=self.device)
        self.pool = TaskPool(self.mdp, self.generator)
        self._steps = 0
        self.reset()

    # ------------------------------------------------------------------------------------------------ state
    _STATE_TENSORS = ("episode_length_buf", "targets", "payloads", "pressures", "tip", "error", "start_error")
    _STATE_COUNTERS = ("num_chamber_steps", "_steps")

    def state_dict(self) -> dict:
        """Everything that decides the environments' future: the random generator, the episode buffers, the task
        pool and the counters (tensors and ints only, for a `weights_only` checkpoint). With the global random
        states, restoring it lets an interrupted training run continue exactly as if it had not stopped."""
        state: dict = {name: getattr(self, name).clone() for name in self._STATE_TENSORS}
        state.update({name: int(getattr(self, name)) for name in self._STATE_COUNTERS})
        state["num_action_clipped"] = self.num_action_clipped.clone()
        state["num_pressure_clipped"] = self.num_pressure_clipped.clone()
        state["generator"] = self.generator.get_state()
        pool = self.pool.state_dict()
        state["_pool_cursor"] = pool.pop("cursor")
        state.update(pool)
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore a `state_dict` of an environment built with the same config."""
        for name in self._STATE_TENSORS:
            current = getattr(self, name)
            if tuple(state[name].shape) != tuple(current.shape):
                raise ValueError(
                    f"environment state {name} has shape {tuple(state[name].shape)}, this environment "
                    f"{tuple(current.shape)}: saved with another config"
                )
            setattr(self, name, state[name].to(current.device, current.dtype))
        for name in self._STATE_COUNTERS:
            setattr(self, name, int(state[name]))
        self.num_action_clipped = state["num_action_clipped"].to(self.device)
        self.num_pressure_clipped = state["num_pressure_clipped"].to(self.device)
        self.generator.set_state(state["generator"].cpu())  # a generator's state is a CPU byte tensor on any device
        self.pool.load_state_dict(
            {"cursor": state["_pool_cursor"], **({"pool": state["pool"]} if "pool" in state else {})}
        )

    # ------------------------------------------------------------------------------------------------ resets
    def reset(self) -> TensorDict:
        """Start a new episode in every environment (fresh tasks); returns the observations."""
        self._start(torch.arange(self.num_envs, device=self.device), self.pool.draw(self.num_envs, self.generator))
        self.episode_length_buf.zero_()
        return self.get_observations()

    def reset_to(self, tasks: Tasks) -> TensorDict:
        """Start every environment on the given tasks (evaluation, tests); returns the observations.

        Args:
            tasks: Exactly ``num_envs`` tasks, on any device.
        """
        if len(tasks) != self.num_envs:
            raise ValueError(f"reset_to got {len(tasks)} tasks for {self.num_envs} environments")
        tasks = tasks.to(self.device, self.mdp.dtype)
        self._start(torch.arange(self.num_envs, device=self.device), tasks)
        self.episode_length_buf.zero_()
        return self.get_observations()

    def _start(self, ids: torch.Tensor, tasks: Tasks) -> None:
        self.targets[ids] = tasks.targets
        self.payloads[ids] = tasks.payloads
        self.pressures[ids] = tasks.start_pressures
        tip = self.mdp.plant(tasks.start_pressures, tasks.payloads).to(self.mdp.dtype)
        self.tip[ids] = tip
        err = torch.linalg.vector_norm(tasks.targets - tip, dim=-1)
        self.error[ids] = err
        self.start_error[ids] = err
        self.episode_length_buf[ids] = 0

    # ------------------------------------------------------------------------------------------------ VecEnv
    def get_observations(self) -> TensorDict:
        """Current observations ``{"policy": (num_envs, 13)}`` float32; never resets anything."""
        obs = self.mdp.observe(self.tip, self.targets, self.payloads, self.pressures)
        return TensorDict({"policy": obs}, batch_size=[self.num_envs], device=self.device)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Apply one pressure change per chamber in every environment.

        Args:
            actions: Normalised pressure changes (clipped to [-1, 1] here). Shape: (num_envs, 6).

        Returns:
            observations ``{"policy": (num_envs, 13)}``, rewards (num_envs,) float, dones (num_envs,) long, and
            extras with ``"time_outs"`` (num_envs,) bool and ``"log"`` (keys starting with ``"/"``).
        """
        if actions.shape != (self.num_envs, self.num_actions):
            raise ValueError(
                f"actions must have shape ({self.num_envs}, {self.num_actions}), got {tuple(actions.shape)}"
            )
        actions = actions.to(self.device)
        pressures, applied, action_clipped, pressure_clipped = self.mdp.apply_action(self.pressures, actions)
        tip = self.mdp.plant(pressures, self.payloads).to(self.mdp.dtype)
        rewards, terms = self.mdp.reward(tip, self.targets, self.error, applied)
        self.pressures = pressures
        self.tip = tip
        self.error = torch.linalg.vector_norm(self.targets - tip, dim=-1)
        self.episode_length_buf += 1

        self.num_chamber_steps += action_clipped.numel()
        self.num_action_clipped += action_clipped.sum()
        self.num_pressure_clipped += pressure_clipped.sum()
        log: dict[str, torch.Tensor | float] = {f"/reward/{k}": terms[k].mean() for k in REWARD_TERMS}
        log["/error/mean_mm"] = self.error.mean() * 1e3
        log["/clip/action_fraction"] = action_clipped.float().mean()
        log["/clip/pressure_fraction"] = pressure_clipped.float().mean()

        time_outs = self.episode_length_buf >= self.max_episode_length
        ids = time_outs.nonzero(as_tuple=False).squeeze(-1)
        if ids.numel() > 0:
            final = self.error[ids]
            log["/episode/final_error_mm"] = final * 1e3
            log["/episode/start_error_mm"] = self.start_error[ids] * 1e3
            log["/episode/within_5mm"] = (final < 5e-3).float()
            self._start(ids, self.pool.draw(int(ids.numel()), self.generator))
        self._steps += 1
        if self._steps % self.cfg.task_pool_refresh_interval == 0:
            self.pool.refresh(self.generator)

        extras = {"time_outs": time_outs, "log": log}
        return self.get_observations(), rewards.to(torch.float32), time_outs.long(), extras

    def rollout(self, policy: PolicyFn, tasks: Tasks, steps: int | None = None) -> RolloutResult:
        """One deterministic episode per task on this environment's level (`training.evaluation.rollout`), without
        touching the training episodes."""
        return rollout(policy, self.mdp, tasks, steps)

    # ------------------------------------------------------------------------------------------------ stats
    def clipping_fractions(self) -> dict[str, float]:
        """Fractions of all chamber-steps so far whose action left [-1, 1] or whose pressure hit a bound."""
        n = max(self.num_chamber_steps, 1)
        return {
            "action": float(self.num_action_clipped) / n,
            "pressure": float(self.num_pressure_clipped) / n,
        }
