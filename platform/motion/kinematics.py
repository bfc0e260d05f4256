"""Go1 leg kinematics, vectorized over leading axes.

Leg geometry (platform/go1.py): the abduction joint sits at HIP_OFFSETS in the trunk
frame and turns about x; the thigh joint sits ABDUCTION_OFFSETS further along y and turns
about y; the calf joint is THIGH_LENGTH below it and turns about y; the foot-sphere centre is
CALF_LENGTH below the calf joint. At zero angles the leg hangs straight down.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from platform import go1
from platform.motion.rotations import quat_to_matrix


def leg_fk(joints: np.ndarray, leg: int) -> np.ndarray:
    """Foot-centre position (..., 3) in the trunk frame for one leg's angles (..., 3)."""
    q_hip, q_thigh, q_calf = np.moveaxis(joints, -1, 0)
    l1, l2, d = go1.THIGH_LENGTH, go1.CALF_LENGTH, go1.ABDUCTION_OFFSETS[leg]
    # foot in the thigh-joint frame (sagittal plane), before abduction
    x = -l1 * np.sin(q_thigh) - l2 * np.sin(q_thigh + q_calf)
    z = -l1 * np.cos(q_thigh) - l2 * np.cos(q_thigh + q_calf)
    # abduction: rotate (x, d, z) about x by q_hip
    c, s = np.cos(q_hip), np.sin(q_hip)
    y_rot = c * d - s * z
    z_rot = s * d + c * z
    return np.stack([x, y_rot, z_rot], axis=-1) + go1.HIP_OFFSETS[leg]


def feet_in_trunk(joint_pos: np.ndarray) -> np.ndarray:
    """Foot-centre positions (..., 4, 3) in the trunk frame from joint positions (..., 12)."""
    legs = joint_pos.reshape(joint_pos.shape[:-1] + (4, 3))
    return np.stack([leg_fk(legs[..., i, :], i) for i in range(4)], axis=-2)


def feet_in_world(base_pos: np.ndarray, base_quat: np.ndarray, joint_pos: np.ndarray) -> np.ndarray:
    """Foot-centre positions (..., 4, 3) in the world frame."""
    local = feet_in_trunk(joint_pos)
    rot = quat_to_matrix(base_quat)
    return np.einsum("...ij,...kj->...ki", rot, local) + base_pos[..., None, :]


class IKResult(NamedTuple):
    """Solution of the leg IK, with the leading axes of the targets.

    joints: angles (..., 3) per leg [hip, thigh, calf] (``leg_ik``) or (..., 12) in joint order
        (``feet_ik``), radians, always within the joint limits.
    reachable: (...,) per leg or (..., 4) per foot; False where the target lay outside the
        leg's workspace and the solution was clamped to it.
    error: (...,) or (..., 4): distance (m) between FK(joints) and the target (0 when reachable).
    """

    joints: np.ndarray
    reachable: np.ndarray
    error: np.ndarray


def sagittal_reach(q_calf: np.ndarray | float) -> np.ndarray:
    """Thigh-joint-to-foot distance (m) at knee angle q_calf (rad): sqrt(l1^2 + l2^2 + 2 l1 l2 cos q_calf)."""
    l1, l2 = go1.THIGH_LENGTH, go1.CALF_LENGTH
    return np.sqrt(l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * np.cos(q_calf))


#: Shortest and longest thigh-joint-to-foot distance the calf range allows (m): 0.0686 and 0.3848.
SAGITTAL_REACH_MIN = float(sagittal_reach(go1.JOINT_LOWER[2]))
SAGITTAL_REACH_MAX = float(sagittal_reach(go1.JOINT_UPPER[2]))


def _wrap(angle: np.ndarray, lower: float) -> np.ndarray:
    """Angle shifted by multiples of 2 pi into [lower, lower + 2 pi)."""
    return lower + np.mod(angle - lower, 2.0 * np.pi)


def _clamp_circular(angle: np.ndarray, lower: float, upper: float) -> np.ndarray:
    """Nearest angle in [lower, upper] on the circle; ``angle`` is already in [lower, lower + 2 pi)."""
    gap_mid = 0.5 * (upper + lower + 2.0 * np.pi)
    return np.where(angle <= upper, angle, np.where(angle < gap_mid, upper, lower))


def _abduction(py: np.ndarray, pz: np.ndarray, d: float, lower: float, upper: float) -> tuple[np.ndarray, np.ndarray]:
    """Sagittal height z and abduction angle q_hip (clamped to [lower, upper]) for a foot at (py, pz).

    Two branches fit: the foot below the thigh joint (z < 0, preferred) or above it (z > 0, e.g.
    a thigh swung past horizontal); the upper one is taken only where it keeps q_hip closer to
    its range.
    """
    z_down = -np.sqrt(np.maximum(py * py + pz * pz - d * d, 0.0))
    hip_down = _wrap(np.arctan2(pz, py) - np.arctan2(z_down, d), -np.pi)
    hip_up = _wrap(np.arctan2(pz, py) - np.arctan2(-z_down, d), -np.pi)
    outside = lambda q: np.maximum(lower - q, 0.0) + np.maximum(q - upper, 0.0)  # noqa: E731
    up = outside(hip_up) < outside(hip_down)
    return np.where(up, -z_down, z_down), np.clip(np.where(up, hip_up, hip_down), lower, upper)


def leg_ik(foot: np.ndarray, leg: int, tol: float = 1e-6) -> IKResult:
    """Analytic IK of one Go1 leg: foot-centre target (..., 3) in the trunk frame -> angles (..., 3).

    The exact inverse of :func:`leg_fk` on the knee-backward branch (calf < 0, the Go1's):
    1. abduction: in the trunk y-z plane the foot lies at distance sqrt(d^2 + z^2) from the
       hip axis, d = the thigh's lateral offset, z the sagittal height, so
       z = -sqrt(py^2 + pz^2 - d^2) (foot below the thigh joint; see :func:`_abduction`) and
       q_hip = atan2(pz, py) - atan2(z, d);
    2. knee: law of cosines on the hip-foot distance L: cos(q_calf) = (L^2 - l1^2 - l2^2) / (2 l1 l2),
       q_calf = -acos(.);
    3. thigh: q_thigh = atan2(-x, -z) - atan2(l2 sin q_calf, l1 + l2 cos q_calf).
    A target out of reach is clamped: L to the calf range's reach, each angle to its limits; the
    foot then lands at FK(joints) and ``reachable`` is False where that moved it more than ``tol`` m.
    """
    foot = np.asarray(foot, dtype=float)
    l1, l2, d = go1.THIGH_LENGTH, go1.CALF_LENGTH, float(go1.ABDUCTION_OFFSETS[leg])
    lo, hi = go1.JOINT_LOWER[3 * leg : 3 * leg + 3], go1.JOINT_UPPER[3 * leg : 3 * leg + 3]
    px, py, pz = np.moveaxis(foot - go1.HIP_OFFSETS[leg], -1, 0)
    z, q_hip = _abduction(py, pz, d, lo[0], hi[0])
    reach = np.clip(np.hypot(px, z), SAGITTAL_REACH_MIN, SAGITTAL_REACH_MAX)
    cos_calf = (reach * reach - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    q_calf = np.clip(-np.arccos(np.clip(cos_calf, -1.0, 1.0)), lo[2], hi[2])
    beta = np.arctan2(l2 * np.sin(q_calf), l1 + l2 * np.cos(q_calf))
    q_thigh = _clamp_circular(_wrap(np.arctan2(-px, -z) - beta, lo[1]), lo[1], hi[1])
    joints = np.stack([q_hip, q_thigh, q_calf], axis=-1)
    error = np.linalg.norm(leg_fk(joints, leg) - foot, axis=-1)
    return IKResult(joints, error <= tol, error)


def feet_ik(feet: np.ndarray, tol: float = 1e-6) -> IKResult:
    """IK of all four legs: foot-centre targets (..., 4, 3) in the trunk frame, leg order FR FL RR RL.

    Returns joints (..., 12) in joint order, reachable (..., 4) and error (..., 4) in metres.
    """
    feet = np.asarray(feet, dtype=float)
    if feet.shape[-2:] != (go1.NUM_LEGS, 3):
        raise ValueError(f"feet_ik: feet must have shape (..., 4, 3), got {feet.shape}")
    legs = [leg_ik(feet[..., i, :], i, tol) for i in range(go1.NUM_LEGS)]
    joints = np.concatenate([r.joints for r in legs], axis=-1)
    return IKResult(joints, np.stack([r.reachable for r in legs], -1), np.stack([r.error for r in legs], -1))


def feet_world_to_trunk(base_pos: np.ndarray, base_quat: np.ndarray, feet_world: np.ndarray) -> np.ndarray:
    """World foot positions (..., 4, 3) expressed in the trunk frame of (base_pos (..., 3), base_quat (..., 4))."""
    rot = quat_to_matrix(base_quat)
    return np.einsum("...ji,...kj->...ki", rot, feet_world - base_pos[..., None, :])
