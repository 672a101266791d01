"""Tests for `fidelity_levels.reduced`: the physics against analytic limits, the artifact, and the fit vs FE."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from fidelity_levels.protocol import TorchLevel
from fidelity_levels.reduced import (
    ARTIFACT_FORMAT,
    PHYSICS_BOUNDS,
    PHYSICS_PARAMETERS,
    REDUCED_ARTIFACT,
    PhysicsParameters,
    ReducedConfig,
    ReducedModel,
    fit_reduced,
    physics_index,
)
from fidelity_levels.sweep import SampleDesign, SerialExecutor, design_samples, run_sweep
from softarm_fem.errors import SoftarmInputError
from softarm_fem.kinematics import tip_position
from softarm_fem.provenance import check_artifact, with_digest
from softarm_fem.sections import section_properties
from softarm_fem.spec import default_arm

SPEC = default_arm()


def _random_inputs(n: int, seed: int = 0, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    lower, upper = (torch.as_tensor(b, dtype=dtype) for b in SPEC.pressure_bounds)
    p = lower + torch.rand(n, 6, generator=g, dtype=dtype) * (upper - lower)
    m = torch.rand(n, generator=g, dtype=dtype) * 0.4
    return p, m


def test_is_a_torch_level_and_follows_dtype():
    model = ReducedModel(SPEC)
    assert isinstance(model, TorchLevel) and model.name == "reduced"
    p, m = _random_inputs(8, dtype=torch.float32)
    out = model.tip_position_torch(p, m)
    assert out.shape == (8, 3) and out.dtype == torch.float32
    p64 = p.double().requires_grad_(True)
    tip = model.tip_position_torch(p64, m.double())
    (grad,) = torch.autograd.grad(tip.sum(), p64)
    assert torch.isfinite(grad).all() and grad.abs().sum() > 0
    np.testing.assert_allclose(model.tip_position(p64.detach().numpy(), m.double().numpy()), tip.detach().numpy())


def test_features_map_the_bounds_and_the_payload_scale_to_minus_one_and_one():
    model = ReducedModel(SPEC)
    lower, upper = (torch.as_tensor(b) for b in SPEC.pressure_bounds)
    scale = model.config.payload_scale
    x = model.features(
        torch.stack([lower, upper, 0.5 * (lower + upper)]), torch.tensor([0.0, scale, 0.5 * scale], dtype=torch.float64)
    )
    assert x.shape == (3, 7) and x.dtype == torch.float64
    expected = torch.tensor([[-1.0] * 7, [1.0] * 7, [0.0] * 7], dtype=torch.float64)
    torch.testing.assert_close(x, expected, rtol=0, atol=1e-15)
    assert model.features(lower[None].float(), torch.zeros(1)).dtype == torch.float32  # the pressures' dtype


def test_without_gravity_it_is_exactly_pcc():
    weightless = dataclasses.replace(SPEC, mounting=dataclasses.replace(SPEC.mounting, gravity=(0.0, 0.0, 0.0)))
    model = ReducedModel(weightless, ReducedConfig(residual=False))
    p, m = _random_inputs(64)
    torch.testing.assert_close(model.tip_position_torch(p, m), tip_position(p, weightless), rtol=0, atol=1e-12)


def test_small_deflection_matches_the_cantilever_integral():
    """A horizontal, nearly weightless arm under a small tip load P: delta = P int (L - s)^2 / EI + 1 / GA ds."""
    rot = ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (-1.0, 0.0, 0.0))  # local z (rest axis) -> world +x
    spec = dataclasses.replace(
        SPEC,
        mounting=dataclasses.replace(SPEC.mounting, base_rotation=rot),
        connector=dataclasses.replace(SPEC.connector, mass=0.0),
    )
    payload = 1e-3  # [kg]: P L^2 / EI ~ 4e-4, deep in the linear range
    model = ReducedModel(spec, ReducedConfig(points_per_arc=48, points_per_passive=6, sag_iterations=3, residual=False))
    model.element_mass.zero_()  # weightless rod (a spec with ~0 density is implausible): the tip load alone
    p = torch.zeros(1, 6, dtype=torch.float64)
    tip = model.tip_position_torch(p, torch.tensor([payload], dtype=torch.float64))[0].numpy()
    # the analytic integral over the pieces (midpoint rule on a fine grid)
    force = payload * 9.81
    pieces = []
    for j, seg in enumerate(spec.segments):
        active, passive = section_properties(spec, j, "active"), section_properties(spec, j, "passive")
        pieces += [(seg.base_length, passive), (seg.active_length, active), (seg.cap_length, passive)]
        if j == 0:
            pieces.append((spec.connector.length, None))  # rigid
    total = sum(length for length, _ in pieces)
    bend = shear = 0.0
    s0 = 0.0
    for length, sec in pieces:
        s = s0 + (np.arange(2000) + 0.5) / 2000 * length
        if sec is not None:
            bend += np.sum((total - s) ** 2) * (length / 2000) / sec.EI
            shear += length / sec.GA
        s0 += length
    expected = -force * (bend + shear)
    assert tip[0] == pytest.approx(total, abs=1e-6)
    assert tip[2] == pytest.approx(expected, rel=0.01), (tip[2], expected)


def _analytic_dataset(tmp_path, n=400, seed=0):
    """A cheap stand-in plant: nominal reduced physics with stiffer arcs plus a smooth extra term."""
    p, m = design_samples(SPEC, SampleDesign(n_sobol=n, seed=seed))
    return run_sweep(
        tmp_path / f"analytic_{seed}",
        SPEC,
        p,
        m,
        settings=None,
        plant_factory=_stand_in_factory,
        design=None,
        executor=SerialExecutor(),
        chunk_size=100,
    )[0]


class _StandIn:
    def __init__(self) -> None:
        self.model = ReducedModel(SPEC, ReducedConfig(residual=False))
        # a stiffer module 1 than nominal: something to calibrate
        self.model.physics[physics_index("log_c_arc1")] = math.log(0.8)

    def solve_batch(self, pressures, payload):
        with torch.no_grad():
            tip = self.model.physics_tip_torch(torch.as_tensor(pressures), torch.as_tensor(payload)).numpy()
        tip = tip + 1e-3 * np.sin(pressures[:, :3] / 1e5)  # [m] a smooth term no physics parameter explains
        failed = (pressures[:, 0] > 195e3) & (payload > 0.35)
        return dataclasses.make_dataclass("R", ["tip", "converged", "iterations", "residual"])(
            tip, ~failed, np.full(len(tip), 3), np.where(failed, 1.0, 1e-12)
        )


def _stand_in_factory(spec, settings):
    return _StandIn()


def test_fit_recovers_the_physics_and_the_residual_helps(tmp_path):
    data = _analytic_dataset(tmp_path)
    assert data.n_failed > 0
    cfg = ReducedConfig(steps=1500, physics_fit_samples=300, hidden=(32, 32))
    model, report = fit_reduced(SPEC, data, cfg)
    assert report.n_excluded_failed == data.n_failed and report.n_train == data.n_samples - data.n_failed
    assert report.physics_parameters["log_c_arc1"] == pytest.approx(math.log(0.8), abs=0.1)
    assert report.physics_mae < 0.5 * report.nominal_physics_mae
    assert report.residual_mae < 0.7 * report.physics_mae
    assert report.pcc_mae > 20 * report.residual_mae


@pytest.fixture(scope="module")
def artifact(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("artifact")
    data = _analytic_dataset(tmp_path, n=100)
    model, _ = fit_reduced(SPEC, data, ReducedConfig(steps=50, physics_fit_samples=50, hidden=(16,)))
    path = model.save(tmp_path / "artifact", metadata={"dataset_manifest_hash": data.manifest_hash})
    return model, path, data


def _copy(path, tmp_path):
    return Path(shutil.copytree(path, tmp_path / "copy"))


def test_artifact_round_trip(artifact):
    model, path, data = artifact
    meta = json.loads((path / "metadata.json").read_text())
    assert {k: meta[k] for k in ("kind", "format", "spec_hash", "spec_name")} == {
        "kind": "reduced",
        "format": ARTIFACT_FORMAT,
        "spec_hash": SPEC.spec_hash,
        "spec_name": SPEC.name,
    }
    assert meta["dataset_manifest_hash"] == data.manifest_hash and "normalisation" in meta
    assert set(meta["versions"]) >= {"torch", "numpy", "exudyn"}
    assert meta["physics_parameters"] == model.physics_parameters.to_dict()
    loaded = ReducedModel.load(path, SPEC)
    assert loaded.metadata["metadata_sha256"] == meta["metadata_sha256"]
    p, m = _random_inputs(16)
    with torch.no_grad():
        torch.testing.assert_close(loaded.tip_position_torch(p, m), model.tip_position_torch(p, m), rtol=0, atol=0)


def test_an_artifact_for_another_arm_is_refused_naming_both(artifact):
    _, path, _ = artifact
    other = dataclasses.replace(SPEC, name="heavier", tip_mass=0.05)
    with pytest.raises(SoftarmInputError) as exc:
        ReducedModel.load(path, other)
    msg = str(exc.value)
    assert str(path / "metadata.json") in msg and "\n" not in msg
    assert f"calibrated for arm 'default' ('spec_hash' '{SPEC.spec_hash}')" in msg
    assert f"not for arm 'heavier' ('spec_hash' '{other.spec_hash}')" in msg


def test_damaged_weights_are_refused(artifact, tmp_path):
    path = _copy(artifact[1], tmp_path)
    weights = path / "weights.pt"
    blob = weights.read_bytes()
    for damaged in (blob[: len(blob) // 2], blob[:100] + bytes([blob[100] ^ 0xFF]) + blob[101:]):
        weights.write_bytes(damaged)
        with pytest.raises(ValueError, match=f"{weights}.*does not match the SHA-256"):
            ReducedModel.load(path, SPEC)


def test_nan_weights_with_a_matching_hash_are_refused_at_load(artifact, tmp_path):
    from softarm_fem.provenance import load_tensors, sha256_file, with_digest

    path = _copy(artifact[1], tmp_path)
    weights = path / "weights.pt"
    state = load_tensors(weights)
    key = next(k for k, v in state.items() if v.is_floating_point())
    state[key] = torch.full_like(state[key], float("nan"))
    torch.save(state, weights)
    meta = json.loads((path / "metadata.json").read_text())
    meta["weights_sha256"] = sha256_file(weights)  # written wrong, not damaged: the hash matches
    (path / "metadata.json").write_text(json.dumps(with_digest(meta)))
    with pytest.raises(ValueError, match=f"{weights}: {key} holds NaN or infinite values"):
        ReducedModel.load(path, SPEC)
    meta["weights_sha256"] = None
    (path / "metadata.json").write_text(json.dumps(with_digest(meta)))
    with pytest.raises(ValueError, match=r"field \$.weights_sha256 is wrong \(expected string; it holds None\)"):
        ReducedModel.load(path, SPEC)
    # a layer width no artifact was trained with is refused before anything is allocated
    meta["weights_sha256"] = sha256_file(weights)
    meta["config"] = {**meta["config"], "hidden": [64, 10**9, 64]}
    (path / "metadata.json").write_text(json.dumps(with_digest(meta)))
    with pytest.raises(ValueError, match=r"field \$.config.hidden\[1\] is wrong \(expected <= 4096"):
        ReducedModel.load(path, SPEC)


def test_an_edited_metadata_file_is_refused(artifact, tmp_path):
    path = _copy(artifact[1], tmp_path)
    meta_path = path / "metadata.json"
    meta = json.loads(meta_path.read_text())
    # an edit of what the artifact computes (fewer sag passes: 0.01 -> 1.45 mm forward error)
    meta_path.write_text(json.dumps(dict(meta, config={**meta["config"], "sag_iterations": 1})))
    with pytest.raises(SoftarmInputError, match=f"{meta_path} does not match its recorded digest: 'metadata_sha256'"):
        ReducedModel.load(path, SPEC)
    # relabelled for another arm: the digest catches it before the arm check could be fooled
    other = dataclasses.replace(SPEC, name="heavier", tip_mass=0.05)
    meta_path.write_text(json.dumps(dict(meta, spec_hash=other.spec_hash, spec_name="heavier")))
    with pytest.raises(SoftarmInputError, match="does not match its recorded digest"):
        ReducedModel.load(path, other)
    # the digest removed: a kind that records one requires it
    meta_path.write_text(json.dumps({k: v for k, v in meta.items() if k != "metadata_sha256"}))
    with pytest.raises(SoftarmInputError, match="'metadata_sha256' is None"):
        ReducedModel.load(path, SPEC)
    meta_path.write_text('{"kind": "reduced", "spec_hash": ')
    with pytest.raises(ValueError, match="metadata.json is not valid JSON"):
        ReducedModel.load(path, SPEC)
    with pytest.raises(SoftarmInputError, match="no reduced-model artifact"):
        ReducedModel.load(tmp_path / "nowhere", SPEC)


@pytest.mark.parametrize(
    ("header", "key", "found"),
    [
        ({"kind": "policy", "format": "softarm-policy/2"}, "kind", "'policy'"),  # another kind of artifact
        ({"level": "reduced", "format": 2}, "kind", "None"),  # written before the shared header
        ({"kind": "reduced", "format": 2}, "format", "2"),  # an older format of this kind
    ],
)
def test_another_kind_or_format_is_refused_naming_the_key(artifact, tmp_path, header, key, found):
    path = _copy(artifact[1], tmp_path)
    meta_path = path / "metadata.json"
    meta = json.loads(meta_path.read_text())
    body = {k: v for k, v in meta.items() if k not in ("kind", "format", "metadata_sha256")}
    meta_path.write_text(json.dumps(with_digest({**body, **header})))
    expected = {"kind": "'reduced'", "format": repr(ARTIFACT_FORMAT)}[key]
    with pytest.raises(SoftarmInputError, match=f"^{meta_path}: '{key}' is {found}, expected {expected}: not a"):
        ReducedModel.load(path, SPEC)


def test_check_artifact_refuses_what_is_not_metadata(tmp_path):
    with pytest.raises(SoftarmInputError, match=f"{tmp_path / 'm.json'} holds list, not a reduced-model"):
        check_artifact([1, 2], SPEC, REDUCED_ARTIFACT, tmp_path / "m.json")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"points_per_arc": 0}, r"ReducedConfig.points_per_arc = 0 \[-\] must be an integer >= 1"),
        ({"sag_iterations": -1}, r"ReducedConfig.sag_iterations = -1 \[-\] must be an integer >= 0"),
        ({"hidden": (64, 0)}, r"ReducedConfig.hidden = \(64, 0\) \(each width\) \[-\] must be an integer >= 1"),
        ({"steps": 10.0}, r"ReducedConfig.steps = 10.0 \[-\] must be an integer >= 40"),
        ({"relaxation": 2.0}, r"ReducedConfig.relaxation = 2.0 \[-\] must be finite and in \(0, 1.5\]"),
        ({"validation_fraction": 1.0}, r"ReducedConfig.validation_fraction = 1.0 \[-\] must be finite and in \(0, 1\)"),
        ({"payload_scale": 0.0}, r"ReducedConfig.payload_scale = 0.0 \[kg\] must be finite and in > 0"),
        ({"learning_rate": float("nan")}, r"ReducedConfig.learning_rate = nan \[-\] must be finite"),
    ],
)
def test_a_bad_config_is_refused_when_built(change, message):
    with pytest.raises(SoftarmInputError, match=f"^{message}"):
        dataclasses.replace(ReducedConfig(), **change)


def test_physics_parameters_by_name_are_the_vector_entries():
    theta = torch.arange(len(PHYSICS_PARAMETERS), dtype=torch.float64)
    named = PhysicsParameters(theta)
    assert named.to_dict() == {name: float(i) for i, name in enumerate(PHYSICS_PARAMETERS)}
    assert named.log_c_arc.tolist() == [named["log_c_arc1"].item(), named["log_c_arc2"].item()]
    assert named.slope_c_arc.tolist() == [named["slope_c_arc1"].item(), named["slope_c_arc2"].item()]
    assert [PHYSICS_BOUNDS[n] for n in ("slope_c_arc1", "log_c_shear")] == [(-10.0, 10.0), (-5.0, 5.0)]


def test_a_dataset_of_another_arm_is_refused_by_the_fit(tmp_path):
    data = _analytic_dataset(tmp_path, n=30)
    other = dataclasses.replace(SPEC, name="heavier", tip_mass=0.05)
    with pytest.raises(
        SoftarmInputError, match=f"dataset's 'spec_hash' is '{SPEC.spec_hash}', expected '{other.spec_hash}'"
    ):
        fit_reduced(other, data, ReducedConfig(steps=40, physics_fit_samples=20, hidden=()))


def test_beats_pcc_by_10x_on_held_out_fe_samples(tmp_path):
    """Real Exudyn solves: a small training sweep and an independent held-out sweep."""
    pytest.importorskip("exudyn")
    from fidelity_levels.sweep import generate_dataset

    train, _ = generate_dataset(
        tmp_path / "train",
        SPEC,
        SampleDesign(n_sobol=96, seed=0),
        executor=SerialExecutor(),
        chunk_size=48,
    )
    held, _ = generate_dataset(
        tmp_path / "held",
        SPEC,
        SampleDesign(n_sobol=12, payload_levels=(0.0, 0.3), seed=1),
        executor=SerialExecutor(),
        chunk_size=48,
    )
    assert train.n_failed == 0 and held.n_failed == 0  # the default arm converges everywhere in its bounds
    model, _ = fit_reduced(SPEC, train, ReducedConfig(steps=300, physics_fit_samples=96, hidden=(32, 32)))
    ok = held.converged
    err_reduced = np.linalg.norm(model.tip_position(held.pressures[ok], held.payload[ok]) - held.tip[ok], axis=1)
    err_pcc = np.linalg.norm(tip_position(held.pressures[ok], SPEC) - held.tip[ok], axis=1)
    assert err_pcc.mean() > 10 * err_reduced.mean(), (err_pcc.mean(), err_reduced.mean())


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_runs_on_cuda():
    model = ReducedModel(SPEC).to("cuda")
    p, m = _random_inputs(64, dtype=torch.float32)
    out = model.tip_position_torch(p.cuda(), m.cuda())
    assert out.device.type == "cuda"
    torch.testing.assert_close(out.cpu(), ReducedModel(SPEC).tip_position_torch(p, m), rtol=1e-4, atol=1e-5)
