import dataclasses
import math

import numpy as np
import pytest

from softarm_fem import (
    ActuationSpec,
    ArmSpec,
    ConnectorSpec,
    ControlSpec,
    MaterialSpec,
    MountingSpec,
    SegmentSpec,
    SensingSpec,
    arm_from_dict,
    default_arm,
    load_arm,
)
from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import validate_payload


def test_default_arm_bounds_and_length():
    spec = default_arm()
    lower, upper = spec.pressure_bounds
    assert lower.shape == upper.shape == (6,)
    assert np.all(lower == 0.0) and np.all(upper == 200e3)
    # 2 x (10 + 140 + 10) mm modules + 20 mm connector
    assert spec.rest_length == pytest.approx(0.340, abs=1e-12)


def test_hash_is_stable_and_content_sensitive():
    a, b = default_arm(), default_arm()
    assert a.spec_hash == b.spec_hash and len(a.spec_hash) == 16
    c = dataclasses.replace(a, material=dataclasses.replace(a.material, shear_modulus=101e3))
    assert c.spec_hash != a.spec_hash


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: SegmentSpec(active_length=-0.1), r"active_length = -0.1 m"),
        (lambda: SegmentSpec(chamber_offset=0.025), r"chamber does not fit in the wall"),
        (lambda: SegmentSpec(chamber_radius=0.012, chamber_offset=0.013), r"chambers overlap"),
        (lambda: SegmentSpec(chamber_angles=(0.0, 0.1, 0.2)), r"overlap|cannot bend"),
        (lambda: MaterialSpec(shear_modulus=math.nan), r"shear_modulus = nan Pa"),
        (lambda: ConnectorSpec(mass=-1.0), r"mass = -1 kg is invalid: it must be >= 0"),
        (lambda: ArmSpec(pressure_min=(0.0,) * 5 + (300e3,)), r"pressure_min\[5\] = 300 kPa exceeds"),
        (lambda: ArmSpec(pressure_max=(200e3,) * 5), r"pressure_max has 5 entries"),
        (lambda: ArmSpec(area_scale=(1.0,) * 5 + (0.0,)), r"area_scale\[5\] = 0 is outside the plausible range"),
    ],
)
def test_invalid_specs_raise_naming_the_field(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_validate_pressures_names_chamber_value_and_range():
    spec = default_arm()
    p = np.zeros((2, 6))
    p[1, 4] = 250e3
    with pytest.raises(ValueError, match=r"250 kPa is outside \[0, 200\] kPa \(sample 1, segment 2, chamber 2\)"):
        spec.validate_pressures(p)
    p[1, 4] = np.nan
    with pytest.raises(ValueError, match="nan kPa"):
        spec.validate_pressures(p)
    with pytest.raises(ValueError, match=r"shape \(batch, 6\)"):
        spec.validate_pressures(np.zeros((2, 5)))


def test_validate_payload():
    assert validate_payload(0.1, 3).shape == (3,)
    with pytest.raises(ValueError, match=r"payload -0.1 kg \(sample 0\) is outside \[0, 5\] kg"):
        validate_payload(np.array([-0.1]), 1)
    with pytest.raises(ValueError, match="300 kg"):
        validate_payload(np.array([300.0]), 1)  # grams passed as kilograms


def test_toml_round_trip(tmp_path):
    text = """
name = "my-arm"
pressure_max = [150e3, 150e3, 150e3, 120e3, 120e3, 120e3]
[segment]
active_length = 0.12
[material]
shear_modulus = 80e3
[connector]
mass = 0.05
"""
    path = tmp_path / "arm.toml"
    path.write_text(text)
    spec = load_arm(path)
    assert spec.name == "my-arm"
    assert spec.segments[0].active_length == spec.segments[1].active_length == 0.12
    assert spec.pressure_bounds[1][3] == 120e3
    assert spec.material.shear_modulus == 80e3 and spec.connector.mass == 0.05
    assert arm_from_dict(spec.to_dict()).spec_hash == spec.spec_hash


def test_toml_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown arm field 'colour'"):
        arm_from_dict({"colour": "red"})
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['stiffness'\] in \[material\]"):
        arm_from_dict({"material": {"stiffness": 1.0}})
    with pytest.raises(SoftarmInputError, match="missing.toml does not exist"):
        load_arm(tmp_path / "missing.toml")


def test_packaged_default_toml_matches_default_arm():
    from importlib import resources

    path = resources.files("softarm_fem") / "arms" / "default.toml"
    assert load_arm(path).spec_hash == default_arm().spec_hash


@pytest.mark.parametrize(
    ("toml", "message"),
    [
        # values of the wrong type name the field, what they are and the unit wanted
        (
            '[segment]\nactive_length = "0.140"',
            r"segment.active_length = '0.140' is a string; it must be a number in m",
        ),
        ("tip_mass = true", r"tip_mass = True is a boolean; it must be a number in kg"),
        (
            'pressure_max = ["200e3", "200e3", "200e3", "200e3", "200e3", "200e3"]',
            r"pressure_max\[0\] = '200e3' is a str",
        ),
        ("segment = 1", r"\[segment\] must be a table of fields .* got an integer"),
        ("name = 123", r"name = 123 must be a non-empty string"),
        (
            "[mounting]\nbase_rotation = [[1.0, 0.0, 0.0], [0.0, -1.0], [0.0, 0.0, -1.0]]",
            r"base_rotation\[1\] has 2 entries",
        ),
        ("[[segments]]\nactive_length = 0.1", r"\[\[segments\]\] must be 2 tables .* got 1"),
        # implausible values for a soft arm: refused with the unit that was probably meant
        (
            "tip_mass = 300",
            r"tip_mass = 300 kg is outside the plausible range \[0, 5\] kg .*; probably g: 300 g = 0.3 kg",
        ),
        ("[segment]\nactive_length = 140.0", r"active_length = 140 m is outside .* probably mm: 140 mm = 0.14 m"),
        (
            "pressure_max = 200",
            r"pressure_max\[0\] = 200 Pa is outside .* \[1, 2000\] kPa.*probably kPa: 200 kPa = 200000 Pa",
        ),
        ("pressure_max = 200e9", r"pressure_max\[0\] = 2e\+11 Pa is outside the plausible range \[1, 2000\] kPa"),
        ("[mounting]\ngravity = [0.0, 0.0, -9810.0]", r"\|gravity\| = 9810 m/s\^2 is outside .* probably mm/s\^2"),
        ("[connector]\nmass = 30.0", r"connector.mass = 30 kg is outside .* probably g"),
        (
            "[material]\ndamping_ratio = 50",
            r"damping_ratio = 50 is outside the plausible range \[0, 1\] for a soft arm; probably %: 50 % = 0.5",
        ),
        ("[material]\ndensity = 1.07", r"density = 1.07 kg/m\^3 .*probably g/cm\^3"),
    ],
)
def test_toml_values_are_type_and_plausibility_checked(tmp_path, toml, message):
    path = tmp_path / "arm.toml"
    path.write_text(toml + "\n")
    with pytest.raises(SoftarmInputError, match=message) as info:
        load_arm(path)
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)


def test_arm_files_that_are_not_arm_descriptions(tmp_path):
    (tmp_path / "empty.toml").write_text("# only a comment\n")
    with pytest.raises(SoftarmInputError, match="sets no field; to use the default arm leave out --arm"):
        load_arm(tmp_path / "empty.toml")
    with pytest.raises(SoftarmInputError, match="is a directory"):
        load_arm(tmp_path)
    with pytest.raises(SoftarmInputError, match="is not a regular file"):
        load_arm("/dev/null")
    (tmp_path / "binary.toml").write_bytes(b'name = "a"\n\xff\xfe\x00\x01')
    with pytest.raises(SoftarmInputError, match=r"binary.toml is not UTF-8 text \(byte 11 is 0xff\)"):
        load_arm(tmp_path / "binary.toml")
    (tmp_path / "broken.toml").write_text("name = \n")
    with pytest.raises(SoftarmInputError, match="broken.toml is not valid TOML"):
        load_arm(tmp_path / "broken.toml")


def test_byte_order_mark_scalar_broadcast_and_integer_values_describe_the_same_arm(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_bytes("\ufeffpressure_max = 200000\ntip_mass = 0\n".encode())
    spec = load_arm(path)
    assert spec.pressure_max == (200e3,) * 6 and isinstance(spec.tip_mass, float)
    assert spec.spec_hash == default_arm().spec_hash


# --- the arm in time: actuation, sensing, control, and the Prony series of the material -------------------------


def test_the_default_arm_is_one_arm_however_it_is_made():
    from importlib import resources

    path = resources.files("softarm_fem") / "arms" / "default.toml"
    assert ArmSpec() == default_arm() == load_arm(path)


def test_the_packaged_default_toml_writes_out_every_field():
    import tomllib
    from importlib import resources

    data = tomllib.loads((resources.files("softarm_fem") / "arms" / "default.toml").read_text())
    tables = {"segment": SegmentSpec, "material": MaterialSpec, "connector": ConnectorSpec}
    tables |= {"mounting": MountingSpec, "actuation": ActuationSpec, "sensing": SensingSpec, "control": ControlSpec}
    for table, cls in tables.items():
        assert set(data[table]) == {f.name for f in dataclasses.fields(cls)}, table
    assert set(data) == {f.name for f in dataclasses.fields(ArmSpec)} - {"segments"} | {"segment"}


def test_time_tables_load_from_toml_and_round_trip(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_text(
        "[actuation]\ntime_constant = 0.0\nmax_rate = 5e5\ndead_time = 0.0\n"
        "[sensing]\nnoise = 0.0\nlatency = 0.005\nrate = 240\nseed = 7\n"
        "[control]\nperiod = 0.02\n"
        "[material]\nprony_moduli = []\nprony_times = []\n"
    )
    spec = load_arm(path)
    assert spec.actuation == ActuationSpec(time_constant=0.0, max_rate=5e5, dead_time=0.0)
    assert spec.sensing == SensingSpec(noise=0.0, latency=0.005, rate=240.0, seed=7)
    assert isinstance(spec.sensing.rate, float) and isinstance(spec.sensing.seed, int)
    assert spec.control.period == 0.02
    assert spec.material.prony_moduli == spec.material.prony_times == () and spec.material.relaxing_fraction == 0.0
    assert arm_from_dict(spec.to_dict()) == spec


@pytest.mark.parametrize(
    "change",
    [
        {"actuation": ActuationSpec(dead_time=0.03)},
        {"sensing": SensingSpec(seed=1)},
        {"control": ControlSpec(period=0.05)},
        {"material": MaterialSpec(prony_times=(1.0, 30.0))},
    ],
)
def test_the_hash_sees_the_time_fields(change):
    assert dataclasses.replace(default_arm(), **change).spec_hash != default_arm().spec_hash


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: ActuationSpec(time_constant=-0.01), r"actuation.time_constant = -0.01 s is invalid: it must be >= 0"),
        (lambda: ActuationSpec(time_constant=50.0), r"time_constant = 50 s is outside .* \[0, 5\] s.*probably ms"),
        (lambda: ActuationSpec(max_rate=0.0), r"max_rate = 0 Pa/s is invalid: it must be > 0"),
        (lambda: ActuationSpec(max_rate=1000.0 - 1), r"max_rate = 999 Pa/s .* \[1, 1e\+06\] kPa/s.*probably kPa/s"),
        (lambda: ActuationSpec(dead_time=20.0), r"dead_time = 20 s is outside .* \[0, 1\] s.*probably ms: 20 ms"),
        (lambda: ActuationSpec(dead_time="0.02"), r"dead_time = '0.02' is a string; it must be a number in s"),
        (lambda: SensingSpec(noise=0.2), r"sensing.noise = 0.2 m is outside .* \[0, 50\] mm.*probably mm"),
        (lambda: SensingSpec(latency=-1e-3), r"latency = -0.001 s is invalid: it must be >= 0"),
        (lambda: SensingSpec(rate=0.0), r"sensing.rate = 0 Hz is invalid: it must be > 0"),
        (lambda: SensingSpec(rate=0.12), r"rate = 0.12 Hz is outside .*probably kHz: 0.12 kHz = 120 Hz"),
        (lambda: SensingSpec(seed=True), r"sensing.seed = True is a boolean; it must be an integer >= 0"),
        (lambda: SensingSpec(seed=1.0), r"sensing.seed = 1.0 is a number; it must be an integer >= 0"),
        (lambda: SensingSpec(seed=-3), r"sensing.seed = -3 is invalid: it must be an integer >= 0"),
        (lambda: ControlSpec(period=0.0), r"control.period = 0 s is invalid: it must be > 0"),
        (lambda: ControlSpec(period=100.0), r"period = 100 s is outside .* \[0.0001, 10\] s.*probably ms"),
        (lambda: MaterialSpec(prony_moduli=(0.1,)), r"prony_moduli has 1 entries but material.prony_times has 2"),
        (lambda: MaterialSpec(prony_moduli=(0.6, 0.5)), r"prony_moduli sum to 1.1; .* must be < 1"),
        (lambda: MaterialSpec(prony_moduli=(6.0, 0.04)), r"prony_moduli\[0\] = 6 is outside .*probably %"),
        (lambda: MaterialSpec(prony_moduli=(-0.1, 0.04)), r"prony_moduli\[0\] = -0.1 is invalid: it must be >= 0"),
        (lambda: MaterialSpec(prony_times=(0.0, 20.0)), r"prony_times\[0\] = 0 s is invalid: it must be > 0"),
        (lambda: MaterialSpec(prony_times=0.5), r"prony_times = 0.5 is a number; it must be a list of numbers in s"),
        (lambda: ArmSpec(sensing=ControlSpec()), r"sensing must be a SensingSpec \(in TOML: a \[sensing\] table\)"),
    ],
)
def test_invalid_time_fields_raise_naming_field_value_unit_and_range(make, message):
    with pytest.raises(SoftarmInputError, match=message):
        make()


def test_a_toml_seed_must_be_an_integer(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_text("[sensing]\nseed = 1.5\n")
    with pytest.raises(SoftarmInputError, match=r"arm.toml: sensing.seed = 1.5 is a number; it must be an integer"):
        load_arm(path)
