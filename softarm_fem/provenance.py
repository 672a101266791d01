"""Files that are never torn, the provenance every artifact records, and the check that refuses a mismatched one.

Shared by all four packages. Every artifact's metadata carries the same header keys (`ARTIFACT_KEYS`): what it is
(`kind`, `format`), a digest of the metadata itself (`metadata_sha256`, where the kind records one) and the arm it
was made for (`spec_hash`, `spec_name`). `artifact_header` writes them and `check_artifact` refuses a file whose
header does not match, naming the file, the key, what it found and what was expected.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import platform
import re
import secrets
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from softarm_fem.errors import DamagedFileError, SoftarmInputError
from softarm_fem.schema import NAME, SHA256, SPEC_HASH, check_schema, obj

if TYPE_CHECKING:
    from softarm_fem.spec import ArmSpec

PACKAGES = (
    "softarm", "exudyn", "numpy", "scipy", "torch", "rsl-rl-lib", "tensordict", "gymnasium", "onnx", "onnxruntime",
)  # fmt: skip
"""The packages whose versions determine a dataset, an artifact or a result."""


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
    """Write `data` to `path` atomically: a temporary file in the same folder, fsync, then `os.replace`.

    The temporary file is created with mode 0o666 and the kernel applies the process umask (and any default ACL),
    so the result has the permissions `open(path, "w")` would give it; the umask is never read or changed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _create_temporary(path)
    try:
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


def _create_temporary(path: Path) -> tuple[int, Path]:
    # `.{name}.<random>.tmp` beside the target: readers that clean up interrupted writes glob for `.*.tmp`
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    for _ in range(100):
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary file name beside {path}")


def json_default(obj: Any) -> Any:
    """`json.dumps(default=...)` for what artifacts hold: numpy arrays and scalars, paths, dataclass instances.

    Raises:
        TypeError: any other type (a silent `repr` would put text into a file that reads back as something else).
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot serialise {type(obj).__name__} to JSON")


def read_json(path: str | Path, remedy: str) -> Any:
    """The JSON value of the file `path` (an artifact's metadata: its schema checks the fields).

    Raises:
        DamagedFileError: not UTF-8, not JSON, nested too deeply, or an integer too long to read; naming `path` and
            `remedy`.
    """
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        raise DamagedFileError(f"{path} is not valid JSON ({type(exc).__name__}: {exc}); {remedy}") from None


def write_json(path: str | Path, obj: Any, sort_keys: bool = False) -> Path:
    """Atomically write `obj` as indented JSON (converted by `json_default`)."""
    return write_atomic(path, json.dumps(obj, indent=2, sort_keys=sort_keys, default=json_default) + "\n")


def sha256_bytes(data: bytes) -> str:
    """SHA-256 (64 hex digits) of `data`."""
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | Path) -> str:
    """SHA-256 (64 hex digits) of a file's bytes."""
    return sha256_bytes(Path(path).read_bytes())


def sha256_files(paths: Iterable[str | Path]) -> str:
    """SHA-256 (64 hex digits) of several files together: each one's name, then its bytes, in the order given.

    Paths that are not files (missing, folders) are skipped. A change to any file, or a renamed one, changes it.
    """
    h = hashlib.sha256()
    for path in map(Path, paths):
        if path.is_file():
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def json_digest(obj: Any) -> str:
    """SHA-256 of the canonical JSON of `obj` (sorted keys, no whitespace): a hash of what a metadata file says."""
    return sha256_bytes(json.dumps(obj, sort_keys=True, separators=(",", ":"), default=json_default).encode())


SHA256_HEX = re.compile(SHA256["pattern"])  # the schemas' pattern: one definition of a recorded hash
"""A SHA-256 as the artifacts record it: 64 lowercase hex digits."""


def check_sha256(value: object, what: str, where: Path | str) -> str:
    """`value` if it is a recorded SHA-256 (`SHA256_HEX`); a missing or null hash is damage, never "skip the check".

    Raises:
        DamagedFileError: naming `where` and `what`.
    """
    if not (isinstance(value, str) and SHA256_HEX.fullmatch(value)):
        raise DamagedFileError(f"{where} records no valid SHA-256 of {what} ({value!r}): it is damaged or was edited")
    return value


def check_finite_tensors(state: Any, path: Path | str) -> None:
    """Every tensor in the (nested) checkpoint `state` finite: weights with NaN or infinities are damage.

    Raises:
        DamagedFileError: naming `path` and the first offending entry.
    """
    import torch

    stack: list[tuple[str, Any]] = [("", state)]
    while stack:
        key, item = stack.pop()
        if isinstance(item, torch.Tensor):
            if item.is_floating_point() and not bool(torch.isfinite(item).all()):
                raise DamagedFileError(f"checkpoint {path}: {key or 'a tensor'} holds NaN or infinite values")
        elif isinstance(item, dict):
            stack += [(f"{key}.{k}" if key else str(k), v) for k, v in item.items()]
        elif isinstance(item, list | tuple):
            stack += [(f"{key}[{i}]", v) for i, v in enumerate(item)]


def load_tensors(path: str | Path, expected_sha256: str | None = None, map_location: Any = "cpu") -> Any:
    """Load a torch checkpoint that may only hold tensors and plain containers (`torch.load(weights_only=True)`).

    A checkpoint from someone else can carry pickled code; `weights_only=True` refuses it instead of running it.

    Args:
        path: the file.
        expected_sha256: the SHA-256 recorded when it was written; a mismatch (a flipped bit, an edit, a truncated
            copy) is refused before anything is unpickled.
        map_location: torch device for the tensors.

    Raises:
        SoftarmInputError: no such file.
        DamagedFileError: the file does not match its recorded hash, holds more than tensors, or is damaged.
    """
    import io
    import pickle

    import torch

    path = Path(path)
    if not path.is_file():
        raise SoftarmInputError(f"checkpoint {path} does not exist")
    blob = path.read_bytes()
    if expected_sha256 is not None and sha256_bytes(blob) != expected_sha256:
        raise DamagedFileError(
            f"checkpoint {path} does not match the SHA-256 recorded when it was written: it is damaged or was changed"
        )
    try:
        return torch.load(io.BytesIO(blob), map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        if "Weights only load failed" in str(exc):
            raise DamagedFileError(
                f"checkpoint {path} holds more than tensors and plain containers (pickled objects); refused, since "
                "loading it would run code from the file"
            ) from exc
        raise DamagedFileError(f"checkpoint {path} is damaged or truncated ({exc})") from None
    except (RuntimeError, EOFError, OSError, ValueError) as exc:
        raise DamagedFileError(f"checkpoint {path} is damaged or truncated ({type(exc).__name__}: {exc})") from None


def save_tensors(path: str | Path, state: Any) -> str:
    """`torch.save` `state` to `path` atomically; returns the SHA-256 of the bytes written."""
    import io

    import torch

    buf = io.BytesIO()
    torch.save(state, buf)
    blob = buf.getvalue()
    write_atomic(path, blob)
    return sha256_bytes(blob)


# ----------------------------------------------------------------------------------------------------------------
# artifact headers
ARTIFACT_KEYS = ("kind", "format", "metadata_sha256", "spec_hash", "spec_name")
"""The header keys every artifact's metadata uses, whatever its kind."""


@dataclass(frozen=True)
class ArtifactKind:
    """One kind of artifact, as its metadata's header names it and as `check_artifact` explains a mismatch."""

    kind: str  # the metadata's "kind" entry, e.g. "reduced"
    format: int | str  # the "format" entry this softarm reads (bumped whenever the layout or its meaning changes)
    title: str  # what it is, for messages: "reduced-model artifact"
    made: str  # how it was made for an arm, for messages: "calibrated", "trained"
    remedy: str  # what to do about a mismatch: "recalibrate with `softarm calibrate`"
    digest: bool = False  # its metadata records `metadata_sha256`, a digest of every other entry (then required)
    schema: Mapping[str, Any] | None = None  # JSON Schema of the fields its loader reads (`softarm_fem.schema`)


def artifact_header(spec: ArmSpec, kind: ArtifactKind) -> dict[str, Any]:
    """The header entries of a new artifact of `kind` made for the arm `spec` (without `metadata_sha256`)."""
    return {"kind": kind.kind, "format": kind.format, "spec_hash": spec.spec_hash, "spec_name": spec.name}


def with_digest(meta: Mapping[str, Any]) -> dict[str, Any]:
    """`meta` with `metadata_sha256`, the `json_digest` of every other entry, added (write it last)."""
    body = {k: v for k, v in meta.items() if k != "metadata_sha256"}
    return {**body, "metadata_sha256": json_digest(body)}


def check_artifact(meta: object, spec: ArmSpec | None, kind: ArtifactKind, path: str | Path) -> None:
    """Refuse an artifact whose header is not that of a `kind` artifact made for the arm `spec`.

    Checked in this order, so the message names the first thing wrong: `kind`, `format`, `metadata_sha256` (for a
    kind that records it: the digest of every other entry, so an edited or damaged file is refused), the fields
    against the kind's JSON Schema (`softarm_fem.schema`: type and range of every field its loader reads) and
    `spec_hash`.

    Args:
        meta: the metadata as read from the file (any JSON value).
        spec: the arm in use (its `spec_hash` and `name`), or None to check everything but the arm.
        kind: the kind of artifact expected.
        path: the metadata file, for the message.

    Raises:
        SoftarmInputError: one line naming `path`, the key, what it holds and what was expected.
        DamagedFileError: a field against the schema (one line: the file, the field's JSON path, what it holds).
    """
    if not isinstance(meta, Mapping):
        raise SoftarmInputError(f"{path} holds {type(meta).__name__}, not a {kind.title}'s metadata (a JSON object)")
    for key in ("kind", "format"):
        found, expected = meta.get(key), getattr(kind, key)
        if found != expected:
            raise SoftarmInputError(
                f"{path}: '{key}' is {found!r}, expected {expected!r}: not a {kind.title} this softarm reads; "
                f"{kind.remedy}"
            )
    if kind.digest:
        recorded = meta.get("metadata_sha256")
        actual = json_digest({k: v for k, v in meta.items() if k != "metadata_sha256"})
        if recorded != actual:
            raise SoftarmInputError(
                f"{path} does not match its recorded digest: 'metadata_sha256' is {recorded!r}, its content hashes "
                f"to {actual!r} (edited or damaged); {kind.remedy}"
            )
    header = obj({"spec_hash": SPEC_HASH, "spec_name": NAME})
    check_schema(meta, {"allOf": [header, kind.schema or {}]}, path, kind.remedy)
    if spec is not None and meta.get("spec_hash") != spec.spec_hash:
        raise SoftarmInputError(
            f"{path} was {kind.made} for arm {meta.get('spec_name')!r} ('spec_hash' {meta.get('spec_hash')!r}), "
            f"not for arm {getattr(spec, 'name', '?')!r} ('spec_hash' {spec.spec_hash!r}); {kind.remedy} for this arm"
        )
