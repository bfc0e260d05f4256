"""Retargeting dog motion capture to the Go1 (the paper's section 3.2).

Steps, per capture (all batched over frames):
1. keypoints in the project frame (platform/motion/mocap.py), lightly smoothed and resampled
   to 100 Hz with a cubic spline;
2. ground: each toe's contact level is a low percentile of its height (robust to capture noise,
   and to toe markers that sit at different heights above the floor); heights are measured
   from it;
3. scale animal -> robot by ``scale`` (Go1 hip height over the dog's);
4. trunk position and orientation: least-squares rigid fit (Kabsch) of the Go1's four hip
   positions (HIP_OFFSETS) to the four scaled shoulder/hip keypoints;
5. feet from the toes: horizontal position = scaled toe moved, in the trunk's yaw frame, from
   the dog's nominal foot placement to the Go1's (under the thigh joint); then foot-height
   thresholding: a toe lower than ``foot_height_threshold_m`` and slower than
   ``stance_speed_mps`` is in stance, its height set to 0 and its position held; off stance
   the height rises smoothly (C1) back to the captured one (:func:`threshold_foot`); the foot
   centre is a foot radius higher;
6. joint angles by analytic IK per foot (platform/motion/kinematics.py), within the joint
   limits, unreachable targets clamped and counted, no foot below the ground
   (:func:`feet_ik_above_ground`).
The clip starts at the origin heading +x. Before any of it the keypoints are checked
(:func:`platform.motion.mocap.check_keypoints`: finite, within reach of the origin, no jumps a dog
cannot make); after it the clip's figures are held to the config's bars (:func:`retarget_failures`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.ndimage import distance_transform_edt, gaussian_filter1d

from platform import go1
from platform.motion.clip import CONTACT_HEIGHT, Clip
from platform.motion.config_files import read_yaml_mapping
from platform.motion.kinematics import IKResult, feet_ik, feet_in_world, feet_world_to_trunk
from platform.motion.mocap import AXES, Keypoints, check_keypoints, load_keypoints
from platform.motion.rotations import matrix_to_quat, quat_to_matrix, yaw_of
from platform.paths import CONFIG_DIR

CONFIG_FILE = CONFIG_DIR / "motion" / "retarget.yaml"
T = TypeVar("T")


def config_from_mapping(cls: type[T], mapping: Mapping[str, Any] | None, section: str) -> T:
    """Build the frozen dataclass ``cls`` from ``mapping``; unknown keys are an error naming them."""
    mapping = dict(mapping or {})
    allowed = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(mapping) - allowed)
    if unknown:
        raise ValueError(f"{section}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(allowed))}")
    kinds = {"float": float, "int": int, "str": str}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        kind = kinds.get(str(f.type))
        if kind is not None and f.name in mapping:
            try:
                mapping[f.name] = kind(mapping[f.name])
            except (TypeError, ValueError):
                raise ValueError(f"{section}.{f.name}: expected a {f.type}, got {mapping[f.name]!r}") from None
    return cls(**mapping)


def load_section(section: str, path: str | Path | None = None) -> dict[str, Any]:
    """The ``section`` of a YAML config file (default conf/motion/retarget.yaml) as a plain dict."""
    path = Path(path) if path is not None else CONFIG_FILE
    cfg = read_yaml_mapping(path, "config", ValueError)
    if not isinstance(cfg.get(section), dict):
        raise ValueError(f"config {path}: has no '{section}' section (a mapping of its keys); sections: {', '.join(map(str, cfg)) or 'none'}")
    return dict(cfg[section])


class SectionConfig:
    """Mixin of a frozen config dataclass read from one section of conf/motion/retarget.yaml."""

    SECTION: ClassVar[str]

    @classmethod
    def from_mapping(cls: type[T], mapping: Mapping[str, Any] | None) -> T:
        return config_from_mapping(cls, mapping, cls.SECTION)  # type: ignore[attr-defined]

    @classmethod
    def load(cls: type[T], path: str | Path | None = None) -> T:
        return cls.from_mapping(load_section(cls.SECTION, path))  # type: ignore[attr-defined]


@dataclasses.dataclass(frozen=True)
class RetargetConfig(SectionConfig):
    """Retargeting parameters (conf/motion/retarget.yaml, section ``retarget``)."""

    SECTION: ClassVar[str] = "retarget"

    axes: str = "unity_left_handed"
    capture_fps: float = 60.0
    fps: float = 100.0
    shoulder_ids: tuple[int, ...] = (6, 11, 16, 20)
    toe_ids: tuple[int, ...] = (10, 15, 19, 23)
    scale: float = 0.8
    animal_shoulder_hip_length_m: float = 0.43
    animal_shoulder_width_m: float = 0.085
    smoothing_sigma_s: float = 0.01
    ground_percentile: float = 15.0
    foot_height_threshold_m: float = 0.02
    stance_speed_mps: float = 0.4
    min_phase_s: float = 0.03
    foot_rise_s: float = 0.05
    foot_free_band_m: float = 0.02
    swing_clearance_m: float = 0.03
    stance_hold_radius_m: float = 0.12
    max_abs_coordinate_m: float = 100.0
    max_keypoint_speed_mps: float = 30.0
    max_foot_rmse_m: float = 0.01
    max_unreachable_fraction: float = 0.02
    max_joint_limit_violation_rad: float = 0.0
    min_foot_height_m: float = -0.001

    def __post_init__(self) -> None:
        if self.axes not in AXES:
            raise ValueError(f"retarget.axes: {self.axes!r} is not known; allowed: {', '.join(AXES)}")
        object.__setattr__(self, "shoulder_ids", tuple(int(i) for i in self.shoulder_ids))
        object.__setattr__(self, "toe_ids", tuple(int(i) for i in self.toe_ids))
        for key in ("shoulder_ids", "toe_ids"):
            ids = getattr(self, key)
            if len(ids) != go1.NUM_LEGS or not all(0 <= i < 27 for i in ids):
                raise ValueError(f"retarget.{key}: needs 4 joint ids in 0..26 (leg order FR FL RR RL), got {ids}")
        positive = ("scale", "fps", "capture_fps", "stance_speed_mps", "foot_rise_s", "foot_free_band_m",
                    "stance_hold_radius_m", "max_abs_coordinate_m", "max_keypoint_speed_mps")
        for key in positive:
            if not getattr(self, key) > 0:
                raise ValueError(f"retarget.{key}: must be > 0, got {getattr(self, key)}")
        if not 0.0 <= self.ground_percentile <= 50.0:
            raise ValueError(f"retarget.ground_percentile: must be in [0, 50], got {self.ground_percentile}")


@dataclasses.dataclass(frozen=True)
class RetargetResult:
    """A retargeted clip and what it was fitted to, all at the clip's fps (T frames)."""

    clip: Clip
    foot_targets: np.ndarray  # (T, 4, 3) world, scaled and thresholded foot-centre targets
    reachable: np.ndarray  # (T, 4) bool: the IK met the target
    metrics: dict[str, float | int]


def smoothstep(u: np.ndarray) -> np.ndarray:
    """3u^2 - 2u^3 on [0, 1] (clipped): rises from 0 to 1 with zero slope at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _drop_short_runs(mask: np.ndarray, min_len: int) -> np.ndarray:
    """(T,) bool with runs of True, then of False, shorter than min_len flipped."""
    out = mask.copy()
    for value in (True, False):
        padded = np.concatenate([[not value], out == value, [not value]]).astype(int)
        edges = np.flatnonzero(np.diff(padded))
        for a, b in zip(edges[0::2], edges[1::2]):
            if b - a < min_len and 0 < a and b < len(out):  # keep runs that touch the clip ends
                out[a:b] = not value
    return out


def stance_mask(height: np.ndarray, speed: np.ndarray, threshold: float, stance_speed: float, min_len: int) -> np.ndarray:
    """(T,) bool: the foot is in stance where it is lower than ``threshold`` m and slower than
    ``stance_speed`` m/s horizontally; phases shorter than min_len frames are merged away."""
    return _drop_short_runs((height < threshold) & (speed < stance_speed), min_len)


def threshold_foot(
    height: np.ndarray, xy: np.ndarray, stance: np.ndarray, rise_frames: float, free_band: float, clearance: float,
    hold_radius: float = np.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """Foot-height thresholding (Kang et al. 2021) with the stance foot held still, one foot.

    height: (T,) captured height above ground (m); xy: (T, 2) horizontal position (m); stance:
    (T,) bool (:func:`stance_mask`). In stance the height is 0 and xy is the stance phase's median,
    as long as that lies within ``hold_radius`` m of the captured xy; a captured foot that slides
    farther (a dog turning on the spot drags its feet round) pulls the held point along at that
    distance, so the target stays within the leg's reach of the trunk above it.
    Off stance the height rises back to the captured one, h' = w max(h, clearance) with
    w = smoothstep(d / rise_frames), d = frames to the nearest stance frame (C1 in time; a
    swinging foot is at least ``clearance`` m up once the rise is over); the foot leaves its
    held position only once it is off the ground: xy' = lock + g (xy - lock),
    g = smoothstep((h' - CONTACT_HEIGHT) / free_band), so a foot that counts as in contact
    (h' < CONTACT_HEIGHT, clip.py) never slides. Returns (h' (T,), xy' (T, 2)).
    """
    if not stance.any():
        return np.maximum(height, 0.0), xy.copy()
    dist, (nearest,) = distance_transform_edt(~stance, return_indices=True)
    lock = xy.copy()
    padded = np.concatenate([[0], stance.astype(int), [0]])
    edges = np.flatnonzero(np.diff(padded))
    for a, b in zip(edges[0::2], edges[1::2]):  # per stance phase, a few per second
        lock[a:b] = np.median(xy[a:b], axis=0)
    lock = lock[nearest]
    pull = lock - xy
    lock = xy + pull * np.minimum(1.0, hold_radius / np.maximum(np.linalg.norm(pull, axis=-1), 1e-12))[:, None]
    h = smoothstep(dist / rise_frames) * np.maximum(height, clearance)
    g = smoothstep((h - CONTACT_HEIGHT) / free_band)
    return h, lock + g[:, None] * (xy - lock)


def kabsch(template: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid fit: R (T, 3, 3), t (T, 3) minimizing sum_k |R template_k + t - points_k|^2.

    template: (K, 3) in the body frame; points: (T, K, 3) observed. Proper rotations only (det +1).
    """
    c_p = template.mean(axis=0)
    c_q = points.mean(axis=1)
    cov = np.einsum("ki,tkj->tij", template - c_p, points - c_q[:, None, :])
    u, _, vt = np.linalg.svd(cov)
    d = np.sign(np.linalg.det(np.einsum("tji,tkj->tik", vt, u)))
    fix = np.ones((len(points), 3))
    fix[:, 2] = d
    rot = np.einsum("tji,tj,tkj->tik", vt, fix, u)
    return rot, c_q - np.einsum("tij,j->ti", rot, c_p)


def _resample(positions: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    """Cubic-spline resampling of (T, ...) along time."""
    t_src = np.arange(len(positions)) / fps_in
    n = int(np.floor(t_src[-1] * fps_out + 1e-9)) + 1
    return CubicSpline(t_src, positions, axis=0)(np.arange(n) / fps_out)


def _heading_frame(rot: np.ndarray) -> np.ndarray:
    """(T, 2, 2) yaw-only rotations of trunk orientations (T, 3, 3)."""
    yaw = np.arctan2(rot[:, 1, 0], rot[:, 0, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def foot_offsets(cfg: RetargetConfig) -> np.ndarray:
    """(4, 2) shift, in the yaw frame, from the dog's scaled nominal foot placement to the Go1's.

    The dog's toes fall roughly under its shoulder/hip keypoints, at (+-L/2, +-W/2) times the scale;
    the Go1's nominal foot is under its thigh joint, HIP_OFFSETS + (0, ABDUCTION_OFFSETS).
    """
    sign_x = np.sign(go1.HIP_OFFSETS[:, 0])
    sign_y = np.sign(go1.ABDUCTION_OFFSETS)
    animal = cfg.scale * np.stack(
        [sign_x * cfg.animal_shoulder_hip_length_m / 2, sign_y * cfg.animal_shoulder_width_m / 2], -1
    )
    robot = go1.HIP_OFFSETS[:, :2] + np.stack([np.zeros(4), go1.ABDUCTION_OFFSETS], -1)
    return robot - animal


def _prepare(keypoints: Keypoints, cfg: RetargetConfig) -> np.ndarray:
    """Smoothed, 100 Hz, scaled keypoints (T, 27, 3), ground at z = 0 per toe (see module doc).

    The toe heights are measured from each toe's own contact level, the other points from their
    mean; the result starts with the trunk at the origin heading +x.
    """
    pos = keypoints.positions.astype(float)
    if cfg.smoothing_sigma_s > 0:
        pos = gaussian_filter1d(pos, cfg.smoothing_sigma_s * keypoints.fps, axis=0, mode="nearest")
    pos = _resample(pos, keypoints.fps, cfg.fps)
    toes = list(cfg.toe_ids)
    ground = np.percentile(pos[:, toes, 2], cfg.ground_percentile, axis=0)  # (4,)
    pos[..., 2] -= ground.mean()
    pos[:, toes, 2] -= (ground - ground.mean())[None, :]
    pos = pos * cfg.scale
    rot0, t0 = kabsch(go1.HIP_OFFSETS, pos[:1, list(cfg.shoulder_ids)])
    heading0 = _heading_frame(rot0)[0]
    pos[..., :2] = np.einsum("ji,tkj->tki", heading0, pos[..., :2] - t0[0, :2])
    return pos


def foot_targets(toes: np.ndarray, rot: np.ndarray, cfg: RetargetConfig) -> np.ndarray:
    """World foot-centre targets (T, 4, 3) from scaled toes (T, 4, 3) and trunk rotations (T, 3, 3).

    The toes move from the dog's nominal placement to the Go1's (:func:`foot_offsets`, in the
    trunk's yaw frame), then each foot is thresholded with its stance held (:func:`threshold_foot`).
    """
    xy = toes[..., :2] + np.einsum("tij,kj->tki", _heading_frame(rot), foot_offsets(cfg))
    speed = np.linalg.norm(np.gradient(xy, axis=0), axis=-1) * cfg.fps  # (T, 4) m/s
    out = np.empty_like(toes)
    for leg in range(go1.NUM_LEGS):
        stance = stance_mask(
            toes[:, leg, 2], speed[:, leg], cfg.foot_height_threshold_m, cfg.stance_speed_mps,
            max(1, int(round(cfg.min_phase_s * cfg.fps))),
        )
        height, out[:, leg, :2] = threshold_foot(
            toes[:, leg, 2], xy[:, leg], stance, cfg.foot_rise_s * cfg.fps, cfg.foot_free_band_m, cfg.swing_clearance_m,
            cfg.stance_hold_radius_m,
        )
        out[:, leg, 2] = height + go1.FOOT_RADIUS
    return out


#: Lifts of a target whose clamped foot lies below the ground (:func:`feet_ik_above_ground`), by the secant
#: method on the foot's height over the lift; 3 to 5 suffice on the spinning captures of
#: tests/test_fuzz_motion.py.
GROUND_LIFTS = 20
#: Depth below the ground (m) that counts as on it: float round-off of the kinematics.
GROUND_TOLERANCE_M = 1e-9
#: Smallest rate at which a clamped foot rises with its target (m/m): caps one lift at 4 times the depth.
MIN_LIFT_SLOPE = 0.25


def feet_ik_above_ground(base_pos: np.ndarray, base_quat: np.ndarray, targets: np.ndarray) -> IKResult:
    """Joints (T, 12) for world foot-centre targets (T, 4, 3) of a trunk (base_pos (T, 3), base_quat (T, 4)),
    with no foot sphere below the ground (z = 0) where a small lift of its target avoids it.

    A target out of reach is clamped by the IK (kinematics.leg_ik), and a clamped foot can land below
    the ground: a clamped abduction keeps the foot's distance from the hip's axis and turns it down, a
    clamped thigh swings it down in the sagittal plane. Such a target is raised until its foot is on
    the ground: by the depth divided by the rate at which the foot rose with the last lift (secant
    method; 1 at first: a reachable foot follows its target), up to GROUND_LIFTS times. A lift that
    puts the foot above its hip is refused and the next one is half as high: the IK took its other
    branch there (the leg swung up over the hip), a jump no clip may make. What depth remains is left
    to the retarget bar. ``reachable`` (T, 4) and ``error`` (T, 4) (m) refer to the targets as given.
    """
    ik = feet_ik(feet_world_to_trunk(base_pos, base_quat, targets))
    joints = ik.joints.reshape(-1, go1.NUM_LEGS, 3).copy()
    feet = feet_in_world(base_pos, base_quat, ik.joints)
    lift, slope = np.zeros(feet.shape[:2]), np.ones(feet.shape[:2])  # (T, 4): m added to the target; m/m
    active = feet[..., 2] - go1.FOOT_RADIUS < -GROUND_TOLERANCE_M
    hip_z = np.einsum("tj,kj->tk", quat_to_matrix(base_quat)[:, 2], go1.HIP_OFFSETS) + base_pos[:, 2:3]  # (T, 4) m
    for _ in range(GROUND_LIFTS):
        if not active.any():
            break
        rows = np.flatnonzero(active.any(axis=-1))
        step = np.where(active[rows], (go1.FOOT_RADIUS - feet[rows, :, 2]) / slope[rows], 0.0)  # (n, 4) m
        lifted = targets[rows].copy()
        lifted[..., 2] += lift[rows] + step
        trial = feet_ik(feet_world_to_trunk(base_pos[rows], base_quat[rows], lifted)).joints
        trial_feet = feet_in_world(base_pos[rows], base_quat[rows], trial)
        ok = active[rows] & (trial_feet[..., 2] < hip_z[rows])
        rate = (trial_feet[..., 2] - feet[rows, :, 2]) / np.where(ok, step, 1.0)
        kept_joints, kept_feet = joints[rows], feet[rows]
        kept_joints[ok], kept_feet[ok] = trial.reshape(-1, go1.NUM_LEGS, 3)[ok], trial_feet[ok]
        joints[rows], feet[rows] = kept_joints, kept_feet
        lift[rows] += np.where(ok, step, 0.0)
        slope[rows] = np.where(ok, np.clip(rate, MIN_LIFT_SLOPE, 1.0), 2.0 * slope[rows])
        active[rows] &= feet[rows, :, 2] - go1.FOOT_RADIUS < -GROUND_TOLERANCE_M
    error = np.linalg.norm(feet - targets, axis=-1)
    return IKResult(joints.reshape(-1, go1.NUM_JOINTS), ik.reachable, error)


def retarget(keypoints: Keypoints, cfg: RetargetConfig | None = None, name: str | None = None) -> RetargetResult:
    """Retarget captured keypoints (T0, 27, 3) at keypoints.fps to a Go1 clip at cfg.fps.

    Keypoints that are non-finite, absurdly far or jumping raise MocapError naming the frame and the
    keypoint (:func:`platform.motion.mocap.check_keypoints`), before any fitting."""
    cfg = cfg or RetargetConfig()
    roles = {k: f"shoulder/hip {leg}" for k, leg in zip(cfg.shoulder_ids, go1.LEGS)}
    roles |= {k: f"toe {leg}" for k, leg in zip(cfg.toe_ids, go1.LEGS)}
    check_keypoints(keypoints, cfg.max_abs_coordinate_m, cfg.max_keypoint_speed_mps, roles)
    pos = _prepare(keypoints, cfg)
    rot, base_pos = kabsch(go1.HIP_OFFSETS, pos[:, list(cfg.shoulder_ids)])
    base_quat = matrix_to_quat(rot)
    targets = foot_targets(pos[:, list(cfg.toe_ids)], rot, cfg)
    ik = feet_ik_above_ground(base_pos, base_quat, targets)
    clip = Clip(
        name=name or keypoints.name,
        source="mocap",
        fps=cfg.fps,
        loop=False,
        base_pos=base_pos,
        base_quat=base_quat,
        joint_pos=ik.joints,
    )
    return RetargetResult(clip, targets, ik.reachable, retarget_metrics(clip, targets, ik.reachable))


def retarget_metrics(clip: Clip, targets: np.ndarray, reachable: np.ndarray) -> dict[str, float | int]:
    """foot_rmse_m, unreachable_fraction, max_joint_limit_violation_rad, min_foot_height_m, frames.

    Lengths and angles are rounded to 1e-9 (m, rad): float round-off (1e-16) is not a miss.
    """
    feet = feet_in_world(clip.base_pos, clip.base_quat, clip.joint_pos)
    violation = np.maximum(go1.JOINT_LOWER - clip.joint_pos, clip.joint_pos - go1.JOINT_UPPER)
    return {
        "foot_rmse_m": round(float(np.sqrt(np.mean(np.sum((feet - targets) ** 2, axis=-1)))), 9),
        "unreachable_fraction": float(np.mean(~reachable.all(axis=-1))),
        "max_joint_limit_violation_rad": round(float(max(violation.max(), 0.0)), 9),
        "min_foot_height_m": round(float((feet[..., 2] - go1.FOOT_RADIUS).min()), 9) + 0.0,
        "frames": int(clip.num_frames),
        "duration_s": float(clip.duration),
        "mean_yaw_rate_radps": float(np.mean(np.gradient(np.unwrap(yaw_of(clip.base_quat)))) * clip.fps),
    }


#: metric -> (config bar, the bar's sense: the metric must be at most / at least the bar)
BARS: dict[str, tuple[str, str]] = {
    "foot_rmse_m": ("max_foot_rmse_m", "at most"),
    "unreachable_fraction": ("max_unreachable_fraction", "at most"),
    "max_joint_limit_violation_rad": ("max_joint_limit_violation_rad", "at most"),
    "min_foot_height_m": ("min_foot_height_m", "at least"),
}


def retarget_failures(metrics: Mapping[str, float | int], cfg: RetargetConfig) -> list[str]:
    """The retarget figures that miss their bar in ``cfg`` (a non-finite figure misses every bar), each as
    'name value (allowed: at most/at least bar)'; empty when the clip meets them all."""
    failures = []
    for name, (key, sense) in BARS.items():
        value, bar = float(metrics[name]), float(getattr(cfg, key))
        ok = value <= bar if sense == "at most" else value >= bar
        if not (ok and np.isfinite(value)):
            failures.append(f"{name} {value:.6g} (allowed: {sense} {bar:g})")
    return failures


def retarget_file(path: str | Path, cfg: RetargetConfig | None = None) -> RetargetResult:
    """Load a ``*_joint_pos.txt`` capture and retarget it."""
    cfg = cfg or RetargetConfig()
    keypoints = load_keypoints(path, axes=cfg.axes, fps=cfg.capture_fps)
    return retarget(dataclasses.replace(keypoints, name=str(path)), cfg, name=keypoints.name)
