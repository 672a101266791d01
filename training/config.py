"""Frozen configs for the reaching MDP, the actor-critic models, PPO and the rsl-rl runner.

All fields are in SI units (m, Pa, kg, s); mm, kPa and g appear only at the CLI edge. Variants are built with
`dataclasses.replace`. Every config checks its own fields when it is built (`__post_init__`, so also under
`dataclasses.replace` and `config_from_dict`): a bad value raises `SoftarmInputError` naming the field, the value,
its unit and the valid range. rsl-rl wants a plain dict and mutates it (it pops ``class_name`` keys, resolves
``obs_groups`` in place and adds ``multi_gpu``), so `to_rsl_rl_dict` builds a fresh deep copy on every call.

The dict follows rsl-rl-lib 5.5.1's `OnPolicyRunner` / `PPO.construct_algorithm` (checked against the installed
source): top-level ``num_steps_per_env``, ``save_interval``, ``obs_groups``, ``logger``, ``check_for_nan``,
``algorithm`` (kwargs of `rsl_rl.algorithms.PPO`), ``actor`` and ``critic`` (kwargs of `rsl_rl.models.MLPModel`,
observation normalisation per model, the action distribution under ``distribution_cfg``).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

from softarm_fem.errors import SoftarmInputError

Prior = Literal["ik", "none", "ff_reduced", "ff_integral"]
"""What the policy's action is added to. ``ik`` (the paper's RRL): episodes start from the PCC inverse-kinematics
pressures and each action changes the command; ``none`` (RL from scratch): the same action law from a random in-bound
guess; ``ff_reduced`` (RRL on a model-based prior, in time only): each command is the reduced model's feedforward
with preview (`controllers.feedforward.Feedforward`: its inverse at the stated payload of the target `prior_lead`
ahead) plus the action as a residual, ``action * action_scale`` per chamber; episodes start at rest at the reduced
model's inverse of the first target; ``ff_integral`` (in time only): the same on the feedforward + filtered integral
feedback (`controllers.integral.FeedforwardIntegral` at ``prior_gain`` and ``prior_filter_length``, from
``softarm tune``)."""
PRIORS: tuple[str, ...] = get_args(Prior)
MODEL_BASED_PRIORS: tuple[str, ...] = ("ff_reduced", "ff_integral")
"""The priors that are a model-based controller in time (the action is a residual on its command)."""
PRIOR_LABELS = {"ik": "pcc_ik", "none": "none", "ff_reduced": "ff_reduced", "ff_integral": "ff_integral"}
"""The name of each prior in tables and summary rows: the PCC IK, none, or the model-based controller's registry
name."""
StateDtype = Literal["float32", "float64"]
Activation = Literal[
    "elu", "selu", "relu", "crelu", "lrelu", "tanh", "sigmoid", "softplus", "gelu", "swish", "mish", "identity"
]
"""The activation names rsl-rl-lib 5.5.1 resolves (`rsl_rl.utils.resolve_nn_activation`)."""
StdType = Literal["scalar", "log"]
Schedule = Literal["adaptive", "fixed"]
LoggerName = Literal["tensorboard", "wandb", "neptune"]
Observation = Literal["paper", "extended", "preview"]
"""``paper``: the paper's 13 values (tip, target - tip, payload, pressures); ``extended``: those, then the previous
applied action (6), the measured tip velocity (3) and the time in the episode (1): 23 values (MDP in time only);
``preview`` (in time only, for moving targets): the paper's 13, the previous applied action (6), the measured tip's
motion (3), the reference over the next ``preview_steps`` control instants relative to the current target
(3 per instant), and with a model-based prior its command (6); no time in the episode (a trajectory runs longer
than a training episode)."""
OBSERVATIONS: tuple[str, ...] = get_args(Observation)
OBS_DIMS = {"paper": 13, "extended": 23}
"""Observation size of the fixed-size observation sets (``preview``: see `EnvConfig.obs_dim`)."""
MAX_PREVIEW_STEPS = 50
"""Most control instants of preview an observation may hold [-] (5 s at 10 Hz)."""


def _unit(unit: str) -> str:
    return f" {unit}" if unit else ""


def _check_int(name: str, value: Any, minimum: int | None = None, unit: str = "") -> None:
    """Refuse a non-integer (or bool) `value`, or one below `minimum`."""
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if not ok or (minimum is not None and value < minimum):
        bound = "" if minimum is None else f" >= {minimum}{_unit(unit)}"
        raise SoftarmInputError(f"{name} = {value!r}{_unit(unit)} must be an integer{bound}")


def _check_real(
    name: str, value: Any, unit: str = "", *, gt: float | None = None, ge: float | None = None, le: float | None = None
) -> None:
    """Refuse a non-number, NaN or infinity, or a `value` outside ``(gt, ...)`` / ``[ge, le]``."""
    u = _unit(unit)
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (gt is None or value > gt) and (ge is None or value >= ge) and (le is None or value <= le)
    if not ok:
        parts = [f"> {gt:g}{u}"] if gt is not None else []
        parts += [f">= {ge:g}{u}"] if ge is not None else []
        parts += [f"<= {le:g}{u}"] if le is not None else []
        bound = f" {' and '.join(parts)}" if parts else ""
        raise SoftarmInputError(f"{name} = {value!r}{u} must be a finite number{bound}")


def _check_choice(name: str, value: Any, choices: Any) -> None:
    """Refuse a `value` that is not one of the `Literal` type `choices`."""
    options = get_args(choices)
    if value not in options:
        raise SoftarmInputError(f"{name} = {value!r} is not one of {options}")


@dataclass(frozen=True)
class RewardConfig:
    """Weights and scales of the reaching reward (see `training.reward.reaching_reward`)."""

    distance_scale: float = 0.01  # [m] tip error that costs 1 reward unit per step in the linear distance term
    precision_scale: float = 0.004  # [m] length scale of the exponential precision bonus exp(-d / scale)
    precision_weight: float = 1.0  # [-] weight of the precision bonus (its maximum per step)
    progress_weight: float = 1.0  # [-] weight of the per-step error reduction (d_prev - d) / distance_scale
    action_weight: float = 0.0  # [-] weight of the mean squared normalised action

    def __post_init__(self) -> None:
        _check_real("distance_scale", self.distance_scale, "m", gt=0)
        _check_real("precision_scale", self.precision_scale, "m", gt=0)
        for name in ("precision_weight", "progress_weight", "action_weight"):
            _check_real(name, getattr(self, name), ge=0)


def _check_range(name: str, value: Any, unit: str, *, gt: float | None = None, ge: float | None = None) -> None:
    """Refuse anything but a pair (lo, hi) of finite numbers with lo <= hi and lo above the bound."""
    if not (isinstance(value, (tuple, list)) and len(value) == 2):
        raise SoftarmInputError(f"{name} = {value!r}{_unit(unit)} must be a pair (lo, hi)")
    _check_real(f"{name}[0]", value[0], unit, gt=gt, ge=ge)
    _check_real(f"{name}[1]", value[1], unit, ge=value[0])


@dataclass(frozen=True)
class RandomisationConfig:
    """Domain randomisation of the MDP in time: each episode draws, per environment and uniformly in its range, the
    arm's actuation time constant, a factor on its creep (Prony) moduli and its sensor noise, and the true payload
    differs from the one the policy observes by up to `payload_error`."""

    time_constant: tuple[float, float] = (0.03, 0.08)  # [s] first-order time constant of valve + tube
    creep_scale: tuple[float, float] = (0.5, 1.5)  # [-] factor on every Prony modulus of the chamber law
    noise: tuple[float, float] = (0.0, 0.4e-3)  # [m] standard deviation of the tip sensor's noise
    payload_error: float = 0.02  # [kg] |true payload - observed payload| <= this (the true one stays >= 0)

    def __post_init__(self) -> None:
        _check_range("randomisation.time_constant", self.time_constant, "s", gt=0)
        _check_range("randomisation.creep_scale", self.creep_scale, "", ge=0)
        _check_range("randomisation.noise", self.noise, "m", ge=0)
        _check_real("randomisation.payload_error", self.payload_error, "kg", ge=0)


@dataclass(frozen=True)
class EnvConfig:
    """The reaching MDP (paper section 4.1), shared by every environment in `training`."""

    # [-] parallel environments in `SoftArmVecEnv` (the gymnasium env is always one). PPO's compute per env step
    # is fixed, so fewer environments give more gradient steps per sample: 512 learnt fastest on 2 CPU cores;
    # raise it on a GPU, where wide batches are nearly free.
    num_envs: int = 512
    prior: Prior = "ik"  # "ik" (RRL: start from PCC IK pressures) or "none" (RL: start from a random in-bound guess)
    action_scale: float = 10e3  # [Pa] pressure change per chamber for an action of 1 (actions are clipped to [-1, 1])
    # [steps] episodes end only by this limit. At 10 kPa per step a ~45 mm IK error takes ~15-20 steps to close
    # (measured on the stand-in plant); the rest of the episode teaches the policy to hold the target.
    episode_length: int = 40
    payload_range: tuple[float, float] = (0.0, 0.3)  # [kg] payload sampled uniformly in [lo, hi]; lo == hi: fixed
    error_scale: float = 0.05  # [m] target - tip is divided by this in the observation
    payload_scale: float = 0.3  # [kg] payload is divided by this in the observation
    task_pool_size: int = 4096  # [-] tasks (target, payload, IK start) kept ready for resets; 0: solve each reset
    task_pool_refresh: int = 256  # [-] pool entries replaced by fresh tasks every task_pool_refresh_interval steps
    task_pool_refresh_interval: int = 64  # [steps] period of the pool refresh
    # dtype of the physical state (pressures, tips, targets): float32 resolves 0.02 Pa and 0.03 um here, far below
    # the millimetres learnt, and runs the reduced level ~1.7x faster than float64 (1.4e5 vs 8e4 env steps/s)
    state_dtype: StateDtype = "float32"
    reward: RewardConfig = field(default_factory=RewardConfig)
    # [s] the MDP in time: one step holds the command for this period on a plant in time (the dynamic reduced
    # model); None: the static MDP (every step a new equilibrium), whose policies run at any control rate
    control_period: float | None = None
    observation: Observation = "paper"  # "paper" (13), "extended" (23) or "preview" (in time only); `Observation`
    # [control instants] of the reference ahead in the "preview" observation: 4 at 10 Hz is 0.4 s, a third of the
    # first bending period and three times the arm's lag
    preview_steps: int = 4
    # [s] prior "ff_reduced": how far ahead its feedforward inverts the reference; None: the arm's lag at the control
    # period (`controllers.feedforward.default_lead`: T / 2 + dead time + time constant), as the evaluation's
    # ff_reduced
    prior_lead: float | None = None
    prior_gain: float | None = None  # [1/s] prior "ff_integral": its integral gain k_i (`softarm tune`); required
    prior_filter_length: int = 1  # [control periods] prior "ff_integral": its moving-average length M (`softarm tune`)
    # in time only: the target moves during the episode, along the plant's static tips of pressures going linearly
    # from one random in-bound set to another (so every instant's target is reachable)
    moving_target: bool = False
    randomisation: RandomisationConfig | None = None  # in time only: domain randomisation (None: the nominal arm)

    def __post_init__(self) -> None:
        """Raise `SoftarmInputError` naming the bad field, its value, unit and the valid range."""
        _check_int("num_envs", self.num_envs, 1)
        _check_choice("prior", self.prior, Prior)
        _check_real("action_scale", self.action_scale, "Pa", gt=0)
        _check_int("episode_length", self.episode_length, 1, "steps")
        if not (isinstance(self.payload_range, (tuple, list)) and len(self.payload_range) == 2):
            raise SoftarmInputError(f"payload_range = {self.payload_range!r} kg must be a pair (lo, hi) of masses")
        lo, hi = self.payload_range
        _check_real("payload_range[0]", lo, "kg", ge=0)
        _check_real("payload_range[1]", hi, "kg", ge=lo)
        _check_real("error_scale", self.error_scale, "m", gt=0)
        _check_real("payload_scale", self.payload_scale, "kg", gt=0)
        _check_int("task_pool_size", self.task_pool_size, 0)
        _check_int("task_pool_refresh", self.task_pool_refresh, 0)
        if self.task_pool_size and self.task_pool_refresh > self.task_pool_size:
            raise SoftarmInputError(
                f"task_pool_refresh = {self.task_pool_refresh} must be within [0, task_pool_size = "
                f"{self.task_pool_size}]"
            )
        _check_int("task_pool_refresh_interval", self.task_pool_refresh_interval, 1, "steps")
        _check_choice("state_dtype", self.state_dtype, StateDtype)
        if not isinstance(self.reward, RewardConfig):
            raise SoftarmInputError(f"reward = {self.reward!r} must be a RewardConfig")
        if self.control_period is not None:
            _check_real("control_period", self.control_period, "s", gt=0)
        _check_choice("observation", self.observation, Observation)
        _check_int("preview_steps", self.preview_steps, 1, "control instants")
        if self.preview_steps > MAX_PREVIEW_STEPS:
            raise SoftarmInputError(
                f"preview_steps = {self.preview_steps} control instants must be within [1, {MAX_PREVIEW_STEPS}]"
            )
        if self.prior_lead is not None:
            _check_real("prior_lead", self.prior_lead, "s", ge=0, le=2.0)
        if self.prior_gain is not None:
            _check_real("prior_gain", self.prior_gain, "1/s", ge=0, le=100.0)
        _check_int("prior_filter_length", self.prior_filter_length, 1, "control periods")
        if self.prior_filter_length > 100:
            raise SoftarmInputError(
                f"prior_filter_length = {self.prior_filter_length} control periods must be within [1, 100]"
            )
        if self.prior == "ff_integral" and self.prior_gain is None:
            raise SoftarmInputError(
                "prior 'ff_integral' needs its integral gain prior_gain [1/s] and filter length prior_filter_length "
                "(from softarm tune: softarm train --tuning FILE)"
            )
        if not isinstance(self.moving_target, bool):
            raise SoftarmInputError(f"moving_target = {self.moving_target!r} must be True or False")
        if self.randomisation is not None and not isinstance(self.randomisation, RandomisationConfig):
            raise SoftarmInputError(f"randomisation = {self.randomisation!r} must be a RandomisationConfig or None")
        if self.control_period is None:
            timed = {
                f"observation {self.observation!r}": self.observation != "paper",
                f"prior {self.prior!r}": self.prior in MODEL_BASED_PRIORS,
                "moving_target": self.moving_target,
                "randomisation": self.randomisation is not None,
            }
            bad = [name for name, on in timed.items() if on]
            if bad:
                raise SoftarmInputError(
                    f"{', '.join(bad)} need the MDP in time (a control_period in s, set by a level in time such as "
                    "reduced_time); the static MDP has the paper's observation and fixed targets only"
                )

    @property
    def obs_dim(self) -> int:
        """Observation size [-]: 13 for the paper's set, 23 extended; preview 22 + 3 per preview instant, + 6 with a
        model-based prior (its command)."""
        if self.observation == "preview":
            return 22 + 3 * self.preview_steps + (6 if self.residual_prior else 0)
        return OBS_DIMS[self.observation]

    def reference_horizon(self, prior_preview: int = 0) -> int:
        """Control instants [-] of the reference ahead that a loop must give: those the observation reads
        (``preview_steps`` for ``"preview"``, else none) and those a model-based prior reads (`prior_preview`)."""
        return max(self.preview_steps if self.observation == "preview" else 0, prior_preview)

    @property
    def residual_prior(self) -> bool:
        """True when the action is a residual on a model-based controller's command (see `Prior`)."""
        return self.prior in MODEL_BASED_PRIORS

    @property
    def prior_label(self) -> str:
        """The prior's name in tables: ``pcc_ik``, ``none`` or the model-based controller's (`PRIOR_LABELS`)."""
        return PRIOR_LABELS[self.prior]

    @property
    def in_time(self) -> bool:
        """True for the MDP in time (a control period is set)."""
        return self.control_period is not None


@dataclass(frozen=True)
class ModelConfig:
    """An rsl-rl `MLPModel` (actor or critic)."""

    hidden_dims: tuple[int, ...] = (64, 64)  # [-] hidden layer widths (128x128 learnt no faster per env step)
    activation: Activation = "elu"  # rsl-rl activation name
    obs_normalization: bool = True  # running mean/std normalisation of the observation inside the model

    def __post_init__(self) -> None:
        if not (isinstance(self.hidden_dims, (tuple, list)) and self.hidden_dims):
            raise SoftarmInputError(f"hidden_dims = {self.hidden_dims!r} must be a non-empty tuple of layer widths")
        for width in self.hidden_dims:
            _check_int("hidden_dims width", width, 1)
        _check_choice("activation", self.activation, Activation)


@dataclass(frozen=True)
class DistributionConfig:
    """The actor's Gaussian action distribution (rsl-rl `GaussianDistribution`)."""

    init_std: float = 0.3  # [-] initial action standard deviation, in normalised action units
    std_type: StdType = "scalar"  # "scalar" or "log" parameterisation

    def __post_init__(self) -> None:
        _check_real("init_std", self.init_std, gt=0)
        _check_choice("std_type", self.std_type, StdType)


@dataclass(frozen=True)
class PPOConfig:
    """Keyword arguments of `rsl_rl.algorithms.PPO`."""

    num_learning_epochs: int = 5  # [-]
    num_mini_batches: int = 16  # [-] more, smaller gradient steps per sample (same compute): learnt ~2x faster
    clip_param: float = 0.2  # [-]
    gamma: float = 0.95  # [-] discount; episodes are short, credit beyond ~20 steps is not needed
    lam: float = 0.95  # [-] GAE lambda
    value_loss_coef: float = 1.0  # [-]
    entropy_coef: float = 0.0  # [-]
    learning_rate: float = 1e-3  # [-] initial Adam learning rate (adapted by the KL schedule)
    max_grad_norm: float = 1.0  # [-]
    use_clipped_value_loss: bool = True
    schedule: Schedule = "adaptive"  # "adaptive" (KL-driven learning rate) or "fixed"
    desired_kl: float = 0.01  # [-] target KL for the adaptive schedule

    def __post_init__(self) -> None:
        _check_int("num_learning_epochs", self.num_learning_epochs, 1)
        _check_int("num_mini_batches", self.num_mini_batches, 1)
        _check_real("clip_param", self.clip_param, gt=0)
        _check_real("gamma", self.gamma, ge=0, le=1)
        _check_real("lam", self.lam, ge=0, le=1)
        _check_real("value_loss_coef", self.value_loss_coef, ge=0)
        _check_real("entropy_coef", self.entropy_coef, ge=0)
        _check_real("learning_rate", self.learning_rate, gt=0)
        _check_real("max_grad_norm", self.max_grad_norm, gt=0)
        _check_choice("schedule", self.schedule, Schedule)
        _check_real("desired_kl", self.desired_kl, gt=0)


@dataclass(frozen=True)
class RunnerConfig:
    """Top-level keys of the rsl-rl `OnPolicyRunner` config."""

    num_steps_per_env: int = 24  # [steps] rollout length per environment and PPO iteration
    save_interval: int = 50  # [iterations] checkpoint period (rsl-rl writes model_{it}.pt)
    logger: LoggerName = "tensorboard"  # rsl-rl log writer
    check_for_nan: bool = True  # rsl-rl raises if the env returns NaN

    def __post_init__(self) -> None:
        _check_int("num_steps_per_env", self.num_steps_per_env, 1, "steps")
        _check_int("save_interval", self.save_interval, 1, "iterations")
        _check_choice("logger", self.logger, LoggerName)


@dataclass(frozen=True)
class TrainConfig:
    """Everything `training.runner.train` needs, besides the fidelity level and the arm."""

    env: EnvConfig = field(default_factory=EnvConfig)
    actor: ModelConfig = field(default_factory=ModelConfig)
    critic: ModelConfig = field(default_factory=ModelConfig)
    distribution: DistributionConfig = field(default_factory=DistributionConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    runner: RunnerConfig = field(default_factory=RunnerConfig)
    total_env_steps: int = 2_000_000  # [steps] training budget, summed over environments (rounded up to iterations)
    seed: int = 0  # [-] seeds torch, the environments' task sampling and the runner
    actor_output_init_scale: float | None = (
        0.01  # [-] rescale the actor's last layer at start (residual ~ 0); None: keep
    )
    eval_interval: int = 5  # [iterations] held-out evaluation period (with eval_ratio: the longest one)
    # [-] None: evaluate every eval_interval iterations. r > 1: geometrically spaced evaluations, each at
    # max(previous + 1, ceil(previous * r)) iterations (at most eval_interval apart), so a threshold's first crossing
    # is bracketed within a factor r of its step count (1.1: within 10 %)
    eval_ratio: float | None = None
    eval_targets_per_payload: int = 64  # [-] held-out targets per payload
    eval_payloads: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3)  # [kg] held-out payloads (within env.payload_range)
    eval_seed: int = 12345  # [-] seed of the held-out set; shared by all runs so that they are comparable

    def __post_init__(self) -> None:
        """Raise `SoftarmInputError` for a bad or inconsistent setting (the nested configs check themselves)."""
        _check_int("total_env_steps", self.total_env_steps, 1, "steps")
        _check_int("seed", self.seed)
        if self.actor_output_init_scale is not None:
            _check_real("actor_output_init_scale", self.actor_output_init_scale, ge=0)
        _check_int("eval_interval", self.eval_interval, 1, "iterations")
        if self.eval_ratio is not None:
            _check_real("eval_ratio", self.eval_ratio, gt=1)
        _check_int("eval_targets_per_payload", self.eval_targets_per_payload, 1)
        _check_int("eval_seed", self.eval_seed)
        if not (isinstance(self.eval_payloads, (tuple, list)) and self.eval_payloads):
            raise SoftarmInputError(f"eval_payloads = {self.eval_payloads!r} kg must be a non-empty tuple of masses")
        lo, hi = self.env.payload_range
        for m in self.eval_payloads:
            _check_real("eval_payloads entry", m, "kg")
            if not lo <= m <= hi:
                raise SoftarmInputError(
                    f"eval_payloads entry = {m!r} kg is outside the training env.payload_range [{lo:g}, {hi:g}] kg"
                )

    @property
    def steps_per_iteration(self) -> int:
        """Env steps per PPO iteration, summed over environments."""
        return self.runner.num_steps_per_env * self.env.num_envs

    @property
    def num_iterations(self) -> int:
        """PPO iterations needed to spend at least `total_env_steps`."""
        return max(1, -(-self.total_env_steps // self.steps_per_iteration))

    def next_evaluation(self, done: int) -> int:
        """The iteration count of the held-out evaluation after `done` iterations (capped at `num_iterations`)."""
        step = self.eval_interval
        if self.eval_ratio is not None:
            step = min(step, max(1, math.ceil(done * self.eval_ratio) - done))
        return min(done + step, self.num_iterations)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable dict of every field (tuples become lists)."""
        return dataclasses.asdict(self)


def config_from_dict(data: dict[str, Any]) -> TrainConfig:
    """Inverse of `TrainConfig.to_dict` (used when resuming and loading policies)."""

    def tup(v: Any) -> Any:
        return tuple(v) if isinstance(v, list) else v

    def build(cls: type, d: dict[str, Any]) -> Any:
        return cls(**{k: tup(v) for k, v in d.items()})

    env = dict(data["env"])
    env["reward"] = build(RewardConfig, env["reward"])
    if env.get("randomisation") is not None:
        env["randomisation"] = build(RandomisationConfig, env["randomisation"])
    return TrainConfig(
        env=build(EnvConfig, env),
        actor=build(ModelConfig, data["actor"]),
        critic=build(ModelConfig, data["critic"]),
        distribution=build(DistributionConfig, data["distribution"]),
        ppo=build(PPOConfig, data["ppo"]),
        runner=build(RunnerConfig, data["runner"]),
        **{k: tup(v) for k, v in data.items() if k not in ("env", "actor", "critic", "distribution", "ppo", "runner")},
    )


def _model_dict(model: ModelConfig) -> dict[str, Any]:
    return {
        "class_name": "MLPModel",
        "hidden_dims": list(model.hidden_dims),
        "activation": model.activation,
        "obs_normalization": model.obs_normalization,
    }


def to_rsl_rl_dict(cfg: TrainConfig) -> dict[str, Any]:
    """The rsl-rl-lib 5.5.x `OnPolicyRunner` config for `cfg`, as a fresh dict the runner may mutate.

    Args:
        cfg: The training config (not modified).

    Returns:
        A new nested dict on every call; the observation group ``"policy"`` of `SoftArmVecEnv` feeds both the
        actor and the critic.
    """
    actor = _model_dict(cfg.actor)
    actor["distribution_cfg"] = {
        "class_name": "GaussianDistribution",
        "init_std": cfg.distribution.init_std,
        "std_type": cfg.distribution.std_type,
    }
    out = {
        "num_steps_per_env": cfg.runner.num_steps_per_env,
        "save_interval": cfg.runner.save_interval,
        "logger": cfg.runner.logger,
        "check_for_nan": cfg.runner.check_for_nan,
        "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
        "algorithm": {"class_name": "PPO", **dataclasses.asdict(cfg.ppo)},
        "actor": actor,
        "critic": _model_dict(cfg.critic),
    }
    return copy.deepcopy(out)
