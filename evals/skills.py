"""Skill success (thresholds in conf/evaluate.yaml `skills`): the high kick and the forward jump, per trial.

One trial = one episode of one environment, from stand through the skill's scenario
(``stand:1,kick,stand:1`` / ``stand:1,jump,stand:1``, conf/scenario/{kick,jump}.yaml), the
deterministic policy, the ``paper`` randomization (masses, sizes, friction, observation noise,
pushes). With the thresholds of ``SkillCriteria`` (conf/evaluate.yaml ``skills``):

- kick: success iff the episode has no fall (no termination) AND the trunk's pitch (nose up,
  ``evals.tracking.pitch_up_rad``: the x axis's elevation above the horizontal) reaches at least
  ``kick_pitch_deg`` AND the kicking foot (the foot the reference lifts highest) reaches at least
  ``kick_foot_height_m`` (the sphere's lowest point above the ground, as ``platform.motion stats``);
- jump: success iff the episode has no fall AND the trunk's forward displacement from the take-off
  stand to the landing stand, along the heading (yaw) at take-off, is at least ``jump_forward_m``.
  Take-off = the log step whose state is the reference's first frame labelled with the skill (the
  end of the first stand); landing = the episode's last step (the end of the landing stand).
  Reported too, not a criterion: ``flight_s``, the longest time with no foot on the ground (the
  env's touch sensors; the reference's contacts of ``clip.derive``), which tells a leap from a
  shuffle.

A skill passes when at least ``required_rate`` of its trials succeed (the issue: 90 of 100). The
measured quantities of every trial (falls included: a fallen trial's maximum up to its fall, its
displacement up to its last step) are summarized by their median and 10th percentile, next to the
reference's own values, measured by the same functions on the reference clip.

Time alignment (evals.rollout): log step t holds the state after action t, which tracks the
reference's frame t + 1 (the episode starts at frame 0).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from platform import go1
from evals.schema import checked_node
from evals.tracking import TrackingLog, pitch_up_rad
from platform.motion.clip import Clip, derive
from platform.motion.kinematics import feet_in_world
from platform.motion.rotations import gravity_in_body, yaw_of

SKILLS = ("kick", "jump")


@dataclasses.dataclass(frozen=True)
class SkillCriteria:
    """Success thresholds (conf/evaluate.yaml ``skills``; defaults: the issue's numbers)."""

    kick_pitch_deg: float = 35.0
    kick_foot_height_m: float = 0.45
    jump_forward_m: float = 0.40
    required_rate: float = 0.90  # a skill passes with at least this fraction of successful trials
    scenarios: Mapping[str, str] = dataclasses.field(default_factory=lambda: {"kick": "kick", "jump": "jump"})

    def __post_init__(self) -> None:
        for name in ("kick_pitch_deg", "kick_foot_height_m", "jump_forward_m"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"skills.{name} = {getattr(self, name)}: must be > 0")
        if not 0.0 < float(self.required_rate) <= 1.0:
            raise ValueError(f"skills.required_rate = {self.required_rate}: must lie in (0, 1]")
        unknown = sorted(set(self.scenarios) - set(SKILLS))
        if unknown:
            raise ValueError(f"skills.scenarios: unknown skill(s) {unknown}; allowed: {list(SKILLS)}")

    @classmethod
    def from_mapping(cls, node: Mapping[str, Any] | None) -> "SkillCriteria":
        """From a config node; an unknown key is an error naming it and the allowed keys."""
        node = checked_node(cls, node, "skills")
        if "scenarios" in node:
            node["scenarios"] = {**cls().scenarios, **dict(node["scenarios"] or {})}
        return cls(**node)


@dataclasses.dataclass
class SkillTrials:
    """Per-trial outcome of one skill: B trials (one episode each).

    success, fell: (B,) bool; measures: name -> (B,) (e.g. ``pitch_deg``, ``foot_height_m``,
    ``forward_m``); reference: the same names -> the reference clip's own value; detail: extra
    labels (e.g. ``foot``: the kicking foot's name); fall_s: (B,) seconds from the skill's first step
    to the step each trial fell on (``fall_time_s``), NaN for the trials that did not fall.
    """

    skill: str
    success: np.ndarray
    fell: np.ndarray
    measures: dict[str, np.ndarray]
    reference: dict[str, float]
    detail: dict[str, Any] = dataclasses.field(default_factory=dict)
    fall_s: np.ndarray | None = None

    @property
    def trials(self) -> int:
        return int(self.success.shape[0])


# --- per-step series -> per-trial measures ---------------------------------------------------------


def masked_max(values: np.ndarray, alive: np.ndarray) -> np.ndarray:
    """(B,) maximum of (B, T) ``values`` over the alive steps; NaN where no step is alive."""
    out = np.max(np.where(alive, values, -np.inf), axis=1)
    return np.where(np.isfinite(out), out, np.nan)


def last_alive_step(alive: np.ndarray) -> np.ndarray:
    """(B,) index of each row's last alive step (0 where none is)."""
    t = alive.shape[1]
    return np.where(alive.any(axis=1), t - 1 - np.argmax(alive[:, ::-1], axis=1), 0)


def kick_measures(pitch_rad: np.ndarray, foot_height: np.ndarray, alive: np.ndarray, foot: int) -> dict[str, np.ndarray]:
    """Per trial: the largest nose-up pitch (deg) and the kicking foot's largest height (m).

    Args:
        pitch_rad: (B, T) trunk pitch, nose up positive (rad).
        foot_height: (B, T, 4) feet's lowest points above the ground (m), FR FL RR RL.
        alive: (B, T) bool, the steps of each trial's episode.
        foot: index of the kicking foot (0..3).
    """
    return {
        "pitch_deg": np.degrees(masked_max(pitch_rad, alive)),
        "foot_height_m": masked_max(foot_height[..., foot], alive),
    }


def longest_flight_s(foot_contact: np.ndarray, alive: np.ndarray, dt: float) -> np.ndarray:
    """(B,) longest run (s) of alive steps on which no foot touches the ground.

    Args:
        foot_contact: (B, T, 4) bool; alive: (B, T) bool; dt: seconds per step.
    """
    airborne = alive & ~foot_contact.any(axis=-1)
    steps = np.arange(airborne.shape[1])
    last_grounded = np.maximum.accumulate(np.where(airborne, -1, steps), axis=1)  # (B, T)
    return (steps - last_grounded).max(axis=1, initial=0) * dt


def forward_series(trunk_pos: np.ndarray, trunk_quat: np.ndarray, alive: np.ndarray, takeoff_step: int) -> np.ndarray:
    """(B, T) forward displacement (m) of the trunk at every step from its take-off position, along
    the heading (yaw) at take-off (the take-off yaw frame's x axis); NaN after each episode's end.

    Args:
        trunk_pos: (B, T, 3) world position (m); trunk_quat: (B, T, 4) world orientation (w x y z).
        alive: (B, T) bool; takeoff_step: log step of the take-off (clamped to each episode's end).
    """
    b = np.arange(trunk_pos.shape[0])
    start = np.minimum(int(takeoff_step), last_alive_step(alive))
    yaw0 = yaw_of(trunk_quat[b, start])
    heading = np.stack([np.cos(yaw0), np.sin(yaw0)], axis=-1)  # (B, 2)
    forward = np.einsum("btk,bk->bt", trunk_pos[..., :2] - trunk_pos[b, start, None, :2], heading)
    return np.where(alive, forward, np.nan)


def jump_forward(trunk_pos: np.ndarray, trunk_quat: np.ndarray, alive: np.ndarray, takeoff_step: int) -> np.ndarray:
    """(B,) forward displacement (m) from take-off to the episode's last step (the landing stand's
    end), along the heading at take-off: ``forward_series`` at each episode's last step."""
    series = forward_series(trunk_pos, trunk_quat, alive, takeoff_step)
    return series[np.arange(series.shape[0]), last_alive_step(alive)]


def kick_success(measures: Mapping[str, np.ndarray], fell: np.ndarray, criteria: SkillCriteria) -> np.ndarray:
    """(B,) bool: no fall, pitch >= kick_pitch_deg and kicking foot >= kick_foot_height_m."""
    return (
        ~fell
        & (np.nan_to_num(measures["pitch_deg"], nan=-np.inf) >= criteria.kick_pitch_deg)
        & (np.nan_to_num(measures["foot_height_m"], nan=-np.inf) >= criteria.kick_foot_height_m)
    )


def jump_success(forward_m: np.ndarray, fell: np.ndarray, criteria: SkillCriteria) -> np.ndarray:
    """(B,) bool: no fall and forward displacement >= jump_forward_m."""
    return ~fell & (np.nan_to_num(forward_m, nan=-np.inf) >= criteria.jump_forward_m)


# --- the reference's own series ----------------------------------------------------------------------


@dataclasses.dataclass
class Series:
    """What the skill measures read, (B, T, ...) aligned with a TrackingLog's steps."""

    pitch_rad: np.ndarray  # (B, T)
    foot_height: np.ndarray  # (B, T, 4)
    trunk_pos: np.ndarray  # (B, T, 3)
    trunk_quat: np.ndarray  # (B, T, 4)
    foot_contact: np.ndarray  # (B, T, 4) bool
    alive: np.ndarray  # (B, T) bool
    fell: np.ndarray  # (B,) bool
    dt: float  # seconds per step

    @classmethod
    def of_log(cls, log: TrackingLog) -> "Series":
        """A rollout's series; a log without body pose (env without physics) is an error."""
        if np.isnan(log.trunk_pos[log.alive]).any() or np.isnan(log.foot_height[log.alive]).any():
            raise ValueError("skill metrics need the trunk pose and foot heights: run the rollout in an env with physics "
                             "(envs.factory.make_env), whose TrackingLog then records them")
        return cls(log.trunk_pitch, log.foot_height, log.trunk_pos, log.trunk_quat, log.foot_contact, log.alive,
                   log.fell, log.dt)

    @classmethod
    def of_reference(cls, reference: Clip) -> "Series":
        """The reference replayed exactly: step t = frame t + 1 (as a rollout from frame 0), no fall."""
        pos, quat = reference.base_pos[1:], reference.base_quat[1:]
        feet = feet_in_world(pos, quat, reference.joint_pos[1:])[..., 2] - go1.FOOT_RADIUS
        contact = derive(reference).foot_contact[1:]
        alive = np.ones((1, len(pos)), dtype=bool)
        return cls(pitch_up_rad(gravity_in_body(quat))[None], feet[None], pos[None], quat[None], contact[None], alive,
                   np.zeros(1, bool), 1.0 / reference.fps)


def kicking_foot(reference: Clip) -> int:
    """Index (FR FL RR RL) of the foot the reference lifts highest."""
    return int(np.argmax(np.max(Series.of_reference(reference).foot_height[0], axis=0)))


def skill_start_step(reference: Clip, skill: str) -> int:
    """Log step of the reference's first frame labelled ``skill`` (frame f: step f - 1); 0 without labels."""
    labels = (getattr(reference, "labels", None) or {}).get("label")
    if labels is None:
        return 0
    frames = np.flatnonzero(np.asarray(labels).astype(str) == skill)
    return max(int(frames[0]) - 1, 0) if frames.size else 0


def fall_time_s(alive: np.ndarray, fell: np.ndarray, start_step: int, dt: float) -> np.ndarray:
    """(B,) seconds from log step ``start_step`` (the skill's first) to the step each trial fell on
    (its last alive step; negative: before the skill began); NaN for the trials that did not fall."""
    steps = alive.shape[1]
    last = steps - 1 - np.argmax(alive[:, ::-1], axis=1)
    return np.where(fell, (last - start_step) * dt, np.nan)


# --- per skill ---------------------------------------------------------------------------------------


def kick_trials(series: Series, reference: Clip, criteria: SkillCriteria) -> SkillTrials:
    """The kick's per-trial outcome (``series``: the rollout's; ``reference``: the scenario clip)."""
    foot = kicking_foot(reference)
    measures = kick_measures(series.pitch_rad, series.foot_height, series.alive, foot)
    ref_series = Series.of_reference(reference)
    ref = kick_measures(ref_series.pitch_rad, ref_series.foot_height, ref_series.alive, foot)
    return SkillTrials("kick", kick_success(measures, series.fell, criteria), series.fell, measures,
                       {k: float(v[0]) for k, v in ref.items()}, {"foot": go1.LEGS[foot]},
                       fall_time_s(series.alive, series.fell, skill_start_step(reference, "kick"), series.dt))


def jump_trials(series: Series, reference: Clip, criteria: SkillCriteria) -> SkillTrials:
    """The jump's per-trial outcome (``series``: the rollout's; ``reference``: the scenario clip)."""
    takeoff = skill_start_step(reference, "jump")

    def measures(x: Series) -> dict[str, np.ndarray]:
        return {"forward_m": jump_forward(x.trunk_pos, x.trunk_quat, x.alive, takeoff),
                "flight_s": longest_flight_s(x.foot_contact, x.alive, x.dt)}

    got, ref = measures(series), measures(Series.of_reference(reference))
    return SkillTrials("jump", jump_success(got["forward_m"], series.fell, criteria), series.fell, got,
                       {k: float(v[0]) for k, v in ref.items()}, {"takeoff_step": takeoff},
                       fall_time_s(series.alive, series.fell, takeoff, series.dt))


TRIALS: dict[str, Callable[[Series, Clip, SkillCriteria], SkillTrials]] = {"kick": kick_trials, "jump": jump_trials}


def skill_trials(skill: str, log: TrackingLog, reference: Clip, criteria: SkillCriteria) -> SkillTrials:
    """Per-trial outcome of ``skill`` ("kick" or "jump") from a rollout of its scenario."""
    if skill not in TRIALS:
        raise ValueError(f"skill {skill!r} has no success criterion; known: {sorted(TRIALS)}")
    return TRIALS[skill](Series.of_log(log), reference, criteria)


def summarize(trials: SkillTrials, criteria: SkillCriteria) -> dict[str, Any]:
    """Flat figures ``<skill>_<name>``: success (count), trials, success_rate, fall_rate, pass
    (success_rate >= required_rate), fall_after_s (the median time into the skill the fallen trials fell, s after
    its first step; NaN without falls), and per measure ``<m>_median``, ``<m>_p10``, ``ref_<m>``."""
    s, n = trials.skill, trials.trials
    out: dict[str, Any] = {
        f"{s}_success": int(trials.success.sum()),
        f"{s}_trials": n,
        f"{s}_success_rate": float(trials.success.mean()) if n else float("nan"),
        f"{s}_fall_rate": float(trials.fell.mean()) if n else float("nan"),
        f"{s}_pass": bool(n and trials.success.mean() >= criteria.required_rate),
    }
    falls = trials.fall_s[np.isfinite(trials.fall_s)] if trials.fall_s is not None else np.zeros(0)
    out[f"{s}_fall_after_s"] = float(np.median(falls)) if falls.size else float("nan")
    for name, values in trials.measures.items():
        finite = values[np.isfinite(values)]
        out[f"{s}_{name}_median"] = float(np.median(finite)) if finite.size else float("nan")
        out[f"{s}_{name}_p10"] = float(np.percentile(finite, 10)) if finite.size else float("nan")
        out[f"{s}_ref_{name}"] = trials.reference[name]
    out.update({f"{s}_{k}": v for k, v in trials.detail.items()})
    return out


def thresholds(criteria: SkillCriteria) -> dict[str, float]:
    """The criteria as report fields."""
    return {
        "kick_pitch_deg_min": criteria.kick_pitch_deg,
        "kick_foot_height_m_min": criteria.kick_foot_height_m,
        "jump_forward_m_min": criteria.jump_forward_m,
        "required_rate": criteria.required_rate,
    }


def render_trials(log: TrackingLog, trials: SkillTrials, reference: Any, stem: Path, progress: bool = True,
                  fail_first: bool = False, width: int = 640, height: int = 480) -> list[Path]:
    """MP4s of a skill's trials: on the left the episode's recorded trunk pose and joint positions, on the right
    the reference frame it tracked at each step (``log.clip_time``), both on the nominal model (the trial's
    randomized masses and sizes are not drawn), ``width`` x ``height`` each: ``<stem>_trial<k>_<success|fail>.mp4``.
    The first successful and the first failed trial, where there is one; ``fail_first``: one video only, of the
    first failed trial, else of trial 0."""
    from platform.motion.render import render_poses  # noqa: PLC0415 (MuJoCo's renderer: only when asked)

    firsts = {outcome: np.flatnonzero(picked)[:1] for outcome, picked in (("success", trials.success), ("fail", ~trials.success))}
    chosen = [(o, int(k[0])) for o, k in firsts.items() if k.size]
    if fail_first:
        chosen = [("fail", int(firsts["fail"][0]))] if firsts["fail"].size else [("success", 0)]
    paths = []
    for outcome, k in chosen:
        alive = log.alive[k]
        frame = np.clip(log.clip_time[k, alive], 0, reference.num_frames - 1)
        paths.append(render_poses(log.trunk_pos[k, alive], log.trunk_quat[k, alive], log.joint_pos[k, alive],
                                  1.0 / log.dt, stem.with_name(f"{stem.name}_trial{k}_{outcome}.mp4"),
                                  width=width, height=height, label=f"{stem.name} trial {k} ({outcome})",
                                  progress=progress, beside=(reference.base_pos[frame], reference.base_quat[frame],
                                                             reference.joint_pos[frame])))
    return paths
