"""The verification suite as tests: each case family solves real Exudyn models against its reference."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from softarm_fem import default_arm, fe_model
from validation.cli import main
from validation.studies import verification as v
from validation.studies.verification.model_form import MODEL_FORM_CHOICES, model_form_table
from validation.studies.verification.physics_consistency import chamber_law_consistency_cases, mass_conservation_cases
from validation.studies.verification.rod_reference import rod_reference_cases

SPEC = default_arm()


def _all_pass(cases):
    failed = [
        f"{c.name} {c.quantity}: {c.computed} vs {c.reference} (tol {c.tolerance})" for c in cases if not c.passed
    ]
    assert not failed, failed
    assert cases


def test_elastica_reproduces_published_mattiasson():
    _all_pass(v.elastica_reference_cases())


def _all_fail(cases):
    """Every referenced case fails: the tolerances can tell this deliberately wrong model from the right one."""
    checked = [c for c in cases if c.tolerance is not None]
    assert checked and not any(c.passed for c in checked), [c.name for c in checked if c.passed]


def test_mattiasson_ge_beam():
    _all_pass(v.mattiasson_cases("ge_beam", (1, 2, 3, 5, 7, 10)))


def test_mattiasson_ancf_cable():
    _all_pass(v.mattiasson_cases("ancf_cable", (1, 4, 10)))


@pytest.mark.parametrize("formulation", ["ge_beam", "ancf_cable"])
@pytest.mark.parametrize("ei_scale", [1.005, 0.995])
def test_mattiasson_fails_an_ei_error_of_half_a_percent(formulation, ei_scale):
    _all_fail(v.mattiasson_cases(formulation, (1, 5, 10), ei_scale=ei_scale))


def test_extensible_shearable_cantilever_against_the_exact_rod():
    _all_pass(v.extensible_cantilever_cases())


@pytest.mark.parametrize("scale", [{"GA": 0.95}, {"EA": 0.95}, {"GA": 100.0}, {"EI": 1.005}])
def test_extensible_cantilever_fails_shear_extension_and_bending_errors(scale):
    _all_fail(v.extensible_cantilever_cases(scale=scale))


def test_rollup():
    _all_pass(v.rollup_cases())


def test_bend45_against_the_exact_rod():
    cases = v.bend45_cases()
    _all_pass(cases)
    assert all(c.tolerance <= 0.05 for c in cases if c.name.startswith("bend45_P"))
    assert any(c.name.startswith("bend45_richardson") for c in cases)


@pytest.mark.parametrize("scale", [{"EI": 1.01}, {"EI": 0.99}])
def test_bend45_fails_an_ei_error_of_one_percent(scale):
    _all_fail([c for c in v.bend45_cases(richardson=False, scale=scale) if c.name.startswith("bend45_P")])


@pytest.mark.parametrize("scale", [{"EA": 0.1}, {"GA": 0.1}])
def test_bend45_richardson_sees_extension_and_shear_errors(scale):
    cases = [c for c in v.bend45_cases(scale=scale) if c.name.startswith("bend45_richardson")]
    assert any(not c.passed for c in cases)


def test_small_deflection_and_eigenfrequencies():
    _all_pass(v.small_deflection_cases() + v.eigenfrequency_cases())


def test_first_eigenfrequency_is_the_analytic_one_and_its_tolerance_bites():
    """Mode 1 of the cantilever (L = EI = rho A = 1) is f1 = 1.875104^2 / 2 pi = 0.559591 Hz. The tolerance is the
    two-node element's a-priori error (beta_1 L / N)^2 / 6 = 5.7e-4 relative at N = 32; since f ~ sqrt(EI), an EI
    error of 1 % moves f1 by 0.5 %, about 9x that, and must fail."""
    mode1 = next(c for c in v.eigenfrequency_cases() if c.name == "eigenfrequency_mode1")
    assert mode1.reference == pytest.approx(0.559591, abs=1e-6)
    assert mode1.tolerance == pytest.approx((1.875104 / 32) ** 2 / 6 * mode1.reference)
    assert mode1.passed
    wrong = [c for c in v.eigenfrequency_cases(ei_scale=1.01) if c.name == "eigenfrequency_mode1"]
    assert not wrong[0].passed


def test_report_json_round_trip():
    """What the pipeline reads back on resume is the report it wrote (NaN <-> null, informative cases kept)."""
    cases = v.small_deflection_cases() + v.objectivity_cases()
    report = v.VerificationReport(cases, None, True, 1.0, SPEC.spec_hash)
    data = json.loads(json.dumps(report.to_dict()))
    back = v.VerificationReport.from_dict(data)
    assert back.to_dict() == data
    assert back.passed == report.passed and [c.name for c in back.cases] == [c.name for c in cases]
    assert any(c.tolerance is None for c in back.cases)  # the ANCF objectivity case stays informative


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
    mc = v.mesh_convergence(SPEC, (2, 4, 8), random_poses=3)
    _all_pass(v.mesh_convergence_cases(mc))
    assert mc.default_elements == 8 and len(mc.tip_mm) == 3 and mc.random_poses == 3
    assert mc.gci_mean_percent <= mc.gci_max_percent and mc.gci_percent <= mc.gci_max_percent
    assert 1.5 < mc.order_min


def test_mass_conservation_and_chamber_law_consistency():
    _all_pass(mass_conservation_cases(SPEC) + chamber_law_consistency_cases(SPEC))


def _rest_mass_and_no_lambda(monkeypatch, mass: bool, stiffness: bool):
    """The two defects of the first ground truth, put back: the rest mass per length on a stretched arc, and the
    tangent modulus per rest length used as the beam's (per actuated length) stiffness."""
    real = fe_model.part_sections

    def defective(spec, stretches, model=None):
        out = real(spec, stretches, model)
        for j in (0, 1):
            name = f"arc_{j + 1}"
            lam = float(np.mean(np.asarray(stretches)[3 * j : 3 * j + 3]))
            sec = out[name]
            changes = {}
            if mass:
                changes["mass_per_length"] = sec.mass_per_length * lam
            if stiffness:
                changes.update(axial_stiffness=sec.EA / lam, bending_stiffness=sec.EI / lam)
            out[name] = replace(sec, **changes)
        return out

    monkeypatch.setattr(fe_model, "part_sections", defective)


def test_mass_conservation_fails_on_the_rest_mass_per_length(monkeypatch):
    _rest_mass_and_no_lambda(monkeypatch, mass=True, stiffness=False)
    cases = {c.name: c for c in mass_conservation_cases(SPEC)}
    assert cases["mass_conservation_p=0kPa"].passed
    assert not cases["mass_conservation_p=100kPa"].passed and not cases["mass_conservation_p=200kPa"].passed
    assert cases["mass_conservation_p=200kPa"].computed > 0.15  # +20 % of the weight at 200 kPa


def test_chamber_law_consistency_fails_without_the_factor_lambda(monkeypatch):
    _rest_mass_and_no_lambda(monkeypatch, mass=False, stiffness=True)
    cases = {c.name: c for c in chamber_law_consistency_cases(SPEC)}
    assert cases["chamber_law_consistency_axial_p=0kPa"].passed  # lambda = 1 at rest
    for p in (100, 200):
        for kind in ("axial", "bending"):
            assert not cases[f"chamber_law_consistency_{kind}_p={p}kPa"].passed
    assert cases["chamber_law_consistency_axial_p=200kPa"].computed == pytest.approx(1.0 / 0.809, rel=0.02)


def test_whole_arm_against_the_independent_rod():
    cases = rod_reference_cases(SPEC, poses=2, payloads_g=(0.0, 500.0))
    _all_pass(cases)
    names = {c.name for c in cases}
    assert {"rod_reference_richardson_hanging_500g", "rod_reference_default_mesh_horizontal_0g"} <= names
    assert all(c.tolerance <= 0.01 for c in cases if "richardson" in c.name)


def test_rod_reference_sees_a_one_percent_stiffness_error(monkeypatch):
    real = fe_model.part_sections

    def stiffer(spec, stretches, model=None):
        return {k: replace(s, bending_stiffness=1.01 * s.EI) for k, s in real(spec, stretches, model).items()}

    monkeypatch.setattr(fe_model, "part_sections", stiffer)
    cases = rod_reference_cases(SPEC, poses=2, payloads_g=(300.0,))
    assert any(not c.passed for c in cases if "richardson" in c.name)


def test_model_form_table():
    rows = model_form_table(SPEC, payloads_g=(0.0, 300.0), poses=3)
    assert {r.choice for r in rows} == set(MODEL_FORM_CHOICES) and len(rows) == 2 * len(MODEL_FORM_CHOICES)
    by = {(r.choice, r.payload_g): r for r in rows}
    assert all(r.poses == 3 and 0.0 < r.mean_mm <= r.max_mm for r in rows)
    # dropping the pre-stretch from EA and EI (lambda E_t(lambda) -> 4 mu) stiffens or softens the arcs by 10-30 %
    # on a ~50 mm sag: millimetres; Cowper's k (0.644) is closer to the default (0.611) than the solid disc's 0.9
    assert by[("tangent_modulus_rest", 300.0)].mean_mm > 1.0
    assert by[("shear_coefficient_cowper", 0.0)].mean_mm < by[("shear_coefficient_solid_disc", 0.0)].mean_mm


def test_verify_quick_cli_writes_json(tmp_path, quick_case_names):
    out = tmp_path / "v.json"
    png = tmp_path / "c.png"
    assert main(["verify", "--quick", "--json", str(out), "--plot", str(png)]) == 0
    doc = json.loads(out.read_text())
    assert doc["passed"] is True
    # the family table yields exactly the cases the quick run had before it existed, in the same order
    assert tuple(c["name"] for c in doc["cases"]) == quick_case_names and "only" not in doc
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
        "rod_reference",
        "mass_conservation",
        "chamber_law_consistency",
        "elastica_extensible",
    )
    for prefix in prefixes:
        assert any(c["name"].startswith(prefix) for c in doc["cases"]), prefix
    mc = doc["mesh_convergence"]
    assert set(mc) >= {"elements_per_segment", "tip_mm", "observed_order", "gci_percent"}
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert doc["model_form"] and all({"choice", "payload_g", "mean_mm", "max_mm"} <= set(r) for r in doc["model_form"])
    bend = [c for c in doc["cases"] if c["name"].startswith("bend45_P")]
    assert bend and all(c["tolerance"] <= 0.05 for c in bend)


@pytest.mark.slow
def test_full_verification_passes():  # ~80 s on 2 cores (the quick suite runs in the default run, through the CLI)
    report = v.run_verification(quick=False, spec=SPEC)
    _all_pass(report.cases)
    assert report.mesh_convergence is not None and len(report.mesh_convergence.elements_per_segment) == 5
