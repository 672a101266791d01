import json
from pathlib import Path

import numpy as np
import pytest

import validation.cli
from validation.cli import COMMAND_MODULES, build_parser, main


def test_every_command_module_is_registered():
    modules = {p.stem for p in Path(validation.cli.__file__).parent.glob("*.py") if not p.stem.startswith("_")}
    assert modules == set(COMMAND_MODULES)
    sub = build_parser()._subparsers._group_actions[0]  # the one sub-parser group
    assert list(sub.choices) == COMMAND_MODULES


@pytest.mark.parametrize("name", COMMAND_MODULES)
def test_every_command_explains_itself(name, capsys):
    with pytest.raises(SystemExit) as info:
        main([name, "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: softarm {name}") and "--threads" in out
    assert len(out.splitlines()) > 4  # a description of the options, not just the usage line


def test_ik_json_and_exit_codes(tmp_path, capsys):
    out = tmp_path / "ik.json"
    assert main(["ik", "--target", "50,20,-330", "--mm", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert set(data) == {
        "level", "payload_g", "pressures_kpa", "tip_mm", "residual_mm", "success", "fe_tip_mm", "fe_residual_mm",
        "fe_solves",
    }  # fmt: skip
    assert len(data["pressures_kpa"]) == 6 and data["success"] is True
    # PCC ignores the arm's weight: its pressures leave the FE tip centimetres off, and the command says so
    assert data["fe_residual_mm"] > 10.0 and data["fe_solves"] == 0
    assert data["tip_mm"] == pytest.approx([50.0, 20.0, -330.0], abs=1e-5)
    assert "[kPa]" in capsys.readouterr().out  # units survive the terminal formatting
    # unreachable: closest tip, success false, non-zero exit
    assert main(["ik", "--target", "0.5,0,0", "--json", str(out)]) == 1
    assert json.loads(out.read_text())["success"] is False


def test_ik_on_the_fe_reaches_a_target_with_a_payload(tmp_path, capsys):
    # the reduced model here is the nominal physics without any FE fit (so the FE refinement has work to do)
    from fidelity_levels.fem import FEModel
    from fidelity_levels.reduced import ReducedModel
    from softarm_fem.spec import default_arm

    spec = default_arm()
    artifact = ReducedModel(spec).save(tmp_path / "reduced")
    out = tmp_path / "ik.json"
    argv = ["ik", "--level", "fem", "--payload", "200", "--target", "80,30,-360", "--mm", "--reduced", str(artifact)]
    assert main([*argv, "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["level"] == "fem" and data["success"] is True and data["fe_solves"] > 1
    assert data["fe_residual_mm"] <= 0.1  # the bar; the solve's own tolerance is 0.01 mm
    # an independent FE solve at the printed pressures puts the tip there with 200 g
    tip = FEModel(spec).tip_position(np.array([data["pressures_kpa"]]) * 1e3, np.array([0.2]))[0]
    assert np.linalg.norm(tip * 1e3 - [80.0, 30.0, -360.0]) <= 0.1
    assert "FE solves" in capsys.readouterr().out
    assert main(["ik", "--level", "fem", "--target", "80,30,-360", "--mm", "--reduced", str(tmp_path / "no")]) == 2
    assert "softarm calibrate" in capsys.readouterr().err


def test_bad_arm_file_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "arm.toml"
    bad.write_text("[segment]\nactive_length = -0.1\n")
    assert main(["ik", "--target", "0,0,-0.34", "--arm", str(bad)]) == 2
    assert "active_length = -0.1 m" in capsys.readouterr().err


def test_workspace_plot(tmp_path):
    png = tmp_path / "ws.png"
    assert main(["workspace", "--plot", str(png), "--samples", "512"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_info_json(tmp_path):
    out = tmp_path / "info.json"
    assert main(["info", "--samples", "512", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert len(data["spec_hash"]) == 16 and data["workspace_mm"]["max_radius"] > 200
