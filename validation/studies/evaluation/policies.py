"""Trained policies by the name the evaluation gives them: RRL (trained with the PCC IK prior), RRL_FF_REDUCED and
RRL_FF_INTEGRAL (residuals on a model-based controller in time) and RL (from scratch)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from softarm_fem import ArmSpec
from softarm_fem.errors import SoftarmInputError
from validation.studies.evaluation.registry import RL, RRL, RRL_FF_INTEGRAL, RRL_FF_REDUCED

if TYPE_CHECKING:
    from training.policy import TrainedPolicy


POLICY_NAMES = {"ik": RRL, "ff_reduced": RRL_FF_REDUCED, "ff_integral": RRL_FF_INTEGRAL, "none": RL}
"""The learned controller a policy trained with each prior (`training.config.Prior`) is."""


def policy_name(prior: str) -> str:
    """The learned controller a policy trained with `prior` is (`POLICY_NAMES`): `RRL` for the PCC IK prior,
    `RRL_FF_REDUCED` / `RRL_FF_INTEGRAL` for a residual on a model-based controller in time, `RL` for a random
    guess."""
    return POLICY_NAMES[prior]


def load_policies(dirs: Iterable[str | Path], spec: ArmSpec) -> dict[str, TrainedPolicy]:
    """{name: policy} from policy directories (`softarm train`), each named by the prior it used (`policy_name`),
    in the order given.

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


__all__ = ["POLICY_NAMES", "load_policies", "policy_name"]
