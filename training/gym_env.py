"""`SoftArmReachEnv`: the reaching MDP as a single gymnasium environment, over any fidelity level (``fem`` too).

Registered as ``softarm/SoftArmReach-v0`` (see `training.__init__`), so other libraries (Stable-Baselines3, ...)
can ``gymnasium.make`` it. It runs exactly the MDP of `SoftArmVecEnv` (`training.mdp.ReachMDP`), one episode at a
time: ``terminated`` is always False (reaching has no terminal state) and ``truncated`` is True after
``cfg.episode_length`` steps. On a level in time (``reduced_time``, with ``cfg.control_period`` its period) it runs
the MDP in time of `training.time_env` on a batch of one arm.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from fidelity_levels.protocol import FidelityLevel, TimePlant
from fidelity_levels.registry import make_level
from softarm_fem.errors import SoftarmInputError
from training.config import EnvConfig
from training.mdp import ACTION_DIM, ReachMDP, Tasks, TorchPrior, torch_plant
from training.time_env import TimeEpisodes, time_mdp

if TYPE_CHECKING:
    from fidelity_levels.reduced_time import ReducedTimeModel
    from softarm_fem.spec import ArmSpec


class SoftArmReachEnv(gym.Env):
    """Move the tip of a soft arm to a reachable target by changing chamber pressures.

    Observation (``cfg.obs_dim``,) float32 (13, or 23 extended) and action (6,) float32 in [-1, 1] as in
    `training.mdp`. The reward is
    `training.reward.reaching_reward`; ``info`` carries the tip error [m], the reward terms and whether a pressure
    hit its bound.

    Args:
        level: A fidelity level object (static, or ``reduced_time`` with ``cfg.control_period`` its period), or its
            name (see `make_level`).
        cfg: The MDP config (``num_envs`` is ignored: this is one environment).
        spec: The arm (kept as ``self.arm``); defaults to ``level.spec``, or to the default arm for a level name.
        prior: IK prior override; defaults to PCC IK for ``cfg.prior == "ik"``.
        artifact: The calibrated model's artifact for ``level="reduced"`` or ``level="reduced_time"``.
        render_mode: Unused (no rendering); accepted for the gymnasium API.

    Raises:
        SoftarmInputError: the MDP in time on a level other than ``reduced_time``, or the static MDP on a level in
            time.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        level: FidelityLevel | ReducedTimeModel | str = "pcc",
        cfg: EnvConfig | None = None,
        spec: ArmSpec | None = None,
        prior: TorchPrior | None = None,
        artifact: str | Path | None = None,
        render_mode: str | None = None,
    ) -> None:
        super().__init__()
        from fidelity_levels.reduced_time import ReducedTimeModel

        built: FidelityLevel | TimePlant[Any]
        if isinstance(level, str):
            from softarm_fem.spec import default_arm

            built = make_level(level, default_arm() if spec is None else spec, artifact)
        else:
            built = level
        self.level = built
        # Not `self.spec`: gymnasium reserves that name for the registration's EnvSpec.
        self.arm = built.spec if spec is None else spec
        self.cfg = EnvConfig() if cfg is None else cfg
        self.render_mode = render_mode
        self._episodes: TimeEpisodes | None = None
        if self.cfg.in_time:
            if not isinstance(built, ReducedTimeModel):
                raise SoftarmInputError(
                    f"EnvConfig.control_period = {self.cfg.control_period:g} s is the MDP in time: it runs on the "
                    f"level in time 'reduced_time', not on {getattr(built, 'name', type(built).__name__)!r}"
                )
            self.mdp = time_mdp(built, self.cfg, self.arm, prior, "cpu", torch.float64)
            self._episodes = TimeEpisodes(built, self.mdp)
        elif isinstance(built, TimePlant):
            raise SoftarmInputError(
                f"level {built.name!r} is in time: set EnvConfig.control_period to its {built.control_period:g} s"
            )
        else:
            self.mdp = ReachMDP(self.arm, self.cfg, torch_plant(built), prior, "cpu", torch.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self.cfg.obs_dim,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)
        self._generator = torch.Generator(device="cpu")
        self._t = 0
        # the episode's state, all set by reset(): (1, 3) [m], (1,) [kg], (1, 6) [Pa], (1, 3) [m], (1,) [m]
        self.targets: torch.Tensor | None = None
        self.payloads: torch.Tensor | None = None
        self.pressures: torch.Tensor | None = None
        self.tip: torch.Tensor | None = None
        self.error: torch.Tensor | None = None

    def _obs(self) -> np.ndarray:
        if self._episodes is not None:
            return self._episodes.observe()[0].numpy()
        assert self.tip is not None and self.targets is not None and self.payloads is not None
        assert self.pressures is not None  # all set together by reset()
        return self.mdp.observe(self.tip, self.targets, self.payloads, self.pressures)[0].numpy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode on a new reachable task.

        Args:
            seed: Seeds the environment's random generator (gymnasium semantics).
            options: Optional fixed task: ``"target"`` (3,) [m], ``"payload"`` [kg] and, optionally,
                ``"start_pressures"`` (6,) [Pa] (otherwise the prior's).
        """
        super().reset(seed=seed)
        self._generator.manual_seed(int(self.np_random.integers(0, 2**62)))
        options = options or {}
        if "target" in options:
            target = torch.as_tensor(np.asarray(options["target"], dtype=float).reshape(1, 3))
            payload = torch.full((1,), float(options.get("payload", self.cfg.payload_range[0])), dtype=torch.float64)
            if "start_pressures" in options:
                start = torch.as_tensor(np.asarray(options["start_pressures"], dtype=float).reshape(1, 6))
            else:
                start = self.mdp.start_pressures(target, payload, self._generator)
            tasks = Tasks(targets=target, payloads=payload, start_pressures=start)
        else:
            payload = None
            if "payload" in options:
                payload = torch.full((1,), float(options["payload"]), dtype=torch.float64)
            tasks = self.mdp.sample_tasks(1, self._generator, payloads=payload)
        self._t = 0
        if self._episodes is not None:  # in time: the arm at rest at the start pressures, the sensor seeded with it
            ep = self._episodes
            ep.start(tasks, self._generator, self._generator)
            self.targets, self.payloads, self.pressures, self.tip, self.error = (
                ep.targets, ep.payloads, ep.pressures, ep.tip, ep.error
            )  # fmt: skip
            return self._obs(), {"error": float(self.error[0])}
        self.targets, self.payloads, self.pressures = tasks.targets, tasks.payloads, tasks.start_pressures
        self.tip = self.mdp.plant(self.pressures, self.payloads).to(torch.float64)
        self.error = torch.linalg.vector_norm(self.targets - self.tip, dim=-1)
        self._t = 0
        return self._obs(), {"error": float(self.error[0])}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Apply one normalised pressure change (6,); returns obs, reward, terminated, truncated, info."""
        if self.targets is None:
            raise RuntimeError("call reset() before step()")
        assert self.payloads is not None and self.pressures is not None and self.error is not None  # set with targets
        a = torch.as_tensor(np.asarray(action, dtype=np.float64).reshape(1, ACTION_DIM))
        if self._episodes is not None:
            ep = self._episodes
            reward, terms, action_clipped, pressure_clipped = ep.step(a)
            self.targets, self.pressures, self.tip, self.error = ep.targets, ep.pressures, ep.tip, ep.error
        else:
            self.pressures, applied, action_clipped, pressure_clipped = self.mdp.apply_action(self.pressures, a)
            self.tip = self.mdp.plant(self.pressures, self.payloads).to(torch.float64)
            reward, terms = self.mdp.reward(self.tip, self.targets, self.error, applied)
            self.error = torch.linalg.vector_norm(self.targets - self.tip, dim=-1)
        self._t += 1
        truncated = self._t >= self.cfg.episode_length
        info = {
            "error": float(self.error[0]),
            "action_clipped": bool(action_clipped.any()),
            "pressure_clipped": bool(pressure_clipped.any()),
            **{f"reward_{k}": float(v[0]) for k, v in terms.items()},
        }
        return self._obs(), float(reward[0]), False, bool(truncated), info
