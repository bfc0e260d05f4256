"""Quaternion helpers in numpy, batched over leading axes. Quaternions are (w, x, y, z)."""

from __future__ import annotations

import numpy as np

GRAVITY_WORLD = np.array([0.0, 0.0, -1.0])


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion(s), (..., 4)."""
    q = np.asarray(q, dtype=float)
    return q / np.sqrt(np.add.reduce(q * q, axis=-1, keepdims=True))  # np.linalg.norm's own sum, without its checks


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b, (..., 4)."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4); columns are the body axes."""
    q = quat_normalize(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0], m[..., 0, 1], m[..., 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    m[..., 1, 0], m[..., 1, 1], m[..., 1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    m[..., 2, 0], m[..., 2, 1], m[..., 2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return m


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4), w >= 0, of rotation matrices (..., 3, 3) (Shepperd's method)."""
    m = np.asarray(m, dtype=float)
    flat = m.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for i, r in enumerate(flat):  # offline use only (clip building), never in a hot path
        tr = np.trace(r)
        if tr > 0:
            s = 2.0 * np.sqrt(tr + 1.0)
            out[i] = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
        else:
            k = int(np.argmax(np.diag(r)))
            a, b, c = k, (k + 1) % 3, (k + 2) % 3
            s = 2.0 * np.sqrt(1.0 + r[a, a] - r[b, b] - r[c, c])
            q = np.empty(4)
            q[0] = (r[c, b] - r[b, c]) / s
            q[1 + a] = 0.25 * s
            q[1 + b] = (r[b, a] + r[a, b]) / s
            q[1 + c] = (r[c, a] + r[a, c]) / s
            out[i] = q
    out *= np.where(out[:, :1] < 0, -1.0, 1.0)
    return out.reshape(m.shape[:-2] + (4,))


def quat_from_euler(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Quaternion of intrinsic z-y'-x'' (yaw, then pitch, then roll) Euler angles, radians."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) radians, (..., 3), of quaternions (..., 4) (z-y'-x'' convention)."""
    q = quat_normalize(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3,))
    out[..., 0] = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    out[..., 1] = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    out[..., 2] = _yaw(q)
    return out


def yaw_of(q: np.ndarray) -> np.ndarray:
    """Heading angle (rad) of quaternions (..., 4)."""
    return _yaw(quat_normalize(q))


def _yaw(q: np.ndarray) -> np.ndarray:
    """Heading angle (rad) of unit quaternions (..., 4)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Express world vectors v (..., 3) in the frame of q (..., 4): R(q)^T v."""
    return np.einsum("...ji,...j->...i", quat_to_matrix(q), v)


def gravity_in_body(q: np.ndarray) -> np.ndarray:
    """Unit gravity direction in the trunk frame, r_g (..., 3), of quaternions (..., 4), normalized first
    (:func:`gravity_in_trunk` of the unit quaternions)."""
    q = quat_normalize(np.asarray(q, dtype=np.float64))
    return gravity_in_trunk(q.reshape(-1, 4)).reshape(q.shape[:-1] + (3,))


def quat_log_angular_velocity(q: np.ndarray, dt: float) -> np.ndarray:
    """Body-frame angular velocity (T, 3) of a quaternion sequence (T, 4) sampled every dt s.

    Central differences inside (one-sided at the ends): omega_t = log(q_{t-1}^* q_{t+1}) / (2 dt), the
    relative rotation taken the short way round (its w >= 0), so the sequence's signs do not matter.
    """
    q = quat_normalize(q)
    if len(q) < 2:
        return np.zeros((len(q), 3))
    prev = np.concatenate([q[:1], q[:-2], q[-2:-1]])
    nxt = np.concatenate([q[1:2], q[2:], q[-1:]])
    span = np.full(len(q), 2.0 * dt)
    span[0] = span[-1] = dt
    rel = quat_multiply(quat_conjugate(prev), nxt)
    rel *= np.where(rel[:, :1] < 0, -1.0, 1.0)
    vec = rel[:, 1:]
    norm = np.sqrt(np.add.reduce(vec * vec, axis=-1))  # np.linalg.norm's own sum, without its checks
    angle = 2.0 * np.arctan2(norm, rel[:, 0])
    axis = vec / np.maximum(norm, 1e-12)[:, None]
    return axis * (angle / span)[:, None]


# --- batched helpers of the env and the controller (w x y z), (B, 4), no normalization -------------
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
