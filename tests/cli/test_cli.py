import json
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import qmc

import validation.cli
import validation.plots
from softarm_fem import default_arm, kinematics
from validation.cli import COMMAND_MODULES, build_parser, main
from validation.trajectories import circle, viviani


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
    assert data["fe_residual_mm"] <= 0.1  # softarm ik's stated FE-residual bar; the solve's own tolerance is 0.01 mm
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


def _pcc_cloud_mm(samples: int) -> np.ndarray:
    """The tips (samples, 3) [mm] of the PCC forward kinematics at scrambled-Sobol pressure sets (seed 0) over the
    default arm's pressure box: the cloud the workspace commands document, computed here from the kinematics alone."""
    spec = default_arm()
    lower, upper = spec.pressure_bounds
    p = lower + qmc.Sobol(d=6, scramble=True, seed=0).random(samples) * (upper - lower)
    return 1e3 * kinematics.tip_position(p, spec)


def _longest_arm_mm() -> tuple[np.ndarray, float]:
    """The base (3,) [mm] and the backbone length [mm] of the straight arm with every chamber at its upper bound.

    A chamber lengthens with its pressure and an arc is as long as the mean of its chambers, so no pose has a longer
    backbone; and no tip is farther from the base than its backbone is long (a chord is never longer than its arc).
    """
    spec = default_arm()
    upper = spec.pressure_bounds[1][None]
    backbone = 1e3 * kinematics.backbone(upper, spec, points_per_arc=4).positions[0]
    return backbone[0], float(np.linalg.norm(np.diff(backbone, axis=0), axis=1).sum())


def test_workspace_plot_shows_the_pcc_cloud_and_both_trajectories(tmp_path, monkeypatch):
    shown = []
    save = validation.plots.save_figure

    def keep(fig, path, **kwargs):  # what each view draws, read before the figure is saved and closed
        shown.extend(
            (
                ax.get_title(),
                [np.array(c.get_offsets()) for c in ax.collections],
                [ln.get_xydata() for ln in ax.lines],
            )
            for ax in fig.axes
        )
        return save(fig, path, **kwargs)

    monkeypatch.setattr(validation.plots, "save_figure", keep)
    png = tmp_path / "ws.png"
    assert main(["workspace", "--plot", str(png), "--samples", "512"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    cloud = _pcc_cloud_mm(512)
    assert [title for title, *_ in shown] == ["xy view", "xz view"]
    for (_, (scatter,), lines), (i, j) in zip(shown, ((0, 1), (0, 2)), strict=True):
        # the same kinematics on the same pressures, both in float64: equal to rounding (observed: bit for bit)
        np.testing.assert_allclose(scatter, cloud[:, [i, j]], rtol=0, atol=1e-9)
        for line, points in zip(lines, (circle(), viviani()), strict=True):
            np.testing.assert_allclose(line, 1e3 * points[:, [i, j]], rtol=0, atol=1e-9)
    # every plotted tip lies where the arm can reach (which bounds its radial reach and its depth too): within the
    # longest backbone of the base. A bound, not an estimate: 512 samples come within about 5 % of it (observed
    # 392 mm of 410 mm; the straight, fully pressurised arm is the one tip on it)
    (_, (xy,), _), (_, (xz,), _) = shown
    plotted = np.column_stack([xy, xz[:, 1]])
    base, reach = _longest_arm_mm()
    assert np.linalg.norm(plotted - base, axis=1).max() <= reach


def test_info_json(tmp_path):
    out = tmp_path / "info.json"
    assert main(["info", "--samples", "512", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert len(data["spec_hash"]) == 16
    ws = data["workspace_mm"]
    cloud = _pcc_cloud_mm(512)  # the extent of the cloud the command sampled, computed from the kinematics alone
    assert ws["samples"] == 512
    np.testing.assert_allclose(ws["lower"], cloud.min(0), rtol=0, atol=1e-9)
    np.testing.assert_allclose(ws["upper"], cloud.max(0), rtol=0, atol=1e-9)
    assert ws["max_radius"] == pytest.approx(np.hypot(cloud[:, 0], cloud[:, 1]).max(), abs=1e-9)
