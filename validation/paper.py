"""The published study this project rebuilds: its test conditions, its reported numbers and the targets set from them.

Source: "Residual Reinforcement Learning Based on Inverse ..." (residual RL with an inverse-kinematic prior, PPO, a
soft arm of two three-chamber pneumatic modules), ASME Journal of Dynamic Systems, Measurement, and Control 147(6):
061007, 2025, https://asmedigitalcollection.asme.org/dynamicsystems/article/147/6/061007/1218731.

Everything the code compares with the paper, and every acceptance target derived from it, lives here once; studies,
the pipeline and the report import it. Values are in the paper's units (mm, g) where they are printed beside ours,
and in SI where they configure a computation.
"""

from __future__ import annotations

from training.efficiency import THRESHOLDS_MM
from validation.studies.evaluation.registry import IK_OPEN_LOOP, RL, RRL
from validation.units import GRAM

PAYLOADS_G: tuple[float, ...] = (0.0, 100.0, 200.0, 300.0)
"""[g] the loads the paper tests every trajectory at (§3.2: 0-300 g in 100 g steps)."""

PAYLOADS_KG: tuple[float, ...] = tuple(g * GRAM for g in PAYLOADS_G)
"""[kg] the same loads in SI: the default payload grid of validation, calibration and evaluation."""

TRAJECTORY_POINTS = 50
"""[-] points per test trajectory (circle and Viviani curve), as in the paper."""

TABLE1_MM: dict[tuple[str, str], dict[int, float]] = {
    ("circle", RL): {0: 5.3, 100: 3.7, 200: 3.9, 300: 5.7},
    ("circle", RRL): {0: 4.8, 100: 5.1, 200: 4.8, 300: 6.3},
    ("viviani", RL): {0: 5.4, 100: 6.4, 200: 6.5, 300: 6.7},
    ("viviani", RRL): {0: 6.2, 100: 5.8, 200: 6.2, 300: 7.6},
    ("circle", IK_OPEN_LOOP): {0: 33.2, 100: 38.2, 200: 42.6, 300: 45.9},
    ("viviani", IK_OPEN_LOOP): {0: 52.5, 100: 57.3, 200: 61.7, 300: 65.4},
}
"""The paper's Table 1 [mm]: (trajectory, controller) -> payload [g] -> tracking MAE."""

IK_MAE_MM: dict[str, dict[int, float]] = {
    traj: rows for (traj, controller), rows in TABLE1_MM.items() if controller == IK_OPEN_LOOP
}
"""The inverse-kinematics rows of Table 1 [mm]: trajectory -> payload [g] -> MAE (the paper's Fig. 4)."""

RRL_ITERATIONS = 30_000
"""[-] training iterations after which the paper's RRL reaches its Table 1 precision."""

RL_ITERATIONS = 300_000
"""[-] training iterations the paper's model-free RL needs for the same precision."""

STEPS_RATIO = RRL_ITERATIONS / RL_ITERATIONS
"""[-] RRL / RL training effort (0.1: the paper's "90 % reduction in training time")."""

# ---------------------------------------------------------------------------------------------------- targets
EFFICIENCY_THRESHOLDS_MM: tuple[float, ...] = THRESHOLDS_MM
"""[mm] held-out MAEs whose first crossing measures training effort: a coarse one and the target (defined where the
training runner records them, `training.efficiency`)."""

TARGET_MAE_MM = EFFICIENCY_THRESHOLDS_MM[-1]
"""[mm] tracking MAE a trained RRL policy must reach on the FE ground truth (5 mm: the paper's best RRL rows are
4.8 mm)."""

TARGET_GAP_MM = 1.0
"""[mm] largest sim-to-sim gap (MAE on FE - MAE on the reduced model) a policy may show."""

TARGET_STEPS_RATIO = 0.2
"""[-] RRL must reach TARGET_MAE_MM in at most this fraction of RL's env steps (the paper reports 0.1)."""

TARGET_REDUCED_HOLDOUT_MM = 1.0
"""[mm] largest held-out MAE of the calibrated reduced model against FE, at every payload."""

__all__ = [
    "EFFICIENCY_THRESHOLDS_MM",
    "IK_MAE_MM",
    "PAYLOADS_G",
    "PAYLOADS_KG",
    "RL_ITERATIONS",
    "RRL_ITERATIONS",
    "STEPS_RATIO",
    "TABLE1_MM",
    "TARGET_GAP_MM",
    "TARGET_MAE_MM",
    "TARGET_REDUCED_HOLDOUT_MM",
    "TARGET_STEPS_RATIO",
    "TRAJECTORY_POINTS",
]
