"""The sweep driver: solve every sample not yet on disk, chunk by chunk, on an executor, and store the chunks."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import ArmSpec

from .design import SampleDesign, design_samples
from .executors import make_executor
from .manifest import PlantFactory, build_manifest
from .store import SweepDataset, SweepResult
from .workers import default_plant_factory, solve_chunk

SweepProgress = Callable[[str, int, int], None]
"""``progress(dataset, done, total)``: the dataset folder's name and how many of the `total` samples [-] that this
call solves are solved; called before the first chunk (done 0) and after each chunk is stored. The CLI draws it as
a progress bar (`validation.cli`)."""


@dataclass(frozen=True)
class SweepStats:
    """What a `run_sweep` call did."""

    solved_chunks: int  # [-] chunks solved by this call (0 for a finished dataset)
    solved_samples: int  # [-]
    wall_seconds: float  # [s] driver wall time of this call
    worker_seconds: float  # [s] summed chunk wall time on the workers


def run_sweep(
    root: str | Path,
    spec: ArmSpec,
    pressures: np.ndarray,
    payload: np.ndarray,
    *,
    settings: Any = None,
    plant_factory: PlantFactory = default_plant_factory,
    design: SampleDesign | dict[str, Any] | None = None,
    executor: cf.Executor | None = None,
    chunk_size: int = 128,
    progress: SweepProgress | None = None,
    on_chunk: Callable[[int], None] | None = None,
    max_in_flight: int = 256,
) -> tuple[SweepResult, SweepStats]:
    """Solve every sample not yet on disk, chunk by chunk, and return the whole dataset.

    Args:
        root: dataset folder (created, or resumed if it holds the same sweep).
        spec: the arm.
        pressures: (N, 6) [Pa], within the arm's bounds.
        payload: (N,) [kg].
        settings: the plant's settings (e.g. `FESettings`), picklable; recorded in the manifest.
        plant_factory: module-level callable `(spec, settings) -> plant` (see `PlantFactory`).
        design: the sample design that produced the inputs, recorded in the manifest.
        executor: where chunks run; None = `make_executor()` (local pool, one worker per core).
        chunk_size: samples per task [-].
        progress: told how far the sweep is (`SweepProgress`); None: nothing is reported.
        on_chunk: called with each chunk index after it is stored (hooks for reports and tests).
        max_in_flight: chunks submitted but not yet stored, at most (keep it a few times the worker count).

    Returns:
        (the dataset, what this call did).

    Raises:
        SoftarmInputError: the folder holds a different sweep, or inputs are out of range.
    """
    p = spec.validate_pressures(pressures)
    m = np.asarray(payload, dtype=float).reshape(-1)
    if len(m) != len(p):
        raise SoftarmInputError(f"payload has {len(m)} samples but pressures {len(p)}; expected one payload [kg] each")
    if np.any(~np.isfinite(m) | (m < 0)):
        bad = m[~np.isfinite(m) | (m < 0)]
        raise SoftarmInputError(f"payload {bad[0] * 1e3:g} g is not finite and >= 0 g ({len(bad)} such samples)")
    for name, value in (("chunk_size", chunk_size), ("max_in_flight", max_in_flight)):
        if value < 1:
            raise SoftarmInputError(f"{name} = {value} [-] must be an integer >= 1")
    manifest = build_manifest(spec, settings, plant_factory, p, m, chunk_size, design)
    ds = SweepDataset.create_or_open(root, manifest, p, m)
    todo = ds.missing_chunks()
    t0 = time.perf_counter()
    worker_seconds = 0.0
    if todo:
        with contextlib.ExitStack() as stack:
            ex = executor if executor is not None else stack.enter_context(make_executor())
            worker_seconds = _drive(ds, spec, settings, plant_factory, ex, todo, progress, on_chunk, max_in_flight)
    stats = SweepStats(
        solved_chunks=len(todo),
        solved_samples=sum(ds.chunk_slice(k).stop - ds.chunk_slice(k).start for k in todo),
        wall_seconds=time.perf_counter() - t0,
        worker_seconds=worker_seconds,
    )
    return ds.load(), stats


def _drive(
    ds: SweepDataset,
    spec: ArmSpec,
    settings: Any,
    plant_factory: PlantFactory,
    ex: cf.Executor,
    todo: list[int],
    progress: SweepProgress | None,
    on_chunk: Callable[[int], None] | None,
    max_in_flight: int,
) -> float:
    # a sliding window of submitted chunks: a 10^6-sample sweep never queues every task (and its inputs) at once
    pending: dict[cf.Future, int] = {}
    queue = list(reversed(todo))
    worker_seconds = 0.0
    total = sum(_len(ds.chunk_slice(k)) for k in todo)
    done_samples = 0

    def submit() -> None:
        while queue and len(pending) < max_in_flight:
            k = queue.pop()
            sl = ds.chunk_slice(k)
            pending[ex.submit(solve_chunk, spec, settings, plant_factory, ds.pressures[sl], ds.payload[sl])] = k

    try:
        if progress is not None:
            progress(ds.root.name, 0, total)
        submit()
        while pending:
            done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                k = pending.pop(fut)
                result = fut.result()
                worker_seconds += float(result.pop("seconds")[0])
                ds.write_chunk(k, result)
                done_samples += _len(ds.chunk_slice(k))
                if progress is not None:
                    progress(ds.root.name, done_samples, total)
                if on_chunk is not None:
                    on_chunk(k)
            submit()
    except BaseException:
        for fut in pending:
            fut.cancel()
        raise
    return worker_seconds


def _len(sl: slice) -> int:
    return sl.stop - sl.start


def generate_dataset(
    root: str | Path,
    spec: ArmSpec,
    design: SampleDesign,
    *,
    anchors: np.ndarray | None = None,
    anchor_payload: np.ndarray | None = None,
    settings: Any = None,
    plant_factory: PlantFactory = default_plant_factory,
    executor: cf.Executor | None = None,
    chunk_size: int = 128,
    progress: SweepProgress | None = None,
) -> tuple[SweepResult, SweepStats]:
    """`design_samples` then `run_sweep`: create, resume or reuse the dataset of a design at `root`."""
    pressures, payload = design_samples(spec, design, anchors, anchor_payload)
    return run_sweep(
        root,
        spec,
        pressures,
        payload,
        settings=settings,
        plant_factory=plant_factory,
        design=design,
        executor=executor,
        chunk_size=chunk_size,
        progress=progress,
    )
