"""The verification suite as tests: each case family solves real Exudyn models against its reference."""

from __future__ import annotations

import json

from softarm_fem import default_arm
from validation import verification as v
from validation.cli import main

SPEC = default_arm()


def _all_pass(cases):
    failed = [
        f"{c.name} {c.quantity}: {c.computed} vs {c.reference} (tol {c.tolerance})" for c in cases if not c.passed
    ]
    assert not failed, failed
    assert cases


def test_elastica_reproduces_published_mattiasson():
    _all_pass(v.elastica_reference_cases())


def test_mattiasson_ge_beam():
    _all_pass(v.mattiasson_cases("ge_beam", (1, 2, 3, 5, 7, 10)))


def test_mattiasson_ancf_cable():
    _all_pass(v.mattiasson_cases("ancf_cable", (1, 4, 10)))


def test_rollup():
    _all_pass(v.rollup_cases())


def test_bend45_against_simo_vu_quoc():
    _all_pass(v.bend45_cases(16, None))


def test_small_deflection_and_eigenfrequencies():
    _all_pass(v.small_deflection_cases() + v.eigenfrequency_cases())


def test_objectivity_beam_and_arm():
    _all_pass(v.objectivity_cases() + v.arm_objectivity_cases(SPEC))


def test_pcc_limit():
    _all_pass(v.pcc_limit_cases(SPEC, samples=5))


def test_element_crosscheck():
    cases = v.element_crosscheck_cases(SPEC)
    _all_pass(cases)
    names = {c.name for c in cases}
    assert {"element_crosscheck_planar", "element_crosscheck_out_of_plane"} <= names


def test_mesh_convergence_order_and_gci():
    mc = v.mesh_convergence(SPEC, (2, 4, 8))
    _all_pass(v.mesh_convergence_cases(mc))
    assert mc.default_elements == 8 and len(mc.tip_mm) == 3


def test_verify_quick_cli_writes_json(tmp_path):
    out = tmp_path / "v.json"
    png = tmp_path / "c.png"
    assert main(["verify", "--quick", "--json", str(out), "--plot", str(png)]) == 0
    doc = json.loads(out.read_text())
    assert doc["passed"] is True
    keys = {"name", "quantity", "reference", "computed", "abs_error", "rel_error", "tolerance", "passed"}
    assert all(keys <= set(c) for c in doc["cases"])
    prefixes = (
        "mattiasson",
        "rollup",
        "bend45",
        "small_deflection",
        "eigenfrequency",
        "objectivity",
        "pcc_limit",
        "element_crosscheck",
    )
    for prefix in prefixes:
        assert any(c["name"].startswith(prefix) for c in doc["cases"]), prefix
    mc = doc["mesh_convergence"]
    assert set(mc) >= {"elements_per_segment", "tip_mm", "observed_order", "gci_percent"}
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_full_verification_passes():  # ~5 s on 2 cores: every published case, in the default run
    report = v.run_verification(quick=False, spec=SPEC)
    _all_pass(report.cases)
    assert report.mesh_convergence is not None and len(report.mesh_convergence.elements_per_segment) == 5
