"""The measurement CSV format (`validation.studies.measurements.format`), the simulated experiment on the FE ground
truth, and the target-point files (`validation.trajectories.load_targets`)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import qmc

from fidelity_levels.fem import FEModel
from softarm_fem import default_arm
from softarm_fem.errors import SoftarmInputError
from validation.studies.measurements.experiment import FE_CHUNK, simulate_measurements
from validation.studies.measurements.format import Measurements, read_measurements, write_measurements
from validation.trajectories import load_targets

HEADER = "p1_1_kPa,p1_2_kPa,p1_3_kPa,p2_1_kPa,p2_2_kPa,p2_3_kPa,payload_g,x_mm,y_mm,z_mm"
ROW = "120,0,35.5,0,80,0,100,-21.3,40.2,-351.7"


def random_measurements(n: int, series: bool, seed: int = 1) -> Measurements:
    """Measurements with values that need all 17 significant digits (not round numbers that survive any format)."""
    rng = np.random.default_rng(seed)
    ids = np.repeat(np.arange(n // 4 + 1) * 7 + 3, 4)[:n] if series else None
    times = (np.tile(np.arange(4), n // 4 + 1)[:n] * 0.05 + rng.random(n) * 0.01) if series else None
    return Measurements(
        pressures=rng.random((n, 6)) * 200e3,
        payloads=rng.random(n) * 0.3,
        tips=rng.normal(size=(n, 3)) * 0.1,
        times=times,
        sample_ids=ids,
    )


def assert_same(a: Measurements, b: Measurements) -> None:
    for name in ("pressures", "payloads", "tips", "times"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_allclose(y, x, rtol=1e-9, atol=0.0, err_msg=name)
    if a.sample_ids is None:
        assert b.sample_ids is None
    else:
        np.testing.assert_array_equal(b.sample_ids, a.sample_ids)


@pytest.mark.parametrize("series", [False, True])
def test_write_then_read_round_trips(series, tmp_path):
    m = random_measurements(10, series)
    path = write_measurements(tmp_path / "m.csv", m, comments=["arm hash: abc", "two\nlines"])
    text = path.read_text()
    assert text.startswith("# arm hash: abc\n# two\n# lines\n")
    back = read_measurements(path)
    assert_same(m, back)
    assert back.source == str(path) and len(back) == 10


def test_comments_blank_lines_and_column_order_are_free(tmp_path):
    names = HEADER.split(",")
    values = ROW.split(",")
    order = [9, 3, 0, 7, 6, 1, 8, 2, 5, 4]
    text = "# provenance\n\n" + ",".join(names[k] for k in order) + "\n  # a comment between rows\n"
    text += ",".join(values[k] for k in order) + "\n"
    path = tmp_path / "shuffled.csv"
    path.write_text(text)
    m = read_measurements(path)
    np.testing.assert_array_equal(m.pressures, [[120e3, 0.0, 35.5e3, 0.0, 80e3, 0.0]])
    np.testing.assert_allclose(m.payloads, [0.1], rtol=1e-15)
    np.testing.assert_allclose(m.tips, [[-0.0213, 0.0402, -0.3517]], rtol=1e-15)
    assert m.times is None and m.sample_ids is None


SERIES_ROWS = [(1, 0.0), (2, 0.0), (1, 0.5), (2, 0.1), (1, 0.2)]  # (sample_id, time_s): sample 1 goes back in time

# (file text, expected line, expected fragments of the message)
MALFORMED = {
    "missing column": (
        "# c\n" + HEADER.replace(",z_mm", "") + "\n" + ROW.rsplit(",", 1)[0] + "\n",
        2,
        ["missing column(s) z_mm", f"the header must name {HEADER}"],
    ),
    "payload in kg": (
        HEADER.replace("payload_g", "payload_kg") + "\n" + ROW + "\n",
        1,
        ["column 7 'payload_kg'", "is in kg", "expects payload_g [g]", "1 kg = 1000 g"],
    ),
    "tip in m": (HEADER.replace("x_mm", "x_m") + "\n" + ROW + "\n", 1, ["'x_m'", "expects x_mm [mm]", "1 m = 1000 mm"]),
    "unknown column": (HEADER + ",humidity\n" + ROW + ",40\n", 1, ["'humidity'", "unknown column", "valid columns"]),
    "text in a number": (
        HEADER + "\n" + ROW + "\n" + ROW.replace("-21.3", "abc") + "\n",
        3,
        ["column x_mm", "'abc' is not a number [mm]"],
    ),
    "digit separator": (
        HEADER + "\n" + ROW.replace("-21.3", "-2_1.3") + "\n",
        2,
        ["column x_mm", "'-2_1.3' is not a number [mm]", "no separators"],
    ),
    "Arabic-Indic digits": (
        HEADER + "\n" + ROW.replace("40.2", "\u0664\u0660.2") + "\n",
        2,
        ["column y_mm", "is not a number [mm]", "ASCII digits"],
    ),
    "overflowing number": (HEADER + "\n" + ROW.replace("40.2", "1e400") + "\n", 2, ["1e400 is too large"]),
    "sample_id beyond its range": (
        "sample_id,time_s," + HEADER + "\n" + f"{10**30},0,{ROW}\n",
        2,
        ["column sample_id", f"{10**30} is outside [0, 1,000,000,000]"],
    ),
    "sample_id not an integer": (
        "sample_id,time_s," + HEADER + "\n" + f"1.5,0,{ROW}\n",
        2,
        ["column sample_id", "'1.5' is not an integer"],
    ),
    "a row repeated": (HEADER + "\n" + ROW + "\n# again\n" + ROW + "\n", 4, ["repeats line 2 exactly"]),
    "a step response repeated under another id": (
        "sample_id,time_s," + HEADER + "\n" + "".join(f"{i},{t},{ROW}\n" for i in (1, 2) for t in (0, 0.5)),
        4,
        ["the step response of sample_id 2 repeats that of sample_id 1 exactly"],
    ),
    "a step response of an hour": (
        "sample_id,time_s," + HEADER + "\n" + f"1,0,{ROW}\n1,3600,{ROW}\n",
        3,
        ["column time_s", "3600 s is outside [0, 60] s"],
    ),
    "a negative time": ("time_s," + HEADER + "\n" + f"-1,{ROW}\n", 2, ["column time_s", "-1 s is outside [0, 60] s"]),
    "a tip beyond reach": (
        HEADER + "\n" + "".join(ROW.replace("-351.7", z) + "\n" for z in ("-351.7", "-352", "-1e10", "-353")),
        4,
        ["column x_mm", "1e+10 mm from the mount, beyond the reach of arm 'default'", "510 mm"],
    ),
    "NaN": (HEADER + "\n" + ROW.replace("40.2", "nan") + "\n", 2, ["column y_mm", "nan is not a finite number"]),
    "negative payload": (
        HEADER + "\n" + ROW.replace(",100,", ",-5,") + "\n",
        2,
        ["column payload_g", "-5 g is negative"],
    ),
    "pressure out of bounds": (
        HEADER + "\n" + ROW + "\n" + ROW.replace("120,0,35.5", "120,250,35.5") + "\n",
        3,
        ["column p1_2_kPa", "250 kPa is outside", "[0, 200] kPa (segment 1, chamber 2)"],
    ),
    "sample_id without time_s": (
        "sample_id," + HEADER + "\n1," + ROW + "\n",
        1,
        ["column sample_id", "sample_id needs a time_s column"],
    ),
    "time decreasing in a sample": (
        "sample_id,time_s," + HEADER + "\n" + "".join(f"{i},{t},{ROW}\n" for i, t in SERIES_ROWS),
        6,
        ["column time_s", "0.2 s is not after 0.5 s on line 4", "sample_id 1 must be in increasing time"],
    ),
    "wrong number of values": (HEADER + "\n" + ROW + ",1\n", 2, ["11 values", "names 10 columns"]),
    "duplicate column": (HEADER + ",x_mm\n" + ROW + ",1\n", 1, ["column x_mm appears twice"]),
    "header only": ("# c\n" + HEADER + "\n", 2, ["no data rows"]),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_files_are_refused_with_the_line_column_and_reason(case, tmp_path):
    text, line, fragments = MALFORMED[case]
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(SoftarmInputError) as info:
        read_measurements(path, spec=default_arm())
    message = str(info.value)
    assert message.startswith(f"{path}, line {line}") or f"(line {line})" in message, message
    for fragment in fragments:
        assert fragment in message, message


def test_an_out_of_bounds_pressure_is_read_without_a_spec(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text(HEADER + "\n" + ROW.replace("120,0,35.5", "120,250,35.5") + "\n")
    assert read_measurements(path).pressures[0, 1] == 250e3


@pytest.mark.parametrize("text", ["", "# only a comment\n\n"])
def test_an_empty_file_is_refused(text, tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text(text)
    with pytest.raises(SoftarmInputError, match=f"measurement file {path} holds no header and no data; its first line"):
        read_measurements(path)


def test_a_missing_file_is_refused(tmp_path):
    with pytest.raises(SoftarmInputError, match="does not exist"):
        read_measurements(tmp_path / "nope.csv")


# ------------------------------------------------------------------------------------------------------ split
def test_split_by_row_is_deterministic_disjoint_and_complete():
    m = random_measurements(20, series=False)
    fit, held = m.split(0.25, seed=3)
    again_fit, again_held = m.split(0.25, seed=3)
    assert_same(fit, again_fit) and assert_same(held, again_held)
    assert (len(fit), len(held)) == (15, 5)
    rows = {tuple(r) for r in fit.pressures} | {tuple(r) for r in held.pressures}
    assert len(rows) == 20  # disjoint and covering: every row on exactly one side
    other = m.split(0.25, seed=4)[1]
    assert not np.array_equal(other.pressures, held.pressures)


@pytest.mark.parametrize("seed", range(6))
def test_split_keeps_each_sample_id_series_together(seed):
    m = random_measurements(24, series=True)  # 6 series of 4 rows
    fit, held = m.split(0.34, seed=seed)
    assert set(fit.sample_ids.tolist()).isdisjoint(held.sample_ids.tolist())
    assert set(fit.sample_ids.tolist()) | set(held.sample_ids.tolist()) == set(m.sample_ids.tolist())
    assert len(set(held.sample_ids.tolist())) == 2 and len(held) == 8  # round(0.34 * 6) whole series
    for part in (fit, held):
        for sid in set(part.sample_ids.tolist()):
            np.testing.assert_array_equal(part.times[part.sample_ids == sid], m.times[m.sample_ids == sid])
    shuffled = m.subset(np.random.default_rng(99).permutation(len(m)))
    assert set(shuffled.split(0.34, seed=seed)[1].sample_ids.tolist()) == set(held.sample_ids.tolist())


@pytest.mark.parametrize("fraction", [0.0, 1.0, -0.1])
def test_split_refuses_a_fraction_outside_0_1(fraction):
    with pytest.raises(SoftarmInputError, match="must be in"):
        random_measurements(4, series=False).split(fraction, seed=0)


# ----------------------------------------------------------------------------------------- simulated experiment
def test_simulated_measurements_without_noise_are_the_fe_tips_and_the_noise_is_the_documented_draw():
    spec = default_arm()
    n = 6
    assert n <= FE_CHUNK  # one chunk: the same warm-start chain as one FEModel batch
    clean = simulate_measurements(spec, n, 0.0, seed=5, workers=1)
    lower, upper = spec.pressure_bounds
    assert len(clean) == n and np.all((clean.pressures >= lower) & (clean.pressures <= upper))
    np.testing.assert_array_equal(clean.payloads, [0.0, 0.1, 0.2, 0.3, 0.0, 0.1])
    fe = FEModel(spec).tip_position(clean.pressures, clean.payloads)
    np.testing.assert_allclose(clean.tips, fe, rtol=0.0, atol=1e-9)
    noise = 0.3e-3
    noisy = simulate_measurements(spec, n, noise, seed=5, workers=1)
    np.testing.assert_array_equal(noisy.pressures, clean.pressures)  # same seed, same design
    design_seed, noise_seed = np.random.SeedSequence(5).spawn(2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Sobol's balance warning for n != 2^k
        u = qmc.Sobol(d=6, scramble=True, seed=np.random.default_rng(design_seed)).random(n)
    np.testing.assert_allclose(clean.pressures, lower + u * (upper - lower), rtol=1e-15)  # the documented design
    draws = np.random.default_rng(noise_seed).standard_normal((n, 3))
    np.testing.assert_allclose((noisy.tips - clean.tips) / noise, draws, rtol=0.0, atol=1e-9)
    assert "hash " + spec.spec_hash in noisy.source and "seed 5" in noisy.source and "0.3 mm" in noisy.source


def test_the_design_depends_on_the_seed():
    # one sample per seed reaches the FE
    spec = default_arm()
    a = simulate_measurements(spec, 1, 0.0, seed=0, workers=1)
    b = simulate_measurements(spec, 1, 0.0, seed=1, workers=1)
    assert not np.array_equal(a.pressures, b.pressures)


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        ({"samples": 0}, "samples = 0"),
        ({"noise": -1e-3}, "noise = -1 mm must be a finite number >= 0 mm"),
        ({"noise": float("nan")}, "must be a finite number"),
        ({"payloads": ()}, "payloads is empty"),
        ({"payloads": (0.1, 300.0)}, "payload 300000 g is outside the plausible range [0, 5000] g"),
    ],
)
def test_simulate_refuses_bad_arguments_before_any_fe_solve(kwargs, expected):
    args = {"samples": 2, "noise": 0.0, **kwargs}
    with pytest.raises(SoftarmInputError) as info:
        simulate_measurements(default_arm(), workers=1, **args)
    assert expected in str(info.value)


def test_step_responses_follow_the_static_samples_which_they_leave_unchanged(tmp_path):
    """Each static sample becomes a series of one row at t = 0; each step response rests at its first row's
    pressures (its tip that static pose), is commanded its second row's from t = 0 on, and is the time plant's
    replay of those commands plus the documented noise draw; the file round-trips."""
    from fidelity_levels.time_fe import replay

    spec = default_arm()
    static = simulate_measurements(spec, 3, 0.0, seed=4, workers=1)
    m = simulate_measurements(spec, 3, 0.0, seed=4, workers=1, steps=2, duration=0.2, rate=25.0)
    assert m.sample_ids is not None and m.times is not None
    np.testing.assert_array_equal(m.sample_ids, [0, 1, 2, *[3] * 6, *[4] * 6])
    np.testing.assert_allclose(m.times[3:9], np.arange(6) / 25.0)
    np.testing.assert_array_equal(m.pressures[:3], static.pressures)
    np.testing.assert_array_equal(m.tips[:3], static.tips)
    np.testing.assert_array_equal(m.static_rows(), [0, 1, 2, 3, 9])
    series = m.series_rows()
    assert [r.tolist() for r in series] == [list(range(3, 9)), list(range(9, 15))]
    for rows, payload in zip(series, (0.0, 0.1), strict=True):
        np.testing.assert_array_equal(m.payloads[rows], payload)  # the payload cycles through the series too
        assert np.all(m.pressures[rows[2:]] == m.pressures[rows[1]]) and not np.array_equal(
            m.pressures[rows[0]], m.pressures[rows[1]]
        )
        np.testing.assert_allclose(m.tips[rows], replay(spec, m.pressures[rows], m.times[rows], payload), atol=1e-12)
    np.testing.assert_allclose(m.tips[3], FEModel(spec).tip_position(m.pressures[3:4], np.zeros(1))[0], atol=1e-9)
    noisy = simulate_measurements(spec, 3, 1e-3, seed=4, workers=1, steps=2, duration=0.2, rate=25.0)
    draws = np.random.default_rng(np.random.SeedSequence(4).spawn(4)[3]).standard_normal((2, 6, 3))
    np.testing.assert_allclose((noisy.tips[3:] - m.tips[3:]) / 1e-3, draws.reshape(-1, 3), atol=1e-9)
    path = write_measurements(tmp_path / "steps.csv", noisy)
    back = read_measurements(path, spec)
    np.testing.assert_array_equal(back.sample_ids, noisy.sample_ids)
    np.testing.assert_allclose(back.tips, noisy.tips, rtol=1e-14)
    assert "2 step responses of 0.2 s sampled at 25 Hz" in noisy.source


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        ({"steps": -1}, "steps = -1 [-] must be an integer >= 0"),
        ({"steps": 1, "duration": 0.0}, "step duration 0.0 s is outside (0, 60] s"),
        ({"steps": 1, "rate": 5000.0}, "step sampling rate 5000.0 Hz is outside (0, 1000] Hz"),
    ],
)
def test_simulated_step_responses_refuse_bad_arguments(kwargs, expected):
    with pytest.raises(SoftarmInputError) as info:
        simulate_measurements(default_arm(), 2, 0.0, workers=1, **kwargs)
    assert expected in str(info.value)


# ----------------------------------------------------------------------------------------------- target points
def test_load_targets_reads_millimetres_into_metres_in_any_column_order(tmp_path):
    path = tmp_path / "targets.csv"
    path.write_text("# two targets\nz_mm,x_mm,y_mm\n-360,100,0\n\n-355.5,0,-12.25\n")
    np.testing.assert_allclose(load_targets(path), [[0.1, 0.0, -0.36], [0.0, -0.01225, -0.3555]], rtol=1e-15)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("x_mm,y_mm\n1,2\n", "line 1: missing column(s) z_mm; the header must name x_mm,y_mm,z_mm"),
        ("x_mm,y_mm,z_mm,w_mm\n1,2,3,4\n", "line 1, column 4 'w_mm': unknown column"),
        ("x_m,y_mm,z_mm\n1,2,3\n", "line 1, column 1 'x_m': the column is in m, but this format expects x_mm [mm]"),
        ("x_mm,y_mm,z_mm\n1,2,3\n1,two,3\n", "line 3, column y_mm: 'two' is not a number [mm]"),
        ("# c\nx_mm,y_mm,z_mm\n1,2,NaN\n", "line 3, column z_mm: NaN is not a finite number"),
        ("x_mm,y_mm,z_mm\n1,,3\n", "line 2, column y_mm: empty"),
        ("", "target file {path} holds no header and no data"),
        ("x_mm,y_mm,z_mm\n", "target file {path} has a header (line 1) but no data rows"),
    ],
)
def test_load_targets_refuses_bad_files_naming_the_line_and_column(text, expected, tmp_path):
    path = tmp_path / "targets.csv"
    path.write_text(text)
    with pytest.raises(SoftarmInputError) as info:
        load_targets(path)
    assert expected.format(path=path) in str(info.value)
    assert str(path) in str(info.value)


def test_targets_written_by_numpy_round_trip(tmp_path):
    pts = np.random.default_rng(0).normal(size=(7, 3)) * 0.1
    path = Path(tmp_path / "t.csv")
    np.savetxt(path, pts * 1e3, delimiter=",", header="x_mm,y_mm,z_mm", comments="", fmt="%.17g")
    np.testing.assert_allclose(load_targets(path), pts, rtol=1e-12)


@pytest.mark.parametrize(
    ("scale", "unit"), [(1e-3, "m"), (0.1, "cm"), (1e3, "um")], ids=["metres", "centimetres", "micrometres"]
)
def test_tips_in_another_unit_than_the_header_are_refused_naming_the_likely_one(scale, unit, tmp_path):
    rows = [ROW.replace("-351.7", f"{-351.7 + k}") for k in range(5)]  # five distinct tips about 355 mm away
    scaled = [",".join(c if i < 7 else f"{float(c) * scale:.6g}" for i, c in enumerate(r.split(","))) for r in rows]
    path = tmp_path / "m.csv"
    path.write_text(HEADER + "\n" + "\n".join(scaled) + "\n")
    with pytest.raises(SoftarmInputError, match=f"x_mm, y_mm, z_mm look like {unit}, not mm; convert them"):
        read_measurements(path, spec=default_arm())
    assert len(read_measurements(path)) == 5  # without an arm there is no reach to check


def test_a_file_beyond_the_row_limit_is_refused_before_its_values_are_read(tmp_path, monkeypatch):
    from validation.studies.measurements import format as fmt

    monkeypatch.setattr(fmt, "MAX_ROWS", 3)
    path = tmp_path / "m.csv"
    path.write_text(HEADER + "\n" + "".join(ROW.replace("-351.7", f"{-351 - k}") + "\n" for k in range(3)) + "x\n")
    with pytest.raises(SoftarmInputError, match="has 4 data rows; at most 3"):
        read_measurements(path)  # the fourth row is not a number: the count is checked first
