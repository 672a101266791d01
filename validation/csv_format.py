"""The comma-separated table format that measurement files and target-point files share: a header that names every
column with its unit, then one row of decimal numbers per line; `#` comments and blank lines skipped.

`read_csv_table` reads one; every refusal names the file, the line (1-based, counting comments), the column and the
reason. The formats built on it (`validation.studies.measurements.format`, `validation.trajectories.load_targets`)
say which columns they require.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softarm_fem.errors import SoftarmInputError

UNITS: dict[str, dict[str, float]] = {
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "in": 0.0254},
    "pressure": {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "mbar": 1e2, "bar": 1e5, "psi": 6894.757293168},
    "mass": {"kg": 1.0, "g": 1e-3, "mg": 1e-6, "lb": 0.45359237},
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "min": 60.0},
}
"""Units a column may be written in, by dimension: unit -> its SI value. Used to say how to convert a column that
names the right quantity in the wrong unit; each format accepts exactly one unit per quantity."""

INTEGER = ""
"""The "dimension" of a column of integers without a unit (`sample_id`)."""
INTEGER_MAX = 10**9
"""The largest value of an INTEGER column (a sample number): beyond it a value is a typo, not an identifier."""

DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)
"""The one number format of files and flags: an optional sign, digits with at most one decimal point, an optional
exponent; ASCII only (no digit separators such as `1_000`, no other scripts' digits, no `nan` or `inf`)."""
FORMAT_HINT = "write numbers as 12, -0.5 or 1.5e-3 (ASCII digits, one point, no separators)"
"""Said with every value refused for its format."""
DIGITS = re.compile(r"[+-]?[0-9]+", re.ASCII)
"""An integer: an optional sign and ASCII digits."""


def decimal(text: str) -> float:
    """The number `text` written in the format `DECIMAL` states (surrounding blanks allowed), as a finite float.

    Raises:
        ValueError: `text` is not in that format, or is too large for a float (say which in the message).
    """
    t = text.strip()
    if not DECIMAL.fullmatch(t):
        if t.lower().lstrip("+-") in ("nan", "inf", "infinity"):
            raise ValueError(f"{t} is not a finite number")
        raise ValueError(f"'{t}' is not a number")
    value = float(t)
    if not math.isfinite(value):
        raise ValueError(f"{t} is too large for a number (above {np.finfo(float).max:.3g})")
    return value


@dataclass(frozen=True, eq=False)  # holds arrays: no generated __eq__
class CsvTable:
    """The numbers of a CSV table, by column, in the units the file names."""

    path: Path  # the file read
    header_line: int  # [-] 1-based line of the header
    lines: np.ndarray  # (N,) int, 1-based line of each row in the file
    columns: dict[str, np.ndarray]  # name -> (N,) values (float; int64 for INTEGER columns)


def read_csv_table(
    path: str | Path,
    required: Mapping[str, str],
    optional: Mapping[str, str] | None = None,
    what: str = "table",
    max_rows: int | None = None,
) -> CsvTable:
    """Read a comma-separated table whose header names every column with its unit.

    Lines starting with `#` and blank lines are skipped; the first other line is the header. Column names match
    without regard to case (`X_MM` is `x_mm`); the order is free.

    Args:
        path: the file (UTF-8, a byte-order mark allowed).
        required: columns the file must have, name -> dimension (a key of `UNITS`, or `INTEGER`).
        optional: columns it may have.
        what: what the file holds, for the messages ("measurement file").
        max_rows: the most data rows the format allows (checked before any value is read); None: no limit.

    Raises:
        SoftarmInputError: naming the file, the line, the column and the reason: the file is missing or not text,
            holds no header or no rows, a column is missing, duplicated, unknown or in another unit, a value is not
            a finite number (or not an integer in an INTEGER column), a row has the wrong number of values, or the
            file has more than `max_rows` rows.
    """
    path = Path(path)
    known = {**required, **(optional or {})}
    lines = _text_lines(path, what)
    rows = [(n, line) for n, line in enumerate(lines, start=1) if line.strip() and not line.lstrip().startswith("#")]
    expected = ",".join(required)
    if not rows:
        raise SoftarmInputError(f"{what} {path} holds no header and no data; its first line must be {expected}")
    header_line, header_text = rows[0]
    names = _header(path, header_line, header_text.split(","), known, expected)
    missing = [c for c in required if c not in names]
    if missing:
        raise SoftarmInputError(
            f"{path}, line {header_line}: missing column(s) {', '.join(missing)}; the header must name "
            f"{expected}" + (f" (optionally also {', '.join(optional)})" if optional else "")
        )
    if len(rows) == 1:
        raise SoftarmInputError(f"{what} {path} has a header (line {header_line}) but no data rows")
    if max_rows is not None and len(rows) - 1 > max_rows:
        raise SoftarmInputError(
            f"{what} {path} has {len(rows) - 1:,} data rows; at most {max_rows:,} (split it into several files)"
        )
    data = {c: np.empty(len(rows) - 1, dtype=np.int64 if known[c] == INTEGER else float) for c in names}
    for i, (n, text) in enumerate(rows[1:]):
        cells = text.split(",")
        if len(cells) != len(names):
            raise SoftarmInputError(
                f"{path}, line {n}: {len(cells)} values, but the header (line {header_line}) names {len(names)} "
                f"columns ({','.join(names)})"
            )
        for name, cell in zip(names, cells, strict=True):
            data[name][i] = _number(cell.strip(), name, known[name], cell_location(path, n, name))
    return CsvTable(path, header_line, np.array([n for n, _ in rows[1:]], dtype=np.int64), data)


def _text_lines(path: Path, what: str) -> list[str]:
    if not path.exists():
        raise SoftarmInputError(f"{what} {path} does not exist")
    if path.is_dir():
        raise SoftarmInputError(f"{what} {path} is a directory; give the CSV file itself")
    raw = path.read_bytes()
    try:
        return raw.decode("utf-8-sig").splitlines()
    except UnicodeDecodeError as exc:
        raise SoftarmInputError(
            f"{what} {path} is not UTF-8 text (byte {exc.start} is {raw[exc.start]:#04x}); it must be a CSV text file"
        ) from None


def _header(path: Path, line: int, cells: list[str], known: Mapping[str, str], expected: str) -> list[str]:
    by_lower = {name.lower(): name for name in known}
    names: list[str] = []
    for k, cell in enumerate(c.strip() for c in cells):
        where = f"{path}, line {line}, column {k + 1}"
        if not cell:
            raise SoftarmInputError(f"{where}: the header names no column here; it must be {expected}")
        name = by_lower.get(cell.lower())
        if name is None:
            raise SoftarmInputError(f"{where} '{cell}': {_unknown_column(cell, known)}")
        if name in names:
            raise SoftarmInputError(f"{where} '{cell}': column {name} appears twice in the header")
        names.append(name)
    return names


def _unknown_column(cell: str, known: Mapping[str, str]) -> str:
    """Why a header cell is not a known column: a known quantity in another unit (and how to convert), or unknown."""
    stem, _, unit = cell.rpartition("_")
    for name, dimension in known.items():
        if dimension == INTEGER:
            continue
        want_stem, _, want_unit = name.rpartition("_")
        if cell.lower() == want_stem.lower():
            return f"no unit; this format expects {name}, the values in {want_unit}"
        if stem.lower() == want_stem.lower():
            units = UNITS[dimension]
            factor = units.get(unit, {u.lower(): f for u, f in units.items()}.get(unit.lower()))
            if factor is None:
                return f"unit '{unit}' is not {want_unit}; this format expects {name}, the values in {want_unit}"
            return (
                f"the column is in {unit}, but this format expects {name} [{want_unit}]: convert the values "
                f"(1 {unit} = {factor / units[want_unit]:g} {want_unit}) and name the column {name}"
            )
    return f"unknown column; the valid columns are {', '.join(known)}"


def cell_location(path: Path, line: int, column: str) -> str:
    return f"{path}, line {line}, column {column}"


def _number(cell: str, column: str, dimension: str, where: str) -> float:
    unit = "-" if dimension == INTEGER else column.rpartition("_")[2]
    if not cell:
        raise SoftarmInputError(f"{where}: empty; every value must be a number [{unit}]")
    if dimension == INTEGER:
        if not DIGITS.fullmatch(cell):
            raise SoftarmInputError(f"{where}: '{cell}' is not an integer (ASCII digits, an optional sign)")
        k = int(cell)
        if not 0 <= k <= INTEGER_MAX:
            raise SoftarmInputError(f"{where}: {cell} is outside [0, {INTEGER_MAX:,}]")
        return k
    try:
        return decimal(cell)
    except ValueError as exc:
        hint = "" if DECIMAL.fullmatch(cell) else f"; {FORMAT_HINT}"
        raise SoftarmInputError(f"{where}: {exc} [{unit}]{hint}") from None


__all__ = [
    "DECIMAL",
    "FORMAT_HINT",
    "INTEGER",
    "INTEGER_MAX",
    "UNITS",
    "CsvTable",
    "cell_location",
    "decimal",
    "read_csv_table",
]
