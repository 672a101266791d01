"""Where the commands put and look for their artifacts by default: one layout, shared by every command.

`softarm pipeline` writes everything under `OUT_DIR`; its calibration stage writes into `OUT_DIR / CALIBRATE_SUBDIR`,
which is also where `softarm calibrate` writes and where `softarm train` and `softarm bench` look for the reduced
model, so the commands chain without flags.
"""

from __future__ import annotations

from pathlib import Path

OUT_DIR = Path("softarm-out")
"""Default output folder of `softarm pipeline`."""

CALIBRATE_SUBDIR = "calibrate"
"""The calibration stage's folder inside an output folder."""

REDUCED_SUBDIR = "reduced"
"""The reduced-model artifact's folder inside a calibration folder."""

REDUCED_TIME_SUBDIR = "reduced_time"
"""The dynamic reduced-model artifact's folder inside a calibration folder (`softarm calibrate --in-time`)."""

CALIBRATE_DIR = OUT_DIR / CALIBRATE_SUBDIR
"""Default output folder of `softarm calibrate`."""

REDUCED_ARTIFACT = CALIBRATE_DIR / REDUCED_SUBDIR
"""Default reduced-model artifact of `softarm train` and `softarm bench`."""

REDUCED_TIME_ARTIFACT = CALIBRATE_DIR / REDUCED_TIME_SUBDIR
"""Default dynamic reduced-model artifact of `softarm train --level reduced_time`."""

TUNING_DEFAULT = CALIBRATE_DIR / "tuning.json"
"""Default tuning file of the model-based controllers in time (`softarm tune`, read by `softarm evaluate --time`)."""

__all__ = [
    "CALIBRATE_DIR",
    "CALIBRATE_SUBDIR",
    "OUT_DIR",
    "REDUCED_ARTIFACT",
    "REDUCED_SUBDIR",
    "REDUCED_TIME_ARTIFACT",
    "REDUCED_TIME_SUBDIR",
    "TUNING_DEFAULT",
]
