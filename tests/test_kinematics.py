"""Go1 leg IK: hand-worked poses, round trips through FK, joint limits and unreachable targets."""

from __future__ import annotations

import numpy as np
import pytest

from platform import go1
from platform.motion.kinematics import (
    SAGITTAL_REACH_MAX,
    feet_ik,
    feet_in_trunk,
    feet_in_world,
    feet_world_to_trunk,
    leg_fk,
    leg_ik,
)
from platform.motion.rotations import quat_from_euler


def test_stand_pose_by_hand() -> None:
    # FR at (0, 0.9, -1.8): the calf folds back by the thigh's angle, so x = 0 and
    # z = -2 * 0.213 * cos(0.9) = -0.426 * 0.62161 = -0.26481; y = hip -0.04675 + offset -0.08.
    foot = np.array([0.1881, -0.12675, -0.26481])
    result = leg_ik(foot, 0)
    np.testing.assert_allclose(result.joints, [0.0, 0.9, -1.8], atol=2e-4)
    assert bool(result.reachable)
    np.testing.assert_allclose(leg_fk(np.array([0.0, 0.9, -1.8]), 0), foot, atol=1e-5)


def test_knee_right_angle_by_hand() -> None:
    # FL at (0, 0, -pi/2): thigh hangs down 0.213, calf points forward 0.213:
    # foot = hip (0.1881, 0.04675, 0) + (0.213, 0.08, -0.213) = (0.4011, 0.12675, -0.213).
    result = leg_ik(np.array([0.4011, 0.12675, -0.213]), 1)
    np.testing.assert_allclose(result.joints, [0.0, 0.0, -np.pi / 2], atol=1e-9)


def test_abduction_by_hand() -> None:
    # FR at (0.3, 0.9, -1.8): sagittal foot (0, -0.08, -0.26481) turned 0.3 rad about x:
    # y = cos(0.3)(-0.08) - sin(0.3)(-0.26481) = -0.076427 + 0.078257 = 0.001830
    # z = sin(0.3)(-0.08) + cos(0.3)(-0.26481) = -0.023642 - 0.252983 = -0.276625
    foot = np.array([0.1881, -0.04675 + 0.001830, -0.276625])
    np.testing.assert_allclose(leg_ik(foot, 0).joints, [0.3, 0.9, -1.8], atol=2e-4)


@pytest.mark.parametrize("leg", range(4))
def test_round_trip_angles_fk_ik(leg: int) -> None:
    rng = np.random.default_rng(leg)
    lo, hi = go1.JOINT_LOWER[3 * leg : 3 * leg + 3], go1.JOINT_UPPER[3 * leg : 3 * leg + 3]
    q = rng.uniform(lo, hi, size=(20000, 3))
    # the IK takes the foot-below-thigh-joint branch; keep poses on it (sagittal z < 0)
    sagittal_z = -go1.THIGH_LENGTH * np.cos(q[:, 1]) - go1.CALF_LENGTH * np.cos(q[:, 1] + q[:, 2])
    q = q[sagittal_z < -1e-3]
    result = leg_ik(leg_fk(q, leg), leg)
    assert result.reachable.all()
    np.testing.assert_allclose(result.joints, q, atol=1e-8)


def test_every_fk_pose_is_reached_even_on_the_upper_branch() -> None:
    rng = np.random.default_rng(7)
    q = rng.uniform(go1.JOINT_LOWER, go1.JOINT_UPPER, size=(5000, 12))
    feet = feet_in_trunk(q)
    result = feet_ik(feet)
    assert result.joints.shape == (5000, 12) and result.reachable.shape == (5000, 4)
    assert result.reachable.all()
    np.testing.assert_allclose(feet_in_trunk(result.joints), feet, atol=1e-8)


def test_unreachable_target_is_clamped_and_flagged() -> None:
    # 0.5 m straight below FR's thigh joint: the calf limit -0.888 allows at most
    # sqrt(2 * 0.213^2 (1 + cos 0.888)) = 0.38470 m, so the foot stops 0.1153 m short.
    target = np.array([0.1881, -0.12675, -0.5])
    result = leg_ik(target, 0)
    assert not bool(result.reachable)
    np.testing.assert_allclose(result.joints, [0.0, 0.444, -0.888], atol=1e-9)
    np.testing.assert_allclose(result.error, 0.5 - SAGITTAL_REACH_MAX, atol=1e-9)
    np.testing.assert_allclose(SAGITTAL_REACH_MAX, 0.38470, atol=1e-5)


def test_random_targets_stay_within_joint_limits() -> None:
    rng = np.random.default_rng(3)
    targets = rng.uniform([-0.6, -0.6, -0.6], [0.6, 0.6, 0.2], size=(4000, 4, 3))
    result = feet_ik(targets)
    assert np.all(result.joints >= go1.JOINT_LOWER - 1e-12)
    assert np.all(result.joints <= go1.JOINT_UPPER + 1e-12)
    # a flagged target is off by more than the tolerance, an unflagged one is met
    np.testing.assert_allclose(feet_in_trunk(result.joints)[result.reachable], targets[result.reachable], atol=1e-6)
    assert np.all(result.error[~result.reachable] > 1e-6)
    assert 0.0 < result.reachable.mean() < 1.0


def test_world_to_trunk_inverts_feet_in_world() -> None:
    quat = quat_from_euler(np.array(0.1), np.array(-0.2), np.array(1.3))
    pos = np.array([0.5, -1.0, 0.3])
    joints = np.tile([0.1, 0.8, -1.6], 4)
    local = feet_world_to_trunk(pos, quat, feet_in_world(pos, quat, joints))
    np.testing.assert_allclose(local, feet_in_trunk(joints), atol=1e-12)


def test_feet_ik_rejects_bad_shape() -> None:
    with pytest.raises(ValueError, match=r"\(\.\.\., 4, 3\)"):
        feet_ik(np.zeros((10, 12)))
