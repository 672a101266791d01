"""Trained policies by the name the evaluation gives them: RRL (trained with the IK prior) and RL (from scratch)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError
from validation.studies.evaluation.registry import RL, RRL

if TYPE_CHECKING:
    from training.policy import TrainedPolicy


def policy_name(prior: str) -> str:
    """The learned controller a policy trained with `prior` is: `RRL` for the IK prior, `RL` for a random guess."""
    return RRL if prior == "ik" else RL


def load_policies(dirs: Iterable[str | Path], spec: ArmSpec) -> dict[str, TrainedPolicy]:
    """{RRL: policy, RL: policy} from policy directories (`softarm train`), named by the prior each used, in the
    order given.

    Raises:
        ValueError: two directories hold policies of the same kind, or one was trained for another arm.
    """
    from training import load_policy

    out: dict[str, TrainedPolicy] = {}
    for d in dirs:
        pol = load_policy(d, spec)
        name = policy_name(pol.prior)
        if name in out:
            raise SoftarmInputError(
                f"two {name.upper()} policies given ({out[name].directory} and {d}); pass one of each"
            )
        out[name] = pol
    return out


__all__ = ["load_policies", "policy_name"]
