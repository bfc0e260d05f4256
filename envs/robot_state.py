"""The robot state: its layout (the first 30 numbers of the policy's observation, keys.ROBOT_STATE) and
the measures of the trunk the task takes from the simulator state.

One definition, read by the task that writes it (envs/tasks/imitation.py), the metrics that read it
(evals/tracking.py), the exporter that records the layout in a policy's policy.json
(platform/export.py) and ``python -m platform.play``, which measures a controller run. Numpy only.
"""

import numpy as np

from platform.layouts import ROBOT_STATE

ROBOT_STATE_DIM = ROBOT_STATE.dim
#: slices into the robot state (platform/layouts.py ROBOT_STATE)
Q_J, DQ_J, OMEGA, R_G = (ROBOT_STATE[name] for name in ("q_j", "dq_j", "omega", "r_g"))
#: name -> slice, in order (the exported policy's observation layout)
ROBOT_STATE_LAYOUT: dict[str, slice] = ROBOT_STATE.slices()


# --- batched rotation helpers (w x y z), (B, 4) -------------------------------------------------
def gravity_in_trunk(quat: np.ndarray) -> np.ndarray:
    """r_g (B, 3): R^T (0, 0, -1), minus the third row of the rotation matrix."""
    w, x, y, z = quat.T
    return -np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for (B, 3) arrays (written out: np.cross costs ~50 us at B = 256)."""
    ax, ay, az = a.T
    bx, by, bz = b.T
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def world_to_trunk(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(q)^T v for (B, 4), (B, 3) -> (B, 3)."""
    u = -quat[:, 1:]
    t = 2.0 * _cross(u, v)
    return v + quat[:, :1] * t + _cross(u, t)


def velocity_in_yaw_frame(quat: np.ndarray, lin_vel_world: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """x_ref's v representation (B, 3): forward and lateral velocity in the yaw frame, yaw rate.

    The heading (cos yaw, sin yaw) is the normalized horizontal part of the trunk x axis,
    (1 - 2 (y^2 + z^2), 2 (w z + x y)); the yaw rate is the world-z component of the angular
    velocity, (R omega)_z = -r_g . omega.
    """
    w, x, y, z = quat.T
    hx, hy = 1 - 2 * (y * y + z * z), 2 * (w * z + x * y)
    norm = np.maximum(np.sqrt(hx * hx + hy * hy), 1e-12)  # 0 only with the trunk x axis vertical
    c, s = hx / norm, hy / norm
    vx, vy = lin_vel_world[:, 0], lin_vel_world[:, 1]
    yaw_rate = -np.einsum("bi,bi->b", gravity_in_trunk(quat), omega)
    return np.stack([c * vx + s * vy, -s * vx + c * vy, yaw_rate], axis=-1)
