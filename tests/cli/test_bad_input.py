"""Every user mistake through the `softarm` entry point: one line on stderr, no traceback, exit status 2.

Most cases call `validation.cli.main` in this process (the function the console script runs), so an uncaught
exception fails the test with its traceback; `test_the_console_script_itself` runs the installed script once, and
the Ctrl-C tests run it in their own process group, as a terminal would.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from unittest import mock

import pytest

from softarm_fem.beam import BeamChain
from validation.cli import main

SOFTARM = str(Path(sys.executable).with_name("softarm"))


def _no_fe_model(*args: object, **kwargs: object) -> None:
    raise AssertionError("an FE model was built before the mistake was refused")


def one_line_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run `softarm argv`; assert exit status 2 and exactly one line on stderr, said before any FE model was built
    (every FE solve, static, in time or modal, starts from a `BeamChain`); return that line."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as info, mock.patch.object(BeamChain, "__init__", _no_fe_model):
        sys.exit(main(argv))
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert info.value.code == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith((f"softarm {argv[0]}: error: ", "softarm: error: ")), lines[0]
    return lines[0]


def write(tmp_path: Path, text: str | bytes, name: str = "arm.toml") -> str:
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return str(path)


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["ik", "--target", "0.1,0.0"], "--target '0.1,0.0' has 2 numbers; it must be 3 comma-separated numbers [m]"),
        (["ik", "--target", "a,b,c"], "--target 'a,b,c' must be comma-separated numbers [m]"),
        (["ik", "--target", "0.1,nan,0", "--mm"], "must be comma-separated numbers [mm]: nan is not a finite number"),
        (["ik", "--target", "1_00,0,-300", "--mm"], "'1_00' is not a number; write numbers as 12, -0.5 or 1.5e-3"),
        (["ik", "--target", "100,,-300", "--mm"], "--target '100,,-300' has an empty item (item 2)"),
        (["validate", "--payloads", "abc"], "--payloads 'abc' must be comma-separated numbers [g]"),
        (["validate", "--payloads", ""], "--payloads '' is empty"),
        (["validate", "--trajectories", "square"], "--trajectories: unknown 'square'; valid: circle, viviani"),
        (["validate", "--levels", ""], "--levels '' is empty"),
        (["evaluate", "--plants", "robot"], "--plants: unknown 'robot'; valid: reduced, fem"),
        (["train", "--num-envs", "0"], "argument --num-envs: 0 must be an integer >= 1"),
        (["train", "--steps", "-5"], "argument --steps: -5 must be an integer >= 1"),
        (["train", "--stop-at-mm", "nan"], "argument --stop-at-mm: nan is not a finite number [mm]"),
        (["train", "--preview-steps", "0"], "argument --preview-steps: 0 must be an integer >= 1"),
        (
            ["train", "--level", "pcc", "--prior", "ff_reduced"],
            "--prior ff_reduced belong to the MDP in time: add --level",
        ),
        (["train", "--level", "pcc", "--observation", "preview"], "--observation preview belong to the MDP in time"),
        (["info", "--threads", "1_0"], "argument --threads: '1_0' is not an integer"),
        (["evaluate", "--points", "100000000"], "points 100000000 must be an integer in [1, 1000]"),
        (["train", "--device", "gpu"], "--device 'gpu' is not cpu, cuda or cuda:N"),
        (["calibrate", "--samples", "8"], "--samples 8 is too small"),
        (["calibrate", "--workers", "0"], "argument --workers: 0 must be an integer >= 1"),
        (["calibrate", "--scheduler", "localhost"], "--scheduler 'localhost' is not an address like tcp://host:8786"),
        (["calibrate", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler tcp://127.0.0.1:1: no Dask scheduler answers"),
        (["info", "--threads", "0"], "argument --threads: 0 must be an integer >= 1"),
        (["info", "--bogus"], "unrecognized arguments: --bogus"),
        (["pipeline", "--device", "cuda:x"], "--device 'cuda:x' is not cpu, cuda or cuda:N"),
    ],
)
def test_bad_flags(argv, expected, capsys):
    assert expected in one_line_error(argv, capsys)


@pytest.mark.parametrize(
    ("toml", "expected"),
    [
        ('[segment]\nactive_length = "0.140"', "segment.active_length = '0.140' is a string; it must be a number in m"),
        ('pressure_max = ["200e3", "200e3", "200e3", "200e3", "200e3", "200e3"]', "pressure_max[0] = '200e3' is a str"),
        ("segment = 1", "[segment] must be a table of fields"),
        ("", "sets no field; to use the default arm leave out --arm"),
        ("tip_mass = 300", "tip_mass = 300 kg is outside the plausible range [0, 5] kg for a soft arm; probably g"),
        ("tip_mass = true", "tip_mass = True is a boolean"),
        ("[segment]\nactive_length = 140.0", "active_length = 140 m is outside the plausible range [1, 2000] mm"),
        ("pressure_max = 200", "pressure_max[0] = 200 Pa is outside the plausible range [1, 2000] kPa"),
        ("pressure_max = 200e9", "pressure_max[0] = 2e+11 Pa is outside the plausible range [1, 2000] kPa"),
        ("[mounting]\ngravity = [0.0, 0.0, -9810.0]", "|gravity| = 9810 m/s^2 is outside"),
        ("[connector]\nmass = 30.0", "connector.mass = 30 kg is outside the plausible range [0, 5] kg"),
        ("[material]\ndamping_ratio = 50", "damping_ratio = 50 is outside the plausible range [0, 1]"),
        ("name = 123", "name = 123 must be a non-empty string"),
        ("[mounting]\nbase_rotation = [[1.0, 0.0, 0.0], [0.0, -1.0], [0.0, 0.0, -1.0]]", "base_rotation[1] has 2"),
        ("colour = 'red'", "unknown arm field 'colour'"),
        ("name = ", "is not valid TOML"),
        ("pressure_min = 100e3\npressure_max = 100e3", "pressure_min[0] = pressure_max[0] = 100 kPa: chamber 1's"),
        ("[material]\nshear_modulus = 100e6", "cannot be actuated: its strongest chamber"),
        ("pressure_max = 2000e3", "mm behind its mounting plane, through the mount it is fixed to"),
    ],
)
def test_bad_arm_descriptions_name_the_file_the_field_the_value_and_its_unit(toml, expected, tmp_path, capsys):
    path = write(tmp_path, toml)
    line = one_line_error(["info", "--arm", path], capsys)
    assert expected in line and path in line


def test_arm_paths_that_are_not_toml_files(tmp_path, capsys):
    assert "does not exist" in one_line_error(["info", "--arm", str(tmp_path / "missing.toml")], capsys)
    assert "is a directory; give the TOML file itself" in one_line_error(["info", "--arm", str(tmp_path)], capsys)
    assert "is not a regular file" in one_line_error(["info", "--arm", "/dev/null"], capsys)
    binary = write(tmp_path, b'name = "x"\n\x89PNG\r\n\x1a\n\x00')
    assert f"{binary} is not UTF-8 text (byte 11 is 0x89)" in one_line_error(["info", "--arm", binary], capsys)


def test_a_toml_with_a_byte_order_mark_is_read(tmp_path, capsys):
    path = write(tmp_path, "\ufeffname = 'bom-arm'\n".encode())
    assert main(["info", "--arm", path, "--samples", "16"]) == 0
    assert "bom-arm" in capsys.readouterr().out


def test_json_pointing_at_a_directory_is_refused_before_any_work(tmp_path, capsys):
    started = time.perf_counter()
    line = one_line_error(["verify", "--json", str(tmp_path)], capsys)
    assert "is a directory; give a file name such as" in line
    assert time.perf_counter() - started < 5.0, "the full verification suite ran before the --json check"
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert "is a file, not a directory" in one_line_error(["info", "--json", str(blocker / "out.json")], capsys)


def test_train_into_an_existing_run_without_resume_and_resume_of_nothing(tmp_path, capsys):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.json").write_text("{}")
    line = one_line_error(["train", "--level", "pcc", "--out", str(run_dir)], capsys)
    assert "already holds a training run; pass --resume" in line
    line = one_line_error(["train", "--level", "pcc", "--out", str(tmp_path / "empty"), "--resume"], capsys)
    assert "holds no training run to continue" in line


def test_train_on_a_missing_reduced_model(tmp_path, capsys):
    line = one_line_error(["train", "--reduced", str(tmp_path / "none"), "--out", str(tmp_path / "r")], capsys)
    assert "no calibrated reduced model at" in line


@pytest.fixture(scope="module")
def policy_dir(tmp_path_factory) -> Path:
    """A real (one-iteration) policy directory from `softarm train` on the PCC level."""
    out = tmp_path_factory.mktemp("policy") / "rrl"
    argv = ["train", "--level", "pcc", "--steps", "64", "--num-envs", "8", "--out", str(out)]
    assert main(argv) == 0
    return out


def _evaluate(policy: Path) -> list[str]:
    return ["evaluate", "--policy", str(policy), "--plants", "reduced", "--points", "2"]


def test_a_pickled_weights_file_is_refused_without_being_unpickled(policy_dir, tmp_path, capsys):
    import shutil

    bad = tmp_path / "pickled"
    shutil.copytree(policy_dir, bad)
    meta = json.loads((bad / "policy.json").read_text())
    weights = bad / next(name for name in meta["sha256"] if name.endswith(".pt"))
    marker = tmp_path / "unpickled"
    weights.write_bytes(_pickle_that_touches(marker))
    line = one_line_error(_evaluate(bad), capsys)
    assert str(weights) in line and ("SHA-256" in line or "sha256" in line.lower())
    # the same file with a matching hash recorded: weights_only loading still refuses to run its code
    from softarm_fem.provenance import sha256_file, with_digest

    meta["sha256"][weights.name] = sha256_file(weights)
    (bad / "policy.json").write_text(json.dumps(with_digest(meta)))
    line = one_line_error(_evaluate(bad), capsys)
    assert str(weights) in line
    assert not marker.exists(), "loading a policy ran code from its weights file"


def _pickle_that_touches(marker: Path) -> bytes:
    import pickle

    class Touch:
        def __reduce__(self):
            return (Path.touch, (marker,))

    return pickle.dumps({"actor": Touch()})


def test_a_truncated_checkpoint_is_refused(policy_dir, tmp_path, capsys):
    import shutil

    bad = tmp_path / "truncated"
    shutil.copytree(policy_dir, bad)
    meta = json.loads((bad / "policy.json").read_text())
    name = next(name for name in meta["sha256"] if name.endswith(".pt"))
    data = (bad / name).read_bytes()
    (bad / name).write_bytes(data[: len(data) // 2])
    assert str(bad / name) in one_line_error(_evaluate(bad), capsys)


def test_the_console_script_itself(tmp_path):
    proc = subprocess.run([SOFTARM, "ik", "--target", "0.1,0.0"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "softarm ik: error: --target '0.1,0.0' has 2 numbers; it must be 3 comma-separated numbers [m]"
    ]


def _interrupt(argv: list[str], ready, timeout: float = 180.0) -> subprocess.CompletedProcess:
    """Start `softarm argv` in its own process group, wait until `ready()`, then Ctrl-C the whole group."""
    proc = subprocess.Popen(
        [SOFTARM, *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    deadline = time.monotonic() + timeout
    while not ready() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert proc.poll() is None, f"finished before it could be interrupted: {proc.communicate()}"
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def test_ctrl_c_during_train_says_where_it_stopped_and_how_to_resume(tmp_path):
    out = tmp_path / "run"
    argv = ["train", "--level", "pcc", "--steps", "100000000", "--num-envs", "8", "--out", str(out)]
    proc = _interrupt(argv, lambda: (out / "model_latest.pt").exists())
    assert proc.returncode == 130, proc.stderr
    assert "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("softarm train: interrupted (Ctrl-C); the last checkpoint is ")
    assert f"--out {out} --resume" in last


def test_ctrl_c_during_calibrate_keeps_the_finished_chunks(tmp_path):
    out = tmp_path / "cal"
    argv = ["calibrate", "--samples", "400", "--chunk-size", "4", "--workers", "2", "--out", str(out), "--no-progress"]
    proc = _interrupt(argv, lambda: any(out.rglob("chunk_*.npz")))
    assert proc.returncode == 130, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("softarm calibrate: interrupted (Ctrl-C); the FE chunks finished so far are kept in")


def test_an_edited_policy_record_or_config_is_refused(policy_dir, tmp_path, capsys):
    import shutil

    edited = tmp_path / "edited"
    shutil.copytree(policy_dir, edited)
    meta = json.loads((edited / "policy.json").read_text())
    (edited / "policy.json").write_text(json.dumps({**meta, "prior": "none"}))
    assert "policy.json does not match its recorded digest" in one_line_error(_evaluate(edited), capsys)
    shutil.copy(policy_dir / "policy.json", edited / "policy.json")
    config = json.loads((edited / "config.json").read_text())
    config["train_config"]["env"]["action_scale"] *= 2
    (edited / "config.json").write_text(json.dumps(config))
    assert "config.json is missing or does not match the SHA-256" in one_line_error(_evaluate(edited), capsys)


def _rewritten(policy_dir: Path, tmp_path: Path, name: str, change) -> Path:
    """A copy of the policy directory whose policy.json is changed by `change(meta)` and given a fresh digest (a
    record written wrong, not one damaged in transit: the digest cannot catch it, the field checks must)."""
    import shutil

    from softarm_fem.provenance import with_digest

    out = tmp_path / name
    shutil.copytree(policy_dir, out)
    meta = json.loads((out / "policy.json").read_text())
    change(meta)
    (out / "policy.json").write_text(json.dumps(with_digest({k: v for k, v in meta.items() if k != "metadata_sha256"})))
    return out


@pytest.mark.parametrize(
    ("name", "change", "expected"),
    [
        ("null-hash", lambda m: m["sha256"].update({m["checkpoint"]: None}), "field $.sha256['model_"),
        ("no-onnx-hash", lambda m: m["sha256"].pop("policy.onnx"), "field $.sha256.policy.onnx is missing"),
        ("no-hashes", lambda m: m.update(sha256=None), "field $.sha256 is wrong (expected object; it holds None)"),
        ("outside", lambda m: m.update(checkpoint="../../x.pt"), "field $.checkpoint is wrong (expected to match"),
        ("absolute", lambda m: m.update(checkpoint="/etc/passwd"), "it holds '/etc/passwd'"),
        ("steps", lambda m: m.update(env_steps=-1), "field $.env_steps is wrong (expected >= 0; it holds -1)"),
    ],
)
def test_a_policy_record_written_wrong_is_refused_naming_the_field(
    policy_dir, tmp_path, capsys, name, change, expected
):
    assert expected in one_line_error(_evaluate(_rewritten(policy_dir, tmp_path, name, change)), capsys)


def test_the_deployed_onnx_file_is_checked_against_its_hash(policy_dir, tmp_path, capsys):
    import shutil

    bad = tmp_path / "onnx"
    shutil.copytree(policy_dir, bad)
    (bad / "policy.onnx").write_bytes(b"garbage")
    assert "policy.onnx is missing or does not match the SHA-256" in one_line_error(_evaluate(bad), capsys)


def test_nan_weights_are_refused_at_load_though_their_hash_matches(policy_dir, tmp_path, capsys):
    import torch

    from softarm_fem.provenance import load_tensors, sha256_file

    bad = _rewritten(policy_dir, tmp_path, "nan", lambda m: None)
    meta = json.loads((bad / "policy.json").read_text())
    state = load_tensors(bad / meta["checkpoint"])
    first = next(iter(state["actor_state_dict"]))
    state["actor_state_dict"][first] = torch.full_like(state["actor_state_dict"][first], float("nan"))
    torch.save(state, bad / meta["checkpoint"])
    recorded = _rewritten(
        bad, tmp_path, "nan2", lambda m: m["sha256"].update({m["checkpoint"]: sha256_file(bad / m["checkpoint"])})
    )
    assert f"{first} holds NaN or infinite values" in one_line_error(_evaluate(recorded), capsys)


def test_target_files_whose_figures_would_share_a_name_are_refused(tmp_path, capsys):
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "square.csv").write_text("x_mm,y_mm,z_mm\n40,40,-360\n-40,40,-360\n")
    (tmp_path / "circle.csv").write_text("x_mm,y_mm,z_mm\n40,40,-360\n")
    a, b, c = (str(tmp_path / n) for n in ("a/square.csv", "b/square.csv", "circle.csv"))
    line = one_line_error(["validate", "--levels", "pcc", "--targets", f"{a},{b}"], capsys)
    assert f"--targets {b!r} and {a!r} are both named 'square'" in line and "rename one" in line
    line = one_line_error(["validate", "--levels", "pcc", "--targets", c], capsys)
    assert f"--targets {c!r} and 'circle' are both named 'circle'" in line
