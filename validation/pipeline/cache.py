"""The pipeline's stage cache: each stage's document carries a key (the arm's hash and the stage's settings), and a
rerun with the same key loads the document instead of recomputing, so an interrupted pipeline resumes."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from softarm_fem.provenance import sha256_bytes, sha256_files
from softarm_fem.spec import ArmSpec


def cached_stage(path: Path, key: str) -> dict[str, Any] | None:
    """The stage document at `path` if it was written with `key` (its "stage_key"), else None."""
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
    return data if data.get("stage_key") == key else None


def stage_hash(spec: ArmSpec, *parts: Any) -> str:
    """A stage's key: 16 hex digits of the SHA-256 of the arm's hash and the stage's settings (their reprs)."""
    text = json.dumps([spec.spec_hash, *[repr(p) for p in parts]], sort_keys=True)
    return sha256_bytes(text.encode())[:16]


def file_hash(path: str | Path) -> str:
    """16 hex digits of the SHA-256 of a file, or of every file under a folder (names and bytes)."""
    p = Path(path)
    return sha256_files(sorted(p.rglob("*")) if p.is_dir() else [p])[:16]


def with_key(document: dict[str, Any], key: str) -> dict[str, Any]:
    """A stage document as the pipeline writes it: the result's JSON and the key it was computed with."""
    return {**document, "stage_key": key}


__all__ = ["cached_stage", "file_hash", "stage_hash", "with_key"]
