"""Segmentation of clips into the animation state machine's nine locomotion states (section 3.4).

Every 100 Hz frame gets a speed level (stand, slow, fast) from the trunk's forward speed and a
direction (straight, left, right) from its yaw rate, both smoothed, with hysteresis, and with
runs shorter than ``min_segment_s`` merged into their neighbours. Frames whose posture is not
locomotion (trunk pitch or roll beyond ``max_pitch_deg``, trunk lower than ``min_height_m``, e.g.
a sitting dog, or walking backwards) are labelled ``other`` and never used.

From the labels come
- one looping clip per state found: the window of that state's frames, between ``loop_min_s``
  and ``loop_max_s`` long, whose last frame best matches its first (joints, joint velocities,
  height, gravity direction and trunk velocity: the same gait phase), with the small remaining
  joint and height mismatch spread linearly over the clip so that the wrap is continuous;
- one transition clip per ordered pair (a, b) of states that follow each other in the data and
  both have a loop: from the frame of a (0.2 s to 2 ``transition_pad_s`` before the change)
  whose gait phase best matches a's loop's first frame, to ``transition_pad_s`` into b
  (shorter where b's run is).
State names: "stand", "stand-left", "stand-right", "slow", "slow-left", ..., "fast-right".
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from scipy.ndimage import gaussian_filter1d

from platform.motion.clip import H_HAT, RG_HAT, V_HAT, Clip, ClipFeatures, derive
from platform.motion.retarget import SectionConfig
from platform.motion.rotations import quat_to_euler

SPEEDS = ("stand", "slow", "fast")
DIRECTIONS = ("straight", "left", "right")
OTHER = "other"


def state_name(speed: str, direction: str) -> str:
    """'slow' + 'left' -> 'slow-left'; straight states carry the speed alone ('fast')."""
    return speed if direction == "straight" else f"{speed}-{direction}"


STATES: tuple[str, ...] = tuple(state_name(s, d) for s, d in itertools.product(SPEEDS, DIRECTIONS))
PAIRS: tuple[tuple[str, str], ...] = tuple((a, b) for a in STATES for b in STATES if a != b)  # 72


@dataclasses.dataclass(frozen=True)
class SegmentationConfig(SectionConfig):
    """Thresholds (conf/motion/retarget.yaml, section ``segmentation``); speeds m/s, rates rad/s."""

    SECTION: ClassVar[str] = "segmentation"

    stand_speed_mps: float = 0.12
    fast_speed_mps: float = 0.95
    turn_rate_radps: float = 0.3
    hysteresis: float = 0.1
    smoothing_s: float = 0.3
    min_segment_s: float = 0.6
    max_pitch_deg: float = 25.0
    min_height_m: float = 0.2
    loop_min_s: float = 0.6
    loop_max_s: float = 2.0
    transition_pad_s: float = 0.5

    def __post_init__(self) -> None:
        if not 0 < self.stand_speed_mps < self.fast_speed_mps:
            raise ValueError(
                f"segmentation: need 0 < stand_speed_mps < fast_speed_mps, got {self.stand_speed_mps}, {self.fast_speed_mps}"
            )
        if not 0 < self.loop_min_s <= self.loop_max_s:
            raise ValueError(f"segmentation: need 0 < loop_min_s <= loop_max_s, got {self.loop_min_s}, {self.loop_max_s}")
        if not 0 <= self.hysteresis < 1:
            raise ValueError(f"segmentation.hysteresis: must be in [0, 1), got {self.hysteresis}")


@dataclasses.dataclass(frozen=True)
class SegmentationResult:
    """What :func:`segment_library` found.

    states: looping clip per state found in the data; transitions: clip per ordered pair found;
    labels: per input clip, (T,) state name of every frame ("other" where not locomotion);
    report: states_from_data, transitions_from_data ("a->b"), counts, seconds per state and
    each loop's wrap mismatch before the correction.
    """

    states: dict[str, Clip]
    transitions: dict[tuple[str, str], Clip]
    labels: list[np.ndarray]
    report: dict[str, Any]


def _hysteresis_levels(x: np.ndarray, edges: Sequence[float], band: float) -> np.ndarray:
    """Level index (T,) of x (T,) against ascending edges, with hysteresis.

    Level k means edges[k-1] < x <= edges[k]; a level changes only once x is beyond the edge by
    band * |edge|, so noise around an edge does not flip labels.
    """
    edges_arr = np.asarray(edges, dtype=float)
    margin = band * np.abs(edges_arr)
    raw = np.searchsorted(edges_arr, x)
    level = np.empty(len(x), dtype=int)
    current = int(raw[0]) if len(x) else 0
    for t, value in enumerate(x):  # offline, a few thousand frames
        while current < raw[t] and value > edges_arr[current] + margin[current]:
            current += 1
        while current > raw[t] and value < edges_arr[current - 1] - margin[current - 1]:
            current -= 1
        level[t] = current
    return level


def _runs(labels: np.ndarray) -> list[tuple[int, int, str]]:
    """(start, stop, label) of each run of equal labels."""
    change = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    bounds = np.concatenate([[0], change, [len(labels)]])
    return [(int(a), int(b), str(labels[a])) for a, b in zip(bounds[:-1], bounds[1:])]


def _merge_short_runs(labels: np.ndarray, min_len: int) -> np.ndarray:
    """Give every run shorter than min_len (except an "other" run) the label of its longer neighbour."""
    labels = labels.copy()
    while True:
        runs = _runs(labels)
        short = [i for i, (a, b, lab) in enumerate(runs) if b - a < min_len and lab != OTHER and len(runs) > 1]
        if not short:
            return labels
        i = min(short, key=lambda k: runs[k][1] - runs[k][0])
        neighbours = [j for j in (i - 1, i + 1) if 0 <= j < len(runs)]
        j = max(neighbours, key=lambda k: runs[k][1] - runs[k][0])
        a, b, _ = runs[i]
        labels[a:b] = runs[j][2]


def label_frames(clip: Clip, cfg: SegmentationConfig, features: ClipFeatures | None = None) -> np.ndarray:
    """State name (T,) of every frame of a clip (see the module docstring)."""
    features = features or derive(clip)
    sigma = cfg.smoothing_s * clip.fps
    v = gaussian_filter1d(features.x_ref[:, 0], sigma, mode="nearest")
    omega = gaussian_filter1d(features.x_ref[:, 2], sigma, mode="nearest")
    speed = _hysteresis_levels(v, (cfg.stand_speed_mps, cfg.fast_speed_mps), cfg.hysteresis)
    turn = _hysteresis_levels(omega, (-cfg.turn_rate_radps, cfg.turn_rate_radps), cfg.hysteresis)
    direction = np.array(["right", "straight", "left"])[turn]
    names = np.array([state_name(SPEEDS[s], d) for s, d in zip(speed, direction)], dtype=object)
    roll_pitch = np.degrees(np.abs(quat_to_euler(clip.base_quat)[:, :2])).max(axis=1)
    posture_bad = gaussian_filter1d((roll_pitch > cfg.max_pitch_deg).astype(float), sigma) > 0.05
    bad = posture_bad | (clip.base_pos[:, 2] < cfg.min_height_m) | (v < -cfg.stand_speed_mps)
    names[bad] = OTHER
    return _merge_short_runs(names, max(1, int(round(cfg.min_segment_s * clip.fps))))


def _phase_features(clip: Clip, features: ClipFeatures) -> np.ndarray:
    """(T, 32) per-frame description of pose and gait phase used to match loop ends."""
    return np.concatenate(
        [
            clip.joint_pos,
            0.1 * features.joint_vel,  # rad/s ~ 10x rad over a gait cycle
            features.x_ref[:, RG_HAT],  # gravity direction
            features.x_ref[:, H_HAT],  # height
            features.x_ref[:, V_HAT],  # trunk velocity in the yaw frame, yaw rate
        ],
        axis=1,
    )


def best_loop(phase: np.ndarray, start: int, stop: int, min_len: int, max_len: int) -> tuple[int, int, float] | None:
    """Window [i, j) inside [start, stop) with min_len <= j - i <= max_len and phase[j] closest to phase[i].

    Returns (i, j, mismatch) with j < stop (frame j exists) or None if the run is too short.
    """
    best: tuple[int, int, float] | None = None
    seg = phase[start:stop]
    for lag in range(min_len, min(max_len, len(seg) - 1) + 1):
        cost = np.linalg.norm(seg[lag:] - seg[:-lag], axis=1)
        i = int(np.argmin(cost))
        if best is None or cost[i] < best[2]:
            best = (start + i, start + i + lag, float(cost[i]))
    return best


def _slice(clip: Clip, a: int, b: int, name: str, loop: bool) -> Clip:
    return dataclasses.replace(
        clip, name=name, loop=loop, base_pos=clip.base_pos[a:b].copy(), base_quat=clip.base_quat[a:b].copy(),
        joint_pos=clip.joint_pos[a:b].copy(),
    )


def loop_clip(clip: Clip, i: int, j: int, name: str) -> Clip:
    """Frames [i, j) as a looping clip; frame j's joints and height are brought onto frame i's.

    The mismatch q_i - q_j is added in a linear ramp (0 at frame i, (j - i - 1)/(j - i) of it
    at frame j - 1) so that the frame after the last is exactly the first again.
    """
    ramp = (np.arange(j - i) / (j - i))[:, None]
    out = _slice(clip, i, j, name, loop=True)
    joints = out.joint_pos + ramp * (clip.joint_pos[i] - clip.joint_pos[j])
    base_pos = out.base_pos.copy()
    base_pos[:, 2:] += ramp * (clip.base_pos[i, 2] - clip.base_pos[j, 2])
    return dataclasses.replace(out, joint_pos=joints, base_pos=base_pos)


def segment_library(clips: Sequence[Clip], cfg: SegmentationConfig | Mapping[str, Any] | None = None) -> SegmentationResult:
    """Label the clips, extract a loop per state found and a transition clip per ordered pair found.

    A transition is kept only where both its states have a loop from the data, and it starts at
    the frame (0.2 s to 2 ``transition_pad_s`` before the change) whose gait phase best matches
    the first frame of its source loop, so that leaving the loop at its wrap is as continuous
    as the data allows.
    """
    cfg = cfg if isinstance(cfg, SegmentationConfig) else SegmentationConfig.from_mapping(cfg)
    labels, loops, changes = [], {}, {}
    seconds = {s: 0.0 for s in STATES}
    for clip in clips:
        features = derive(clip)
        lab = label_frames(clip, cfg, features)
        labels.append(lab)
        phase = _phase_features(clip, features)
        runs = _runs(lab)
        for a, b, name in runs:
            if name == OTHER:
                continue
            seconds[name] += (b - a) / clip.fps
            found = best_loop(phase, a, b, int(cfg.loop_min_s * clip.fps), int(cfg.loop_max_s * clip.fps))
            if found and (name not in loops or found[2] < loops[name][0]):
                loops[name] = (found[2], clip, found[0], found[1])
        for (a0, a1, first), (_, b1, second) in zip(runs[:-1], runs[1:]):
            if OTHER not in (first, second):
                changes.setdefault((first, second), []).append((clip, phase, a0, a1, b1))
    states = {name: loop_clip(clip, i, j, name) for name, (_, clip, i, j) in loops.items()}
    transitions, start_mismatch = _transitions(changes, states, cfg)
    report = {
        "states_from_data": [s for s in STATES if s in states],
        "transitions_from_data": [f"{a}->{b}" for a, b in PAIRS if (a, b) in transitions],
        "transitions_without_data_loops": sorted(f"{a}->{b}" for a, b in changes if (a, b) not in transitions),
        "num_states": len(states),
        "num_transitions": len(transitions),
        "seconds_per_state": {s: round(t, 2) for s, t in seconds.items()},
        "loop_mismatch": {name: round(c[0], 4) for name, c in loops.items()},
        "transition_start_mismatch": {f"{a}->{b}": round(c, 4) for (a, b), c in start_mismatch.items()},
    }
    return SegmentationResult(states, transitions, labels, report)


def _transitions(
    changes: dict[tuple[str, str], list[tuple[Clip, np.ndarray, int, int, int]]],
    states: dict[str, Clip],
    cfg: SegmentationConfig,
) -> tuple[dict[tuple[str, str], Clip], dict[tuple[str, str], float]]:
    """Per ordered pair with both loops, the change whose start best matches the source loop's first frame."""
    loop_start = {name: _phase_features(c, derive(c))[0] for name, c in states.items()}
    clips, mismatch = {}, {}
    for (first, second), found in changes.items():
        if first not in states or second not in states:
            continue
        best = None
        for clip, phase, a0, a1, b1 in found:
            pad, lead = int(cfg.transition_pad_s * clip.fps), int(0.2 * clip.fps)
            lo, hi = max(a0, a1 - 2 * pad), max(a0, a1 - lead)
            cost = np.linalg.norm(phase[lo : hi + 1] - loop_start[first], axis=1)
            k = int(np.argmin(cost))
            if best is None or cost[k] < best[0]:
                best = (float(cost[k]), clip, lo + k, min(b1, a1 + pad))
        cost, clip, start, stop = best
        clips[(first, second)] = _slice(clip, start, stop, f"{first}->{second}", loop=False)
        mismatch[(first, second)] = cost
    return clips, mismatch
