"""The inspect commands: retarget's JSON line, stats of hand-made clips, show's PNGs, render's MP4."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from platform import go1
from platform.motion import cli_inspect
from platform.motion.cli_inspect import clip_stats
from platform.motion.clip import Clip, load, save
from platform.motion.kinematics import leg_ik
from platform.motion.retarget import retarget_file
from platform.motion.rotations import quat_from_euler

FPS = 100.0
STAND_HEIGHT = 2 * 0.213 * np.cos(0.9) + go1.FOOT_RADIUS  # 0.26481 + 0.023: stand feet touch z = 0
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def walking_clip() -> Clip:
    """2 s (201 frames) gliding at 0.5 m/s along heading 0.5 rad, FR lifted 0.10 m, others standing."""
    n = 201
    t = np.arange(n) / FPS
    heading = np.array([np.cos(0.5), np.sin(0.5)])
    base_pos = np.concatenate([0.5 * t[:, None] * heading, np.full((n, 1), STAND_HEIGHT)], axis=1)
    quat = quat_from_euler(np.zeros(n), np.zeros(n), np.full(n, 0.5))
    joints = np.tile(go1.STAND_JOINTS, (n, 1))
    joints[:, 0:3] = leg_ik(np.array([0.1881, -0.12675, -0.26481 + 0.10]), 0).joints
    return Clip("glide", "synthetic", FPS, False, base_pos, quat, joints)


def test_stats_of_a_hand_made_walking_clip() -> None:
    stats = clip_stats(walking_clip())
    assert stats["duration_s"] == pytest.approx(2.01)
    assert stats["mean_forward_speed_mps"] == pytest.approx(0.5, abs=1e-9)
    assert stats["mean_yaw_rate_radps"] == pytest.approx(0.0, abs=1e-9)
    # 0.5 m/s x 2.0 s along the first frame's heading
    assert stats["forward_displacement_m"] == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(stats["max_foot_height_m"], [0.10, 0.0, 0.0, 0.0], atol=2e-5)
    assert stats["max_pitch_deg"] == pytest.approx(0.0, abs=1e-9)
    # FR never touches; the three others slide 1.0 m each in one contact phase
    assert stats["contact_fraction"] == [0.0, 1.0, 1.0, 1.0]
    assert stats["stance_slip_m"] == pytest.approx(1.0, abs=1e-6)


def test_stats_pitch_is_nose_up_positive() -> None:
    # a rotation of +a about y turns the trunk's x axis to (cos a, 0, -sin a): nose down, so a
    # nose-up pitch of 20 deg is Euler pitch -20 deg; it peaks half way through
    n = 101
    pitch = -np.radians(20.0) * np.sin(np.pi * np.arange(n) / (n - 1))
    quat = quat_from_euler(np.zeros(n), pitch, np.zeros(n))
    clip = Clip("nod", "sketch", FPS, False, np.tile([0.0, 0.0, 0.3], (n, 1)), quat, np.tile(go1.STAND_JOINTS, (n, 1)))
    stats = clip_stats(clip)
    assert stats["max_pitch_deg"] == pytest.approx(20.0, abs=1e-9)
    assert stats["min_pitch_deg"] == pytest.approx(0.0, abs=1e-9)
    assert stats["forward_displacement_m"] == pytest.approx(0.0, abs=1e-12)


def _last_json(capsys: pytest.CaptureFixture[str]) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_retarget_command_prints_metrics_last(mocap_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "trot.npz"
    cli_inspect.main(["retarget", str(mocap_dir / "dog_trot_joint_pos.txt"), "--out", str(out)])
    metrics = _last_json(capsys)
    for key in ("foot_rmse_m", "unreachable_fraction", "max_joint_limit_violation_rad", "min_foot_height_m", "frames"):
        assert key in metrics
    assert metrics["foot_rmse_m"] <= 0.01 and metrics["unreachable_fraction"] <= 0.02
    assert load(out).num_frames == metrics["frames"] == 54  # 33 frames at 60 fps -> 0.533 s at 100 Hz
    override = tmp_path / "override.yaml"
    override.write_text("retarget:\n  scael: 0.7\n")
    with pytest.raises(SystemExit, match="unknown key.*scael"):
        cli_inspect.main(["retarget", str(mocap_dir / "dog_trot_joint_pos.txt"), "--out", str(out), "--config", str(override)])


def test_retarget_command_names_a_malformed_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad_joint_pos.txt"
    bad.write_text("1, 2, 3\n")
    with pytest.raises(SystemExit, match=r"bad_joint_pos.txt: line 1: expected 81"):
        cli_inspect.main(["retarget", str(bad), "--out", str(tmp_path / "x.npz")])


def test_stats_command_prints_one_json_object(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = save(walking_clip(), tmp_path / "glide.npz")
    cli_inspect.main(["stats", str(path)])
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1
    assert json.loads(out[0])["forward_displacement_m"] == pytest.approx(1.0, abs=1e-9)


def _assert_pngs(files: list[str]) -> None:
    assert [Path(f).name for f in files] == ["joints.png", "feet.png", "velocity.png", "path.png"]
    for f in files:
        data = Path(f).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 10_000


def test_show_writes_plots_of_a_capture(mocap_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = save(retarget_file(mocap_dir / "dog_trot_joint_pos.txt").clip, tmp_path / "trot.npz")
    cli_inspect.main(["show", str(path), "--out", str(tmp_path / "plots")])
    result = _last_json(capsys)
    _assert_pngs(result["files"])
    assert result["labels"] and not result["command"]  # no command in a capture: state labels


def test_show_plots_a_reference_against_its_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    clip = walking_clip()
    path = save(clip, tmp_path / "ref.npz")
    with np.load(path) as data:
        fields = dict(data)
    command = np.tile([0.5, 0.0, 0.0], (clip.num_frames, 1))
    np.savez(path, **fields, command=command, state=np.array(["slow"] * clip.num_frames))
    cli_inspect.main(["show", str(path), "--out", str(tmp_path / "plots")])
    result = _last_json(capsys)
    _assert_pngs(result["files"])
    assert result["command"] and result["labels"]


def test_render_writes_an_mp4(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import imageio.v2 as imageio

    clip = walking_clip()
    short = Clip("glide", "synthetic", FPS, False, clip.base_pos[:20], clip.base_quat[:20], clip.joint_pos[:20])
    path = save(short, tmp_path / "glide.npz")
    out = tmp_path / "glide.mp4"
    cli_inspect.main(["render", str(path), "--out", str(out), "--width", "160", "--height", "120"])
    assert _last_json(capsys)["bytes"] > 0
    with imageio.get_reader(out, format="FFMPEG") as reader:
        frames = list(reader.iter_data())
    assert len(frames) == 10 and frames[0].shape == (120, 160, 3)  # 20 frames at 100 Hz -> 10 at 50 fps
    assert np.std(frames[0]) > 5  # not a blank image
