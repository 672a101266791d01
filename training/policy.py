"""Trained policies on disk: the policy directory, loading it for one arm, and ONNX export.

A policy directory (written by `training.runner.train`) holds::

    policy.json          provenance: arm hash, level (and the artifact behind it: a reduced model's digest), prior,
                         seed, package versions, the files below with their SHA-256
    config.json          the TrainConfig and the rsl-rl dict that was given to the runner
    model_final.pt       the rsl-rl checkpoint of the final policy (also model_{it}.pt from rsl-rl itself)
    model_latest.pt      the checkpoint of the last evaluation, with the state a resume continues from (as are the
                         model_{it}.pt of each evaluation); their SHA-256 and the curve in train_state.json
                         (see `training.checkpoint`)
    policy.onnx          the deterministic actor, observations (batch, 13 or 23) -> actions (batch, 6)
    learning_curve.csv   env steps, wall seconds, held-out MAE [mm] (and .json)
    events.out.tfevents* TensorBoard logs from rsl-rl

`load_policy(dir, spec)` refuses a directory written for another arm. Running a policy on another level (for
the sim-to-sim gap on ``fem``) uses exactly the training MDP::

    policy = load_policy(run_dir, spec)
    mdp = policy.mdp(FEModel(spec), spec)                   # same observation builder, action law, reward
    result = policy.rollout(mdp, mdp.tasks_for(targets, payloads))
    result.final_errors                                     # (batch,) [m]
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import torch
from tensordict import TensorDict

from softarm_fem.errors import DamagedFileError, SoftarmInputError
from softarm_fem.provenance import (
    ArtifactKind,
    check_artifact,
    check_finite_tensors,
    check_sha256,
    load_tensors,
    read_json,
    sha256_file,
)
from softarm_fem.schema import NAME, SHA256, integer, obj
from training.config import TrainConfig, config_from_dict, to_rsl_rl_dict
from training.evaluation import RolloutResult, rollout
from training.mdp import ACTION_DIM, OBS_DIM, ReachMDP, Tasks, TipMap, TorchPrior, TorchTipMap, torch_plant

if TYPE_CHECKING:
    from softarm_fem.spec import ArmSpec

POLICY_FORMAT = "softarm-policy/3"  # 3: the shared artifact header, a digest of policy.json, config.json hashed
"""Version tag of the policy directory layout (``policy.json["format"]``)."""


def build_actor(cfg: TrainConfig, device: torch.device | str = "cpu") -> torch.nn.Module:
    """An untrained rsl-rl actor (`rsl_rl.models.MLPModel`) exactly as `OnPolicyRunner` builds it for `cfg`."""
    from rsl_rl.utils import resolve_class

    actor_class, actor_cfg = resolve_class(to_rsl_rl_dict(cfg)["actor"])
    obs = TensorDict({"policy": torch.zeros(1, cfg.env.obs_dim)}, batch_size=[1])
    return actor_class(obs, {"actor": ["policy"]}, "actor", ACTION_DIM, **actor_cfg).to(device)


def actor_fn(actor: torch.nn.Module) -> Any:
    """``f(obs (B, obs_dim)) -> actions (B, 6)``: the actor's deterministic output (the Gaussian mean)."""

    def f(obs: torch.Tensor) -> torch.Tensor:
        return actor(TensorDict({"policy": obs}, batch_size=[obs.shape[0]]))

    return f


class TrainedPolicy:
    """A trained residual (or from-scratch) reaching policy for one arm.

    Call it on normalised observations (built by `mdp`, exactly as in training) to get actions in normalised units;
    `rollout` runs whole episodes on any fidelity level.

    Attributes:
        directory: Where it was loaded from.
        config: The training config (its ``env`` is the MDP the policy expects).
        meta: The ``policy.json`` record (arm hash, level, prior, seed, package versions).
        actor: The rsl-rl actor, in eval mode.
    """

    def __init__(self, directory: Path, config: TrainConfig, meta: dict[str, Any], actor: torch.nn.Module) -> None:
        self.directory = directory
        self.config = config
        self.meta = meta
        self.actor = actor.eval()
        self.device = next(actor.parameters()).device

    @property
    def prior(self) -> str:
        """``"ik"`` (RRL) or ``"none"`` (RL)."""
        return self.config.env.prior

    @property
    def level(self) -> str:
        """Name of the fidelity level it was trained on."""
        return str(self.meta["level"])

    @torch.inference_mode()
    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        """Deterministic actions (B, 6) for observations (B, obs_dim) (on any device; returned on the input's)."""
        return actor_fn(self.actor)(obs.to(self.device, torch.float32)).to(obs.device)

    def mdp(
        self,
        level: TorchTipMap | TipMap,
        spec: ArmSpec,
        prior: TorchPrior | None = None,
        device: str = "cpu",
        control_period: float | None = None,
    ) -> ReachMDP:
        """The training MDP (observation builder, action law, reward) with `level` as the plant (a model-based prior is
        the loop's: see `validation.studies.evaluation.in_time.controllers.PolicyController`).

        Args:
            level: any fidelity level; numpy-only levels (``fem``) are wrapped by `training.mdp.torch_plant`.
            spec: The arm (must be the one the policy was trained for).
            prior: IK prior override; defaults to PCC IK when the policy's prior is ``ik``.
            device: Torch device of the MDP's tensors.
            control_period: The control period [s] of the loop the policy will run in; None: a static evaluation
                (every step a new equilibrium).

        Raises:
            SoftarmInputError: another arm, or a loop the policy was not trained for (`check_loop`).
        """
        check_arm(self.meta, spec, self.directory)
        self.check_loop(control_period)
        return ReachMDP(spec, self.config.env, torch_plant(level), prior, device)

    def check_loop(self, control_period: float | None) -> None:
        """Refuse to run this policy in a loop it was not trained for.

        A policy trained in time (``config.env.control_period`` set) runs only at that period, since its actions
        are pressure changes per period; one with the extended observation (previous action, tip motion, time)
        only in time. A static policy runs statically or at any period.

        Raises:
            SoftarmInputError: naming the policy, what it was trained for and what was asked.
        """
        env = self.config.env
        if control_period is None and env.residual_prior:
            raise SoftarmInputError(
                f"policy {self.directory} is a residual on the model-based controller {env.prior_label!r} in time, "
                "which only a loop in time runs; evaluate it in time (softarm evaluate --time)"
            )
        if control_period is None and env.observation != "paper":
            raise SoftarmInputError(
                f"policy {self.directory} observes {env.obs_dim} values ({env.observation!r}: with the previous "
                "action and the tip's motion), which only a loop in time has; evaluate it in time (softarm evaluate "
                "--time)"
            )
        if control_period is None or env.control_period is None:
            return
        if abs(control_period - env.control_period) > 1e-9 * env.control_period:
            raise SoftarmInputError(
                f"policy {self.directory} was trained in time at a control period of {env.control_period:g} s "
                f"({1 / env.control_period:g} Hz); this loop runs every {control_period:g} s "
                f"({1 / control_period:g} Hz): evaluate it at {1 / env.control_period:g} Hz"
            )

    def rollout(self, mdp: ReachMDP, tasks: Tasks, steps: int | None = None) -> RolloutResult:
        """One deterministic episode per task on ``mdp.plant`` (see `training.evaluation.rollout`)."""
        return rollout(self, mdp, tasks, steps)


CHECKPOINT_NAME = re.compile(r"model_[A-Za-z0-9_]+\.pt", re.ASCII)
"""A checkpoint's file name as training writes it (model_final.pt, model_latest.pt, model_120.pt)."""
ONNX_FILE = "policy.onnx"

_RUN_SCHEMA = obj({"level": NAME, "prior": NAME, "seed": integer(0)})
POLICY_ARTIFACT = ArtifactKind(
    "policy",
    POLICY_FORMAT,
    "policy directory",
    "trained",
    "retrain it",
    digest=True,
    schema={
        "allOf": [
            _RUN_SCHEMA,
            obj(
                {
                    # the checkpoint is a file of this directory: a name, never a path that leads out of it
                    "checkpoint": {"type": "string", "pattern": f"^{CHECKPOINT_NAME.pattern}$"},
                    "onnx": {"const": ONNX_FILE},
                    "sha256": obj({"config.json": SHA256, ONNX_FILE: SHA256}) | {"additionalProperties": SHA256},
                    "env_steps": integer(0),
                }
            ),
        ]
    },
)
"""policy.json: the header, the hashes of the checkpoint, the ONNX file and config.json, and a digest of itself."""

TRAINING_RUN = ArtifactKind(
    "policy",
    POLICY_FORMAT,
    "training run",
    "trained",
    "start a new run with another --out",
    schema={"allOf": [_RUN_SCHEMA, obj({"train_config": {"type": "object"}})]},
)
"""config.json of a run directory (rewritten at every resume, so it carries no digest of its own)."""


def check_arm(meta: dict[str, Any], spec: ArmSpec, directory: Path | str, kind: ArtifactKind = POLICY_ARTIFACT) -> None:
    """Raise `SoftarmInputError` unless `meta` is a policy.json (or, with `TRAINING_RUN`, a config.json) of this
    format, unedited, trained for the arm `spec`."""
    name = "policy.json" if kind is POLICY_ARTIFACT else "config.json"
    check_artifact(meta, spec, kind, Path(directory) / name)


def load_policy(directory: str | Path, spec: ArmSpec, device: str = "cpu") -> TrainedPolicy:
    """Load the final policy of a training run for the arm `spec`.

    Args:
        directory: A policy directory written by `training.runner.train`.
        spec: The arm the caller will run it on.
        device: Torch device for the actor.

    Raises:
        SoftarmInputError: If `directory` has no ``policy.json`` (not a policy directory, or training unfinished),
            the policy was trained for another arm (spec hash mismatch) or another directory format, or its
            checkpoint does not hold its actor.
        DamagedFileError: If policy.json was edited or is not JSON, or its checkpoint or config.json does not match
            its recorded SHA-256, or the checkpoint holds anything but tensors.
    """
    directory = Path(directory)
    meta_path = directory / "policy.json"
    if not meta_path.is_file():
        raise SoftarmInputError(f"{meta_path} not found: {directory} is not a finished softarm training run")
    meta = read_json(meta_path, POLICY_ARTIFACT.remedy)
    check_arm(meta, spec, directory)  # every field it reads typed and in range (POLICY_ARTIFACT's schema)
    hashes, checkpoint = meta["sha256"], meta["checkpoint"]
    config_path = directory / "config.json"
    want = {name: check_sha256(hashes.get(name), name, meta_path) for name in ("config.json", checkpoint, ONNX_FILE)}
    for name in ("config.json", ONNX_FILE):  # the ONNX file is the one people deploy: checked as the weights are
        if not (directory / name).is_file() or sha256_file(directory / name) != want[name]:
            raise DamagedFileError(
                f"{directory / name} is missing or does not match the SHA-256 recorded in policy.json: it was changed"
            )
    try:
        cfg = config_from_dict(read_json(config_path, POLICY_ARTIFACT.remedy)["train_config"])
    except (KeyError, TypeError, ValueError) as exc:
        raise DamagedFileError(f"{config_path} is incomplete or mistyped ({type(exc).__name__}: {exc})") from None
    actor = build_actor(cfg, device)
    # tensors only (a checkpoint with pickled objects is refused, not run), and the bytes written by training
    state = load_tensors(directory / checkpoint, want[checkpoint], map_location=device)
    try:
        actor_state = state["actor_state_dict"]
        check_finite_tensors(actor_state, directory / checkpoint)
        actor.load_state_dict(actor_state)
    except (KeyError, TypeError, RuntimeError) as exc:
        raise SoftarmInputError(f"{directory / checkpoint} does not hold this policy's actor ({exc})") from exc
    return TrainedPolicy(directory, cfg, meta, actor)


def export_onnx(actor: torch.nn.Module, path: str | Path, obs_dim: int = OBS_DIM) -> Path:
    """Export the deterministic actor to ONNX with a dynamic batch dimension.

    rsl-rl's own `OnPolicyRunner.export_policy_to_onnx` traces a fixed batch of one; this uses the same
    export module (`MLPModel.as_onnx`) with input ``obs`` (batch, obs_dim: 13, or 23 extended) and output
    ``actions`` (batch, 6).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # rsl-rl's MLPModel.as_onnx; nn.Module's __getattr__ would type the attribute as a tensor or a submodule
    as_onnx = cast(Callable[..., torch.nn.Module], actor.as_onnx)
    module = as_onnx(verbose=False).to("cpu").eval()
    tmp = path.with_name(f".{path.name}.tmp")
    torch.onnx.export(
        module,
        (torch.zeros(1, obs_dim),),
        str(tmp),
        export_params=True,
        opset_version=18,
        input_names=["obs"],
        output_names=["actions"],
        dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}},
        dynamo=False,
    )
    tmp.replace(path)
    return path


def onnx_max_abs_diff(actor: torch.nn.Module, path: str | Path, obs: torch.Tensor) -> float:
    """Largest |ONNX - torch| action difference over a batch of observations (B, obs_dim), run with onnxruntime."""
    import onnxruntime as ort  # a core dependency (every training checks its export); imported here for start-up time

    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    x = obs.detach().to("cpu", torch.float32)
    onnx_out = session.run(["actions"], {"obs": x.numpy()})[0]
    was_training = actor.training
    actor.eval()
    with torch.inference_mode():
        device = next(actor.parameters()).device
        torch_out = actor_fn(actor)(x.to(device)).cpu().numpy()
    actor.train(was_training)
    return float(np.max(np.abs(onnx_out - torch_out)))
