"""`softarm calibrate` interrupted twice (Ctrl-C, then SIGKILL of the driver) and resumed, run on a Dask cluster,
and run locally without interruption; and the full-size calibration serial and pooled: the FE datasets on disk are
byte-identical, file for file."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from validation.cli import main

SOFTARM = str(Path(sys.executable).with_name("softarm"))
ARGS = ["calibrate", "--samples", "48", "--holdout", "2", "--anchor-every", "25", "--trajectory-every", "25"]
ARGS += ["--steps", "50", "--chunk-size", "2", "--no-progress"]


def dataset_files(out: Path) -> dict[str, bytes]:
    root = out / "datasets"
    return {str(f.relative_to(root)): f.read_bytes() for f in sorted(root.rglob("*")) if f.is_file()}


def chunks(out: Path) -> int:
    return len(list((out / "datasets").rglob("chunk_*.npz")))


def start(out: Path) -> subprocess.Popen:
    argv = [SOFTARM, *ARGS, "--workers", "2", "--out", str(out)]
    return subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def wait_for(proc: subprocess.Popen, ready, timeout: float = 300.0) -> None:
    deadline = time.monotonic() + timeout
    while not ready() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert proc.poll() is None, f"finished before it could be interrupted: {proc.communicate()}"


@pytest.mark.slow
def test_interrupted_resumed_dask_and_local_calibrations_write_identical_datasets(tmp_path):
    distributed = pytest.importorskip("distributed")
    pytest.importorskip("exudyn")
    local = tmp_path / "local"
    assert main([*ARGS, "--workers", "2", "--out", str(local)]) == 0
    reference = dataset_files(local)
    assert sum(name.endswith(".npz") for name in reference) > 10

    resumed = tmp_path / "resumed"
    proc = start(resumed)
    wait_for(proc, lambda: chunks(resumed) >= 2)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C in a terminal reaches the whole process group
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err, err
    first = chunks(resumed)

    proc = start(resumed)
    wait_for(proc, lambda: chunks(resumed) >= first + 2)
    os.kill(proc.pid, signal.SIGKILL)  # the driver alone: its workers must notice and exit
    proc.communicate(timeout=120)  # returns once no process holds the driver's stdout and stderr: workers gone
    assert 0 < chunks(resumed) < sum(name.endswith(".npz") for name in reference)
    assert main([*ARGS, "--workers", "2", "--out", str(resumed)]) == 0
    assert dataset_files(resumed) == reference

    dask_out = tmp_path / "dask"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as c:
        assert main([*ARGS, "--scheduler", c.scheduler_address, "--out", str(dask_out)]) == 0
    assert dataset_files(dask_out) == reference


@pytest.mark.slow
def test_the_full_calibration_is_byte_identical_serial_and_pooled(tmp_path):
    """The hard near-trajectory solves (50-97 Newton iterations), all of the default calibration's (every trajectory
    point and every anchor, beside 256 Sobol samples instead of 2,048), show whether a chunk's answer depends on what
    its worker solved before: a serial run (one plant history) and a 2-worker pool (another) must write the same
    bytes."""
    pytest.importorskip("exudyn")
    full = ["calibrate", "--samples", "256", "--holdout", "2", "--anchor-every", "1", "--trajectory-every", "1"]
    full += ["--steps", "40", "--no-progress"]
    assert main([*full, "--workers", "1", "--out", str(tmp_path / "serial")]) == 0
    assert main([*full, "--workers", "2", "--out", str(tmp_path / "pool")]) == 0
    serial, pooled = dataset_files(tmp_path / "serial"), dataset_files(tmp_path / "pool")
    # 256 samples and 500 anchors in 24 chunks of 32, the trajectory points in 13
    assert sum(name.startswith("train/chunks/") for name in serial) == 24
    assert sum(name.startswith("trajectories/chunks/") for name in serial) == 13
    assert [name for name in serial if serial[name] != pooled.get(name)] == []
