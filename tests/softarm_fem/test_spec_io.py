"""Tests of `softarm_fem/spec_io.py`: an arm written to TOML reads back as the same arm (the same spec_hash)."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from softarm_fem.spec import ArmSpec, SegmentSpec, default_arm, load_arm
from softarm_fem.spec_io import arm_to_toml, write_arm

DEFAULT_TOML = Path(__file__).resolve().parents[2] / "softarm_fem" / "arms" / "default.toml"


def _round_trip(spec: ArmSpec, tmp_path: Path, comments: tuple[str, ...] = ()) -> ArmSpec:
    return load_arm(write_arm(tmp_path / "arm.toml", spec, comments))


def _rotation(rotvec: tuple[float, float, float]) -> tuple[tuple[float, ...], ...]:
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_rotvec(rotvec).as_matrix() @ default_arm().mounting.rotation
    return tuple(tuple(float(v) for v in row) for row in rot)


def _perturbed() -> ArmSpec:
    base = default_arm()
    seg = base.segments[0]
    return dataclasses.replace(
        base,
        name='lab arm "B\\2" \u00e9',  # a quote, a backslash and a non-ASCII letter survive the string escaping
        segments=(seg, dataclasses.replace(seg, active_length=0.1312345678901234, chamber_radius=0.0087)),
        area_scale=(1.07, 0.93, 1.1234567890123457, 0.88, 1.0, 1.15),
        modulus_scale=(1.0, 0.95, 1.0, 1.0, 1.05, 1.0),
        tip_mass=0.0523,
        pressure_max=(150e3, 150e3, 150e3, 180e3, 180e3, 180e3),
        material=dataclasses.replace(base.material, shear_modulus=113456.789, prony_moduli=(), prony_times=()),
        mounting=dataclasses.replace(
            base.mounting, base_position=(0.001, -0.0025, 0.3), base_rotation=_rotation((0.03, -0.02, 0.4))
        ),
        sensing=dataclasses.replace(base.sensing, seed=7, noise=0.3e-3),
    )


def test_the_default_arm_round_trips_to_the_same_hash(tmp_path):
    spec = default_arm()
    back = _round_trip(spec, tmp_path)
    assert back.spec_hash == spec.spec_hash == load_arm(DEFAULT_TOML).spec_hash
    assert back == spec


def test_a_perturbed_arm_round_trips_to_the_same_hash(tmp_path):
    spec = _perturbed()
    assert spec.spec_hash != default_arm().spec_hash
    back = _round_trip(spec, tmp_path)
    assert back.spec_hash == spec.spec_hash
    assert back == spec  # every field, not only the hash
    text = (tmp_path / "arm.toml").read_text()
    assert text.count("[[segments]]") == 2 and "[segment]\n" not in text  # modules that differ get a table each
    assert "prony_moduli = []" in text


def test_every_written_line_has_its_unit_in_the_layout_of_default_toml():
    text = arm_to_toml(default_arm())
    data = tomllib.loads(text)
    assert set(data) == set(tomllib.loads(DEFAULT_TOML.read_text()))  # same tables and top-level keys
    for line in text.splitlines():
        if "=" in line and not line.startswith(("#", "name")):
            assert "# [" in line, line  # "value  # [unit] ..."


def test_header_comments_are_comments(tmp_path):
    spec = _perturbed()
    comments = ("identified from data.csv (sha256 abc)", "two\nlines", "= not a key = ")
    text = arm_to_toml(spec, comments)
    assert text.startswith("# identified from data.csv (sha256 abc)\n# two\n# lines\n# = not a key =\n")
    assert _round_trip(spec, tmp_path, comments).spec_hash == spec.spec_hash


def test_write_arm_is_atomic_and_leaves_no_temporary_file(tmp_path):
    path = tmp_path / "sub" / "arm.toml"
    write_arm(path, default_arm())
    write_arm(path, _perturbed())  # replaces the file whole
    assert load_arm(path).spec_hash == _perturbed().spec_hash
    assert sorted(p.name for p in path.parent.iterdir()) == ["arm.toml"]


@settings(max_examples=40, deadline=None)
@given(
    mu=st.floats(2e3, 50e6),
    tip=st.floats(0.0, 4.0),
    scales=st.lists(st.floats(0.11, 9.9), min_size=6, max_size=6),
    rotvec=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-3.0, 3.0)),
    length=st.floats(0.05, 0.3),
)
def test_any_float_round_trips_exactly(tmp_path_factory, mu, tip, scales, rotvec, length):
    base = default_arm()
    spec = dataclasses.replace(
        base,
        segments=(SegmentSpec(active_length=length), base.segments[1]),
        material=dataclasses.replace(base.material, shear_modulus=mu),
        tip_mass=tip,
        area_scale=tuple(scales),
        mounting=dataclasses.replace(base.mounting, base_rotation=_rotation(rotvec)),
    )
    back = _round_trip(spec, tmp_path_factory.mktemp("arm"))
    assert back.spec_hash == spec.spec_hash
    assert back.material.shear_modulus == mu and back.tip_mass == tip  # bit for bit, not approximately
    assert np.array_equal(back.mounting.rotation, spec.mounting.rotation)
    assert math.isclose(back.segments[0].active_length, length, rel_tol=0.0, abs_tol=0.0)
