"""FE datasets at scale: space-filling sample designs, a chunked resumable store, and executor-driven sweeps.

A sweep solves a fixed list of (pressures, payload) samples on a plant (by default the Exudyn FE model) and stores
each sample's tip together with its convergence flag. A dataset is a directory:

```
manifest.json          what produced it: arm-spec hash, FE settings, plant (and a digest of its source), package
                       versions, seed, sample design
inputs.npz             pressures (N, 6) [Pa] and payload (N,) [kg], in sample order
chunks/chunk_000000.npz  samples [0, chunk_size): tip (n, 3) [m], converged (n,), iterations (n,), residual (n,)
...
```

Every file is written atomically (temporary file in the same folder, then `os.replace`), so an interrupted sweep
leaves only whole chunks; re-running the same sweep solves only the missing chunks, and a finished dataset is never
rewritten. Opening a dataset whose manifest differs from the one requested is refused, naming the differing keys.

Failed samples stay in the dataset: their `converged` flag is False, their tip is NaN and the residual the solver
reached is kept. Nothing is dropped or filled in; the consumer decides (the calibration trains on converged samples
only and reports how many failed).

Execution goes through a `concurrent.futures.Executor`. The default is a local `ProcessPoolExecutor` with one worker
per core; each worker keeps its own warm plant (a module-level cache keyed by the spec hash and the settings) and
solves one contiguous chunk per task, starting cold (its `reset()`), so that a chunk's answers are a function of the
chunk alone, whichever worker solved what before: a resumed, a Dask and a local run give byte-identical datasets.
For many machines, pass a Dask scheduler address: the same tasks go to
`distributed.Client(address).get_executor()`. The driver writes the chunks, so workers need no shared filesystem.

Modules: `design` (sample designs), `manifest` (what identifies a sweep, and its digests), `store` (the dataset
directory), `workers` (the chunk task and its warm plant), `executors` (serial, process pool, Dask) and `driver`
(`run_sweep`, `generate_dataset`).
"""

from .design import SampleDesign, design_samples
from .driver import SweepProgress, SweepStats, generate_dataset, run_sweep
from .executors import DRIVER_POLL_S, SerialExecutor, make_executor
from .manifest import FORMAT_VERSION, PlantFactory, build_manifest, plant_source_digest, settings_to_dict
from .store import SweepDataset, SweepResult, atomic_write_json, atomic_write_npz
from .workers import default_plant_factory, solve_chunk

__all__ = [
    "DRIVER_POLL_S",
    "FORMAT_VERSION",
    "PlantFactory",
    "SampleDesign",
    "SerialExecutor",
    "SweepDataset",
    "SweepProgress",
    "SweepResult",
    "SweepStats",
    "atomic_write_json",
    "atomic_write_npz",
    "build_manifest",
    "default_plant_factory",
    "design_samples",
    "generate_dataset",
    "make_executor",
    "plant_source_digest",
    "run_sweep",
    "settings_to_dict",
    "solve_chunk",
]
