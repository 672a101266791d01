"""Malformed measurement and target files, generated: every file is either refused in one line that names it
(`SoftarmInputError`) or read into values that pass every rule of the format (finite, in range, in the arm's reach,
in bounded time, no copies). Never another exception, never an unbounded read.

The generator starts from a valid file (static rows, or step responses) and damages it the ways a lab's first file
is wrong: a cell replaced by another number format (`1_00`, Arabic-Indic digits, `nan`, `1e400`, a comma decimal),
a column in another unit (metres or micrometres under `x_mm`), a row copied, a time of an hour, a huge sample id,
a column dropped or repeated, a ragged row, a byte-order mark, CRLF line ends, comments and blank lines."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import default_arm
from validation.studies.measurements import format as fmt
from validation.studies.measurements.format import PRESSURE_COLUMNS, TIP_COLUMNS, read_measurements
from validation.trajectories import MAX_TARGET_ROWS, load_targets

SPEC = default_arm()
EXAMPLES = 500  # [-] generated files per format in the default run (the reader takes about a millisecond each)

NASTY = ["1_00", "\u0664\u0660", "nan", "inf", "-inf", "1e400", "1,5", "", " ", "0x10", "1e10", "-1e10", "+.5", "5.",
         "abc", "1e-400", "\uff11", "10" * 20, "-0", "1e+3", "٫5", "1 000", "TRUE"]  # fmt: skip
"""Cells a lab's file may hold: other number formats, overflow, blanks, words."""


def _valid_rows(rng: np.random.Generator, n: int, series: bool) -> tuple[list[str], list[list[str]]]:
    header = [*(["sample_id", "time_s"] if series else []), *PRESSURE_COLUMNS, "payload_g", *TIP_COLUMNS]
    rows = []
    for i in range(n):
        p = rng.uniform(0.0, 200.0, 6)
        tip = np.array([0.0, 0.0, -350.0]) + rng.normal(0.0, 30.0, 3)
        ids = [str(i // 4), f"{(i % 4) * 0.25:g}"] if series else []
        rows.append([*ids, *(f"{v:.3f}" for v in p), f"{rng.choice([0, 100, 200, 300])}", *(f"{v:.3f}" for v in tip)])
    return header, rows


@st.composite
def measurement_files(draw: st.DrawFn) -> str:
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    series = draw(st.booleans())
    header, rows = _valid_rows(rng, draw(st.integers(1, 12)), series)
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(st.sampled_from(["cell", "scale", "copy", "time", "id", "drop", "repeat", "ragged", "unit"]))
        if kind == "cell":
            r, c = draw(st.integers(0, len(rows) - 1)), draw(st.integers(0, len(header) - 1))
            rows[r][c] = draw(st.sampled_from(NASTY))
        elif kind == "scale":  # the tips in metres or micrometres under an mm header
            k = draw(st.sampled_from([1e-3, 1e-1, 1e3]))
            for row in rows:
                for c in range(len(header) - 3, len(header)):
                    row[c] = f"{float(row[c]) * k:.6g}" if _is_float(row[c]) else row[c]
        elif kind == "copy":
            rows.append(list(rows[draw(st.integers(0, len(rows) - 1))]))
        elif kind == "time" and series:
            rows[draw(st.integers(0, len(rows) - 1))][1] = draw(st.sampled_from(["3600", "1e9", "-1", "60.5"]))
        elif kind == "id" and series:
            rows[draw(st.integers(0, len(rows) - 1))][0] = draw(st.sampled_from([str(10**30), "-3", "1.5", "1e3"]))
        elif kind == "drop":
            c = draw(st.integers(0, len(header) - 1))
            header, rows = header[:c] + header[c + 1 :], [row[:c] + row[c + 1 :] for row in rows]
        elif kind == "repeat":
            header = [*header, draw(st.sampled_from(header))]
            rows = [[*row, "1"] for row in rows]
        elif kind == "ragged":
            rows[draw(st.integers(0, len(rows) - 1))].append("7")
        elif kind == "unit":
            c = draw(st.integers(0, len(header) - 1))
            header[c] = header[c].replace("_mm", "_m").replace("_kPa", "_bar").replace("_g", "_kg")
    lines = [",".join(header), *(",".join(row) for row in rows)]
    if draw(st.booleans()):
        lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(["# comment", "", "   "])))
    text = ("\r\n" if draw(st.booleans()) else "\n").join(lines) + "\n"
    return ("\ufeff" if draw(st.booleans()) else "") + text


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _refused_in_one_line(exc: SoftarmInputError, path: Path) -> None:
    message = str(exc)
    assert "\n" not in message and str(path) in message, message


def _assert_plausible(m: fmt.Measurements) -> None:
    """What an accepted file guarantees: finite SI values, pressures in the arm's bounds, tips in mm as the header
    says and in reach, bounded times, no exact copies."""
    lower, upper = SPEC.pressure_bounds
    assert 1 <= len(m) <= fmt.MAX_ROWS
    assert np.isfinite(m.pressures).all() and np.isfinite(m.tips).all() and np.isfinite(m.payloads).all()
    assert (m.pressures >= lower - 1e-6).all() and (m.pressures <= upper + 1e-6).all()
    assert (m.payloads >= 0.0).all()
    d = np.linalg.norm(m.tips - np.asarray(SPEC.mounting.base_position), axis=1)
    assert (d <= fmt.REACH_FACTOR * SPEC.rest_length).all()
    assert SPEC.rest_length / fmt.UNIT_RATIO <= np.median(d) <= SPEC.rest_length * fmt.UNIT_RATIO
    if m.times is not None:
        assert ((m.times >= 0.0) & (m.times <= fmt.MAX_SERIES_TIME)).all()
    if m.sample_ids is not None:
        assert ((m.sample_ids >= 0) & (m.sample_ids <= 10**9)).all()
    columns = [m.pressures, m.payloads[:, None], m.tips] + ([m.times[:, None]] if m.times is not None else [])
    columns += [m.sample_ids[:, None].astype(float)] if m.sample_ids is not None else []
    table = np.hstack(columns)
    assert len(np.unique(table, axis=0)) == len(table)


@settings(max_examples=EXAMPLES, deadline=2000, suppress_health_check=[HealthCheck.too_slow], database=None)
@given(text=measurement_files())
def test_a_generated_measurement_file_is_refused_in_one_line_or_read_plausibly(text):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "data.csv"
        path.write_text(text, encoding="utf-8", newline="")
        try:
            m = read_measurements(path, spec=SPEC)
        except SoftarmInputError as exc:
            _refused_in_one_line(exc, path)
            return
        _assert_plausible(m)


@st.composite
def target_files(draw: st.DrawFn) -> str:
    cells = st.one_of(st.sampled_from(NASTY), st.floats(-1e3, 1e3, allow_nan=False).map(lambda v: f"{v:g}"))
    n = draw(st.integers(0, 8))
    header = draw(st.sampled_from(["x_mm,y_mm,z_mm", "x_m,y_m,z_m", "z_mm,x_mm,y_mm", "x_mm,y_mm", "x_mm,y_mm,z_mm,w"]))
    rows = [",".join(draw(st.lists(cells, min_size=2, max_size=4))) for _ in range(n)]
    return "\n".join([header, *rows]) + "\n"


@settings(max_examples=EXAMPLES, deadline=2000, suppress_health_check=[HealthCheck.too_slow], database=None)
@given(text=target_files())
def test_a_generated_target_file_is_refused_in_one_line_or_read_as_finite_points(text):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "targets.csv"
        path.write_text(text, encoding="utf-8")
        try:
            points = load_targets(path)
        except SoftarmInputError as exc:
            _refused_in_one_line(exc, path)
            return
        assert points.ndim == 2 and points.shape[1] == 3 and 1 <= len(points) <= MAX_TARGET_ROWS
        assert all(math.isfinite(v) for v in points.ravel())
