"""Tests for `fidelity_levels.sweep`: sample design, the chunked resumable store, local-pool and Dask sweeps.

The plant here is a cheap analytic stand-in (unit tests of the sweep machinery only); the real FE sweeps run in
`softarm calibrate` and in the slow end-to-end test of `tests/validation/test_calibration.py`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from fidelity_levels.sweep import (
    DRIVER_POLL_S,
    SampleDesign,
    SerialExecutor,
    design_samples,
    make_executor,
    run_sweep,
)
from softarm_fem.spec import default_arm


@dataclasses.dataclass(frozen=True)
class AnalyticSettings:
    """Settings of the analytic stand-in plant."""

    compliance: float = 0.05  # [m/kg] tip sag per kg of payload
    fail_above: float = 0.38  # [kg] samples with a payload above this and chamber 1 above 190 kPa "fail"


class AnalyticPlant:
    """A smooth analytic map (pressures, payload) -> tip, with forced failures, standing in for the FE model."""

    def __init__(self, spec, settings: AnalyticSettings) -> None:
        self.settings = settings
        rng = np.random.default_rng(7)
        self.a = rng.normal(size=(6, 3)) * 0.02  # [m] per 100 kPa
        self.builds = 1

    def solve_batch(self, pressures: np.ndarray, payload: np.ndarray) -> SimpleNamespace:
        x = pressures / 1e5
        tip = np.tanh(x) @ self.a + np.array([0.0, 0.0, -0.3])
        tip[:, 2] -= self.settings.compliance * payload * (1.0 + 0.1 * x[:, 0])
        failed = (payload > self.settings.fail_above) & (pressures[:, 0] > 190e3)
        tip[failed] = 1e9  # a diverged iterate: the sweep must not keep it
        return SimpleNamespace(
            tip=tip,
            converged=~failed,
            iterations=np.where(failed, 25, 3),
            residual=np.where(failed, 1e-2, 1e-10),
        )


def analytic_factory(spec, settings):
    return AnalyticPlant(spec, settings)


SPEC = default_arm()
SETTINGS = AnalyticSettings()
DESIGN = SampleDesign(n_sobol=600, n_per_anchor=5, seed=3)


def _inputs(design: SampleDesign = DESIGN):
    lower, upper = SPEC.pressure_bounds
    anchors = np.stack([lower + f * (upper - lower) for f in (0.1, 0.5, 0.9)])
    return design_samples(SPEC, design, anchors)


def _sweep(root, executor=None, **kw):
    p, m = _inputs()
    return run_sweep(
        root,
        SPEC,
        p,
        m,
        settings=SETTINGS,
        plant_factory=analytic_factory,
        design=DESIGN,
        executor=executor if executor is not None else SerialExecutor(),
        chunk_size=64,
        **kw,
    )


def _assert_same(a, b):
    np.testing.assert_array_equal(a.pressures, b.pressures)
    np.testing.assert_array_equal(a.payload, b.payload)
    np.testing.assert_array_equal(a.converged, b.converged)
    np.testing.assert_array_equal(a.tip, b.tip)  # NaN == NaN here
    np.testing.assert_array_equal(a.iterations, b.iterations)
    np.testing.assert_array_equal(a.force_residual, b.force_residual)


def test_design_is_bounded_seeded_and_complete():
    p, m = _inputs()
    lower, upper = SPEC.pressure_bounds
    assert p.shape == (600 + 15, 6) and m.shape == (615,)
    assert np.all(p >= lower) and np.all(p <= upper)
    assert m.min() >= 0.0 and m.max() <= 0.4
    # space-filling: every chamber's range and the payload range are covered to within a few percent
    assert np.all(p[:600].min(0) < lower + 0.02 * (upper - lower))
    assert np.all(p[:600].max(0) > upper - 0.02 * (upper - lower))
    assert m[:600].max() > 0.39
    p2, m2 = _inputs()
    np.testing.assert_array_equal(p, p2)
    np.testing.assert_array_equal(m, m2)
    p3, _ = design_samples(SPEC, dataclasses.replace(DESIGN, seed=4))
    assert not np.allclose(p3, p[:600])
    # anchor samples stay near their anchor (5 % spread of a 200 kPa range)
    anchor = lower + 0.5 * (upper - lower)
    assert np.abs(p[605:610] - anchor).max() < 0.05 * 200e3 * 5


def test_payload_levels_cross_every_pressure_set():
    design = SampleDesign(n_sobol=8, payload_levels=(0.0, 0.1, 0.3), n_per_anchor=0)
    p, m = design_samples(SPEC, design)
    assert p.shape == (24, 6)
    np.testing.assert_array_equal(m[:3], [0.0, 0.1, 0.3])
    np.testing.assert_array_equal(p[0], p[2])
    assert not np.array_equal(p[0], p[3])


def test_failed_samples_are_recorded_not_dropped(tmp_path):
    result, stats = _sweep(tmp_path / "ds")
    p, m = _inputs()
    expected_failed = (m > SETTINGS.fail_above) & (p[:, 0] > 190e3)
    assert expected_failed.sum() > 0, "the design must exercise the failure path"
    assert result.n_samples == len(m)
    np.testing.assert_array_equal(~result.converged, expected_failed)
    assert np.all(np.isnan(result.tip[expected_failed]))
    assert np.all(np.isfinite(result.tip[~expected_failed]))
    assert np.all(result.residual[expected_failed] == 1e-2)
    assert stats.solved_samples == len(m)


def test_interrupted_sweep_resumes_to_the_uninterrupted_result(tmp_path):
    reference, _ = _sweep(tmp_path / "ref")
    root = tmp_path / "interrupted"
    seen: list[int] = []

    def interrupt(k: int) -> None:
        seen.append(k)
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _sweep(root, on_chunk=interrupt)
    on_disk = sorted((root / "chunks").glob("chunk_*.npz"))
    assert len(on_disk) == 3
    assert not list((root / "chunks").glob(".*.tmp"))
    resumed, stats = _sweep(root)
    n_chunks = resumed.manifest["n_chunks"]
    assert stats.solved_chunks == n_chunks - 3
    _assert_same(resumed, reference)
    assert resumed.manifest_hash == reference.manifest_hash


def test_progress_counts_the_samples_this_call_solves(tmp_path):
    root = tmp_path / "ds"

    def interrupt(k: int) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _sweep(root, on_chunk=interrupt)  # one chunk stored
    calls: list[tuple[str, int, int]] = []
    resumed, stats = _sweep(root, progress=lambda *call: calls.append(call))
    todo = stats.solved_samples
    assert 0 < todo < resumed.n_samples  # the resumed call solves what is missing, not the whole dataset
    assert calls[0] == ("ds", 0, todo) and calls[-1] == ("ds", todo, todo)
    assert len(calls) == 1 + stats.solved_chunks  # the start, then once per stored chunk
    done = [c[1] for c in calls]
    assert all(b > a for a, b in zip(done, done[1:], strict=False)) and {c[2] for c in calls} == {todo}
    calls.clear()
    _sweep(root, progress=lambda *call: calls.append(call))
    assert calls == []  # a finished dataset solves nothing and reports nothing


def test_finished_dataset_is_never_rewritten(tmp_path):
    root = tmp_path / "ds"
    first, _ = _sweep(root)
    stamps = {f: f.stat().st_mtime_ns for f in (root / "chunks").iterdir()}
    again, stats = _sweep(root)
    assert stats.solved_chunks == 0
    assert {f: f.stat().st_mtime_ns for f in (root / "chunks").iterdir()} == stamps
    _assert_same(first, again)


def test_a_damaged_chunk_is_one_line_naming_the_file_and_the_remedy(tmp_path):
    from softarm_fem.errors import DamagedFileError

    root = tmp_path / "ds"
    _sweep(root)
    chunk = sorted((root / "chunks").glob("chunk_*.npz"))[1]
    chunk.write_bytes(chunk.read_bytes()[:100])
    with pytest.raises(DamagedFileError, match=f"chunk file {chunk} cannot be read .*; delete it to re-solve") as info:
        _sweep(root)
    assert "\n" not in str(info.value)


def test_mismatched_manifest_is_refused(tmp_path):
    root = tmp_path / "ds"
    _sweep(root)
    p, m = _inputs()
    other_arm = dataclasses.replace(SPEC, tip_mass=0.01)
    with pytest.raises(ValueError, match="spec_hash"):
        run_sweep(
            root,
            other_arm,
            p,
            m,
            settings=SETTINGS,
            plant_factory=analytic_factory,
            design=DESIGN,
            executor=SerialExecutor(),
            chunk_size=64,
        )
    with pytest.raises(ValueError, match="fe_settings.compliance"):
        run_sweep(
            root,
            SPEC,
            p,
            m,
            settings=AnalyticSettings(compliance=0.1),
            plant_factory=analytic_factory,
            design=DESIGN,
            executor=SerialExecutor(),
            chunk_size=64,
        )
    manifest = json.loads((root / "manifest.json").read_text())
    assert manifest["spec_hash"] == SPEC.spec_hash and manifest["seed"] == 3
    assert len(manifest["plant_source_digest"]) == 16 and manifest["plant"].endswith(":analytic_factory")
    assert set(manifest["versions"]) >= {"python", "numpy", "scipy", "exudyn"}


def test_local_process_pool_equals_serial(tmp_path):
    serial, _ = _sweep(tmp_path / "serial")
    with make_executor(workers=2) as pool:
        pooled, stats = _sweep(tmp_path / "pool", executor=pool, max_in_flight=3)  # a window smaller than the work
    _assert_same(pooled, serial)
    assert stats.worker_seconds > 0


def test_dask_local_cluster_equals_serial(tmp_path):
    distributed = pytest.importorskip("distributed")
    serial, _ = _sweep(tmp_path / "serial")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        # through the scheduler address, exactly as `softarm calibrate --scheduler tcp://...` does
        with make_executor(scheduler=cluster.scheduler_address) as ex:
            dasked, _ = _sweep(tmp_path / "dask", executor=ex)
    _assert_same(dasked, serial)


def test_fe_datasets_are_byte_identical_resumed_pooled_and_serial(tmp_path):
    """Every chunk starts cold on the real Exudyn plant, so its answers depend on the chunk alone: an interrupted and
    resumed sweep, a 2-worker process pool (which hands the chunks out in another order), a Dask cluster and a
    serial run agree
    bit for bit, as does a chunk solved right after another one in the same worker."""
    pytest.importorskip("exudyn")
    from fidelity_levels.sweep import default_plant_factory, solve_chunk

    p, m = design_samples(SPEC, SampleDesign(n_sobol=12, seed=5))
    kw = dict(plant_factory=default_plant_factory, chunk_size=4)
    reference, _ = run_sweep(tmp_path / "ref", SPEC, p, m, executor=SerialExecutor(), **kw)

    def interrupt(k: int) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(tmp_path / "cut", SPEC, p, m, on_chunk=interrupt, executor=SerialExecutor(), **kw)
    resumed, stats = run_sweep(tmp_path / "cut", SPEC, p, m, executor=SerialExecutor(), **kw)
    assert stats.solved_chunks == 2
    assert reference.converged.all()
    # each sample records the equilibrium residual it was accepted at, relative to the weight the arm carries: at
    # 1e-4 of the weight (< 1 mN on the 0.77 kg arm) times the tip compliance (< 0.02 m/N: 300 g sags the tip by
    # less than 60 mm), an unbalanced force moves the tip by less than 20 um, below the reduced model's 30 um error
    assert np.all(np.isfinite(reference.force_residual)) and reference.force_residual.max() < 1e-4
    _assert_same(resumed, reference)
    with make_executor(workers=2) as pool:
        pooled, _ = run_sweep(tmp_path / "pool", SPEC, p, m, executor=pool, **kw)
    _assert_same(pooled, reference)
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        with make_executor(scheduler=cluster.scheduler_address) as ex:
            dasked, _ = run_sweep(tmp_path / "dask", SPEC, p, m, executor=ex, **kw)
    _assert_same(dasked, reference)
    # the last chunk again, on this process's plant that has just solved the first one
    solve_chunk(SPEC, None, default_plant_factory, p[:4], m[:4])
    again = solve_chunk(SPEC, None, default_plant_factory, p[8:], m[8:])
    np.testing.assert_array_equal(again["tip"], reference.tip[8:])


_DRIVER = """
import time
from fidelity_levels.sweep import make_executor

with make_executor(workers=2) as pool:
    busy = [pool.submit(time.sleep, 120) for _ in range(2)]
    while len(pool._processes) < 2:  # the pool starts its workers on demand
        time.sleep(0.05)
    from multiprocessing import resource_tracker

    tracker = resource_tracker._resource_tracker._pid
    print(" ".join(str(p) for p in [*pool._processes, tracker] if p), flush=True)
    time.sleep(120)
"""


def _parent(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[1])


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")  # a zombie (exited, not yet reaped by init) counts as gone
    return not (stat.exists() and stat.read_text().split(")")[-1].split()[0] == "Z")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forkserver pool and /proc: Linux")
def test_workers_forkserver_and_resource_tracker_exit_when_the_driver_is_killed():
    proc = subprocess.Popen([sys.executable, "-c", _DRIVER], stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        *found, tracker = (int(p) for p in line.split())
        workers = set(found)
        forkservers = {_parent(p) for p in workers} - {proc.pid}
        assert len(workers) == 2 and all(_alive(p) for p in workers | forkservers), line
        forkservers.add(tracker)  # the resource tracker must go too
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 10 * DRIVER_POLL_S + 5.0
        while time.monotonic() < deadline and any(_alive(p) for p in workers | forkservers):
            time.sleep(0.2)
        assert not [p for p in workers | forkservers if _alive(p)], "orphaned pool processes"
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"n_sobol": -1}, r"SampleDesign.n_sobol = -1 \[-\] must be an integer >= 0"),
        ({"seed": 1.5}, r"SampleDesign.seed = 1.5 \[-\] must be an integer >= 0"),
        ({"payload_range": (0.3, 0.1)}, r"SampleDesign.payload_range = \(300, 100\) g must satisfy 0 g <= low <= high"),
        ({"payload_levels": (0.0, -0.1)}, r"SampleDesign.payload_levels = \[0.0, -100.0\] g must all be finite"),
        ({"anchor_spread": -0.1}, r"SampleDesign.anchor_spread = -0.1 \[-\] \(fraction of the pressure range\)"),
        ({"anchor_payload_spread": float("inf")}, r"SampleDesign.anchor_payload_spread = inf \[kg\] must be finite"),
    ],
)
def test_a_bad_design_is_refused_when_built(change, message):
    from softarm_fem.errors import SoftarmInputError

    with pytest.raises(SoftarmInputError, match=f"^{message}"):
        dataclasses.replace(DESIGN, **change)


def test_bad_sweep_inputs_are_input_errors(tmp_path):
    from softarm_fem.errors import SoftarmInputError

    p, m = _inputs()
    kw = dict(plant_factory=analytic_factory, settings=SETTINGS, executor=SerialExecutor())
    with pytest.raises(SoftarmInputError, match="payload has 3 samples but pressures"):
        run_sweep(tmp_path / "a", SPEC, p, m[:3], **kw)
    with pytest.raises(SoftarmInputError, match="payload -100 g is not finite and >= 0 g"):
        run_sweep(tmp_path / "b", SPEC, p, np.where(np.arange(len(m)) == 4, -0.1, m), **kw)
    with pytest.raises(SoftarmInputError, match=r"chunk_size = 0 \[-\] must be an integer >= 1"):
        run_sweep(tmp_path / "c", SPEC, p, m, chunk_size=0, **kw)
    with pytest.raises(SoftarmInputError, match=r"anchors have shape \(2, 5\); expected \(M, 6\) \[Pa\]"):
        design_samples(SPEC, DESIGN, np.zeros((2, 5)))
    assert not any((tmp_path / d).exists() for d in "abc")  # refused before anything was written
