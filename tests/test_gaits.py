"""Procedural gaits: zero slip in stance, the paper's contact patterns, continuous loops and transitions."""

from __future__ import annotations

import numpy as np
import pytest
from omegaconf import OmegaConf

from platform.motion import gaits
from platform.motion.clip import derive
from platform.motion.library import DEFAULT_CONFIG

CFG = OmegaConf.load(DEFAULT_CONFIG)


@pytest.fixture(scope="module")
def generated() -> tuple[dict, dict]:
    return gaits.generate(CFG.gaits)


def _stance_slip(clip) -> float:
    """Largest horizontal foot motion (m) between two frames in which the foot is in contact
    (derive's definition: sphere bottom < 1 cm above the ground)."""
    f = derive(clip)
    both = f.foot_contact[1:] & f.foot_contact[:-1]
    step = np.linalg.norm(np.diff(f.foot_pos[..., :2], axis=0), axis=-1)
    return float(step[both].max())


def test_names_cover_nine_states_and_72_transitions(generated) -> None:
    states, transitions = generated
    assert sorted(states) == sorted(
        ["stand", "stand-left", "stand-right", "slow", "slow-left", "slow-right", "fast", "fast-left", "fast-right"]
    )
    assert len(transitions) == 72 and all(a != b for a, b in transitions)
    assert all(c.loop for c in states.values()) and not any(c.loop for c in transitions.values())


def test_feet_do_not_slip_in_stance(generated) -> None:
    states, transitions = generated
    # a stance foot is pinned to one world point; near-ground swing frames only move vertically
    # (lift_fraction), so even derive's 1 cm contact band sees < 0.1 mm of horizontal motion
    for clip in list(states.values()) + [transitions[("stand", "fast")], transitions[("fast-left", "slow-right")]]:
        assert _stance_slip(clip) < 1e-4, clip.name


def test_commanded_velocities_are_tracked(generated) -> None:
    states, _ = generated
    x_ref = derive(states["fast-left"]).x_ref
    # fast: 1.0 m/s forward, +0.6 rad/s yaw (left = counter-clockwise seen from above)
    assert x_ref[:, 0].mean() == pytest.approx(1.0, abs=1e-3)
    assert x_ref[:, 2].mean() == pytest.approx(0.6, abs=1e-3)
    assert derive(states["slow-right"]).x_ref[:, 2].mean() == pytest.approx(-0.5, abs=1e-3)
    assert np.allclose(derive(states["stand"]).x_ref[:, :3], 0.0)


def test_trot_is_diagonal_and_pace_lateral(generated) -> None:
    states, _ = generated
    c = derive(states["fast"]).foot_contact  # legs FR FL RR RL
    assert np.array_equal(c[:, 0], c[:, 3]) and np.array_equal(c[:, 1], c[:, 2])  # FR+RL, FL+RR
    assert not np.array_equal(c[:, 0], c[:, 1])
    c = derive(states["slow"]).foot_contact
    assert np.array_equal(c[:, 0], c[:, 2]) and np.array_equal(c[:, 1], c[:, 3])  # FR+RR, FL+RL
    assert not np.array_equal(c[:, 0], c[:, 1])
    # every foot of a moving gait really lifts: apex = configured step height (sphere bottom)
    heights = derive(states["slow"]).foot_pos[..., 2].max(axis=0) - 0.023
    assert np.allclose(heights, 0.07, atol=2e-3)


def test_loops_wrap_continuously() -> None:
    settings = gaits.gait_settings(OmegaConf.merge(CFG.gaits, {"loop_cycles": 4}))
    for name in ("slow-left", "fast", "stand-right"):
        long, _ = gaits.state_clip(name, settings)
        period = long.num_frames // 4
        # whole cycles repeat exactly: the wrap from the last frame to the first is a normal step
        assert np.allclose(long.joint_pos[:period], long.joint_pos[period : 2 * period], atol=1e-9)
        wrap = np.abs(long.joint_pos[0] - long.joint_pos[-1]).max()
        assert wrap <= np.abs(np.diff(long.joint_pos, axis=0)).max()


def test_transitions_join_the_loops_exactly(generated) -> None:
    states, transitions = generated
    for (a, b), clip in transitions.items():
        # first frame = A's first frame (the clip starts where A's loop wraps); last frame = B's
        # last frame (B's loop continues from it), so playback is continuous in joints and phase
        assert np.allclose(clip.joint_pos[0], states[a].joint_pos[0], atol=1e-9), (a, b)
        assert np.allclose(clip.joint_pos[-1], states[b].joint_pos[-1], atol=1e-9), (a, b)
        assert clip.base_pos[0, 2] == pytest.approx(states[a].base_pos[0, 2])


def test_trot_becomes_pace_with_phase_offsets_blended(generated) -> None:
    _, transitions = generated
    c = derive(transitions[("fast", "slow")]).foot_contact
    n = len(c)
    head, tail = c[: n // 5], c[-n // 5 :]
    assert np.array_equal(head[:, 0], head[:, 3])  # trot at the start
    assert np.array_equal(tail[:, 0], tail[:, 2])  # pace at the end


def test_bad_step_frequency_names_the_key() -> None:
    bad = OmegaConf.merge(CFG.gaits, {"speeds": {"slow": {"step_hz": 3.0}}})
    with pytest.raises(gaits.GaitConfigError, match="gaits.speeds.slow.step_hz"):
        gaits.gait_settings(bad)


def _lateral(clip) -> np.ndarray:
    """(T,) trunk position across the heading (m): y of a straight clip, which starts heading +x."""
    return clip.base_pos[:, 1]


def test_a_pace_sways_over_its_supporting_side_as_an_inverted_pendulum(generated) -> None:
    states, _ = generated
    slow, stance = gaits.state_clip("slow", gaits.gait_settings(CFG.gaits))  # stance (T, 4): FR FL RR RL
    y = _lateral(slow)
    left_only = stance[:, 1] & stance[:, 3] & ~stance[:, 0] & ~stance[:, 2]
    right_only = stance[:, 0] & stance[:, 2] & ~stance[:, 1] & ~stance[:, 3]
    # the trunk is left of its mean path while the left pair alone carries it, right for the right pair
    assert y[left_only].mean() > y.mean() + 0.015 and y[right_only].mean() < y.mean() - 0.015
    v = np.gradient(y) * slow.fps
    assert 0.1 < np.sqrt(np.mean(v**2)) < 0.5  # m/s, about what a replay of a straight pace swings by
    # y'' = (g / h) (y - p) at every interior frame: p = mean lateral offset of the stance feet
    lateral = gaits.nominal_feet(gaits.gait_settings(CFG.gaits))[:, 1]
    p = (stance * lateral).sum(1) / stance.sum(1)
    acc = np.diff(y, 2) * slow.fps**2
    y = y - y.mean() + p.mean()  # the clip is moved to start at y = 0; a periodic sway has p's mean
    pendulum = 9.81 / CFG.gaits.trunk_height_m * (y[1:-1] - p[1:-1])
    steady = (p[:-2] == p[1:-1]) & (p[1:-1] == p[2:])  # away from a foot's touch-down or lift-off
    assert steady.mean() > 0.8
    assert np.abs(acc - pendulum)[steady].max() < 0.02 * np.abs(pendulum).max()
    # a trot (diagonal pairs) and the stand carry the trunk on both sides: no sway
    for name in ("fast", "stand"):
        assert np.ptp(_lateral(states[name])) < 1e-9


def test_sway_none_keeps_the_trunk_on_its_path_and_a_bad_mode_names_the_key() -> None:
    settings = gaits.gait_settings(OmegaConf.merge(CFG.gaits, {"sway": "none"}))
    assert np.ptp(gaits.state_clip("slow", settings)[0].base_pos[:, 1]) < 1e-12
    with pytest.raises(gaits.GaitConfigError, match="gaits.sway"):
        gaits.gait_settings(OmegaConf.merge(CFG.gaits, {"sway": "wobble"}))
