"""The reaching MDP in time: one step holds the command for one control period on a plant in time.

The plant is a batch of arms in time (`fidelity_levels.reduced_time.ReducedTimeModel`: inertia, valve + tube lag,
creep and a sampled, late, noisy tip sensor). At each control instant the policy sees `ReachMDP.observe` of the
*measured* tip and of the pressures it *commanded*; its action changes the command by at most one action scale per
chamber (the static MDP's action law), and the plant holds that command for one control period. The reward is on
the *true* tip (a simulator may use what a lab cannot measure to teach; the policy never sees it).

`TimeEpisodes` is one batch of episodes on one clock (the plant's batch shares its clock, so every environment of a
batch starts and ends its episode together): `SoftArmTimeVecEnv` (rsl-rl) and `SoftArmReachEnv` in time
(gymnasium, a batch of one) run it, and `time_rollout` scores a policy with it. Options of `EnvConfig`:
``observation="extended"`` (previous action, measured tip motion, time in episode), ``moving_target`` and
``randomisation`` (per environment and episode: actuation time constant, creep moduli, sensor noise, and a true
payload that differs from the observed one).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from softarm_fem.errors import SoftarmInputError
from training.config import EnvConfig
from training.evaluation import PolicyFn, RolloutResult
from training.mdp import ACTION_DIM, ReachMDP, TaskPool, Tasks, TimeObservation, TorchPrior, torch_plant
from training.reward import REWARD_TERMS

if TYPE_CHECKING:  # the levels are imported by whoever builds one
    from fidelity_levels.protocol import TimePlant
    from fidelity_levels.reduced_time import ReducedTimeModel
    from softarm_fem.spec import ArmSpec
    from training.feedforward_prior import ModelBasedPrior

PERIOD_TOLERANCE = 1e-9
"""Relative difference [-] under which two control periods are the same."""


def check_period(cfg: EnvConfig, plant: TimePlant[Any]) -> None:
    """Refuse a plant in time whose control period is not the MDP's."""
    period = float(plant.control_period)
    if cfg.control_period is None or abs(period - cfg.control_period) > PERIOD_TOLERANCE * period:
        have = "none (the static MDP)" if cfg.control_period is None else f"{cfg.control_period:g} s"
        raise SoftarmInputError(
            f"the plant in time steps every {period:g} s ({1 / period:g} Hz), the MDP's control_period is {have}: "
            "they must be the same"
        )


def time_mdp(
    plant: ReducedTimeModel,
    cfg: EnvConfig,
    spec: ArmSpec,
    prior: TorchPrior | None,
    device: torch.device | str,
    dtype: torch.dtype | None,
) -> ReachMDP:
    """The MDP in time on `plant`: its forward map (tasks, moving targets) is the plant's static map; prior
    ``ff_reduced`` is the feedforward of that same static map (`training.feedforward_prior.FeedforwardPrior`),
    ``ff_integral`` that plus its integral feedback (`training.feedforward_prior.IntegralPrior`)."""
    check_period(cfg, plant)
    feedforward: ModelBasedPrior | None = None
    if cfg.residual_prior:
        from training.feedforward_prior import FeedforwardPrior, IntegralPrior

        # without the full-solve fallback: see `FeedforwardPrior` for its cost and the decisions it changes
        feedforward = FeedforwardPrior(plant.static, spec, float(plant.control_period), cfg.prior_lead, fallback=False)
        if cfg.prior == "ff_integral":
            assert cfg.prior_gain is not None  # EnvConfig refuses ff_integral without it
            feedforward = IntegralPrior(feedforward, cfg.prior_gain, cfg.prior_filter_length)
    return ReachMDP(spec, cfg, torch_plant(plant.static), prior, device, dtype, feedforward)


class TimeEpisodes:
    """One batch of episodes of the MDP in time, on one plant and one clock (no automatic reset).

    Args:
        plant: A batch of arms in time: ``reset(pressures, payload, generator, variation) -> measured``,
            ``step(commands) -> (measured, true)``, ``control_period`` [s], ``static`` (its static map).
        mdp: The MDP (see `time_mdp`).
        randomise: Apply ``mdp.cfg.randomisation`` (training); False: the nominal arm (evaluation).
    """

    def __init__(self, plant: ReducedTimeModel, mdp: ReachMDP, randomise: bool = True) -> None:
        self.plant = plant
        self.mdp = mdp
        self.cfg = mdp.cfg
        self.randomisation = self.cfg.randomisation if randomise else None
        self.steps = 0
        # the model-based prior's episode state is this batch's own (a held-out rollout runs beside training's)
        self.feedforward = ff = None if mdp.feedforward is None else mdp.feedforward.fresh()
        # instants of the reference ahead that the observation and the prior read
        self.horizon = self.cfg.reference_horizon(ff.preview if ff else 0)

    def _timed(self, timing: TimeObservation) -> TimeObservation:
        """`timing` with the preview and the prior's command of this instant."""
        return dataclasses.replace(timing, preview=self.preview, prior_command=self.prior_command)

    @torch.no_grad()  # the plant may have trainable parameters (the static map's residual network)
    def start(self, tasks: Tasks, generator: torch.Generator, sensor: torch.Generator) -> None:
        """Every arm at rest at its task's start pressures; `generator` draws the randomisation, `sensor` the noise."""
        mdp = self.mdp
        self.tasks = tasks.to(mdp.device, mdp.dtype)
        self.payloads = self.tasks.payloads  # what the policy is told [kg]
        self.true_payloads = self.payloads  # what the arm carries [kg]
        kwargs: dict[str, Any] = {}
        r = self.randomisation
        if r is not None:
            from fidelity_levels.reduced_time import RowVariation

            n = len(self.tasks)

            def uniform(lo_hi: tuple[float, float]) -> torch.Tensor:
                u = torch.rand(n, generator=generator, device=generator.device, dtype=mdp.dtype).to(mdp.device)
                return lo_hi[0] + u * (lo_hi[1] - lo_hi[0])

            kwargs["variation"] = RowVariation(
                time_constant=uniform(r.time_constant), creep_scale=uniform(r.creep_scale), noise=uniform(r.noise)
            )
            error = uniform((-r.payload_error, r.payload_error))
            self.true_payloads = torch.clamp(self.payloads + error, min=0.0)
        self.pressures = self.tasks.start_pressures
        self.measured = self.plant.reset(self.pressures, self.true_payloads, generator=sensor, **kwargs).to(mdp.dtype)
        self.tip = self.plant.tip.to(mdp.dtype)
        self.preview = mdp.preview_at(self.tasks, 0, self.horizon, self.true_payloads)
        self.targets = self.preview[:, 0]
        self.prior_command = None
        if self.feedforward is not None:  # the prior's first decision, at the payload the policy is told
            self.prior_command = self.feedforward.start(self.preview, self.payloads, self.measured)
            self.prior_command = self.prior_command.to(mdp.device, mdp.dtype)
        self.timing = self._timed(TimeObservation.start(self.measured))
        self.error = torch.linalg.vector_norm(self.targets - self.tip, dim=-1)
        self.start_error = self.error
        self.steps = 0

    def observe(self) -> torch.Tensor:
        """The observations now (batch, ``cfg.obs_dim``) float32: measured tip, commanded pressures."""
        return self.mdp.observe(self.measured, self.targets, self.payloads, self.pressures, self.timing)

    @torch.no_grad()
    def step(self, actions: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor], torch.Tensor, torch.Tensor]:
        """One control period: (rewards (batch,), reward terms, action_clipped (batch, 6), pressure_clipped)."""
        mdp = self.mdp
        # the action changes the command held now, or (model-based prior) is a residual on the prior's command
        base = self.pressures if self.prior_command is None else self.prior_command
        pressures, applied, action_clipped, pressure_clipped = mdp.apply_action(base, actions)
        measured, tip = self.plant.step(pressures)
        measured, tip = measured.to(mdp.dtype), tip.to(mdp.dtype)
        self.steps += 1
        if self.tasks.target_path is not None:  # the reference moves on: one new instant at the preview's end
            end = min((self.steps + self.horizon) / self.cfg.episode_length, 1.0)
            last = mdp.targets_at(self.tasks, end, self.true_payloads)
            self.preview = torch.cat([self.preview[:, 1:], last.unsqueeze(1)], 1)
        self.targets = self.preview[:, 0]
        if self.feedforward is not None:
            self.prior_command = self.feedforward.step(self.preview, measured).to(mdp.device, mdp.dtype)
        rewards, terms = mdp.reward(tip, self.targets, self.error, applied)
        timing = TimeObservation.after(applied, measured, self.measured, self.steps, self.cfg.episode_length)
        self.timing = self._timed(timing)
        self.pressures, self.measured, self.tip = pressures, measured, tip
        self.error = torch.linalg.vector_norm(self.targets - tip, dim=-1)
        return rewards, terms, action_clipped, pressure_clipped


@torch.inference_mode()
def time_rollout(
    policy: PolicyFn, plant: ReducedTimeModel, mdp: ReachMDP, tasks: Tasks, steps: int | None = None, seed: int = 0
) -> RolloutResult:
    """One deterministic episode per task on the nominal `plant` in time (a batch of len(tasks) arms).

    Args:
        policy: Deterministic policy on the MDP's observations.
        plant: A batch of arms in time (see `TimeEpisodes`); it is reset here.
        mdp: The MDP in time (see `time_mdp`).
        tasks: Targets (and paths), payloads and start pressures.
        steps: Control steps; default the episode length.
        seed: Seed of the sensor noise.

    Returns:
        The true-tip errors at the start and after every control period.
    """
    steps = mdp.cfg.episode_length if steps is None else int(steps)
    episodes = TimeEpisodes(plant, mdp, randomise=False)
    sensor = torch.Generator(device=mdp.device).manual_seed(int(seed))
    episodes.start(tasks, sensor, sensor)
    errors = [episodes.error]
    clipped = 0
    for _ in range(steps):
        *_, pressure_clipped = episodes.step(policy(episodes.observe()))
        clipped += int(pressure_clipped.sum())
        errors.append(episodes.error)
    frac = clipped / max(steps * episodes.pressures.numel(), 1)
    return RolloutResult(torch.stack(errors), episodes.tip, episodes.pressures, frac)


class SoftArmTimeVecEnv(VecEnv):
    """The batched reaching MDP in time, for rsl-rl (the contract of `training.vec_env.SoftArmVecEnv`).

    Every environment of the batch shares the plant's clock, so all episodes start and end together, every
    ``cfg.episode_length`` steps (rsl-rl's random initial episode lengths do not apply: the batch's step count
    is the clock). Episodes end only by that limit (``dones == time_outs``).

    Args:
        level: The plant in time (`fidelity_levels.reduced_time.ReducedTimeModel`); its control period must be
            ``cfg.control_period``. A second, un-reset copy of it scores held-out rollouts.
        cfg: The MDP in time.
        spec: The arm; default ``level.spec``.
        prior: IK prior for ``cfg.prior == "ik"``; default the PCC IK of the arm.
        device: Torch device of every buffer and of the level.
        dtype: Floating dtype of the physical state; default ``cfg.state_dtype``.
        seed: Seeds this environment's random generators (tasks, randomisation, sensor noise).
    """

    def __init__(
        self,
        level: ReducedTimeModel,
        cfg: EnvConfig,
        *,
        spec: ArmSpec | None = None,
        prior: TorchPrior | None = None,
        device: torch.device | str = "cpu",
        dtype: torch.dtype | None = None,
        seed: int = 0,
    ) -> None:
        self.device = torch.device(device)
        self.level = level.to(self.device)
        self.spec = level.spec if spec is None else spec
        self.cfg = cfg
        self.mdp = time_mdp(self.level, cfg, self.spec, prior, self.device, dtype)
        self.eval_level = self.level.with_effects(self.level.effects)
        self.num_envs = cfg.num_envs
        self.num_actions = ACTION_DIM
        self.max_episode_length = cfg.episode_length
        self.generator = torch.Generator(device=self.device).manual_seed(int(seed))
        self.sensor_generator = torch.Generator(device=self.device).manual_seed(int(seed) + 1)
        self.episode_length_buf = torch.zeros(cfg.num_envs, dtype=torch.long, device=self.device)
        self.num_chamber_steps = 0
        self.num_action_clipped = torch.zeros((), dtype=torch.long, device=self.device)
        self.num_pressure_clipped = torch.zeros((), dtype=torch.long, device=self.device)
        self.pool = TaskPool(self.mdp, self.generator)
        self.episodes = TimeEpisodes(self.level, self.mdp)
        self._steps = 0
        self.reset()

    # ------------------------------------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """The random generators, the task pool and the counters (tensors and ints only). A resumed run starts new
        episodes from them: the plant's state inside an episode is not saved, so a resume continues the run's random
        streams exactly but not the episodes that were under way."""
        state: dict = {
            "generator": self.generator.get_state(),
            "sensor_generator": self.sensor_generator.get_state(),
            "num_chamber_steps": self.num_chamber_steps,
            "steps": self._steps,
            "num_action_clipped": self.num_action_clipped.clone(),
            "num_pressure_clipped": self.num_pressure_clipped.clone(),
        }
        state.update({f"pool_{k}": v for k, v in self.pool.state_dict().items()})
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore a `state_dict` of an environment with the same config; starts new episodes."""
        self.generator.set_state(state["generator"].cpu())
        self.sensor_generator.set_state(state["sensor_generator"].cpu())
        self.num_chamber_steps = int(state["num_chamber_steps"])
        self._steps = int(state["steps"])
        self.num_action_clipped = state["num_action_clipped"].to(self.device)
        self.num_pressure_clipped = state["num_pressure_clipped"].to(self.device)
        self.pool.load_state_dict({k[5:]: v for k, v in state.items() if k.startswith("pool_")})
        self.reset()

    # ------------------------------------------------------------------------------------------------ VecEnv
    def reset(self) -> TensorDict:
        """New episodes in every environment (fresh tasks, the arms at rest); returns the observations."""
        self.episodes.start(self.pool.draw(self.num_envs, self.generator), self.generator, self.sensor_generator)
        self.episode_length_buf.zero_()
        return self.get_observations()

    def reset_to(self, tasks: Tasks) -> TensorDict:
        """Start every environment on the given tasks (``num_envs`` of them); returns the observations."""
        if len(tasks) != self.num_envs:
            raise ValueError(f"reset_to got {len(tasks)} tasks for {self.num_envs} environments")
        self.episodes.start(tasks, self.generator, self.sensor_generator)
        self.episode_length_buf.zero_()
        return self.get_observations()

    def get_observations(self) -> TensorDict:
        """Current observations ``{"policy": (num_envs, cfg.obs_dim)}`` float32; never resets anything."""
        return TensorDict({"policy": self.episodes.observe()}, batch_size=[self.num_envs], device=self.device)

    @property
    def targets(self) -> torch.Tensor:
        """The current targets [m]. Shape: (num_envs, 3)."""
        return self.episodes.targets

    @property
    def tip(self) -> torch.Tensor:
        """The true tips [m]. Shape: (num_envs, 3)."""
        return self.episodes.tip

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """One control period in every environment (see `training.vec_env.SoftArmVecEnv.step`)."""
        if actions.shape != (self.num_envs, self.num_actions):
            raise ValueError(
                f"actions must have shape ({self.num_envs}, {self.num_actions}), got {tuple(actions.shape)}"
            )
        ep = self.episodes
        rewards, terms, action_clipped, pressure_clipped = ep.step(actions.to(self.device))
        self.num_chamber_steps += action_clipped.numel()
        self.num_action_clipped += action_clipped.sum()
        self.num_pressure_clipped += pressure_clipped.sum()
        log: dict[str, torch.Tensor | float] = {f"/reward/{k}": terms[k].mean() for k in REWARD_TERMS}
        log["/error/mean_mm"] = ep.error.mean() * 1e3
        log["/clip/action_fraction"] = action_clipped.float().mean()
        log["/clip/pressure_fraction"] = pressure_clipped.float().mean()
        done = ep.steps >= self.cfg.episode_length
        time_outs = torch.full((self.num_envs,), done, dtype=torch.bool, device=self.device)
        if done:
            log["/episode/final_error_mm"] = ep.error * 1e3
            log["/episode/start_error_mm"] = ep.start_error * 1e3
            log["/episode/within_5mm"] = (ep.error < 5e-3).float()
            self.reset()
        self.episode_length_buf.fill_(ep.steps)
        self._steps += 1
        if self._steps % self.cfg.task_pool_refresh_interval == 0:
            self.pool.refresh(self.generator)
        extras = {"time_outs": time_outs, "log": log}
        return self.get_observations(), rewards.to(torch.float32), time_outs.long(), extras

    # ------------------------------------------------------------------------------------------------ evaluation
    def rollout(self, policy: PolicyFn, tasks: Tasks, steps: int | None = None) -> RolloutResult:
        """One deterministic episode per task on a nominal copy of the plant (the training episodes go on)."""
        return time_rollout(policy, self.eval_level, self.mdp, tasks, steps)

    def clipping_fractions(self) -> dict[str, float]:
        """Fractions of all chamber-steps so far whose action left [-1, 1] or whose pressure hit a bound."""
        n = max(self.num_chamber_steps, 1)
        return {"action": float(self.num_action_clipped) / n, "pressure": float(self.num_pressure_clipped) / n}


__all__ = ["PERIOD_TOLERANCE", "SoftArmTimeVecEnv", "TimeEpisodes", "check_period", "time_mdp", "time_rollout"]
