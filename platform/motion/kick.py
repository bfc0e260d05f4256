"""The high-kick sketch (paper, sections 3.3 and 5.3): kinematics only, no dynamics.

From stand, the trunk pitches nose up to ``pitch_deg`` (40 deg) while one foreleg (FR or FL)
reaches its foot to ``foot_height_m`` (0.50 m, sphere bottom above the ground), holds, and
returns to stand. Built from smooth trunk and foot trajectories (a quintic smoothstep w(t) on
the way up, 1 during the hold, back down symmetrically) and the analytic leg IK:

    pitch(t) = -pitch_deg * w(t)                 (nose up is negative pitch about +y)
    trunk(t) = stand + w(t) * (-trunk_back_m, 0, trunk_height_m - stand height)
    kick foot z(t) = (1 - w) * r + w * (foot_height_m + r)        (r = foot radius)
    kick foot xy(t) = stand foothold -> (hip_x(top) + foot_forward_m, foothold y), weighted by
                      smoothstep((w - 0.05) / 0.95): the foot lifts before it moves forward

The other three feet stay on their stand footholds (zero slip). The clip starts and ends at the
stand pose of the gait generator, so the state machine can enter and leave it from "stand".
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from platform import go1
from platform.motion.clip import Clip
from platform.motion.gaits import GaitSettings, joints_by_ik, nominal_feet, smoothstep
from platform.motion.kinematics import feet_in_world
from platform.motion.retarget import config_from_mapping
from platform.motion.rotations import quat_from_euler, quat_to_euler

KICK_LEGS = ("FR", "FL")
LIFT_FIRST = 0.05  # share of the rise (in w) in which the kicking foot only lifts


class KickConfigError(ValueError):
    """A kick configuration value that cannot work: the message names the key."""


@dataclasses.dataclass(frozen=True)
class KickConfig:
    leg: str = "FR"
    pitch_deg: float = 40.0
    foot_height_m: float = 0.50  # sphere bottom above the ground at the top
    foot_forward_m: float = 0.15  # kicking foot ahead of its hip (world x) at the top
    trunk_height_m: float = 0.26  # trunk height at the top
    trunk_back_m: float = 0.03  # trunk moves back over the hind legs by this much
    stand_s: float = 0.5  # still stand before and after
    rise_s: float = 1.0
    hold_s: float = 0.5
    return_s: float = 1.0

    @staticmethod
    def from_mapping(cfg: Mapping[str, Any]) -> "KickConfig":
        """From the `kick` config section; an unknown key or leg is an error naming it."""
        kc = config_from_mapping(KickConfig, plain_mapping(cfg), "kick")
        if kc.leg not in KICK_LEGS:
            raise KickConfigError(f"motion config: 'kick.leg' is {kc.leg!r}; allowed: {', '.join(KICK_LEGS)}")
        return kc


def plain_mapping(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """A config section as a plain dict (OmegaConf containers resolved, lists as tuples)."""
    from omegaconf import DictConfig, OmegaConf

    items = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    return {str(k): tuple(v) if isinstance(v, list) else v for k, v in items.items()}  # type: ignore[union-attr]


def kick_weight(cfg: KickConfig, fps: float) -> np.ndarray:
    """w(t) (T,): 0 in stand, quintic up to 1, held, quintic back to 0."""
    n = lambda s: int(round(s * fps))  # noqa: E731
    up = smoothstep(np.arange(n(cfg.rise_s) + 1) / n(cfg.rise_s))
    down = smoothstep(1.0 - np.arange(1, n(cfg.return_s) + 1) / n(cfg.return_s))
    still = np.zeros(n(cfg.stand_s))
    return np.concatenate([still, up, np.ones(n(cfg.hold_s)), down, still])


def sketch_kick(cfg: Mapping[str, Any], settings: GaitSettings) -> Clip:
    """The kick clip (source "sketch", skill "kick") at settings.fps, from and to the stand pose."""
    kc = KickConfig.from_mapping(cfg)
    w = kick_weight(kc, settings.fps)
    stand_h = settings.states["stand"].trunk_height_m
    pitch = -np.radians(kc.pitch_deg) * w
    base_pos = np.stack([-kc.trunk_back_m * w, np.zeros_like(w), stand_h + (kc.trunk_height_m - stand_h) * w], axis=-1)
    base_quat = quat_from_euler(np.zeros_like(w), pitch, np.zeros_like(w))
    feet = np.zeros((len(w), 4, 3))
    feet[..., :2] = nominal_feet(settings)
    feet[..., 2] = go1.FOOT_RADIUS
    leg = go1.LEGS.index(kc.leg)
    top = int(np.argmax(w))
    hip_top = base_pos[top] + _rotate_pitch(go1.HIP_OFFSETS[leg], pitch[top])
    target = np.array([hip_top[0] + kc.foot_forward_m, feet[0, leg, 1], kc.foot_height_m + go1.FOOT_RADIUS])
    # the foot first rises, then also moves forward: no horizontal motion within 1 cm of the ground
    w_xy = smoothstep((w - LIFT_FIRST) / (1.0 - LIFT_FIRST))
    feet[:, leg, :2] = (1.0 - w_xy)[:, None] * feet[0, leg, :2] + w_xy[:, None] * target[:2]
    feet[:, leg, 2] = (1.0 - w) * feet[0, leg, 2] + w * target[2]
    hint = "adjust kick.trunk_height_m, kick.trunk_back_m or kick.foot_forward_m"
    joints = joints_by_ik(base_pos, base_quat, feet, "kick", hint, KickConfigError)
    return Clip("kick", "sketch", settings.fps, False, base_pos, base_quat, joints, skill="kick").validate("kick")


def _rotate_pitch(v: np.ndarray, pitch: float) -> np.ndarray:
    c, s = np.cos(pitch), np.sin(pitch)
    return np.array([c * v[0] + s * v[2], v[1], -s * v[0] + c * v[2]])


def kick_metrics(clip: Clip, leg: str = "FR") -> dict[str, float]:
    """max_pitch_deg (nose up positive) and the kicking foot's max height (sphere bottom, m)."""
    pitch_up = -np.degrees(quat_to_euler(clip.base_quat)[:, 1])
    feet = feet_in_world(clip.base_pos, clip.base_quat, clip.joint_pos)
    return {
        "max_pitch_deg": float(pitch_up.max()),
        "kick_foot_max_height_m": float((feet[:, go1.LEGS.index(leg), 2] - go1.FOOT_RADIUS).max()),
        "duration_s": float(clip.duration),
    }
