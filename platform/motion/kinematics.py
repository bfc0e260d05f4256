"""Go1 leg kinematics, vectorized over leading axes.

Leg geometry (envs/go1/constants.py): the abduction joint sits at HIP_OFFSETS in the trunk
frame and turns about x; the thigh joint sits ABDUCTION_OFFSETS further along y and turns
about y; the calf joint is THIGH_LENGTH below it and turns about y; the foot-sphere centre is
CALF_LENGTH below the calf joint. At zero angles the leg hangs straight down.
"""

from __future__ import annotations

import numpy as np

from envs.go1 import constants as go1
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
