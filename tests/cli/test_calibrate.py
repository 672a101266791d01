"""`softarm calibrate --in-time` (the reduced model in time) and its deprecated spelling `--dynamics`: both reach the
same command, the old one with a line saying so; the options of the model in time without the flag are refused."""

from __future__ import annotations

import sys

import pytest

from validation.cli import main


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, list[str]]:
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        sys.exit(main(argv))
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return int(info.value.code), [line for line in err.splitlines() if line.strip()]


@pytest.mark.parametrize("flag", ["--in-time", "--dynamics"])
def test_both_spellings_reach_the_calibration_in_time(flag, tmp_path, capsys):
    # a missing static artifact is refused by the calibration in time itself, before any FE work
    code, lines = _run(["calibrate", flag, "--reduced", str(tmp_path / "none"), "--out", str(tmp_path)], capsys)
    assert code == 2
    assert lines[-1] == f"softarm calibrate: error: no reduced-model artifact at {tmp_path / 'none'} " + (
        "(expected metadata.json and weights.pt)"
    )
    deprecated = [line for line in lines if "deprecated" in line]
    assert deprecated == (
        ["softarm calibrate: --dynamics is deprecated and will be removed; use --in-time"] * (flag == "--dynamics")
    )


@pytest.mark.parametrize(
    "option", [["--transients", "4"], ["--reduced", "somewhere"], ["--no-score"], ["--swing-axes", "radial"]]
)
def test_the_options_in_time_need_the_flag(option, capsys):
    code, lines = _run(["calibrate", *option], capsys)
    assert code == 2
    assert lines == [
        "softarm calibrate: error: --transients, --reduced, --swing-axes and --no-score belong to --in-time; add "
        "--in-time or leave them out"
    ]
