"""`softarm train` end to end on the PCC level (exact IK, so quick): progress, summary and the JSON record."""

from __future__ import annotations

import json

from validation.cli import main


def test_softarm_train_writes_its_json_contract(tmp_path, capsys):
    out, record = tmp_path / "run", tmp_path / "train.json"
    argv = ["train", "--prior", "ik", "--level", "pcc", "--steps", "1", "--seed", "3", "--num-envs", "64"]
    assert main([*argv, "--out", str(out), "--json", str(record)]) == 0
    data = json.loads(record.read_text())
    assert set(data) == {
        "prior",
        "level",
        "seed",
        "env_steps",
        "wall_s",
        "final_mae_mm",
        "steps_to_mm",
        "steps_to_mm_interval",
        "checkpoint",
        "onnx",
    }
    assert data["prior"] == "ik" and data["level"] == "pcc" and data["seed"] == 3
    assert data["env_steps"] == 64 * 24  # one PPO iteration covers the 1-step budget
    assert set(data["steps_to_mm"]) == {"10", "5"}
    # On PCC its own IK is exact, so the held-out MAE is below 5 mm from the first evaluation (env step 0).
    assert data["steps_to_mm"] == {"10": 0, "5": 0}
    assert data["steps_to_mm_interval"] == {"10": [0, 0], "5": [0, 0]}  # crossed at the first evaluation
    assert (out / "policy.onnx").is_file() and data["onnx"] == str(out / "policy.onnx")
    assert "held-out MAE, final policy" in capsys.readouterr().out


def test_softarm_train_refuses_a_missing_reduced_model(tmp_path, capsys):
    assert main(["train", "--level", "reduced", "--reduced", str(tmp_path / "none"), "--out", str(tmp_path)]) == 2
    assert "softarm calibrate" in capsys.readouterr().err


def test_softarm_train_keeps_the_options_in_time_for_a_level_in_time(tmp_path, capsys):
    argv = ["train", "--level", "pcc", "--moving-target", "--out", str(tmp_path / "run")]
    assert main(argv) == 2
    assert "--moving-target belong to the MDP in time: add --level reduced_time" in capsys.readouterr().err
    argv = ["train", "--level", "reduced_time", "--reduced-time", str(tmp_path / "none"), "--out", str(tmp_path)]
    assert main(argv) == 2
    assert "softarm calibrate --in-time" in capsys.readouterr().err
