"""The animation state machine: routing, continuity, look-ahead window, determinism, the synth command."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from platform import keys
from platform.motion import library, state_machine
from platform.motion.clip import derive, load
from platform.motion.gaits import TRANSITION_PAIRS

REPO = Path(__file__).resolve().parents[1]
SCRIPT = "stand:2,slow:3,fast:4,fast-left:3,stand:2,kick,jump"


@pytest.fixture(scope="module")
def lib() -> library.MotionLibrary:
    # the default library (reused from .cache/motion when unchanged; the jump solve is cached too)
    return library.load_library(library.ensure_default_library(library.REPO_ROOT / ".cache/motion", None, progress=False))


def _clips_played(labels: np.ndarray) -> list[str]:
    return [str(c) for i, c in enumerate(labels) if i == 0 or c != labels[i - 1]]


def test_script_plays_the_route_with_kick_through_stand(lib) -> None:
    ref = state_machine.synthesize(lib, SCRIPT, seed=0)
    played = _clips_played(ref.labels["clip"])
    assert played == [
        "stand", "stand->slow", "slow", "slow->fast", "fast", "fast->fast-left", "fast-left",
        "fast-left->stand", "stand", "kick", "stand", "jump", "stand",
    ]
    # 2 + 3 + 4 + 3 + 2 s of held commands, then the kick (3.51 s) and the jump, each back to stand
    assert ref.duration > 14.0 and not ref.loop and ref.source == "synthetic"
    assert set(ref.labels["source"]) == {"synthetic", "sketch", "trajopt"}


def test_reference_is_as_smooth_as_its_clips(lib) -> None:
    ref = state_machine.synthesize(lib, SCRIPT, seed=0)
    clips = list(lib.clips.values())
    own = lambda f, order: max(np.abs(np.diff(f(c), order, axis=0)).max() for c in clips)  # noqa: E731
    for field in (lambda c: c.joint_pos, lambda c: c.base_pos):
        # pose steps (order 1) and velocity steps (order 2) across clip boundaries stay within the clips' own
        for order in (1, 2):
            assert np.abs(np.diff(field(ref), order, axis=0)).max() <= own(field, order) + 1e-9
    x_ref = derive(ref).x_ref
    yaw_steps = np.abs(np.diff(x_ref[:, 2]))
    assert yaw_steps.max() <= max(np.abs(np.diff(derive(c).x_ref[:, 2])).max() for c in clips) + 1e-9
    fast_left = ref.labels["clip"] == "fast-left"
    assert x_ref[fast_left, 2].mean() == pytest.approx(0.6, abs=0.01)  # left = positive yaw rate
    assert np.allclose(ref.labels["command_velocity"][fast_left], [1.0, 0.0, 0.6], atol=0.01)


def test_kick_while_trotting_goes_through_stand(lib) -> None:
    sm = state_machine.StateMachine(lib, seed=0, start="fast")
    sm.command("kick")
    played = []
    while not sm.skill_done:
        sm.step()
        if not played or played[-1] != sm.label()["clip"]:
            played.append(sm.label()["clip"])
    # (the seed may start the loop at a cycle boundary, where the machine leaves at once)
    assert played[-4:] == ["fast->stand", "stand", "kick", "stand"] and set(played[:-4]) <= {"fast"}
    assert sm.label()["command"] == "stand"  # a skill runs once


def test_every_transition_is_reachable(lib) -> None:
    for a, b in TRANSITION_PAIRS:
        sm = state_machine.StateMachine(lib, seed=1, start=a)
        sm.command(b)
        seen = set()
        for _ in range(600):
            sm.step()
            seen.add(sm.label()["clip"])
            if sm.label()["clip"] == b:
                break
        assert f"{a}->{b}" in seen and sm.label()["clip"] == b, (a, b)


def test_window_is_the_future_of_the_stream(lib) -> None:
    sm = state_machine.StateMachine(lib, seed=0)
    sm.command("slow")
    for _ in range(37):
        sm.step()
    window = sm.window(16)  # x_ref of frames t+1 .. t+16, shape (16, 19)
    frames = np.stack([sm.step() for _ in range(18)])
    assert window.shape == (16, 19)
    replay = state_machine.StateMachine(lib, seed=0)
    replay.command("slow")
    stream = np.stack([replay.step() for _ in range(37 + 18)])
    x_ref = derive(state_machine._frames_clip(stream, 100.0)).x_ref
    assert np.allclose(window, x_ref[37:53], atol=1e-9)
    assert np.allclose(frames, stream[37:], atol=1e-12)


def test_same_script_and_seed_give_the_same_reference(lib) -> None:
    a = state_machine.synthesize(lib, "slow:1.5,stand-left:2,kick", seed=3)
    b = state_machine.synthesize(lib, "slow:1.5,stand-left:2,kick", seed=3)
    assert np.array_equal(a.joint_pos, b.joint_pos) and np.array_equal(a.base_pos, b.base_pos)
    assert list(a.labels["clip"]) == list(b.labels["clip"])


def test_bad_script_lists_the_allowed_commands(lib) -> None:
    with pytest.raises(state_machine.CommandError, match="unknown command 'gallop'.*fast-left"):
        state_machine.synthesize(lib, "stand:1,gallop:2", seed=0)
    with pytest.raises(state_machine.CommandError, match="STATE:SECONDS"):
        state_machine.synthesize(lib, "slow:abc", seed=0)


def test_synth_command_writes_a_loadable_reference_with_labels(lib, tmp_path: Path) -> None:
    out = tmp_path / "ref.npz"
    run = subprocess.run(
        [sys.executable, "-m", "platform.motion", "synth", str(lib.root), "--commands", SCRIPT, "--out", str(out)],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout.strip().splitlines()[-1])
    assert summary["clips"][7:10] == ["fast-left->stand", "stand", "kick"]
    clip = load(out)  # the lead's loader reads it as a plain clip and ignores the labels
    labels = state_machine.load_labels(out)
    assert clip.num_frames == summary["frames"] == len(labels["clip"]) == len(labels["command_velocity"])


def test_capture_library_joins_are_blended(tmp_path: Path, mocap_dir: Path) -> None:
    # captured loops meet synthetic transitions with a mismatch in joints; the machine blends it
    # out over 0.2 s, so the joint steps (pose and velocity) stay within the library clips' own
    library.build_library(tmp_path / "lib", None, mocap_dir=mocap_dir, progress=False)
    lib = library.load_library(tmp_path / "lib")
    ref = state_machine.synthesize(lib, SCRIPT, seed=0)
    for order in (1, 2):
        own = max(np.abs(np.diff(c.joint_pos, order, axis=0)).max() for c in lib.clips.values())
        assert np.abs(np.diff(ref.joint_pos, order, axis=0)).max() <= own


def test_a_transition_continues_into_its_loop_as_the_machine_plays_it() -> None:
    """bench learn's 10-second episodes: transition A->B, then B's loop wrap after wrap, placed
    continuously; reference state initialization stays on the transition's own frames."""
    from omegaconf import OmegaConf

    from platform.motion import gaits
    from platform.motion.library import DEFAULT_CONFIG
    from platform.motion.state_machine import continued_clip, continued_transitions

    settings = gaits.gait_settings(OmegaConf.load(DEFAULT_CONFIG).gaits)
    loop, _ = gaits.state_clip("slow-left", settings)
    trans, _ = gaits.transition_clip("fast", "slow-left", settings)
    n, lb = trans.num_frames, loop.num_frames
    c = continued_clip(trans, loop, 3 * lb + 7)
    assert c.num_frames == n + 3 * lb + 7 and not c.loop and c.start_frames == n - 1
    # the loop part is B's joints frame for frame (the generator's transition ends in B's last frame)
    np.testing.assert_array_equal(c.joint_pos[n:], loop.joint_pos[np.arange(3 * lb + 7) % lb])
    # continuous: no joint or trunk step at the join or at a wrap beyond the loop's own steps
    x = derive(c).x_ref
    own = derive(loop).x_ref
    assert np.abs(np.diff(c.joint_pos[n - 5 :], axis=0)).max() <= np.abs(np.diff(loop.joint_pos, axis=0)).max() + 1e-9
    assert np.abs(np.diff(x[n - 2 :, :3], axis=0)).max() <= np.abs(np.diff(own[:, :3], axis=0)).max() + 1e-3
    # loops and clips with no end state among the clips stay as they are
    out = continued_transitions([loop, trans], 50)
    assert out[0] is loop and out[1].num_frames == n + 50
    assert continued_transitions([trans], 50)[0] is trans


def test_rsi_starts_only_on_a_continued_clips_own_frames() -> None:
    from omegaconf import OmegaConf

    from envs.config import compose_config
    from envs.factory import make_env
    from envs.reference import build_clip_bank
    from platform.motion import gaits
    from platform.motion.library import DEFAULT_CONFIG
    from platform.motion.state_machine import continued_clip

    settings = gaits.gait_settings(OmegaConf.load(DEFAULT_CONFIG).gaits)
    loop, _ = gaits.state_clip("fast", settings)
    trans, _ = gaits.transition_clip("stand", "fast", settings)
    c = continued_clip(trans, loop, 1000)
    bank = build_clip_bank([c])
    assert bank.start_span.tolist() == [trans.num_frames - 1]
    starts = bank.sample_start(np.zeros(4000, np.int64), np.random.default_rng(0), True)
    assert starts.max() < trans.num_frames - 1 and starts.max() > 0.9 * trans.num_frames
    env = make_env(compose_config(["env.threads=1", "task.init=random"]), [c], num_envs=256, seed=0)
    times = env.reset()[keys.CLIP_TIME].numpy()
    assert times.max() < trans.num_frames - 1 and len(np.unique(times)) > 50
