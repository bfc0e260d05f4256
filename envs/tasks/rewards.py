"""The imitation reward, eq. (1)-(6) of the paper (section 3.5), as named pure term functions.

Every term maps a batch of robot measurements and reference targets to (B,) values in [0, 1];
the total is the weighted sum of eq. (1) with the weights of ``RewardConfig.weights``.
Notation follows the paper: v (base velocity in x_ref's representation), h (trunk height),
r_g (gravity direction in the trunk frame), tau (joint torques), q_j / dq_j (joint positions /
velocities); hats are the reference.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from envs.config import RewardConfig
from platform.layouts import REWARD_TERMS
from platform.motion.clip import H_HAT, QJ_HAT, RG_HAT, V_HAT


@dataclasses.dataclass(frozen=True)
class RobotMeasurement:
    """What the task reads from the simulator after a policy step (B envs, float64).

    q_j, dq_j: (B, 12) rad, rad/s; omega: (B, 3) trunk angular velocity, trunk frame, rad/s;
    r_g: (B, 3) unit gravity direction, trunk frame; height: (B,) m (trunk origin z);
    v: (B, 3) forward and lateral velocity in the yaw frame (m/s) and yaw rate (rad/s);
    lin_vel_trunk: (B, 3) m/s, trunk frame; tau: (B, 12) N m, actuator torques at the last
    physics substep; dtau: (B, 12) N m per policy step, the change of tau since the previous step;
    foot_contact: (B, 4) bool; trunk_contact: (B,) bool.
    """

    q_j: np.ndarray
    dq_j: np.ndarray
    omega: np.ndarray
    r_g: np.ndarray
    height: np.ndarray
    v: np.ndarray
    lin_vel_trunk: np.ndarray
    tau: np.ndarray
    dtau: np.ndarray
    foot_contact: np.ndarray
    trunk_contact: np.ndarray


@dataclasses.dataclass(frozen=True)
class ReferenceTarget:
    """The reference the reward compares against: x_ref (B, 19) and joint velocities dq_j_hat (B, 12) rad/s."""

    x_ref: np.ndarray
    dq_j_hat: np.ndarray


def _sq(err: np.ndarray) -> np.ndarray:
    """Squared Euclidean norm over the last axis: (B, D) -> (B,)."""
    return np.einsum("bi,bi->b", err, err)


def r_v(m: RobotMeasurement, ref: ReferenceTarget, c: RewardConfig) -> np.ndarray:
    """Eq. (2): exp(-8 ||v - v_hat||^2), v = (forward, lateral, yaw rate)."""
    return np.exp(-c.velocity_scale * _sq(m.v - ref.x_ref[:, V_HAT]))


def r_h(m: RobotMeasurement, ref: ReferenceTarget, c: RewardConfig) -> np.ndarray:
    """Eq. (3): exp(-80 (h - h_hat)^2)."""
    return np.exp(-c.height_scale * (m.height - ref.x_ref[:, H_HAT.start]) ** 2)


def r_b(m: RobotMeasurement, ref: ReferenceTarget, c: RewardConfig) -> np.ndarray:
    """Eq. (4): exp(-80 ||r_g - rg_hat||^2)."""
    return np.exp(-c.posture_scale * _sq(m.r_g - ref.x_ref[:, RG_HAT]))


def r_tau(m: RobotMeasurement, ref: ReferenceTarget, c: RewardConfig) -> np.ndarray:
    """Eq. (5): 0.5 exp(-||0.05 tau||^2) + 0.5 exp(-||0.5 dtau||^2), dtau in N m per policy step."""
    size = np.exp(-_sq(c.torque_coef * m.tau))
    rate = np.exp(-_sq(c.torque_rate_coef * m.dtau))
    return c.torque_mix * size + (1.0 - c.torque_mix) * rate


def r_j(m: RobotMeasurement, ref: ReferenceTarget, c: RewardConfig) -> np.ndarray:
    """Eq. (6): 0.25 exp(-2 ||dq_j||^2) + 0.75 exp(-2 ||d dq_j||^2) (position / velocity errors)."""
    pos = np.exp(-c.joint_pos_scale * _sq(m.q_j - ref.x_ref[:, QJ_HAT]))
    vel = np.exp(-c.joint_vel_scale * _sq(m.dq_j - ref.dq_j_hat))
    return c.joint_pos_weight * pos + c.joint_vel_weight * vel


RewardTerm = Callable[[RobotMeasurement, ReferenceTarget, RewardConfig], np.ndarray]
#: The reward terms of eq. (1), by name (reported under keys.REWARD_TERMS).
#: Their order is platform/layouts.py REWARD_TERMS, which the weights, the logs and the kernels read.
TERMS: dict[str, RewardTerm] = {name: {"r_v": r_v, "r_h": r_h, "r_b": r_b, "r_tau": r_tau, "r_j": r_j}[name] for name in REWARD_TERMS}


def compute_reward(
    m: RobotMeasurement, ref: ReferenceTarget, c: RewardConfig
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Eq. (1): the weighted sum (B,) and each term (B,)."""
    terms = {name: fn(m, ref, c) for name, fn in TERMS.items()}
    total = sum(getattr(c.weights, name) * value for name, value in terms.items())
    return total, terms
