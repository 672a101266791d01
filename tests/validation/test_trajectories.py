import numpy as np
import pytest

from fidelity_levels import PCCModel
from softarm_fem import default_arm
from softarm_fem.errors import SoftarmInputError
from validation.studies.workspace import sample_workspace
from validation.trajectories import (
    CircleSpec,
    circle,
    representative_targets,
    resolve_trajectories,
    resolve_trajectory,
    trajectory,
    viviani,
)


def test_circle_is_the_papers_circle():
    pts = circle()
    assert pts.shape == (50, 3)
    assert np.allclose(np.hypot(pts[:, 0], pts[:, 1]), CircleSpec().radius, atol=1e-15)
    assert np.ptp(pts[:, 2]) == 0.0
    steps = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1)
    assert np.ptp(steps) < 1e-12  # uniformly spaced


def test_viviani_is_uniform_in_arc_length_and_three_dimensional():
    pts = viviani()
    assert pts.shape == (50, 3)
    steps = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1)
    assert np.ptp(steps) < 1e-3 * steps.mean()  # chords of equal arcs on a smooth curve (polyline resampling)
    r = np.hypot(pts[:, 0], pts[:, 1])
    assert r.min() < 0.01 and r.max() > 0.099  # from the arm axis out to 100 mm
    assert np.ptp(pts[:, 2]) > 0.02  # not planar


@pytest.mark.parametrize("name", ["circle", "viviani"])
def test_trajectories_are_fully_reachable_by_the_pcc_ik(name):
    model = PCCModel(default_arm())
    res = model.inverse(trajectory(name), 0.0)
    assert res.success.all()


def test_unknown_trajectory_lists_the_valid_ones():
    with pytest.raises(ValueError, match="valid trajectories: circle, viviani"):
        trajectory("lemniscate")


def test_workspace_extent():
    ws = sample_workspace(PCCModel(default_arm()), samples=4096)
    assert ws.tips.shape == (4096, 3)
    # straight arm length bounds the reach: nothing above the base, nothing farther than the fully elongated arm
    assert ws.upper[2] < 0.0
    assert np.linalg.norm(ws.tips, axis=1).max() < 0.46
    assert ws.max_radius > 0.2


def test_representative_targets_span_the_trajectories():
    t = representative_targets()
    radius = np.hypot(t[:, 0], t[:, 1])
    assert np.allclose(radius[:2], CircleSpec().radius, atol=1e-12)  # a circle point and the Viviani crossing
    assert radius[2] == pytest.approx(np.hypot(viviani()[:, 0], viviani()[:, 1]).min())  # nearest the axis
    assert any(np.allclose(t[1], p) for p in viviani()) and any(np.allclose(t[0], p) for p in circle())


@pytest.mark.parametrize(("name", "curve"), [("circle", circle), ("viviani", viviani)])
def test_a_resolved_builtin_is_its_curve(name, curve):
    rec = resolve_trajectory(name, 7)
    assert (rec.name, rec.stem, rec.from_file) == (name, name, False)
    np.testing.assert_array_equal(rec.points, curve(n=7))  # the same numbers as the curve itself
    np.testing.assert_array_equal(rec.points, trajectory(name, 7))
    np.testing.assert_array_equal(resolve_trajectory(name).points, curve())  # the paper's 50 by default
    fine = rec.resampled(1000)
    assert (fine.name, fine.stem, fine.from_file) == (name, name, False)
    np.testing.assert_array_equal(fine.points, curve(n=1000))
    assert rec.resampled(7) is rec


def test_resolving_refuses_an_unknown_name_and_a_point_count_below_one():
    with pytest.raises(SoftarmInputError, match="unknown trajectory 'lemniscate'; valid trajectories: circle, viviani"):
        resolve_trajectory("lemniscate")
    with pytest.raises(SoftarmInputError, match="points 0 of trajectory 'circle' must be an integer >= 1"):
        resolve_trajectory("circle", 0)
    with pytest.raises(SoftarmInputError, match="unknown trajectory 'lemniscate'"):
        resolve_trajectories(["circle", "lemniscate"])


def test_resolving_several_names_keeps_their_order_and_resolves_a_repeated_one_once():
    recs = resolve_trajectories(["viviani", "circle", "viviani"], 5)
    assert list(recs) == ["viviani", "circle"]
    assert all(len(r.points) == 5 for r in recs.values())
