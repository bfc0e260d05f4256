"""Segmentation: labels on a hand-made speed profile, loops that wrap, transitions and the report."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from platform import go1
from platform.motion.clip import Clip, derive
from platform.motion.retarget import retarget_file
from platform.motion.rotations import quat_from_euler
from platform.motion.segmentation import (
    PAIRS,
    STATES,
    SegmentationConfig,
    label_frames,
    segment_library,
)

FPS = 100.0


def profile_clip(segments: list[tuple[float, float, float]], name: str = "profile") -> Clip:
    """A clip whose trunk follows (seconds, forward m/s, yaw rate rad/s) segments at 0.28 m, standing joints."""
    v = np.concatenate([np.full(int(s * FPS), f) for s, f, _ in segments])
    omega = np.concatenate([np.full(int(s * FPS), w) for s, _, w in segments])
    yaw = np.concatenate([[0.0], np.cumsum(omega[:-1]) / FPS])
    xy = np.concatenate([[[0.0, 0.0]], np.cumsum(np.stack([v * np.cos(yaw), v * np.sin(yaw)], -1)[:-1], 0) / FPS])
    n = len(v)
    base_pos = np.concatenate([xy, np.full((n, 1), 0.28)], axis=1)
    quat = quat_from_euler(np.zeros(n), np.zeros(n), yaw)
    return Clip(name, "mocap", FPS, False, base_pos, quat, np.tile(go1.STAND_JOINTS, (n, 1)))


# 0-2 s stand, 2-5 s slow 0.5 m/s, 5-8 s fast 1.5 m/s, 8-10 s fast turning left 0.8 rad/s,
# 10-12 s slow turning right -0.8 rad/s, 12-14 s turning in place left
PROFILE = [(2.0, 0.0, 0.0), (3.0, 0.5, 0.0), (3.0, 1.5, 0.0), (2.0, 1.5, 0.8), (2.0, 0.5, -0.8), (2.0, 0.0, 0.8)]
EXPECTED = ["stand", "slow", "fast", "fast-left", "slow-right", "stand-left"]


def test_labels_on_a_hand_made_speed_profile() -> None:
    labels = label_frames(profile_clip(PROFILE), SegmentationConfig())
    starts = np.cumsum([0.0] + [s for s, _, _ in PROFILE])
    for (a, b), expected in zip(zip(starts[:-1], starts[1:]), EXPECTED):
        # away from the edges (smoothing 0.3 s, hysteresis), every frame has the segment's label
        middle = labels[int((a + 0.45) * FPS) : int((b - 0.45) * FPS)]
        assert set(middle) == {expected}, (expected, set(middle))
    # switches happen within 0.4 s of the true change
    change = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    assert len(change) == len(PROFILE) - 1
    np.testing.assert_allclose(change / FPS, starts[1:-1], atol=0.4)


def test_short_blips_are_merged_and_bad_posture_is_other() -> None:
    # a 0.2 s burst to 1.5 m/s inside slow walking is shorter than min_segment_s (0.6 s)
    labels = label_frames(profile_clip([(2.0, 0.5, 0.0), (0.2, 1.5, 0.0), (2.0, 0.5, 0.0)]), SegmentationConfig())
    assert set(labels) == {"slow"}
    clip = profile_clip([(3.0, 0.0, 0.0)])
    sitting = quat_from_euler(np.zeros(300), np.full(300, -0.6), np.zeros(300))  # nose up 34 deg
    clip = Clip("sit", "mocap", FPS, False, clip.base_pos, sitting, clip.joint_pos)
    assert set(label_frames(clip, SegmentationConfig())) == {"other"}


def test_segment_library_states_transitions_and_report() -> None:
    result = segment_library([profile_clip(PROFILE)], SegmentationConfig())
    assert set(result.states) == set(EXPECTED)
    assert set(result.transitions) == set(zip(EXPECTED[:-1], EXPECTED[1:]))
    assert result.report["transitions_from_data"] == [f"{a}->{b}" for a, b in PAIRS if (a, b) in result.transitions]
    assert len(PAIRS) == 72 and len(STATES) == 9
    for name, clip in result.states.items():
        assert clip.loop and clip.name == name and 0.6 <= clip.duration <= 2.0
    trans = result.transitions[("slow", "fast")]
    v = derive(trans).x_ref[:, 0]
    # 0.2 s to 1.0 s of slow before the change, 0.5 s of fast after it
    assert 0.7 <= trans.duration <= 1.5 and v[5] == pytest.approx(0.5, abs=0.01) and v[-5] == pytest.approx(1.5, abs=0.01)
    # a steady profile repeats its phase exactly: the start matches the slow loop's first frame
    assert result.report["transition_start_mismatch"]["slow->fast"] < 1e-9
    assert result.labels[0].shape == (1400,)


def test_transitions_need_loops_of_both_states() -> None:
    # 1.0 s of slow is too short for a 1.5 s loop: no slow loop, so no transition through slow
    clip = profile_clip([(3.0, 0.0, 0.0), (1.0, 0.5, 0.0), (3.0, 1.5, 0.0)])
    result = segment_library([clip], SegmentationConfig(loop_min_s=1.5, loop_max_s=2.0))
    assert set(result.states) == {"stand", "fast"}
    assert result.transitions == {}
    assert result.report["transitions_without_data_loops"] == ["slow->fast", "stand->slow"]


def test_unknown_segmentation_key_is_named() -> None:
    with pytest.raises(ValueError, match="segmentation: unknown key.*stand_speed"):
        SegmentationConfig.from_mapping({"stand_speed": 0.1})
    with pytest.raises(ValueError, match="stand_speed_mps < fast_speed_mps"):
        SegmentationConfig(stand_speed_mps=1.0, fast_speed_mps=0.5)


def test_capture_loops_wrap_at_matching_phase(mocap_dir: Path) -> None:
    clip = retarget_file(mocap_dir / "dog_walk03_joint_pos.txt").clip
    result = segment_library([clip], SegmentationConfig.load())
    assert {"stand", "slow", "fast"} <= set(result.states)
    for name, loop in result.states.items():
        q = loop.joint_pos
        step = np.abs(np.diff(q, axis=0)).max(axis=0)  # the clip's own largest step per joint
        wrap = np.abs(q[0] - q[-1])
        assert np.all(wrap <= step + 1e-9), name
    fast = derive(result.states["fast"]).x_ref[:, 0]
    assert fast.mean() > 0.95
