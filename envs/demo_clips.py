"""Small procedurally made reference clips (platform.motion.clip format), for tests and the bench.

Until the motion library exists these give the environment something real to track:

- :func:`stand`: the nominal pose, still, looping.
- :func:`trot`: a forward trot (diagonal pairs FR+RL / FL+RR alternate, duty factor 0.5); the
  stance feet stay fixed on the ground in the world (the trunk moves over them at ``speed``),
  the swing feet lift by ``step_height``; joint angles come from the analytic leg IK, so the
  feet in a clip and in the derived foot positions agree. Looping (a whole number of periods).
- :func:`crouch`: a non-looping dip of the trunk and back, to exercise the end-of-clip rule.

All clips are at 100 Hz (the policy rate) with the feet's sphere bottoms on the ground (z = 0).
"""

from __future__ import annotations

import numpy as np

from platform import go1
from platform.motion.clip import Clip
from platform.motion.kinematics import feet_ik, feet_in_trunk

FPS = 100.0
_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def nominal_feet() -> np.ndarray:
    """Foot-centre positions (4, 3) in the trunk frame at the nominal standing pose (m)."""
    return feet_in_trunk(go1.STAND_JOINTS)


def stand_height() -> float:
    """Trunk height (m) that puts the nominal pose's foot spheres on the ground (about 0.30 m)."""
    return float(go1.FOOT_RADIUS - nominal_feet()[:, 2].mean())


def _still_base(num_frames: int, height: float) -> tuple[np.ndarray, np.ndarray]:
    base_pos = np.tile([0.0, 0.0, height], (num_frames, 1))
    return base_pos, np.tile(_IDENTITY, (num_frames, 1))


def stand(seconds: float = 2.0) -> Clip:
    """The nominal standing pose held still; looping."""
    n = int(round(seconds * FPS))
    base_pos, base_quat = _still_base(n, stand_height())
    joints = np.tile(go1.STAND_JOINTS, (n, 1))
    return Clip("stand", "synthetic", FPS, True, base_pos, base_quat, joints).validate("demo_clips.stand")


def _trot_feet(phase: np.ndarray, stride: float, step_height: float) -> np.ndarray:
    """Foot-centre offsets (T, 4, 3) from the nominal feet, trunk frame, at gait phase (T,) in [0, 1).

    Pair A (FR, RL) is in stance for phase < 0.5, pair B (FL, RR) for phase >= 0.5. In stance a foot
    slides backward relative to the trunk from +stride/2 to -stride/2; in swing it returns forward
    on a cosine ease and lifts by step_height * sin(pi s).
    """
    offsets = np.zeros(phase.shape + (4, 3))
    for leg, shift in zip(range(4), (0.0, 0.5, 0.5, 0.0)):
        p = np.mod(phase + shift, 1.0)
        stance = p < 0.5
        s_stance = p / 0.5
        s_swing = (p - 0.5) / 0.5
        ease = 0.5 * (1.0 - np.cos(np.pi * s_swing))
        offsets[:, leg, 0] = np.where(stance, stride * (0.5 - s_stance), stride * (ease - 0.5))
        offsets[:, leg, 2] = np.where(stance, 0.0, step_height * np.sin(np.pi * s_swing))
    return offsets


def trot(speed: float = 0.4, seconds: float = 2.0, period: float = 0.5, step_height: float = 0.06) -> Clip:
    """A forward trot at ``speed`` m/s, gait ``period`` s; looping over whole periods."""
    periods = max(1, int(round(seconds / period)))
    n = int(round(periods * period * FPS))
    t = np.arange(n) / FPS
    phase = np.mod(t / period, 1.0)
    stride = speed * period / 2.0  # the trunk travels this far during one stance phase
    feet = nominal_feet()[None] + _trot_feet(phase, stride, step_height)
    ik = feet_ik(feet)
    if not np.all(ik.reachable):
        raise ValueError(f"demo_clips.trot: speed {speed} m/s / step_height {step_height} m is out of the legs' reach")
    base_pos, base_quat = _still_base(n, stand_height())
    base_pos[:, 0] = speed * t
    return Clip("trot", "synthetic", FPS, True, base_pos, base_quat, ik.joints).validate("demo_clips.trot")


def crouch(seconds: float = 1.5, depth: float = 0.08) -> Clip:
    """The trunk dips by ``depth`` m and rises again, feet fixed (cosine profile); NOT looping."""
    n = int(round(seconds * FPS))
    s = np.arange(n) / (n - 1)
    dip = depth * 0.5 * (1.0 - np.cos(2.0 * np.pi * s))  # 0 -> depth -> 0
    base_pos, base_quat = _still_base(n, stand_height())
    base_pos[:, 2] -= dip
    feet = np.broadcast_to(nominal_feet(), (n, 4, 3)).copy()
    feet[..., 2] += dip[:, None]  # the ground comes closer to the trunk
    ik = feet_ik(feet)
    return Clip("crouch", "synthetic", FPS, False, base_pos, base_quat, ik.joints).validate("demo_clips.crouch")


def demo_clips() -> list[Clip]:
    """The default demo set: stand, trot, crouch."""
    return [stand(), trot(), crouch()]
