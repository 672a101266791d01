"""The dataset store: a chunked directory whose every file is written atomically, and the samples it holds."""

from __future__ import annotations

import dataclasses
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from softarm_fem.errors import DamagedFileError, SoftarmInputError
from softarm_fem.provenance import json_digest, write_atomic, write_json
from softarm_fem.spec import NUM_CHAMBERS

from .manifest import array_digest, diff_keys, json_roundtrip

CHUNK_DIR = "chunks"
MANIFEST = "manifest.json"
INPUTS = "inputs.npz"
RESULT_FIELDS = ("tip", "converged", "iterations", "residual", "force_residual")
"""The arrays every chunk file holds, one row per sample."""


def atomic_write_npz(path: Path, **arrays: np.ndarray) -> None:
    """`np.savez` into memory, then `softarm_fem.provenance.write_atomic`."""
    buf = io.BytesIO()
    # mypy matches the unpacked names against savez's `allow_pickle: bool` too; they are array names only
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    write_atomic(path, buf.getvalue())


def atomic_write_json(path: Path, obj: Any) -> None:
    """JSON (sorted keys, indented) written atomically."""
    write_json(path, obj, sort_keys=True)


@dataclass(frozen=True)
class SweepResult:
    """All samples of a dataset, in sample order. Failed samples are kept: `converged` False, `tip` NaN."""

    pressures: np.ndarray  # (N, 6) [Pa]
    payload: np.ndarray  # (N,) [kg]
    tip: np.ndarray  # (N, 3) [m] FE tip; NaN where the solve failed
    converged: np.ndarray  # (N,) bool
    iterations: np.ndarray  # (N,) Newton iterations the solver used [-]
    residual: np.ndarray  # (N,) the solver's own error measure at the accepted iterate [solver units]
    force_residual: np.ndarray  # (N,) equilibrium residual / weight carried [-]; NaN: failed or not reported
    manifest: dict[str, Any]  # the dataset's manifest
    manifest_hash: str  # sha256 (16 hex) of the manifest, for artifacts built on the dataset

    @property
    def n_samples(self) -> int:
        return len(self.payload)

    @property
    def n_failed(self) -> int:
        return int((~self.converged).sum())

    def subset(self, index: np.ndarray) -> SweepResult:
        """The samples `index` (an index array or a boolean mask of shape (N,))."""
        return dataclasses.replace(
            self,
            pressures=self.pressures[index],
            payload=self.payload[index],
            tip=self.tip[index],
            converged=self.converged[index],
            iterations=self.iterations[index],
            residual=self.residual[index],
            force_residual=self.force_residual[index],
        )


class SweepDataset:
    """A chunked dataset directory (see `fidelity_levels.sweep`). Use `SweepDataset.create_or_open`."""

    def __init__(self, root: Path, manifest: dict[str, Any], pressures: np.ndarray, payload: np.ndarray) -> None:
        self.root = Path(root)
        self.manifest = manifest
        self.pressures = pressures
        self.payload = payload
        self.chunk_size = int(manifest["chunk_size"])
        self.n_samples = int(manifest["n_samples"])
        self.n_chunks = int(manifest["n_chunks"])

    @property
    def manifest_hash(self) -> str:
        return json_digest(self.manifest)[:16]

    @classmethod
    def create_or_open(
        cls, root: str | Path, manifest: dict[str, Any], pressures: np.ndarray, payload: np.ndarray
    ) -> SweepDataset:
        """Open the dataset at `root` if its manifest equals `manifest`; create it if `root` holds none.

        Raises:
            SoftarmInputError: `root` holds a dataset with a different manifest (the message names the differing
                keys).
            DamagedFileError: its manifest is not valid JSON, or its inputs do not match the manifest.
        """
        root = Path(root)
        manifest = json_roundtrip(manifest)
        path = root / MANIFEST
        if path.exists():
            try:
                existing = json.loads(path.read_text())
            except json.JSONDecodeError as exc:
                raise DamagedFileError(
                    f"dataset manifest {path} is not valid JSON ({exc}); remove the folder"
                ) from None
            diff = diff_keys(existing, manifest)
            if diff:
                raise SoftarmInputError(
                    f"dataset at {root} was produced by a different sweep; differing manifest entries: "
                    f"{', '.join(diff)}. Use another --out folder or delete this one."
                )
            with np.load(root / INPUTS) as f:
                p, m = f["pressures"], f["payload"]
            if array_digest(p, m) != manifest["inputs_digest"]:
                raise DamagedFileError(
                    f"{root / INPUTS} does not match its manifest's inputs_digest; remove the folder"
                )
            # leftovers of writes that were interrupted before their rename are garbage by construction
            for tmp in (root / CHUNK_DIR).glob(".*.tmp"):
                tmp.unlink(missing_ok=True)
            return cls(root, existing, p, m)
        root.mkdir(parents=True, exist_ok=True)
        (root / CHUNK_DIR).mkdir(exist_ok=True)
        atomic_write_npz(root / INPUTS, pressures=pressures, payload=payload)
        atomic_write_json(path, manifest)  # last: a folder with a manifest always has its inputs
        return cls(root, manifest, np.asarray(pressures), np.asarray(payload))

    @classmethod
    def open(cls, root: str | Path) -> SweepDataset:
        """Open an existing dataset as it is (no manifest to compare: for reading and reports)."""
        root = Path(root)
        path = root / MANIFEST
        if not path.is_file():
            raise SoftarmInputError(f"no sweep dataset at {root} (no {MANIFEST})")
        manifest = json.loads(path.read_text())
        return cls.create_or_open(root, manifest, np.zeros((0, NUM_CHAMBERS)), np.zeros(0))

    def chunk_path(self, k: int) -> Path:
        return self.root / CHUNK_DIR / f"chunk_{k:06d}.npz"

    def chunk_slice(self, k: int) -> slice:
        return slice(k * self.chunk_size, min((k + 1) * self.chunk_size, self.n_samples))

    def missing_chunks(self) -> list[int]:
        """Indices of the chunks not yet on disk."""
        return [k for k in range(self.n_chunks) if not self.chunk_path(k).exists()]

    @property
    def complete(self) -> bool:
        return not self.missing_chunks()

    def write_chunk(self, k: int, result: dict[str, np.ndarray]) -> None:
        """Store chunk `k` atomically. An existing chunk is never rewritten."""
        path = self.chunk_path(k)
        if path.exists():
            raise FileExistsError(f"chunk {k} of {self.root} already exists; finished chunks are never rewritten")
        n = self.chunk_slice(k).stop - self.chunk_slice(k).start
        for name in RESULT_FIELDS:
            if len(result[name]) != n:
                raise ValueError(f"chunk {k}: '{name}' has {len(result[name])} rows, expected {n}")
        atomic_write_npz(path, **result)

    def load(self) -> SweepResult:
        """All samples; raises if any chunk is missing."""
        missing = self.missing_chunks()
        if missing:
            raise RuntimeError(f"dataset {self.root} is incomplete: {len(missing)} of {self.n_chunks} chunks missing")
        parts: dict[str, list[np.ndarray]] = {name: [] for name in RESULT_FIELDS}
        for k in range(self.n_chunks):
            try:
                with np.load(self.chunk_path(k)) as f:
                    for name in RESULT_FIELDS:
                        parts[name].append(f[name])
            except Exception as exc:  # a damaged chunk is reported, not papered over
                raise DamagedFileError(
                    f"chunk file {self.chunk_path(k)} cannot be read ({type(exc).__name__}: {exc}); delete it to "
                    "re-solve"
                ) from None
        cat = {name: np.concatenate(v) if v else np.zeros((0,)) for name, v in parts.items()}
        tip = cat["tip"].reshape(-1, 3)
        return SweepResult(
            pressures=self.pressures,
            payload=self.payload,
            tip=tip,
            converged=cat["converged"].astype(bool),
            iterations=cat["iterations"],
            residual=cat["residual"],
            force_residual=cat["force_residual"],
            manifest=self.manifest,
            manifest_hash=self.manifest_hash,
        )
