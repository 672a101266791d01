"""The verification family table (`validation/studies/verification/families.py`) and `softarm verify --only`.

The quick run's case list is the contract of `softarm verify --quick --json`: `quick_case_names.txt` holds it, and
the quick run itself is checked against it in test_cases.py (`test_verify_quick_cli_writes_json`); the
`quick_case_names` fixture (conftest.py) reads it."""

from __future__ import annotations

import json
import math

import pytest

from softarm_fem.errors import SoftarmInputError
from validation.cli import main
from validation.studies import verification as v
from validation.studies.verification.cases import check, info


def _family_of(case_name: str) -> str:
    """The one family whose name prefixes `case_name` (the table's naming rule)."""
    (family,) = [f.name for f in v.FAMILIES if case_name.startswith(f.name + "_")]
    return family


def test_family_names_are_unique_and_every_row_says_what_it_verifies():
    names = v.family_names()
    assert len(set(names)) == len(names) == len(v.FAMILIES)
    assert all(f.verifies and callable(f.run) for f in v.FAMILIES)
    assert all(f.quick for f in v.FAMILIES)  # today every family runs in the quick subset, some at a reduced size
    assert v.select_families(quick=True) == v.select_families(quick=False) == v.FAMILIES


def test_every_quick_case_belongs_to_one_family_and_the_families_run_in_table_order(quick_case_names):
    families = [_family_of(name) for name in quick_case_names]
    runs = [f for k, f in enumerate(families) if k == 0 or f != families[k - 1]]  # consecutive runs of one family
    assert len(runs) == len(set(runs)), "a family's cases are not contiguous"
    order = v.family_names()
    assert runs == [n for n in order if n in runs]
    # every family yields cases but model_form, which yields its table only
    assert set(order) - set(runs) == {"model_form"}


def test_only_runs_exactly_the_named_family(tmp_path, capsys, quick_case_names):
    """`--only small_deflection`: its four cases (the Timoshenko tip and uniform loads, GE beam and ANCF cable),
    exactly as the family's own function computes them, and nothing of the other families."""
    out = tmp_path / "v.json"
    assert main(["verify", "--only", "small_deflection", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    names = [c["name"] for c in doc["cases"]]
    assert names == [n for n in quick_case_names if _family_of(n) == "small_deflection"]
    assert len(names) == 4 and doc["only"] == ["small_deflection"]
    assert doc["mesh_convergence"] is None and doc["model_form"] == []
    expected = v.VerificationReport(v.small_deflection_cases(), None, False, 0.0, doc["spec_hash"]).to_dict()
    assert doc["cases"] == expected["cases"]  # the same numbers as the family's function, bit for bit
    assert "verify: small_deflection ..." in capsys.readouterr().err


def test_only_keeps_the_table_order_and_the_report_records_it():
    report = v.run_verification(only=["eigenfrequency", "small_deflection"])
    families = [_family_of(c.name) for c in report.cases]
    assert families == ["small_deflection"] * 4 + ["eigenfrequency"] * 3
    assert report.only == ("small_deflection", "eigenfrequency")


def test_an_unknown_family_exits_2_with_one_line_naming_the_valid_ones(capsys):
    assert main(["verify", "--only", "small_deflection,bend_45"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "'bend_45'" in lines[0] and lines[0].startswith("softarm verify: error: --only")
    assert all(name in lines[0] for name in v.family_names())
    assert "verify: small_deflection ..." not in captured.err  # refused before any family ran


def test_the_library_refuses_an_unknown_family_before_running_any():
    ran: list[str] = []
    with pytest.raises(SoftarmInputError, match=r"unknown verification family 'linear'; valid: mattiasson, rollup"):
        v.run_verification(only=["small_deflection", "linear"], progress=ran.append)
    assert ran == []
    with pytest.raises(SoftarmInputError, match="no verification family given"):
        v.check_families([])


def test_plot_without_the_mesh_family_is_refused(tmp_path, capsys):
    assert main(["verify", "--only", "small_deflection", "--plot", str(tmp_path / "c.png")]) == 2
    assert "needs the mesh_convergence family" in capsys.readouterr().err
    assert not (tmp_path / "c.png").exists()


def test_a_report_of_every_family_has_no_only_key_and_a_restricted_one_round_trips():
    cases = [check("small_deflection_x", "x [-]", 1.0, 1.0 + 1e-9, 1e-6), info("small_deflection_y", "y", 0.5, "")]
    full = v.VerificationReport(cases, None, True, 1.0, "hash")
    assert "only" not in full.to_dict()  # `verify --quick/--json` documents are what they were before `--only`
    restricted = v.VerificationReport(cases, None, False, 1.0, "hash", only=("small_deflection",))
    data = json.loads(json.dumps(restricted.to_dict()))
    back = v.VerificationReport.from_dict(data)
    assert back.only == ("small_deflection",) and back.to_dict() == data
    assert math.isnan(back.cases[1].rel_error) and back.cases[1].tolerance is None
