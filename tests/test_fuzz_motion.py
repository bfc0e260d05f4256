"""Bad motion inputs and env actions: each gives one line that names the file, key or value and what is
allowed (or is recovered from safely); a capture spinning on the spot keeps its feet on the ground; a
wild frame is refused before any fitting, by frame and keypoint."""

from __future__ import annotations

import json
import os
import pathlib
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from envs import demo_clips
from envs.config import compose_config
from envs.factory import make_dm_control_env, make_env
from platform import keys
from platform.motion.__main__ import main
from platform.motion.clip import Clip, load, save
from platform.motion.library import DEFAULT_CONFIG, build_library
from platform.motion.mocap import AXES, Keypoints, MocapError, load_keypoints
from platform.motion.retarget import RetargetConfig, retarget, retarget_failures

STAND = np.array([0.0, 0.9, -1.8] * 4)
GOOD_LINE = ", ".join(["0.1"] * 81)


# --- helpers that make the inputs -------------------------------------------------------------------------


def write_keypoints(path: Path, positions: np.ndarray) -> Path:
    """A ``*_joint_pos.txt`` file of keypoints (T, 27, 3) given in the project frame (written in Unity axes)."""
    raw = np.einsum("ji,tkj->tki", AXES["unity_left_handed"], positions)  # the axes map is a reflection: A^-1 = A^T
    path.write_text("\n".join(", ".join(f"{v:.9g}" for v in row) for row in raw.reshape(len(raw), -1)) + "\n")
    return path


def spun_on_the_spot(keypoints: Keypoints, rate_radps: float) -> Keypoints:
    """The capture turned about the vertical axis through its trunk centre (the mean of the four
    shoulder/hip keypoints, every frame) by rate_radps * t as it plays: a dog standing still becomes one
    turning on the spot, its feet dragged round with it."""
    pos = keypoints.positions
    yaw = rate_radps * np.arange(len(pos)) / keypoints.fps
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.zeros((len(pos), 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1.0
    centre = pos[:, list(RetargetConfig().shoulder_ids)].mean(axis=1) * [1.0, 1.0, 0.0]
    turned = np.einsum("tij,tkj->tki", rot, pos - centre[:, None]) + centre[:, None]
    return Keypoints(f"{keypoints.name}_spun", turned, keypoints.fps)


def standing_capture(mocap_dir: Path) -> Keypoints:
    """dog_walk03's first 2.5 s (frames 0-149 at 60 fps): the dog stands (segmentation labels it stand)."""
    keypoints = load_keypoints(mocap_dir / "dog_walk03_joint_pos.txt")
    return Keypoints("walk03_stand", keypoints.positions[:150], keypoints.fps)


def save_fields(path: Path, **changes: object) -> Path:
    """A small standing clip's .npz with some fields replaced (None: left out)."""
    fields: dict[str, object] = {
        "name": np.array("stand"), "source": np.array("synthetic"), "fps": np.array(100.0), "loop": np.array(True),
        "base_pos": np.tile([0.0, 0.0, 0.3], (3, 1)), "base_quat": np.tile([1.0, 0.0, 0.0, 0.0], (3, 1)),
        "joint_pos": np.tile(STAND, (3, 1)),
    }
    fields.update(changes)
    np.savez(path, **{k: v for k, v in fields.items() if v is not None})
    return path


def unreadable(path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """``path`` made unreadable: by its mode, or, for root (who reads any mode), by refusing its read."""
    path.chmod(0)
    if os.geteuid() == 0:
        real = pathlib.Path.read_bytes

        def refuse(self: Path) -> bytes:
            if self == path:
                raise PermissionError(13, "Permission denied", str(self))
            return real(self)

        monkeypatch.setattr(pathlib.Path, "read_bytes", refuse)
    return path


def capture_with(mocap_dir: Path, tmp: Path, frame: int, field: int, value: str) -> Path:
    """dog_trot's capture (33 frames) with one field (0-based, of 81) of one frame replaced by ``value``."""
    lines = (mocap_dir / "dog_trot_joint_pos.txt").read_text().splitlines()
    fields = lines[frame].split(",")
    fields[field] = f" {value}"
    lines[frame] = ",".join(fields)
    path = tmp / "wild_joint_pos.txt"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def small_library(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The generated gaits and the kick (no jump: no solve), built once for the synth cases."""
    cfg = OmegaConf.load(DEFAULT_CONFIG)
    del cfg["jump"]
    out = tmp_path_factory.mktemp("fuzz") / "lib"
    build_library(out, cfg, progress=False)
    return out


# --- the table of bad inputs --------------------------------------------------------------------------------

#: Each case: (id, a function of (tmp folder, mocap folder, small library, monkeypatch) -> argv, the message's
#: pattern). The command must exit with one line naming the input and what is wrong.
Case = tuple[str, Callable[[Path, Path, Path, pytest.MonkeyPatch], list[str]], str]
TROT = "dog_trot_joint_pos.txt"


def _retarget(keypoints: Path, tmp: Path, *more: str) -> list[str]:
    return ["retarget", str(keypoints), "--out", str(tmp / "out.npz"), *more]


def _config(tmp: Path, text: str | bytes) -> Path:
    path = tmp / "cfg.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def _folder(tmp: Path, name: str) -> Path:
    (tmp / name).mkdir()
    return tmp / name


def _library_with_graph(tmp: Path, graph: bytes) -> Path:
    (tmp / "lib").mkdir()
    (tmp / "lib" / "graph.json").write_bytes(graph)
    return tmp / "lib"


def _synth(lib: Path, tmp: Path, script: str) -> list[str]:
    return ["synth", str(lib), "--commands", script, "--out", str(tmp / "ref.npz")]


CASES: list[Case] = [
    # retarget: the keypoint file
    ("keypoints-unreadable", lambda t, m, lib, mp: _retarget(unreadable(write_keypoints(t / "a_joint_pos.txt", np.zeros((2, 27, 3))), mp), t),
     r"keypoint file .*a_joint_pos.txt: cannot be read \(permission denied\); expected a text file"),
    ("keypoints-folder", lambda t, m, lib, mp: _retarget(_folder(t, "d_joint_pos.txt"), t), r"d_joint_pos.txt: is a folder, not a file"),
    ("keypoints-missing", lambda t, m, lib, mp: _retarget(t / "none_joint_pos.txt", t), r"none_joint_pos.txt: not found"),
    ("keypoints-not-utf8", lambda t, m, lib, mp: _retarget(_config(t, (GOOD_LINE + "\n").encode() + b"\xff\xfe 1, 2\n"), t),
     rf"cfg.yaml: line 2: not UTF-8 text \(byte 0xff at offset {len(GOOD_LINE) + 1}\)"),
    ("keypoints-empty", lambda t, m, lib, mp: _retarget(_config(t, ""), t), r"cfg.yaml: needs at least 2 frames, got 0"),
    ("keypoints-short-line", lambda t, m, lib, mp: _retarget(_config(t, GOOD_LINE + "\n1, 2\n"), t), r"line 2: expected 81 .* got 2"),
    ("keypoints-word", lambda t, m, lib, mp: _retarget(_config(t, GOOD_LINE + "\n" + GOOD_LINE.replace("0.1", "x", 1)), t),
     r"line 2: field 1 is 'x', not a number"),
    ("keypoints-nan", lambda t, m, lib, mp: _retarget(capture_with(m, t, 20, 30, "nan"), t), r"line 21: field 31 is not finite"),
    ("keypoints-1e300", lambda t, m, lib, mp: _retarget(capture_with(m, t, 20, 30, "1e300"), t),
     r"wild_joint_pos.txt: frame 20, keypoint 10 \(toe FR\): coordinate 1e\+300 m from the origin; allowed: within 100 m"),
    ("keypoints-toe-at-1000m", lambda t, m, lib, mp: _retarget(capture_with(m, t, 20, 30, "1000"), t),
     r"frame 20, keypoint 10 \(toe FR\): coordinate 1000 m .* allowed: within 100 m"),
    ("keypoints-jump", lambda t, m, lib, mp: _retarget(capture_with(m, t, 20, 32, "5"), t),
     r"frame 20, keypoint 10 \(toe FR\): jumps .* m from frame 19 .*allowed: at most 30 m/s"),
    # retarget: the config and the output
    ("config-not-utf8", lambda t, m, lib, mp: _retarget(m / TROT, t, "--config", str(_config(t, b"retarget:\n  scale: \xe9\n"))),
     r"config .*cfg.yaml: line 2: not UTF-8 text"),
    ("config-folder", lambda t, m, lib, mp: _retarget(m / TROT, t, "--config", str(_folder(t, "conf"))), r"config .*conf: is a folder, not a file"),
    ("config-not-yaml", lambda t, m, lib, mp: _retarget(m / TROT, t, "--config", str(_config(t, "retarget: [1, 2\n"))), r"cfg.yaml: .*not valid YAML"),
    ("config-no-section", lambda t, m, lib, mp: _retarget(m / TROT, t, "--config", str(_config(t, "scale: 0.7\n"))),
     r"cfg.yaml: has no 'retarget' section .*sections: scale"),
    ("config-unknown-key", lambda t, m, lib, mp: _retarget(m / TROT, t, "--config", str(_config(t, "retarget:\n  scael: 0.7\n"))),
     r"retarget: unknown key\(s\) scael; allowed: .*scale"),
    ("config-bad-number", lambda t, m, lib, mp: _retarget(m / TROT, t, "--config", str(_config(t, "retarget:\n  scale: big\n"))),
     r"retarget.scale: expected a float, got 'big'"),
    ("bar-missed", lambda t, m, lib, mp: _retarget(m / TROT, t, "--config", str(_config(t, "retarget:\n  min_foot_height_m: 0.01\n"))),
     r"dog_trot_joint_pos.txt: the clip misses the retarget bars: min_foot_height_m 0 \(allowed: at least 0.01\); not written \(--force"),
    ("out-folder", lambda t, m, lib, mp: ["retarget", str(m / TROT), "--out", str(_folder(t, "o.npz"))], r"o.npz: is a folder; expected the path of a .npz"),
    # stats / show / render: the clip file
    ("clip-loop-string", lambda t, m, lib, mp: ["stats", str(save_fields(t / "c.npz", loop=np.array("False")))],
     r"c.npz: field 'loop' must be a boolean \(True/False\), got <U5 of shape \(\) \('False'\)"),
    ("clip-loop-two", lambda t, m, lib, mp: ["stats", str(save_fields(t / "c.npz", loop=np.array(2)))], r"field 'loop' must be a boolean"),
    ("clip-fps-string", lambda t, m, lib, mp: ["stats", str(save_fields(t / "c.npz", fps=np.array("100")))], r"c.npz: field 'fps' must be a number"),
    ("clip-fps-array", lambda t, m, lib, mp: ["stats", str(save_fields(t / "c.npz", fps=np.ones(3)))], r"field 'fps' must be a number, got float64 of shape \(3,\)"),
    ("clip-fps-zero", lambda t, m, lib, mp: ["stats", str(save_fields(t / "c.npz", fps=np.array(0.0)))], r"field 'fps' must be a positive number, got 0.0"),
    ("clip-name-number", lambda t, m, lib, mp: ["stats", str(save_fields(t / "c.npz", name=np.array(3)))], r"field 'name' must be a string"),
    ("clip-pos-text", lambda t, m, lib, mp: ["stats", str(save_fields(t / "c.npz", base_pos=np.full((3, 3), "a")))], r"field 'base_pos' must hold numbers"),
    ("clip-pos-nan", lambda t, m, lib, mp: ["stats", str(save_fields(t / "c.npz", base_pos=np.array([[0, 0, 0.3], [0, np.nan, 0.3], [0, 0, 0.3]])))],
     r"field 'base_pos' has a non-finite value at frame 1"),
    ("clip-quat-not-unit", lambda t, m, lib, mp: ["stats", str(save_fields(t / "c.npz", base_quat=np.tile([2.0, 0, 0, 0], (3, 1))))],
     r"field 'base_quat' is not a unit quaternion at frame 0"),
    ("clip-source", lambda t, m, lib, mp: ["stats", str(save_fields(t / "c.npz", source=np.array("dream")))], r"field 'source' is 'dream'; allowed: mocap, sketch"),
    ("clip-no-frames", lambda t, m, lib, mp: ["stats", str(save_fields(t / "c.npz", base_pos=np.zeros((0, 3)), base_quat=np.zeros((0, 4)), joint_pos=np.zeros((0, 12))))],
     r"field 'base_pos' needs at least 2 frames, got 0"),
    ("clip-missing-field", lambda t, m, lib, mp: ["stats", str(save_fields(t / "c.npz", joint_pos=None))], r"c.npz: missing field\(s\) joint_pos; a clip needs"),
    ("clip-not-npz", lambda t, m, lib, mp: ["stats", str(_config(t, b"\x80\x04garbage"))], r"cfg.yaml: not an .npz file \(no zip archive, 9 bytes\)"),
    ("clip-broken-zip", lambda t, m, lib, mp: ["stats", str(_config(t, b"PK\x03\x04broken"))], r"cfg.yaml: not a readable .npz clip"),
    ("clip-unreadable", lambda t, m, lib, mp: ["stats", str(unreadable(save_fields(t / "c.npz"), mp))], r"clip .*c.npz: cannot be read \(permission denied\)"),
    ("clip-folder", lambda t, m, lib, mp: ["show", str(_folder(t, "c.npz")), "--out", str(t / "png")], r"clip .*c.npz: is a folder, not a file"),
    ("clip-missing", lambda t, m, lib, mp: ["stats", str(t / "none.npz")], r"clip .*none.npz: not found"),
    # build: the capture folder, the config, the output
    ("mocap-dir-missing", lambda t, m, lib, mp: ["build", "--out", str(t / "lib"), "--mocap-dir", str(t / "none")], r"mocap_dir .*none: not found; expected a folder"),
    ("mocap-dir-file", lambda t, m, lib, mp: ["build", "--out", str(t / "lib"), "--mocap-dir", str(m / TROT)], r"mocap_dir .*dog_trot_joint_pos.txt: is a file"),
    ("mocap-dir-empty", lambda t, m, lib, mp: ["build", "--out", str(t / "lib"), "--mocap-dir", str(_folder(t, "caps"))], r"caps: no \*_joint_pos.txt capture files"),
    ("motion-config-not-utf8", lambda t, m, lib, mp: ["build", "--out", str(t / "lib"), "--config", str(_config(t, b"\xff"))], r"motion config .*cfg.yaml: line 1: not UTF-8"),
    ("motion-config-list", lambda t, m, lib, mp: ["build", "--out", str(t / "lib"), "--config", str(_config(t, "- 1\n"))], r"cfg.yaml: holds list, not a mapping"),
    ("motion-config-unknown-gait", lambda t, m, lib, mp: ["build", "--out", str(t / "lib"), "--config",
                                                          str(_config(t, DEFAULT_CONFIG.read_text().replace("gait: pace", "gait: gallop", 1)))],
     r"'gaits.speeds.slow.gait' is 'gallop'; allowed: trot, pace"),
    ("build-out-file", lambda t, m, lib, mp: ["build", "--out", str(_config(t, "x")), "--quiet"], r"library .*cfg.yaml: is a file; expected a folder"),
    # synth: the library and the script
    ("synth-inf", lambda t, m, lib, mp: _synth(lib, t, "stand:inf"), r"'stand:inf': seconds must be a finite number > 0, got inf"),
    ("synth-nan", lambda t, m, lib, mp: _synth(lib, t, "stand:nan"), r"'stand:nan': seconds must be a finite number > 0"),
    ("synth-negative", lambda t, m, lib, mp: _synth(lib, t, "stand:-1"), r"'stand:-1': seconds must be a finite number > 0, got -1"),
    ("synth-huge", lambda t, m, lib, mp: _synth(lib, t, "stand:1e308"), r"holds its states for 1e\+308 s; allowed: at most max_seconds=600 s"),
    ("synth-no-frames", lambda t, m, lib, mp: _synth(lib, t, "stand:0.001"), r"lasts 0 frame\(s\) at 100 Hz; a reference needs at least 2"),
    ("synth-empty", lambda t, m, lib, mp: _synth(lib, t, " , "), r"command script: empty; e.g."),
    ("synth-unknown-state", lambda t, m, lib, mp: _synth(lib, t, "gallop:2"), r"unknown command 'gallop' .*allowed: states stand, .*slow.* and skills kick"),
    ("synth-unknown-skill", lambda t, m, lib, mp: _synth(lib, t, "stand:1,backflip"), r"unknown command 'backflip' .*skills kick"),
    ("synth-missing-skill", lambda t, m, lib, mp: _synth(lib, t, "jump"), r"unknown command 'jump' .*skills kick(?!, jump)"),
    ("synth-seconds-word", lambda t, m, lib, mp: _synth(lib, t, "stand:long"), r"'stand:long' needs STATE:SECONDS with a number"),
    ("library-missing", lambda t, m, lib, mp: _synth(t / "none", t, "stand:1"), r"library .*none: not found; expected a library folder"),
    ("library-file", lambda t, m, lib, mp: _synth(m / TROT, t, "stand:1"), r"dog_trot_joint_pos.txt: is a file; expected a library folder"),
    ("library-no-graph", lambda t, m, lib, mp: _synth(_folder(t, "empty"), t, "stand:1"), r"library .*empty: no graph.json \(build one"),
    ("graph-not-utf8", lambda t, m, lib, mp: _synth(_library_with_graph(t, b'{"a": "\xff"}'), t, "stand:1"), r"graph.json: line 1: not UTF-8 text \(byte 0xff at offset 7\)"),
    ("graph-not-json", lambda t, m, lib, mp: _synth(_library_with_graph(t, b"{states"), t, "stand:1"), r"graph.json: not valid JSON"),
    ("graph-list", lambda t, m, lib, mp: _synth(_library_with_graph(t, b"[]"), t, "stand:1"), r"graph.json: holds a JSON list; expected an object"),
    ("graph-flag-string", lambda t, m, lib, mp: _synth(_library_with_graph(t, b'{"states": {}, "transitions": {}, "skills": {}, "clips": {"a": {"file": "a.npz", "from_data": "false"}}}'), t, "stand:1"),
     r"clip 'a' field 'from_data' is 'false'; allowed: true, false"),
    ("graph-clip-entry", lambda t, m, lib, mp: _synth(_library_with_graph(t, b'{"states": {}, "transitions": {}, "skills": {}, "clips": {"a": 1}}'), t, "stand:1"),
     r"clip 'a' has no field 'file'"),
]


@pytest.mark.parametrize("argv_of, pattern", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_named_line(
    argv_of: Callable, pattern: str, tmp_path: Path, mocap_dir: Path, small_library: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("PLATFORM_TRACEBACK", raising=False)
    argv = argv_of(tmp_path, mocap_dir, small_library, monkeypatch)
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    message = exit_info.value.code
    assert isinstance(message, str), f"exit code {message!r}, not a message"  # sys.exit(str): status 1
    assert "\n" not in message and message.startswith(f"python -m platform.motion {argv[0]}: error: "), message
    assert re.search(pattern, message), message
    assert not (tmp_path / "out.npz").exists()  # nothing is written from bad input


def test_traceback_only_when_asked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PLATFORM_TRACEBACK", "1")
    with pytest.raises(MocapError, match="not found"):
        main(_retarget(tmp_path / "none_joint_pos.txt", tmp_path))


@pytest.mark.parametrize("bad", ["0", "-5", "inf", "nan", "wide"])
def test_render_sizes_and_rates_are_positive_numbers(bad: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["render", str(save_fields(tmp_path / "c.npz")), "--out", str(tmp_path / "v.mp4"), "--fps", bad])
    assert exit_info.value.code == 2
    assert f"argument --fps: must be a" in capsys.readouterr().err and not (tmp_path / "v.mp4").exists()


# --- safe recoveries ------------------------------------------------------------------------------------------


def test_integer_loop_flags_read_as_booleans_and_the_clip_round_trips(tmp_path: Path) -> None:
    assert load(save_fields(tmp_path / "a.npz", loop=np.array(0))).loop is False
    assert load(save_fields(tmp_path / "b.npz", loop=np.array(1, dtype=np.uint8))).loop is True
    clip = Clip("x", "synthetic", 100.0, False, np.tile([0, 0, 0.3], (3, 1)), np.tile([1.0, 0, 0, 0], (3, 1)), np.tile(STAND, (3, 1)))
    assert load(save(clip, tmp_path / "c.npz")).loop is False


def test_force_keeps_a_clip_that_misses_a_bar_and_names_the_miss(mocap_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path, "retarget:\n  max_foot_rmse_m: -1.0\n")
    main(_retarget(mocap_dir / TROT, tmp_path, "--config", str(cfg), "--force"))
    out = capsys.readouterr()
    assert "kept with --force, misses the retarget bar: foot_rmse_m 0 (allowed: at most -1)" in out.err
    assert json.loads(out.out.splitlines()[-1])["failures"] == ["foot_rmse_m 0 (allowed: at most -1)"]
    assert load(tmp_path / "out.npz").num_frames == 54


def test_a_non_finite_figure_misses_every_bar() -> None:
    metrics = {"foot_rmse_m": float("inf"), "unreachable_fraction": float("nan"), "max_joint_limit_violation_rad": 0.0, "min_foot_height_m": 0.0}
    assert [f.split()[0] for f in retarget_failures(metrics, RetargetConfig())] == ["foot_rmse_m", "unreachable_fraction"]


def test_wild_frame_is_named_before_any_fitting(mocap_dir: Path, tmp_path: Path) -> None:
    keypoints = load_keypoints(mocap_dir / TROT)
    wild = keypoints.positions.copy()
    wild[17, 19] = [1e300, 0.0, 0.0]  # the RR toe of frame 17
    with pytest.raises(MocapError, match=r"frame 17, keypoint 19 \(toe RR\): coordinate 1e\+300 m"):
        retarget(Keypoints("wild", wild, keypoints.fps))
    wild[17, 19] = keypoints.positions[16, 19] + [0.0, 0.0, 1.0]  # 1 m above frame 16's toe: 60 m/s
    with pytest.raises(MocapError, match=r"frame 17, keypoint 19 \(toe RR\): jumps 1 m from frame 16 \(60 m/s\)"):
        retarget(Keypoints("wild", wild, keypoints.fps))
    wild[17, 19] = np.inf
    with pytest.raises(MocapError, match=r"frame 17, keypoint 19 \(toe RR\): non-finite"):
        retarget(Keypoints("wild", wild, keypoints.fps))
    with pytest.raises(SystemExit) as exit_info:  # and the command: non-zero, nothing written
        main(_retarget(capture_with(mocap_dir, tmp_path, 20, 30, "1e300"), tmp_path))
    assert "frame 20, keypoint 10 (toe FR)" in str(exit_info.value.code) and not (tmp_path / "out.npz").exists()


@pytest.mark.parametrize("rate", [1.3, -1.3])
def test_spinning_on_the_spot_keeps_the_feet_on_the_ground(rate: float, mocap_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # before the stance hold radius and the ground lift: min_foot_height_m -0.0388 (+1.3) and -0.0401 m (-1.3),
    # unreachable_fraction 0.36 and 0.39 (a stance foot held at its phase's median while the trunk turned under it)
    path = write_keypoints(tmp_path / "spin_joint_pos.txt", spun_on_the_spot(standing_capture(mocap_dir), rate).positions)
    main(_retarget(path, tmp_path))
    metrics = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert metrics["mean_yaw_rate_radps"] == pytest.approx(rate, abs=0.1)  # it does turn on the spot ...
    assert metrics["min_foot_height_m"] >= -0.001  # ... on the ground within 1 mm
    assert metrics["failures"] == [] and metrics["unreachable_fraction"] <= 0.02 and metrics["foot_rmse_m"] <= 0.01
    clip = load(tmp_path / "out.npz")
    assert np.ptp(clip.base_pos[:, 0]) < 0.1 and np.ptp(clip.base_pos[:, 1]) < 0.1  # on the spot: the trunk stays within 10 cm


# --- env actions ----------------------------------------------------------------------------------------------------

ACTION_CASES = [
    ("too-narrow", (2, 11), torch.float32, r"expected a floating-point tensor of shape \(2, 12\) \(B, 12\), got torch.float32 of shape \(2, 11\)"),
    ("too-wide", (2, 13), torch.float32, r"got torch.float32 of shape \(2, 13\)"),
    ("wrong-batch", (3, 12), torch.float32, r"shape \(2, 12\) .* of shape \(3, 12\)"),
    ("flat", (24,), torch.float32, r"of shape \(24,\)"),
    ("integer", (2, 12), torch.int64, r"got torch.int64 of shape \(2, 12\)"),
    ("boolean", (2, 12), torch.bool, r"got torch.bool of shape \(2, 12\)"),
    ("float32", (2, 12), torch.float32, None),
    ("float64", (2, 12), torch.float64, None),
]


@pytest.fixture(scope="module")
def env():  # noqa: ANN201
    return make_env(compose_config(["env.threads=1", "randomization=none"]), demo_clips.demo_clips(), num_envs=2, seed=0)


@pytest.mark.parametrize("shape, dtype, pattern", [c[1:] for c in ACTION_CASES], ids=[c[0] for c in ACTION_CASES])
def test_env_checks_the_actions_shape_and_dtype(env, shape: tuple, dtype: torch.dtype, pattern: str | None) -> None:  # noqa: ANN001
    env.reset()
    action = torch.zeros(shape, dtype=dtype)
    if pattern is not None:  # at the entry every step passes (a TensorDict of batch 2 refuses the batch misfits itself)
        with pytest.raises(ValueError, match=pattern):
            env.base_env.step_entries(action)
        return
    obs, _, flags = env.base_env.step_entries(action)
    assert all(np.isfinite(v).all() for v in obs.values()) and not flags[keys.DONE].any()


def test_env_step_refuses_eleven_joints(env) -> None:  # noqa: ANN001
    td = env.reset()
    td.set(keys.ACTION, torch.zeros(2, 11))  # the kernel would read env 1's first action as env 0's calf
    with pytest.raises(ValueError, match=r"shape \(2, 12\) \(B, 12\), got torch.float32 of shape \(2, 11\)"):
        env.step(td)
    with pytest.raises(ValueError, match=r"shape \(2, 12\)"):
        env.step_and_maybe_reset(td)


def test_env_contains_a_nan_action(env) -> None:  # noqa: ANN001
    td = env.reset()
    action = torch.zeros(2, 12)
    action[1, 4] = float("nan")
    td.set(keys.ACTION, action)
    step, _ = env.step_and_maybe_reset(td)
    assert step["next", keys.DIVERGED][:, 0].tolist() == [False, True]
    assert torch.isfinite(step["next", keys.OBSERVATION]).all()


@pytest.mark.parametrize("action, pattern", [
    (np.zeros(11), r"expected a floating-point array of shape \(12,\), got float64 of shape \(11,\)"),
    (np.zeros(12, dtype=np.int64), r"got int64 of shape \(12,\)"),
    (np.zeros(12, dtype=np.float32), None),
], ids=["dm-too-narrow", "dm-integer", "dm-float32"])
def test_dm_control_door_checks_the_action(action: np.ndarray, pattern: str | None) -> None:
    door = make_dm_control_env(compose_config(["randomization=none"]), demo_clips.demo_clips(), seed=0)
    door.reset()
    if pattern is None:
        assert np.isfinite(door.step(action).observation["observation"]).all()
        return
    with pytest.raises(ValueError, match=pattern):
        door.step(action)
