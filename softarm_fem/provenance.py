"""Files that are never torn, and the provenance every artifact records (shared by all four packages)."""

from __future__ import annotations

import contextlib
import json
import os
import platform
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

PACKAGES = (
    "softarm", "exudyn", "numpy", "scipy", "torch", "rsl-rl-lib", "tensordict", "gymnasium", "onnx", "onnxruntime",
)  # fmt: skip
"""The packages whose versions determine a dataset, an artifact or a result."""

_UMASK = os.umask(0)
os.umask(_UMASK)


def package_versions() -> dict[str, str | None]:
    """Installed versions of `PACKAGES` and Python (None where a package is not installed); nothing is imported."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def write_atomic(path: str | Path, data: bytes | str) -> Path:
    """Write `data` to `path` atomically: a temporary file in the same folder, fsync, then `os.replace`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp creates 0600; give the file the permissions open() would
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot serialise {type(obj).__name__} to JSON")


def write_json(path: str | Path, obj: Any, sort_keys: bool = False) -> Path:
    """Atomically write `obj` as indented JSON (numpy arrays and scalars, and paths, converted)."""
    return write_atomic(path, json.dumps(obj, indent=2, sort_keys=sort_keys, default=_json_default) + "\n")
