"""The clip bank: every reference clip's derived frames in one array, and the reference window.

All clips are resampled to the policy rate (100 Hz, one frame per policy step) and derived once
(:func:`platform.motion.clip.derive`); their frames are concatenated along one axis with per-clip
``offsets``, ``lengths`` and ``loop`` flags. An environment is at ``(clip_index, clip_time)``;
any set of frames is gathered with one vectorized index computation (:meth:`ClipBank.frame_index`).

End-of-clip rule (documented in envs/README.md):
- a looping clip wraps: local frame ``t`` reads frame ``t mod L`` (frame L is frame 0 again);
- a non-looping clip holds its last frame: frame ``min(t, L - 1)``; the task truncates the
  episode when the clip time reaches ``L - 1``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.lib.stride_tricks import as_strided

from platform.motion.clip import Clip, ClipError, derive, resample

POLICY_FPS = 100.0
#: Skill labels with fixed indices (SKILL_INDEX); other labels found in the clips follow, sorted.
KNOWN_SKILLS: tuple[str, ...] = ("locomotion", "kick", "jump")


@dataclasses.dataclass(frozen=True)
class ClipBank:
    """All clips' frames concatenated (F = total frames) plus per-clip bookkeeping (C clips).

    x_ref: (F, 19) float32, the 19-number reference frames.
    base_pos (F, 3) m world; base_quat (F, 4) w x y z; joint_pos (F, 12) rad;
    base_lin_vel (F, 3) m/s world; base_ang_vel (F, 3) rad/s trunk frame; joint_vel (F, 12) rad/s:
    what reference state initialization writes into the simulator (float64).
    offsets, lengths: (C,) int64; loop: (C,) bool; skill_index: (C,) int64 into ``skills``;
    start_span: (C,) int64, the frames reference state initialization starts on (0 .. span - 1):
    L on a looping clip, L - 1 else (the last frame ends the episode), or the clip's ``start_frames``.
    """

    names: tuple[str, ...]
    skills: tuple[str, ...]
    x_ref: np.ndarray
    base_pos: np.ndarray
    base_quat: np.ndarray
    joint_pos: np.ndarray
    base_lin_vel: np.ndarray
    base_ang_vel: np.ndarray
    joint_vel: np.ndarray
    offsets: np.ndarray
    lengths: np.ndarray
    loop: np.ndarray
    skill_index: np.ndarray
    start_span: np.ndarray
    #: horizon -> :meth:`extended_frames` (built on first use; the bank's arrays never change)
    _window_cache: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

    @property
    def num_clips(self) -> int:
        return len(self.names)

    def frame_index(self, clip_index: np.ndarray, clip_time: np.ndarray) -> np.ndarray:
        """Global frame indices for local times, applying the end-of-clip rule.

        clip_index: (B,) int; clip_time: (B,) or (B, K) int (local frame numbers, >= 0).
        Returns an int64 array of clip_time's shape indexing the (F, ...) arrays.
        """
        lead = (slice(None),) + (None,) * (clip_time.ndim - 1)
        length = self.lengths[clip_index][lead]
        local = np.where(self.loop[clip_index][lead], clip_time % length, np.minimum(clip_time, length - 1))
        return self.offsets[clip_index][lead] + local

    def local_time(self, clip_index: np.ndarray, clip_time: np.ndarray) -> np.ndarray:
        """The end-of-clip rule on local times (B,): t mod L (looping) or min(t, L - 1), int64."""
        length = self.lengths[clip_index]
        return np.where(self.loop[clip_index], clip_time % length, np.minimum(clip_time, length - 1))

    def window(self, clip_index: np.ndarray, clip_time: np.ndarray, horizon: int) -> np.ndarray:
        """Reference window x_ref at t+1 .. t+N: (B, N, 19) float32 for clip_time t (B,).

        One gather of B contiguous runs of N frames from :meth:`_windows` (index work on (B,)
        only, not (B, N)): the same frames as ``x_ref[frame_index(clip_index, t + 1 .. t + N)]``.
        """
        return self.window_at(clip_index, self.local_time(clip_index, clip_time), horizon)

    def window_at(self, clip_index: np.ndarray, local_time: np.ndarray, horizon: int) -> np.ndarray:
        """:meth:`window` for local times (B,) already under the end-of-clip rule (:meth:`local_time`)."""
        windows, starts = self._windows(horizon)
        return windows[starts[clip_index] + local_time]

    def _windows(self, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        """Every clip's frames extended by ``horizon`` frames under the end-of-clip rule, as a
        read-only strided view (E - N, N, 19) whose row starts[c] + t' + 1 ... is the window of
        local time t' of clip c (rows overlap in memory: no copy), and the (C,) row offsets ``starts``
        shifted by one (the window begins at t' + 1)."""
        self.extended_frames(horizon)
        _, starts, view = self._window_cache[horizon]
        return view, starts

    def extended_frames(self, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        """(ext (E, 19) float32, starts (C,) int64): clip c's frames under the end-of-clip rule, extended
        by ``horizon`` frames, one block per clip; the window of local time t' of clip c is
        ext[starts[c] + t' : starts[c] + t' + horizon] (built once per horizon, read-only)."""
        if horizon in self._window_cache:
            return self._window_cache[horizon][:2]
        blocks, starts, offset = [], [], 0
        for c in range(self.num_clips):
            length = int(self.lengths[c])
            u = np.arange(length + horizon)
            local = u % length if self.loop[c] else np.minimum(u, length - 1)
            blocks.append(self.x_ref[self.offsets[c] + local])
            starts.append(offset + 1)
            offset += length + horizon
        ext = np.ascontiguousarray(np.concatenate(blocks, axis=0))
        ext.flags.writeable = False
        row, col = ext.strides
        view = as_strided(ext, shape=(ext.shape[0] - horizon + 1, horizon, ext.shape[1]), strides=(row, row, col), writeable=False)
        starts = np.asarray(starts, dtype=np.int64)
        self._window_cache[horizon] = ext, starts, view
        return ext, starts

    def last_frame(self, clip_index: np.ndarray) -> np.ndarray:
        """Local index of each clip's last frame, L - 1: (B,) int64."""
        return self.lengths[clip_index] - 1

    def sample_start(self, clip_index: np.ndarray, rng: np.random.Generator, random_time: bool,
                     start_prob: float = 0.0) -> np.ndarray:
        """Initial clip times (k,): uniform over the frames from which a step is possible, or 0.

        Looping clips: any frame 0 .. L-1. Non-looping clips: 0 .. L-2 (the last frame ends the episode);
        a clip with ``start_frames`` S: 0 .. S - 1 (``start_span``).
        With ``start_prob`` > 0, that share of the random starts is moved to frame 0 (:func:`start_draws`).
        """
        if not random_time:
            return np.zeros_like(clip_index)
        span = self.start_span[clip_index]
        return np.floor(start_draws(rng, clip_index.shape[0], start_prob) * span).astype(np.int64)


def start_draws(rng: np.random.Generator, k: int, start_prob: float) -> np.ndarray:
    """(k,) uniform draws in [0, 1) of the start frames (frame floor(u * span)), with a share ``start_prob``
    set to 0 (frame 0: a skill from its first frame, as the evaluation starts it) by a second draw."""
    u = rng.random(k)
    if start_prob > 0.0:
        u[rng.random(k) < start_prob] = 0.0
    return u


def _skill_vocabulary(clips: Sequence[Clip]) -> tuple[str, ...]:
    extra = sorted({c.skill for c in clips} - set(KNOWN_SKILLS))
    return KNOWN_SKILLS + tuple(extra)


def build_clip_bank(clips: Sequence[Clip]) -> ClipBank:
    """Validate, resample to 100 Hz, derive and concatenate ``clips`` (at least one)."""
    if len(clips) == 0:
        raise ClipError("clip bank: no clips given; pass at least one Clip (e.g. envs.demo_clips.demo_clips())")
    derived = []
    for i, clip in enumerate(clips):
        if not isinstance(clip, Clip):
            raise ClipError(f"clip bank: item {i} is a {type(clip).__name__}, not a platform.motion.clip.Clip")
        clip.validate(f"{clip.name!r} (clip {i})")
        clip = resample(clip, POLICY_FPS)
        derived.append((clip, derive(clip)))
    skills = _skill_vocabulary(clips)
    lengths = np.array([c.num_frames for c, _ in derived], dtype=np.int64)

    def cat(get) -> np.ndarray:
        return np.concatenate([get(c, f) for c, f in derived], axis=0)

    return ClipBank(
        names=tuple(c.name for c, _ in derived),
        skills=skills,
        x_ref=cat(lambda c, f: f.x_ref).astype(np.float32),
        base_pos=cat(lambda c, f: c.base_pos),
        base_quat=cat(lambda c, f: c.base_quat / np.linalg.norm(c.base_quat, axis=1, keepdims=True)),
        joint_pos=cat(lambda c, f: c.joint_pos),
        base_lin_vel=cat(lambda c, f: f.base_lin_vel),
        base_ang_vel=cat(lambda c, f: f.base_ang_vel),
        joint_vel=cat(lambda c, f: f.joint_vel),
        offsets=np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64),
        lengths=lengths,
        loop=np.array([c.loop for c, _ in derived], dtype=bool),
        skill_index=np.array([skills.index(c.skill) for c, _ in derived], dtype=np.int64),
        start_span=np.array([_start_span(c) for c, _ in derived], dtype=np.int64),
    )


def _start_span(clip: Clip) -> int:
    full = clip.num_frames if clip.loop else clip.num_frames - 1
    if not 1 <= clip.start_span <= full:
        raise ClipError(f"clip {clip.name!r}: start_frames {clip.start_frames} not in [1, {full}]")
    return clip.start_span


def normalize_weights(weights: Sequence[float] | None, num_clips: int) -> np.ndarray:
    """Per-clip sampling probabilities (C,) from non-negative weights (uniform when None)."""
    if weights is None:
        return np.full(num_clips, 1.0 / num_clips)
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (num_clips,):
        raise ValueError(f"clip_weights: need one weight per clip ({num_clips}), got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError(f"clip_weights: must be finite, >= 0 and not all zero, got {w.tolist()}")
    return w / w.sum()
