"""Every controller by name: the one place that lists the controllers that the evaluations (static and in time), the
fidelity ladder, the command line and the reports know.

A controller is either model-based (built from the arm description and its calibrated models: nothing to train) or
a learned policy (trained with rsl-rl PPO; it needs a policy directory). Code elsewhere refers to a controller by the
constants below, never by a string literal, and checks a user's names with `check_controllers`.

Adding a controller is its entry here and its builder in each evaluation that runs it: in time
`validation.studies.evaluation.in_time.controllers.BUILDERS`, statically (optional)
`validation.studies.evaluation.static.controllers.STATIC_BASELINES`. Tables list the controllers in registry order
unless a study keeps its own (the paper's Table 1 columns, the ladder's rows).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from softarm_fem.errors import SoftarmInputError


@dataclass(frozen=True)
class ControllerInfo:
    """What the framework knows of one controller, before it is built."""

    name: str  # the name on the command line, in JSON rows and in reports
    learned: bool  # True: a policy trained with rsl-rl (needs a policy directory); False: model-based
    summary: str  # one line for tables, legends and `--help`
    needs: tuple[str, ...] = ()  # the models it is built from: "reduced", "reduced_time", "tuning"
    start: str = "pcc"  # where its episodes start at rest: "pcc" (PCC IK of the first target), "reduced" (the
    # reduced model's IK at the stated payload: its own first command), "random" (the MDP's seeded random guess)


IK_OPEN_LOOP = "ik_open_loop"
FF_PCC = "ff_pcc"
FF_REDUCED = "ff_reduced"
FF_INTEGRAL = "ff_integral"
MPC = "mpc"
JACOBIAN_CLOSED_LOOP = "jacobian_closed_loop"
JACOBIAN_LOW_GAIN = "jacobian_low_gain"
RRL = "rrl"
RRL_FF_REDUCED = "rrl_ff_reduced"
RRL_FF_INTEGRAL = "rrl_ff_integral"
RL = "rl"

CONTROLLERS: dict[str, ControllerInfo] = {
    c.name: c
    for c in (
        ControllerInfo(IK_OPEN_LOOP, False, "PCC inverse kinematics of the current target, open loop"),
        ControllerInfo(
            FF_PCC, False, "PCC inverse kinematics of the target the arm's lag ahead (preview), open loop", ("tuning",)
        ),
        ControllerInfo(
            FF_REDUCED,
            False,
            "reduced-model inverse at the stated payload of the target the lag ahead, open loop",
            ("reduced", "tuning"),
            "reduced",
        ),
        ControllerInfo(
            FF_INTEGRAL,
            False,
            "ff_reduced + integral feedback through the reduced Jacobian, mode-filtered, tuned",
            ("reduced", "tuning"),
            "reduced",
        ),
        ControllerInfo(
            MPC,
            False,
            "model-predictive control on the dynamic reduced model (OSQP, Kalman filter)",
            ("reduced", "reduced_time", "tuning"),
            "reduced",
        ),
        ControllerInfo(JACOBIAN_CLOSED_LOOP, False, "damped-least-squares steps on the measured error (PCC Jacobian)"),
        ControllerInfo(
            JACOBIAN_LOW_GAIN, False, "jacobian_closed_loop at the gain tuned on the dynamic reduced model", ("tuning",)
        ),
        ControllerInfo(RRL, True, "residual RL: a PPO policy on top of the PCC IK prior"),
        ControllerInfo(
            RRL_FF_REDUCED,
            True,
            "residual RL in time on ff_reduced: a PPO residual on the reduced model's feedforward with preview",
            ("reduced",),
            "reduced",
        ),
        ControllerInfo(
            RRL_FF_INTEGRAL,
            True,
            "residual RL in time on ff_integral: a PPO residual on the feedforward + filtered integral feedback",
            ("reduced",),
            "reduced",
        ),
        ControllerInfo(RL, True, "RL from scratch: a PPO policy from a seeded random guess", start="random"),
    )
}
"""Every controller, by name, in the order of the evaluations' tables."""

CONTROLLER_NAMES: tuple[str, ...] = tuple(CONTROLLERS)
"""The controller names, in table order."""

MODEL_BASED: tuple[str, ...] = tuple(n for n, c in CONTROLLERS.items() if not c.learned)
"""The controllers that need no trained policy."""

LEARNED: tuple[str, ...] = tuple(n for n, c in CONTROLLERS.items() if c.learned)
"""The controllers that are trained policies."""


def check_controllers(names: Iterable[str], valid: Sequence[str] = CONTROLLER_NAMES) -> tuple[str, ...]:
    """`names` as a tuple, each checked against the registry and against `valid`, the controllers an evaluation can
    run (default: every controller).

    Raises:
        SoftarmInputError: a name that is not a controller, one that this evaluation cannot run, or a name given
            twice; the message lists the valid ones.
    """
    out = tuple(names)
    choices = f"valid controllers: {', '.join(valid)}"
    unknown = [n for n in out if n not in CONTROLLERS]
    if unknown:
        raise SoftarmInputError(f"unknown {_controllers(unknown)}; {choices}")
    elsewhere = [n for n in out if n not in valid]
    if elsewhere:
        raise SoftarmInputError(f"{_controllers(elsewhere)} cannot run in this evaluation; {choices}")
    twice = list(dict.fromkeys(n for n in out if out.count(n) > 1))
    if twice:
        raise SoftarmInputError(f"{_controllers(twice)} named more than once; {choices}")
    return out


def _controllers(names: Sequence[str]) -> str:
    """The names as a phrase: controller 'a', or controllers 'a', 'b'."""
    return f"controller{'s' if len(names) > 1 else ''} {', '.join(map(repr, names))}"


def controller_help(names: Iterable[str]) -> str:
    """One `--help` sentence on `names`: each name with its summary, in the order given."""
    return "; ".join(f"{n}: {CONTROLLERS[n].summary}" for n in names)


__all__ = [
    "CONTROLLERS",
    "CONTROLLER_NAMES",
    "FF_INTEGRAL",
    "FF_PCC",
    "FF_REDUCED",
    "IK_OPEN_LOOP",
    "JACOBIAN_CLOSED_LOOP",
    "JACOBIAN_LOW_GAIN",
    "MPC",
    "LEARNED",
    "MODEL_BASED",
    "RL",
    "RRL",
    "RRL_FF_INTEGRAL",
    "RRL_FF_REDUCED",
    "ControllerInfo",
    "check_controllers",
    "controller_help",
]
