"""Tip-position measurements of an arm: the CSV format a lab writes them in, its reader and writer (a simulated
experiment on the FE ground truth that produces the same kind of file: `validation.studies.experiment`).

One row per measurement; a header line names every column with its unit (docs/measurements.md):

```
# lines starting with '#' are comments: provenance, never data
p1_1_kPa,p1_2_kPa,p1_3_kPa,p2_1_kPa,p2_2_kPa,p2_3_kPa,payload_g,x_mm,y_mm,z_mm
120,0,35.5,0,80,0,100,-21.3,40.2,-351.7
```

Optional columns: `time_s` and `sample_id` (a step response: the rows with one sample_id, in increasing time).
Columns come in any order; an unknown column, or a known one in another unit (`payload_kg`, `x_m`), is refused,
naming the unit expected and the conversion. Inside the code everything is SI: `Measurements` holds Pa, kg, m, s.

`read_csv_table` is the reader both this format and the target-point files (`trajectories.load_targets`) use: every
refusal names the file, the line (1-based, counting comments), the column and the reason.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import write_atomic
from softarm_fem.spec import CHAMBERS_PER_SEGMENT, NUM_CHAMBERS, NUM_SEGMENTS, ArmSpec
from validation.units import GRAM, KPA, MM, to_g, to_kpa, to_mm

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

PRESSURE_COLUMNS = tuple(
    f"p{j + 1}_{k + 1}_kPa" for j in range(NUM_SEGMENTS) for k in range(CHAMBERS_PER_SEGMENT)
)  # chamber order of `ArmSpec`: segment 1 chambers 1..3, then segment 2
TIP_COLUMNS = ("x_mm", "y_mm", "z_mm")
REQUIRED_COLUMNS: dict[str, str] = {
    **dict.fromkeys(PRESSURE_COLUMNS, "pressure"),
    "payload_g": "mass",
    **dict.fromkeys(TIP_COLUMNS, "length"),
}
"""The columns every measurement file has: name (with its unit) -> dimension."""
OPTIONAL_COLUMNS: dict[str, str] = {"time_s": "time", "sample_id": INTEGER}
"""Columns a measurement file may have: a step response's time and the id of the series a row belongs to."""


@dataclass(frozen=True, eq=False)  # holds arrays: no generated __eq__
class CsvTable:
    """The numbers of a CSV table, by column, in the units the file names."""

    path: Path  # the file read
    header_line: int  # [-] 1-based line of the header
    lines: np.ndarray  # (N,) int, 1-based line of each row in the file
    columns: dict[str, np.ndarray]  # name -> (N,) values (float; int64 for INTEGER columns)


def read_csv_table(
    path: str | Path, required: Mapping[str, str], optional: Mapping[str, str] | None = None, what: str = "table"
) -> CsvTable:
    """Read a comma-separated table whose header names every column with its unit.

    Lines starting with `#` and blank lines are skipped; the first other line is the header. Column names match
    without regard to case (`X_MM` is `x_mm`); the order is free.

    Args:
        path: the file (UTF-8, a byte-order mark allowed).
        required: columns the file must have, name -> dimension (a key of `UNITS`, or `INTEGER`).
        optional: columns it may have.
        what: what the file holds, for the messages ("measurement file").

    Raises:
        SoftarmInputError: naming the file, the line, the column and the reason: the file is missing or not text,
            holds no header or no rows, a column is missing, duplicated, unknown or in another unit, a value is not
            a finite number (or not an integer in an INTEGER column), or a row has the wrong number of values.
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
    data = {c: np.empty(len(rows) - 1, dtype=np.int64 if known[c] == INTEGER else float) for c in names}
    for i, (n, text) in enumerate(rows[1:]):
        cells = text.split(",")
        if len(cells) != len(names):
            raise SoftarmInputError(
                f"{path}, line {n}: {len(cells)} values, but the header (line {header_line}) names {len(names)} "
                f"columns ({','.join(names)})"
            )
        for name, cell in zip(names, cells, strict=True):
            data[name][i] = _number(cell.strip(), name, known[name], _where(path, n, name))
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


def _where(path: Path, line: int, column: str) -> str:
    return f"{path}, line {line}, column {column}"


def _number(cell: str, column: str, dimension: str, where: str) -> float:
    unit = "-" if dimension == INTEGER else column.rpartition("_")[2]
    if not cell:
        raise SoftarmInputError(f"{where}: empty; every value must be a number [{unit}]")
    try:
        value = float(cell)
    except ValueError:
        raise SoftarmInputError(f"{where}: '{cell}' is not a number [{unit}]") from None
    if not math.isfinite(value):
        raise SoftarmInputError(f"{where}: {cell} is not a finite number; every value must be finite [{unit}]")
    if dimension == INTEGER and not value.is_integer():
        raise SoftarmInputError(f"{where}: {cell} is not an integer")
    return value


# ------------------------------------------------------------------------------------------------ measurements
@dataclass(frozen=True, eq=False)  # eq=False: a generated __eq__ would compare arrays with ==, which is ambiguous
class Measurements:
    """Measured tip positions under known pressures and payloads, in SI units.

    Raises:
        SoftarmInputError: arrays of inconsistent shapes, or sample ids without times.
    """

    pressures: np.ndarray  # (N, 6) [Pa] gauge chamber pressures, chamber order of `ArmSpec`
    payloads: np.ndarray  # (N,) [kg] tip payload
    tips: np.ndarray  # (N, 3) [m] measured tip positions, world frame
    times: np.ndarray | None = None  # (N,) [s] time of each row within its step response
    sample_ids: np.ndarray | None = None  # (N,) int: the step response (series) each row belongs to
    source: str = ""  # where they came from (a file path or a description)

    def __post_init__(self) -> None:
        n = len(self.payloads)
        shapes = {"pressures": (n, NUM_CHAMBERS), "payloads": (n,), "tips": (n, 3), "times": (n,), "sample_ids": (n,)}
        for name, shape in shapes.items():
            value = getattr(self, name)
            if value is not None and np.shape(value) != shape:
                raise SoftarmInputError(f"Measurements.{name} has shape {np.shape(value)}; expected {shape}")
        if self.sample_ids is not None and self.times is None:
            raise SoftarmInputError("Measurements.sample_ids needs times: the rows of one sample_id are a time series")

    def __len__(self) -> int:
        return len(self.payloads)

    def subset(self, rows: np.ndarray) -> Measurements:
        """The measurements at `rows` (an index array or a boolean mask of shape (N,)), in that order."""
        return dataclasses.replace(
            self,
            pressures=self.pressures[rows],
            payloads=self.payloads[rows],
            tips=self.tips[rows],
            times=None if self.times is None else self.times[rows],
            sample_ids=None if self.sample_ids is None else self.sample_ids[rows],
        )

    def static_rows(self) -> np.ndarray:
        """Row indices of the static poses: every row without sample ids; with them, the first row of each series
        (a series starts at rest in static equilibrium under its first row's pressures)."""
        if self.sample_ids is None:
            return np.arange(len(self))
        return np.sort(np.unique(self.sample_ids, return_index=True)[1])

    def series_rows(self) -> list[np.ndarray]:
        """Row indices of each series of two or more rows (a response in time), in ascending sample id."""
        if self.sample_ids is None:
            return []
        rows = [np.flatnonzero(self.sample_ids == sid) for sid in np.unique(self.sample_ids)]
        return [r for r in rows if len(r) >= 2]

    def split(self, holdout_fraction: float, seed: int) -> tuple[Measurements, Measurements]:
        """(fit, held-out): a random `holdout_fraction` of the series held out, deterministic for `seed`.

        A series is a sample_id (all its rows stay on one side) or, without sample ids, a row. The series are
        shuffled with `default_rng(seed)` in ascending id order, so the split does not depend on the row order;
        round(fraction * series) are held out, at least one and leaving at least one. Rows keep their order.

        Raises:
            SoftarmInputError: the fraction is not in (0, 1), or there are fewer than two series.
        """
        held = self.heldout_mask(holdout_fraction, seed)
        return self.subset(~held), self.subset(held)

    def heldout_mask(self, holdout_fraction: float, seed: int) -> np.ndarray:
        """(N,) bool: the rows `split` holds out."""
        if not 0.0 < holdout_fraction < 1.0:
            raise SoftarmInputError(f"holdout fraction {holdout_fraction!r} must be in (0, 1)")
        series = self.sample_ids if self.sample_ids is not None else np.arange(len(self))
        ids = np.unique(series)
        if len(ids) < 2:
            kind = "sample_id series" if self.sample_ids is not None else "rows"
            raise SoftarmInputError(f"cannot split {self.source or 'measurements'}: {len(ids)} {kind}; at least 2")
        n_held = min(max(1, round(holdout_fraction * len(ids))), len(ids) - 1)
        return np.isin(series, np.random.default_rng(seed).permutation(ids)[:n_held])


def read_measurements(path: str | Path, spec: ArmSpec | None = None) -> Measurements:
    """Read a measurement CSV (module docstring, docs/measurements.md) into SI units.

    Args:
        path: the file.
        spec: if given, every pressure must lie within this arm's bounds.

    Raises:
        SoftarmInputError: naming the file, the line, the column and the reason (see `read_csv_table`), and also: a
            negative payload, a pressure outside the arm's bounds, sample_id without time_s, or times that do not
            increase within a sample_id.
    """
    t = read_csv_table(path, REQUIRED_COLUMNS, OPTIONAL_COLUMNS, what="measurement file")
    c = t.columns
    if "sample_id" in c and "time_s" not in c:
        raise SoftarmInputError(
            f"{t.path}, line {t.header_line}, column sample_id: sample_id needs a time_s column (the rows of one "
            "sample_id are a step response in time); add time_s or leave out sample_id"
        )
    negative = np.flatnonzero(c["payload_g"] < 0.0)
    if len(negative):
        i = negative[0]
        raise SoftarmInputError(
            f"{_where(t.path, t.lines[i], 'payload_g')}: {c['payload_g'][i]:g} g is negative; a payload is >= 0 g"
        )
    pressures = np.stack([c[name] for name in PRESSURE_COLUMNS], axis=1) * KPA
    if spec is not None:
        _check_bounds(t, pressures, spec)
    if "sample_id" in c:
        _check_increasing(t, c["time_s"], c["sample_id"])
    return Measurements(
        pressures=pressures,
        payloads=c["payload_g"] * GRAM,
        tips=np.stack([c[name] for name in TIP_COLUMNS], axis=1) * MM,
        times=c.get("time_s"),
        sample_ids=c.get("sample_id"),
        source=str(t.path),
    )


def _check_bounds(t: CsvTable, pressures: np.ndarray, spec: ArmSpec) -> None:
    lower, upper = spec.pressure_bounds
    tol = 1e-9 * np.maximum(upper, 1.0)  # as `ArmSpec.validate_pressures`: a value written at a bound is inside
    bad = (pressures < lower - tol) | (pressures > upper + tol)
    if bad.any():
        i, k = np.argwhere(bad)[0]
        raise SoftarmInputError(
            f"{_where(t.path, t.lines[i], PRESSURE_COLUMNS[k])}: {to_kpa(pressures[i, k]):g} kPa is outside "
            f"[{to_kpa(lower[k]):g}, {to_kpa(upper[k]):g}] kPa (segment {k // 3 + 1}, chamber {k % 3 + 1}), the "
            f"bounds of arm '{spec.name}'"
        )


def _check_increasing(t: CsvTable, times: np.ndarray, ids: np.ndarray) -> None:
    last: dict[int, int] = {}  # sample_id -> row index of its previous row
    for i, sid in enumerate(ids.tolist()):
        j = last.get(sid)
        if j is not None and not times[i] > times[j]:
            raise SoftarmInputError(
                f"{_where(t.path, t.lines[i], 'time_s')}: {times[i]:g} s is not after {times[j]:g} s on line "
                f"{t.lines[j]}; the rows of sample_id {sid} must be in increasing time"
            )
        last[sid] = i


def write_measurements(path: str | Path, m: Measurements, comments: Sequence[str] = ()) -> Path:
    """Write `m` as a measurement CSV, atomically; `comments` (e.g. provenance) go first as `#` lines.

    Values are written as the shortest decimal that reads back as the same float in the file's unit (kPa, g, mm,
    s), so `read_measurements` returns `m` to a few ulp (the unit conversion's rounding).

    Returns:
        the path written.
    """
    lines = [f"# {line}".rstrip() for text in comments for line in str(text).splitlines() or [""]]
    columns: list[tuple[str, np.ndarray]] = []
    if m.sample_ids is not None:
        columns.append(("sample_id", np.asarray(m.sample_ids)))
    if m.times is not None:
        columns.append(("time_s", np.asarray(m.times, dtype=float)))
    columns += [(name, to_kpa(m.pressures[:, k])) for k, name in enumerate(PRESSURE_COLUMNS)]
    columns.append(("payload_g", to_g(m.payloads)))
    columns += [(name, to_mm(m.tips[:, k])) for k, name in enumerate(TIP_COLUMNS)]
    lines.append(",".join(name for name, _ in columns))
    # repr: the shortest decimal that reads back as the same float
    cells = [[str(int(v)) if name == "sample_id" else repr(float(v)) for v in col] for name, col in columns]
    lines += [",".join(row) for row in zip(*cells, strict=True)]
    return write_atomic(path, "\n".join(lines) + "\n")


def concatenate(first: Measurements, second: Measurements) -> Measurements:
    """The rows of `first`, then those of `second` (both with times and sample ids, or both without); the sample ids
    of `second` are shifted past the largest of `first`, so its series stay separate."""
    if (first.sample_ids is None) != (second.sample_ids is None):
        raise SoftarmInputError("cannot join measurements with sample ids to measurements without")
    ids = None
    if first.sample_ids is not None and second.sample_ids is not None:
        shift = int(first.sample_ids.max()) + 1 if len(first) else 0
        ids = np.concatenate([first.sample_ids, np.asarray(second.sample_ids, dtype=int) + shift])
    times = None if first.times is None or second.times is None else np.concatenate([first.times, second.times])
    return Measurements(
        pressures=np.concatenate([first.pressures, second.pressures]),
        payloads=np.concatenate([first.payloads, second.payloads]),
        tips=np.concatenate([first.tips, second.tips]),
        times=times,
        sample_ids=ids,
        source=first.source,
    )
