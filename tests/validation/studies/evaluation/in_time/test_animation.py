"""The animation of an episode in time: the replayed backbones match the recorded tips, the GIF has its frames."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image, ImageChops, ImageSequence

from softarm_fem.errors import SoftarmInputError
from softarm_fem.spec import default_arm
from validation.studies.evaluation.in_time.animation import (
    REPLAY_TOLERANCE,
    ReplayMismatchError,
    animate_episode,
    frame_indices,
    replay_backbones,
    resample_backbone,
)
from validation.studies.evaluation.in_time.episodes import run_episode
from validation.studies.evaluation.in_time.run import TimeEvaluationConfig, plan_episodes


@pytest.fixture(scope="module")
def episode_run():
    """A short moving episode on the FE arm in time: 5 control steps at 10 Hz (a 0.5 s lap of the circle)."""
    spec = default_arm()
    cfg = TimeEvaluationConfig(
        trajectories=("circle",),
        payloads=(0.1,),
        controllers=("ik_open_loop",),
        plants=("fem_time",),
        tasks=("moving",),
        lap_times=(("circle", 0.5),),
        control_hz=(10.0,),
        effects_budget=False,
    )
    (episode,) = plan_episodes(spec, {}, cfg)
    result = run_episode(spec, episode)
    assert result.failure is None
    return spec, episode, result, replay_backbones(spec, episode, result)


def test_replayed_backbones_end_at_the_recorded_tips(episode_run) -> None:
    spec, episode, result, bb = episode_run
    assert bb.shape[0] == episode.steps + 1 and bb.shape[2] == 3
    np.testing.assert_allclose(bb[:, -1], result.tips, rtol=0.0, atol=REPLAY_TOLERANCE)
    # every node of the clamped base stays where it is; the tip moves over the lap
    np.testing.assert_allclose(bb[:, 0], np.broadcast_to(bb[0, 0], bb[:, 0].shape), rtol=0.0, atol=1e-12)
    assert np.linalg.norm(bb[-1, -1] - bb[0, -1]) > 1e-3


def test_resampled_backbone_keeps_base_tip_and_arc_length(episode_run) -> None:
    spec, episode, result, bb = episode_run
    nodes = bb[2]
    x = resample_backbone(nodes, 50)
    np.testing.assert_allclose(x[[0, -1]], nodes[[0, -1]], rtol=0.0, atol=1e-12)
    # points on the polyline: the resampled polyline is no longer than the node polyline, and spaced evenly
    seg = np.linalg.norm(np.diff(x, axis=0), axis=1)
    assert seg.sum() <= np.linalg.norm(np.diff(nodes, axis=0), axis=1).sum() + 1e-12
    assert np.ptp(seg) < 0.5 * seg.mean()


def test_a_tampered_result_is_refused(episode_run) -> None:
    spec, episode, result, _ = episode_run
    tips = result.tips.copy()
    tips[3, 0] += 1e-6  # 1 um off: far above the replay tolerance
    bad = type(result)(**{**result.__dict__, "tips": tips})
    with pytest.raises(ReplayMismatchError, match="tip difference"):
        replay_backbones(spec, episode, bad)


def test_animation_is_a_gif_with_one_frame_per_instant(episode_run, tmp_path) -> None:
    spec, episode, result, bb = episode_run
    path = animate_episode(spec, episode, result, tmp_path / "sub" / "episode.gif", backbones=bb)
    assert path == tmp_path / "sub" / "episode.gif"
    assert [p.name for p in path.parent.iterdir()] == ["episode.gif"]  # no temporary file left
    with Image.open(path) as im:
        assert im.format == "GIF"
        frames = [f.convert("RGB") for f in ImageSequence.Iterator(im)]
    assert len(frames) == episode.steps + 1
    assert ImageChops.difference(frames[0], frames[-1]).getbbox() is not None


def test_long_episodes_are_subsampled() -> None:
    assert frame_indices(5).tolist() == list(range(6))
    idx = frame_indices(1000, 200)
    assert len(idx) == 200 and idx[0] == 0 and idx[-1] == 1000 and (np.diff(idx) > 0).all()


@pytest.mark.parametrize("name", ["episode.avi", "episode.png", "episode"])
def test_a_bad_suffix_is_refused(episode_run, tmp_path, name) -> None:
    spec, episode, result, bb = episode_run
    with pytest.raises(SoftarmInputError, match=r"\.gif, \.mp4"):
        animate_episode(spec, episode, result, tmp_path / name, backbones=bb)
    assert not (tmp_path / name).exists()


def test_mp4_without_ffmpeg_names_it(episode_run, tmp_path, monkeypatch) -> None:
    from matplotlib import animation

    spec, episode, result, bb = episode_run
    monkeypatch.setattr(animation.FFMpegWriter, "isAvailable", classmethod(lambda cls: False))
    with pytest.raises(SoftarmInputError, match="ffmpeg"):
        animate_episode(spec, episode, result, tmp_path / "episode.mp4", backbones=bb)
