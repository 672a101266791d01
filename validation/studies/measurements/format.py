"""Tip-position measurements of an arm: the CSV format a lab writes them in, its reader and writer (a simulated
experiment on the FE ground truth that produces the same kind of file: `validation.studies.measurements.experiment`).

One row per measurement; a header line names every column with its unit (docs/measurements.md):

```
# lines starting with '#' are comments: provenance, never data
p1_1_kPa,p1_2_kPa,p1_3_kPa,p2_1_kPa,p2_2_kPa,p2_3_kPa,payload_g,x_mm,y_mm,z_mm
120,0,35.5,0,80,0,100,-21.3,40.2,-351.7
```

Optional columns: `time_s` and `sample_id` (a step response: the rows with one sample_id, in increasing time).
Columns come in any order; an unknown column, or a known one in another unit (`payload_kg`, `x_m`), is refused,
naming the unit expected and the conversion. Inside the code everything is SI: `Measurements` holds Pa, kg, m, s.

The table itself (header, units, numbers) is `validation.csv_format`, which target-point files share: every refusal
names the file, the line (1-based, counting comments), the column and the reason.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softarm_fem.errors import SoftarmInputError
from softarm_fem.provenance import write_atomic
from softarm_fem.spec import CHAMBERS_PER_SEGMENT, NUM_CHAMBERS, NUM_SEGMENTS, ArmSpec
from validation.csv_format import INTEGER, UNITS, CsvTable, cell_location, read_csv_table
from validation.units import GRAM, KPA, MM, to_g, to_kpa, to_mm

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
MAX_ROWS = 100_000
"""[-] The most rows a measurement file may have (identification solves the FE at every static row)."""
MAX_SERIES = 1_000
"""[-] The most step responses (sample_id series) a measurement file may have."""
MAX_SERIES_TIME = 60.0
"""[s] The latest `time_s` of a step response (time since the step): identification simulates each series on the FE
in time up to its last row, so this bounds the work one file asks for (`softarm measure` caps its steps alike)."""
REACH_FACTOR = 1.5
"""[-] A measured tip farther from the mount than this many rest lengths of the arm is not a tip of that arm (the
chambers' elongation at full pressure takes the default arm's PCC tip to 1.17 rest lengths at most)."""
UNIT_RATIO = 3.0
"""[-] A file whose median tip distance from the mount is below 1/UNIT_RATIO or above UNIT_RATIO rest lengths is in
another unit than its header says (over the default arm's PCC workspace, 4096 Sobol pressure sets, the tip is 0.87 to
1.17 rest lengths from the mount; the nearest wrong units are 10x and 25.4x off: cm and inches)."""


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
            negative payload, a pressure outside the arm's bounds, sample_id without time_s, times that do not
            increase within a sample_id or lie outside [0, MAX_SERIES_TIME], more than MAX_ROWS rows or MAX_SERIES
            series, a row or a step response repeated exactly, and (with `spec`) tips in another unit than the
            header's or beyond the arm's reach.
    """
    t = read_csv_table(path, REQUIRED_COLUMNS, OPTIONAL_COLUMNS, what="measurement file", max_rows=MAX_ROWS)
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
            f"{cell_location(t.path, t.lines[i], 'payload_g')}: {c['payload_g'][i]:g} g is negative; "
            "a payload is >= 0 g"
        )
    pressures = np.stack([c[name] for name in PRESSURE_COLUMNS], axis=1) * KPA
    if spec is not None:
        _check_bounds(t, pressures, spec)
    if "time_s" in c:
        _check_times(t, c["time_s"])
    if "sample_id" in c:
        _check_increasing(t, c["time_s"], c["sample_id"])
    _check_duplicates(t)
    tips = np.stack([c[name] for name in TIP_COLUMNS], axis=1) * MM
    if spec is not None:
        _check_reach(t, tips, spec)
    return Measurements(
        pressures=pressures,
        payloads=c["payload_g"] * GRAM,
        tips=tips,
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
            f"{cell_location(t.path, t.lines[i], PRESSURE_COLUMNS[k])}: {to_kpa(pressures[i, k]):g} kPa is outside "
            f"[{to_kpa(lower[k]):g}, {to_kpa(upper[k]):g}] kPa (segment {k // 3 + 1}, chamber {k % 3 + 1}), the "
            f"bounds of arm '{spec.name}'"
        )


def _check_times(t: CsvTable, times: np.ndarray) -> None:
    """Every time in [0, MAX_SERIES_TIME] s (the time since the step); at most MAX_SERIES series."""
    bad = np.flatnonzero((times < 0.0) | (times > MAX_SERIES_TIME))
    if len(bad):
        i = bad[0]
        raise SoftarmInputError(
            f"{cell_location(t.path, t.lines[i], 'time_s')}: {times[i]:g} s is outside [0, {MAX_SERIES_TIME:g}] s, "
            "the time since the step of a step response (identification simulates each response up to its last row)"
        )
    if "sample_id" in t.columns and (n := len(np.unique(t.columns["sample_id"]))) > MAX_SERIES:
        raise SoftarmInputError(
            f"measurement file {t.path} has {n:,} step responses (sample_id); at most {MAX_SERIES:,}"
        )


def _check_duplicates(t: CsvTable) -> None:
    """No row repeated exactly (a copy counted twice, perhaps on both sides of the held-out split), and no step
    response repeated under another sample_id."""
    names = list(t.columns)
    table = np.stack([np.asarray(t.columns[n], dtype=float) for n in names], axis=1)
    _, first, counts = np.unique(table, axis=0, return_index=True, return_counts=True)
    if (counts > 1).any():
        row = table[first[counts > 1][0]]
        lines = t.lines[np.flatnonzero((table == row).all(axis=1))]
        raise SoftarmInputError(
            f"{t.path}, line {lines[1]}: repeats line {lines[0]} exactly; remove the copy (a repeated measurement "
            "differs at least in its noise)"
        )
    if "sample_id" not in t.columns:
        return
    ids = t.columns["sample_id"]
    rest = table[:, [k for k, n in enumerate(names) if n != "sample_id"]]
    seen: dict[bytes, int] = {}
    for sid in dict.fromkeys(ids.tolist()):
        rows = np.flatnonzero(ids == sid)
        key = rest[rows].tobytes()
        if key in seen:
            raise SoftarmInputError(
                f"{t.path}, line {t.lines[rows[0]]}: the step response of sample_id {sid} repeats that of sample_id "
                f"{seen[key]} exactly; remove the copy"
            )
        seen[key] = sid


def _check_reach(t: CsvTable, tips: np.ndarray, spec: ArmSpec) -> None:
    """Tips in the unit the header says and within the arm's reach of its mount."""
    base = np.asarray(spec.mounting.base_position, dtype=float)
    d = np.linalg.norm(tips - base, axis=1)
    length = spec.rest_length
    median = float(np.median(d))
    if not length / UNIT_RATIO <= median <= length * UNIT_RATIO:
        ratio = length / max(median, 1e-300)  # how many mm one written "mm" really is
        units = {u: f / UNITS["length"]["mm"] for u, f in UNITS["length"].items() if u != "mm"}
        guess = min(units, key=lambda u: abs(np.log(units[u] / ratio)))
        raise SoftarmInputError(
            f"measurement file {t.path}: the median tip is {to_mm(median):.3g} mm from the mount, but arm "
            f"'{spec.name}' is {to_mm(length):.0f} mm long: x_mm, y_mm, z_mm look like {guess}, not mm; convert "
            f"them (1 {guess} = {units[guess]:g} mm)"
        )
    far = np.flatnonzero(d > REACH_FACTOR * length)
    if len(far):
        i = far[0]
        raise SoftarmInputError(
            f"{cell_location(t.path, t.lines[i], 'x_mm')}: the tip ({', '.join(f'{v:.4g}' for v in to_mm(tips[i]))}) "
            f"mm is {to_mm(d[i]):.4g} mm from the mount, beyond the reach of arm '{spec.name}' "
            f"({REACH_FACTOR:g} x its rest length, {to_mm(REACH_FACTOR * length):.0f} mm)"
        )


def _check_increasing(t: CsvTable, times: np.ndarray, ids: np.ndarray) -> None:
    last: dict[int, int] = {}  # sample_id -> row index of its previous row
    for i, sid in enumerate(ids.tolist()):
        j = last.get(sid)
        if j is not None and not times[i] > times[j]:
            raise SoftarmInputError(
                f"{cell_location(t.path, t.lines[i], 'time_s')}: {times[i]:g} s is not after {times[j]:g} s on line "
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
