"""`softarm_fem.schema`: the artifacts' metadata checked field by field (type and range) with jsonschema, every
refusal one line naming the file and the field's JSON path."""

from __future__ import annotations

import pytest

from softarm_fem.errors import DamagedFileError
from softarm_fem.provenance import read_json
from softarm_fem.schema import SHA256, array, check_schema, integer, number, obj

SCHEMA = obj(
    {
        "gain": number(exclusive_minimum=0.0, maximum=5.0),
        "hash": SHA256,
        "rows": array(obj({"n": integer(1, 10)}), min_items=1),
        "axes": {"enum": ["bending", "radial"]},
    },
    optional=("axes",),
)
GOOD = {"gain": 1.5, "hash": "ab" * 32, "rows": [{"n": 3}], "extra": float("nan")}


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"gain": float("nan")}, "field $.gain is wrong (expected a finite number; it holds nan)"),
        ({"gain": float("inf")}, "field $.gain is wrong (expected a finite number; it holds inf)"),
        ({"gain": 10**400}, "field $.gain is wrong (expected a finite number"),
        ({"gain": True}, "field $.gain is wrong (expected a finite number; it holds True)"),
        ({"gain": 0.0}, "field $.gain is wrong (expected > 0.0; it holds 0.0)"),
        ({"gain": 6}, "field $.gain is wrong (expected <= 5.0; it holds 6)"),
        ({"hash": None}, "field $.hash is wrong (expected string; it holds None)"),
        ({"hash": "AB" * 32}, "field $.hash is wrong (expected a SHA-256 (64 hex digits)"),
        ({"rows": []}, "field $.rows is wrong (expected at least this many items: 1; it holds [])"),
        ({"rows": [{"n": 3}, {"n": 2.5}]}, "field $.rows[1].n is wrong (expected integer; it holds 2.5)"),
        ({"rows": [{}]}, "field $.rows[0].n is missing"),
        ({"axes": "tip"}, "field $.axes is wrong (expected one of 'bending', 'radial'; it holds 'tip')"),
    ],
)
def test_a_wrong_field_is_one_line_naming_it(change, expected):
    with pytest.raises(DamagedFileError) as info:
        check_schema({**GOOD, **change}, SCHEMA, "m.json", "recalibrate")
    line = str(info.value)
    assert line.startswith("m.json: ") and expected in line and line.endswith("; recalibrate") and "\n" not in line


def test_what_the_loader_does_not_read_stays_open_and_optional_fields_may_be_absent():
    check_schema(GOOD, SCHEMA, "m.json", "")  # NaN in a field no loader reads (a report) is allowed
    check_schema({**GOOD, "axes": "radial"}, SCHEMA, "m.json", "")
    with pytest.raises(DamagedFileError, match=r"field \$.gain is missing"):
        check_schema({k: v for k, v in GOOD.items() if k != "gain"}, SCHEMA, "m.json", "")


@pytest.mark.parametrize(
    "text",
    ['{"a": ', "[" * 100_000 + "]" * 100_000, '{"a": ' + "9" * 5000 + "}", b"\xff\xfe{}"],
    ids=["truncated", "nested", "long-int", "not-utf8"],
)
def test_a_file_that_is_not_json_is_one_line(tmp_path, text):
    path = tmp_path / "m.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(DamagedFileError, match=r"m.json is not valid JSON \(.*\); retrain") as info:
        read_json(path, "retrain")
    assert "\n" not in str(info.value)
    path.write_text('{"a": [1, 2.5]}')
    assert read_json(path, "retrain") == {"a": [1, 2.5]}
