"""Go1 names and published constants (../shared/reference/go1.md). Joint order everywhere:
FR, FL, RR, RL; per leg hip abduction, thigh, calf."""

from __future__ import annotations

import numpy as np

LEGS: tuple[str, ...] = ("FR", "FL", "RR", "RL")
JOINT_KINDS: tuple[str, ...] = ("hip", "thigh", "calf")
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{kind}_joint" for leg in LEGS for kind in JOINT_KINDS)
FOOT_NAMES: tuple[str, ...] = tuple(f"{leg}_foot" for leg in LEGS)
NUM_JOINTS = 12
NUM_LEGS = 4

#: Hip (abduction joint) position in the trunk frame, per leg, metres. (4, 3)
HIP_OFFSETS = np.array(
    [[0.1881, -0.04675, 0.0], [0.1881, 0.04675, 0.0], [-0.1881, -0.04675, 0.0], [-0.1881, 0.04675, 0.0]]
)
#: Lateral offset of the thigh joint from the hip joint: -0.08 for right legs, +0.08 for left.
ABDUCTION_OFFSETS = np.array([-0.08, 0.08, -0.08, 0.08])
THIGH_LENGTH = 0.213
CALF_LENGTH = 0.213
FOOT_RADIUS = 0.023

#: Joint ranges (rad), (12, 2), joint order.
JOINT_LOWER = np.tile([-0.863, -0.686, -2.818], NUM_LEGS)
JOINT_UPPER = np.tile([0.863, 4.501, -0.888], NUM_LEGS)
#: Motor torque limits (N m), (12,).
TORQUE_LIMITS = np.tile([23.7, 23.7, 35.55], NUM_LEGS)
JOINT_VELOCITY_LIMIT = 30.0
#: Nominal standing pose (rad), (12,).
STAND_JOINTS = np.tile([0.0, 0.9, -1.8], NUM_LEGS)
TOTAL_MASS = 5.204 + 4 * (0.68 + 1.009 + 0.195862)
