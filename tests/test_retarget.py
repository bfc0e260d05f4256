"""Mocap parsing and axes, the trunk fit, foot-height thresholding, and retargeting targets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from platform import go1
from platform.motion.cli_inspect import clip_stats
from platform.motion.clip import derive
from platform.motion.mocap import Keypoints, MocapError, convert_axes, load_keypoints, read_keypoint_file
from platform.motion.kinematics import feet_ik, feet_in_world, feet_world_to_trunk
from platform.motion.retarget import (
    RetargetConfig,
    feet_ik_above_ground,
    kabsch,
    retarget,
    retarget_file,
    stance_mask,
    threshold_foot,
)
from platform.motion.rotations import quat_from_euler, quat_to_matrix

TARGETS = {"foot_rmse_m": 0.01, "unreachable_fraction": 0.02}


def assert_meets_targets(metrics: dict) -> None:
    assert metrics["foot_rmse_m"] <= TARGETS["foot_rmse_m"], metrics
    assert metrics["unreachable_fraction"] <= TARGETS["unreachable_fraction"], metrics
    assert metrics["max_joint_limit_violation_rad"] == 0.0, metrics
    assert metrics["min_foot_height_m"] >= 0.0, metrics


def test_unity_axes_by_hand() -> None:
    # Unity (x right, y up, z forward) -> project (x forward, y left, z up): (1, 2, 3) -> (3, -1, 2)
    np.testing.assert_allclose(convert_axes(np.array([1.0, 2.0, 3.0])), [3.0, -1.0, 2.0])
    with pytest.raises(MocapError, match="allowed: unity_left_handed"):
        convert_axes(np.zeros(3), "z_down")


def test_malformed_file_names_file_line_and_problem(tmp_path: Path) -> None:
    good = ", ".join(["0.1"] * 81)
    short = tmp_path / "short_joint_pos.txt"
    short.write_text(good + "\n" + ", ".join(["0.1"] * 80) + "\n")
    with pytest.raises(MocapError, match=r"short_joint_pos.txt: line 2: expected 81 .* got 80"):
        read_keypoint_file(short)
    word = tmp_path / "word_joint_pos.txt"
    word.write_text(good + "\n" + good + "\n" + good.replace("0.1", "abc", 1) + "\n")
    with pytest.raises(MocapError, match=r"word_joint_pos.txt: line 3: field 1 is 'abc', not a number"):
        read_keypoint_file(word)
    one = tmp_path / "one_joint_pos.txt"
    one.write_text(good + "\n")
    with pytest.raises(MocapError, match="at least 2 frames"):
        read_keypoint_file(one)
    with pytest.raises(MocapError, match="not found"):
        read_keypoint_file(tmp_path / "missing.txt")


def test_kabsch_recovers_a_known_rigid_motion() -> None:
    # the Go1's four hips turned by yaw 30 deg, pitch -10 deg, roll 5 deg and moved to (1, 2, 0.3)
    quat = quat_from_euler(np.radians([5.0, 0.0]), np.radians([-10.0, 0.0]), np.radians([30.0, 90.0]))
    rot_true = quat_to_matrix(quat)
    t_true = np.array([[1.0, 2.0, 0.3], [-0.5, 0.0, 0.28]])
    points = np.einsum("tij,kj->tki", rot_true, go1.HIP_OFFSETS) + t_true[:, None, :]
    rot, t = kabsch(go1.HIP_OFFSETS, points)
    np.testing.assert_allclose(rot, rot_true, atol=1e-12)
    np.testing.assert_allclose(t, t_true, atol=1e-12)
    # second frame, by hand: yaw 90 deg maps the trunk's x axis to world y
    np.testing.assert_allclose(rot[1, :, 0], [0.0, 1.0, 0.0], atol=1e-12)


def test_kabsch_is_least_squares_with_noise() -> None:
    rng = np.random.default_rng(0)
    points = go1.HIP_OFFSETS[None] + rng.normal(0.0, 0.005, size=(200, 4, 3))
    rot, t = kabsch(go1.HIP_OFFSETS, points)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)
    residual = np.sum((np.einsum("tij,kj->tki", rot, go1.HIP_OFFSETS) + t[:, None] - points) ** 2)
    # identity is the true motion; the fit can only do as well or better on the noisy points
    assert residual <= np.sum((go1.HIP_OFFSETS[None] - points) ** 2)


def _level_trunk_with_fr_target(xy: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A level trunk at 0.2 m, every foot on the ground under the stand pose, FR's target moved to ``xy`` (m)."""
    base_pos, base_quat = np.array([[0.0, 0.0, 0.2]]), np.array([[1.0, 0.0, 0.0, 0.0]])
    targets = feet_in_world(base_pos, base_quat, np.tile([0.0, 0.9, -1.8], 4)[None])
    targets[..., 2] = go1.FOOT_RADIUS
    targets[0, 0, :2] = xy
    return base_pos, base_quat, targets


def test_a_clamped_foot_is_lifted_out_of_the_ground() -> None:
    # FR's target 0.4 m right of the trunk centre (0.35 m outside its hip), 0.25 m ahead, on the ground:
    # the abduction clamps at -0.863 rad and, keeping the foot's distance from the hip axis, turns it
    # 9.2 mm into the ground
    base_pos, base_quat, targets = _level_trunk_with_fr_target((0.25, -0.4))
    plain = feet_ik(feet_world_to_trunk(base_pos, base_quat, targets))
    low = feet_in_world(base_pos, base_quat, plain.joints)[0, :, 2] - go1.FOOT_RADIUS
    assert low[0] == pytest.approx(-0.00919, abs=1e-5) and plain.joints[0, 0] == pytest.approx(-0.863)
    lifted = feet_ik_above_ground(base_pos, base_quat, targets)
    height = feet_in_world(base_pos, base_quat, lifted.joints)[0, :, 2] - go1.FOOT_RADIUS
    assert height[0] >= -1e-9 and height[0] < 0.001  # on the ground, not above it
    np.testing.assert_array_equal(lifted.joints[0, 3:], plain.joints[0, 3:])  # the other legs as they were
    assert lifted.reachable.tolist() == [[False, True, True, True]]
    assert lifted.error[0, 0] == pytest.approx(0.0234, abs=1e-4)  # the miss is measured from the target as given


def test_a_lift_never_swings_the_leg_over_the_hip() -> None:
    # 0.45 m right and 0.2 m ahead: a lifted target would take the IK's other branch (the foot over the hip,
    # 0.37 m up); the lift is refused and the depth is left for the retarget bar to see
    base_pos, base_quat, targets = _level_trunk_with_fr_target((0.2, -0.45))
    lifted = feet_ik_above_ground(base_pos, base_quat, targets)
    height = feet_in_world(base_pos, base_quat, lifted.joints)[0, 0, 2] - go1.FOOT_RADIUS
    assert -0.0123 < height < -0.012


def _step_sequence() -> tuple[np.ndarray, np.ndarray]:
    """Stance for frames 0-9 at x = 0 (+-1 mm noise), then a swing: h = 0.01 (t - 9), x = 0.02 (t - 9)."""
    t = np.arange(20)
    height = np.where(t < 10, 0.0, 0.01 * (t - 9))
    x = np.where(t < 10, 0.001 * (-1.0) ** t, 0.02 * (t - 9))
    return height, np.stack([x, np.zeros(20)], axis=-1)


def test_stance_mask_by_hand() -> None:
    height, xy = _step_sequence()
    speed = np.where(np.arange(20) < 10, 0.2, 2.0)  # m/s: 2 mm per frame noise in stance, 2 m/s in swing
    stance = stance_mask(height, speed, threshold=0.02, stance_speed=0.4, min_len=3)
    # frame 10 is low (0.01 < 0.02) but moves at 2 m/s: swing
    np.testing.assert_array_equal(stance, np.arange(20) < 10)
    blip = stance.copy()
    blip[15] = True  # a one-frame "stance" inside the swing is merged away
    np.testing.assert_array_equal(stance_mask(np.where(blip, 0.0, 0.05), np.where(blip, 0.0, 2.0), 0.02, 0.4, 3), stance)


def test_thresholding_by_hand() -> None:
    # rise 4 frames, free band 0.02 m, clearance 0.03 m; w = smoothstep(d / 4), d = frames to stance
    height, xy = _step_sequence()
    h, out = threshold_foot(height, xy, np.arange(20) < 10, rise_frames=4, free_band=0.02, clearance=0.03)
    np.testing.assert_allclose(h[:10], 0.0)  # stance: on the ground ...
    np.testing.assert_allclose(out[:10], 0.0, atol=1e-12)  # ... and held at the median x = 0
    # frame 10: d = 1, w = 3/16 - 2/64 = 0.15625, h' = w max(0.01, 0.03) = 0.0046875 < 0.01: still held
    assert h[10] == pytest.approx(0.0046875) and out[10, 0] == pytest.approx(0.0)
    # frame 11: w = 0.5, h' = 0.015; g = smoothstep((0.015 - 0.01) / 0.02) = 0.15625, x' = g 0.04
    assert h[11] == pytest.approx(0.015) and out[11, 0] == pytest.approx(0.00625)
    # frame 12: w = smoothstep(0.75) = 0.84375, h' = 0.0253125; g = smoothstep(0.765625) = 0.860954
    assert h[12] == pytest.approx(0.0253125) and out[12, 0] == pytest.approx(0.860954 * 0.06, rel=1e-5)
    # from frame 13 on (d >= 4) the captured trajectory, at least the clearance high
    np.testing.assert_allclose(h[14:], height[14:])
    np.testing.assert_allclose(out[14:], xy[14:])


def test_config_rejects_unknown_keys_and_bad_values() -> None:
    with pytest.raises(ValueError, match="unknown key.*scael.*allowed"):
        RetargetConfig.from_mapping({"scael": 0.8})
    with pytest.raises(ValueError, match="retarget.scale: must be > 0"):
        RetargetConfig.from_mapping({"scale": 0.0})
    with pytest.raises(ValueError, match="retarget.scale: expected a float, got 'big'"):
        RetargetConfig.from_mapping({"scale": "big"})
    with pytest.raises(ValueError, match="retarget.axes.*allowed: unity_left_handed"):
        RetargetConfig.from_mapping({"axes": "y_down"})
    assert RetargetConfig.load().scale == pytest.approx(0.8)


def _turn_yaw_rate(clip_yaw_rate: np.ndarray, first: int, last: int) -> float:
    return float(np.mean(clip_yaw_rate[int(first / 60 * 100) : int(last / 60 * 100)]))


def test_handedness_on_the_walk09_turns(mocap_dir: Path) -> None:
    result = retarget_file(mocap_dir / "dog_walk09_joint_pos.txt")
    yaw_rate = derive(result.clip).x_ref[:, 2]
    assert _turn_yaw_rate(yaw_rate, 1085, 1124) > 0.5  # the README's left turn: counter-clockwise
    assert _turn_yaw_rate(yaw_rate, 2404, 2450) < -0.5  # the right turn


def test_side_mapping_from_the_data(mocap_dir: Path) -> None:
    # FR (shoulder 6) must lie right of FL (shoulder 11) in the trunk frame: y < 0
    result = retarget_file(mocap_dir / "dog_walk03_joint_pos.txt")
    feet = derive(result.clip).foot_pos
    local = np.einsum("tji,tkj->tki", quat_to_matrix(result.clip.base_quat), feet - result.clip.base_pos[:, None])
    assert np.median(local[:, 0, 1]) < -0.05 and np.median(local[:, 1, 1]) > 0.05


@pytest.mark.parametrize("name", ["dog_trot", "dog_pace"])
def test_short_capture_meets_targets(mocap_dir: Path, name: str) -> None:
    result = retarget_file(mocap_dir / f"{name}_joint_pos.txt")
    assert_meets_targets(result.metrics)
    clip = result.clip
    assert clip.fps == 100.0 and clip.source == "mocap"
    clip.validate()
    stats = clip_stats(clip)
    assert stats["stance_slip_m"] < 0.005  # stance feet are held: no sliding
    assert all(0.25 < c < 0.8 for c in stats["contact_fraction"])
    # 0.64 s of capture at 60 fps -> 64 frames at 100 Hz; the clip starts at the origin heading +x
    np.testing.assert_allclose(clip.base_pos[0, :2], 0.0, atol=1e-9)
    assert 0.22 < np.median(clip.base_pos[:, 2]) < 0.34  # Go1 trunk height range (go1.md)


def _unseen_capture(keypoints: Keypoints) -> Keypoints:
    """A capture the method never saw: a 10 % smaller dog, mirrored, turned 2 rad, moved away,
    with 3 mm of extra marker noise."""
    pos = keypoints.positions * 0.9 + np.random.default_rng(0).normal(0.0, 0.003, keypoints.positions.shape)
    pos[..., 1] *= -1.0
    mirror = np.arange(27)
    for a, b in ((6, 11), (7, 12), (8, 13), (9, 14), (10, 15), (16, 20), (17, 21), (18, 22), (19, 23)):
        mirror[a], mirror[b] = b, a
    pos = pos[:, mirror]
    c, s = np.cos(2.0), np.sin(2.0)
    pos = np.einsum("ij,tkj->tki", np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), pos) + [3.0, -4.0, 0.05]
    return Keypoints(name="unseen", positions=pos, fps=keypoints.fps)


def test_unseen_transformed_capture_meets_targets(mocap_dir: Path) -> None:
    keypoints = load_keypoints(mocap_dir / "dog_walk03_joint_pos.txt")
    keypoints = Keypoints("walk03_part", keypoints.positions[400:700], keypoints.fps)
    result = retarget(_unseen_capture(keypoints))
    assert_meets_targets(result.metrics)
    assert clip_stats(result.clip)["stance_slip_m"] < 0.005
    # the mirrored dog walks forward just the same
    assert np.mean(derive(result.clip).x_ref[:, 0]) > 0.3


@pytest.mark.slow
def test_every_capture_meets_targets(mocap_dir: Path) -> None:
    files = sorted(mocap_dir.glob("*_joint_pos.txt"))
    assert files
    for path in files:
        result = retarget_file(path)
        assert_meets_targets(result.metrics)


def _agreement(contact: np.ndarray, a: int, b: int) -> float:
    """Share of frames where feet a and b are both down or both up (legs FR 0, FL 1, RR 2, RL 3)."""
    return float(np.mean(contact[:, a] == contact[:, b]))


def test_trot_is_diagonal_and_pace_is_lateral(mocap_dir: Path) -> None:
    # measured: trot diagonal 0.83/0.96 vs lateral 0.13/0.26; pace lateral 0.88/0.81 vs diagonal 0.20/0.11
    trot = derive(retarget_file(mocap_dir / "dog_trot_joint_pos.txt").clip).foot_contact
    pace = derive(retarget_file(mocap_dir / "dog_pace_joint_pos.txt").clip).foot_contact
    assert min(_agreement(trot, 0, 3), _agreement(trot, 1, 2)) > 0.7 > 0.4 > max(_agreement(trot, 0, 2), _agreement(trot, 1, 3))
    assert min(_agreement(pace, 0, 2), _agreement(pace, 1, 3)) > 0.7 > 0.4 > max(_agreement(pace, 0, 3), _agreement(pace, 1, 2))
