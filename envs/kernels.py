"""Compiled (numba) kernels of the env's per-step math: one call over the B envs instead of tens of numpy calls.

At B = 256 each numpy call costs 1-3 us whatever it computes (measured with `time.thread_time` over 150 calls, hot caches), so
the task's ~150 calls a step cost ~2 ms of main-thread CPU. Each kernel here is one loop over the
envs (``@njit(cache=True, nogil=True)``, compiled once per machine into ``envs/__pycache__``).

The reward's terms are envs/rewards.py's row functions and the termination conditions envs/terminations.py's,
which the observe kernel composes (one copy each). The numpy
implementations are the tests' oracle (tests/oracle/imitation.py and tests/oracle/rewards.py; the noise's in
envs/transforms.py); tests/test_env_kernels.py compares every output on a rollout with resets:
the same float64 formulas term by term (equal to ~1e-15), exactly equal flags and indices. Random
draws stay outside (numpy's Generator and torch's), passed in, so seeding and determinism are as before.

Layouts: every offset the kernels read comes from platform/layouts.py (the robot state, x_ref, the privileged
state, the measurement and target rows, ``cols`` = STATE_COLUMNS, ``params`` = KERNEL_PARAMS), bound here as module
constants that numba compiles in. The compiled cache is dropped when the layouts change (:func:`_check_cache`).
"""

from __future__ import annotations

import hashlib
import os
import threading
from pathlib import Path

import numba
import numpy as np
from numba import njit, prange

from envs import rewards, terminations
from envs.config import TaskConfig
from platform import actions
from platform.files import written_whole
from platform.layouts import KERNEL_PARAMS, MEASUREMENT, PRIVILEGED, ROBOT_STATE, STATE_COLUMNS, TARGET, WINDOW, X_REF, observation
from platform.layouts import fingerprint as layouts_fingerprint

ROBOT_STATE_DIM = ROBOT_STATE.dim
X_REF_DIM = X_REF.dim
MEASUREMENT_DIM, TARGET_DIM = MEASUREMENT.dim, TARGET.dim
NUM_JOINTS = ROBOT_STATE.field("q_j").size
NUM_TERMS = rewards.NUM_TERMS

# offsets, compiled in as constants: the robot state's fields, x_ref's, the privileged state's
_S_RG = ROBOT_STATE.offset("r_g")
# each robot-state column's column in the measurement row (every robot-state field is a measurement field)
_STATE_FROM_MEAS = np.array([MEASUREMENT.offset(f.name) + k for f in ROBOT_STATE.fields for k in range(f.size)], dtype=np.int64)
_M_V, _M_H, _M_RG, _M_QJ, _M_DQ, _M_OM, _M_TAU, _M_DTAU = (
    MEASUREMENT.offset(n) for n in ("v", "height", "r_g", "q_j", "dq_j", "omega", "tau", "dtau"))
_X_QJ = X_REF.offset("qj_hat")
_T_XREF, _T_DQJ = TARGET.offset(X_REF.fields[0].name), TARGET.offset("dqj_hat")
assert [f.name for f in TARGET.fields[:len(X_REF.fields)]] == list(X_REF), "the target starts with x_ref's fields"
_P_LIN, _P_H, _P_MU, _P_MASS, _P_FOOT = (
    PRIVILEGED.offset(n) for n in ("lin_vel_trunk", "height", "friction", "trunk_mass_scale", "foot_contact"))
# where the observation's robot state and window start (their offsets do not depend on pad_to)
_O_STATE, _O_WIN = observation(1).offset(ROBOT_STATE.fields[0].name), observation(1).offset(WINDOW)
assert observation(2).offset(WINDOW) == _O_WIN, "the kernels need the window after the robot state"
# the columns of ``cols``
_Z, _QUAT, _QJ, _LV, _OM, _DQ, _TAU, _TOUCH, _XY = (
    STATE_COLUMNS.offset(n) for n in ("base_z", "quat", "q_j", "lin_vel", "omega", "dq_j", "tau", "touch", "base_xy"))


# observe_kernel_parallel: from this many rows. Measured on a 2-core AMD EPYC (workqueue layer, hot caches):
# the serial kernel took 131 / 261 / 826 us for 256 / 512 / 1024 rows, the parallel one on 2 threads 265 / 464 /
# 940 us (its launch costs more than half the rows save), so below this the full batch stays serial too
PARALLEL_MIN_ROWS = 2048


def parallel_threads(threads: int) -> int:
    """How many numba threads the full-batch observe may use beside ``threads`` MuJoCo threads: min(threads,
    numba's pool), or 1 (serial) where the threading layer would be OpenMP, whose threads spin-wait after a
    parallel region and steal the cores MuJoCo steps on (measured: bench env ratio 0.67 under OpenMP against
    0.87 serial and 0.87-0.89 with the workqueue layer). The workqueue layer is chosen here unless the user set
    NUMBA_THREADING_LAYER; it supports one launching thread at a time, which is the env's stepping thread."""
    if threads <= 1:
        return 1
    try:
        layer = numba.threading_layer()  # already launched: fixed for the process
    except ValueError:
        if "NUMBA_THREADING_LAYER" not in os.environ and numba.config.THREADING_LAYER == "default":
            numba.config.THREADING_LAYER = "workqueue"
        layer = numba.config.THREADING_LAYER
    if layer not in ("workqueue", "tbb"):
        return 1
    return max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS))


_THREADS_SET = threading.local()  # the count use_threads last set on each thread


def use_threads(threads: int) -> None:
    """numba.set_num_threads for the calling thread, only when it differs (the setting is per thread).

    Remembered per thread: ``numba.get_num_threads`` costs 10-30 us a call on a busy 2-core machine, once
    per step here. Should other code on this thread change numba's count afterwards, the parallel observe
    runs with that count: the same rows, the same values (each row is written by one thread).
    """
    if getattr(_THREADS_SET, "threads", None) == threads:
        return
    if numba.get_num_threads() != threads:
        numba.set_num_threads(threads)
    _THREADS_SET.threads = threads


def pack_params(task: TaskConfig, episode_steps: int) -> np.ndarray:
    """The termination constants as one float64 (KERNEL_PARAMS.dim,) array, filled by field name (the reward's:
    envs/rewards.py pack)."""
    t = task.termination
    values = {
        "min_height": t.min_height, "cos_max_tilt": np.cos(t.max_tilt), "trunk_contact": 1.0 if t.trunk_contact else 0.0,
        "max_height_error": t.max_height_error, "max_posture_error_sq": t.max_posture_error**2,
        "max_joint_error_sq": NUM_JOINTS * t.max_joint_error**2, "episode_steps": float(episode_steps),
    }  # fmt: skip
    params = np.full(KERNEL_PARAMS.dim, np.nan)
    for name, value in values.items():
        params[KERNEL_PARAMS[name]] = value
    return params


@njit(cache=True, nogil=True)
def local_time(clip_index: int, clip_time: int, lengths: np.ndarray, loop: np.ndarray) -> int:
    """The end-of-clip rule (envs/reference.py): t mod L on a looping clip, else min(t, L - 1)."""
    length = lengths[clip_index]
    if loop[clip_index]:
        return clip_time % length
    return min(clip_time, length - 1)


_joint_targets = njit(cache=True, nogil=True)(actions.joint_targets)  # the action map, compiled as it is


@njit(cache=True, nogil=True)
def q_des_kernel(
    action: np.ndarray, base: np.ndarray, residual: bool, scale: float, lower: np.ndarray, upper: np.ndarray,
    clip_index: np.ndarray, clip_time: np.ndarray, offsets: np.ndarray, lengths: np.ndarray, loop: np.ndarray,
    x_ref: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """q_des (B, 12) rad: platform/actions.py's joint_targets of each env's base (NaN passes, as np.clip).

    action (B, 12) float64; base (12,) the nominal pose (absolute mode) or, with ``residual``,
    qj_hat at clip time t + 1 from x_ref (F, 19) float32.
    """
    b = action.shape[0]
    bases = np.empty((b, NUM_JOINTS))
    for i in range(b):
        if residual:
            c = clip_index[i]
            g = offsets[c] + local_time(c, clip_time[i] + 1, lengths, loop)
            for j in range(NUM_JOINTS):
                bases[i, j] = np.float64(x_ref[g, _X_QJ + j])
        else:
            bases[i] = base
    return _joint_targets(bases, action, scale, lower, upper)


@njit(cache=True, nogil=True)
def push_schedule_kernel(wait: np.ndarray, left: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """Advance the push schedule one step in place (envs/tasks/randomization.py Pushes.step, before its draws).

    left = max(left - 1, 0); a finished push's wrench (B, 6) is zeroed; wait -= 1. Returns the ids
    (int64) whose next push starts now (wait <= 0), for which the caller draws.
    """
    b = wait.shape[0]
    start = np.empty(b, dtype=np.int64)
    n = 0
    for i in range(b):
        left[i] = max(left[i] - 1, 0)
        if left[i] == 0:
            wrench[i, :] = 0.0
        wait[i] -= 1
        if wait[i] <= 0:
            start[n] = i
            n += 1
    return start[:n]


@njit(cache=True, nogil=True)
def advance_kernel(clip_time: np.ndarray, step_count: np.ndarray, diverged: np.ndarray) -> int:
    """after_step's bookkeeping in place (envs/tasks/imitation.py Imitation._advance): clip_time and
    step_count (B,) + 1 for every env; returns how many envs diverged (diverged (B,) bool)."""
    n = 0
    for i in range(clip_time.shape[0]):
        clip_time[i] += 1
        step_count[i] += 1
        if diverged[i]:
            n += 1
    return n


@njit(cache=True, nogil=True)
def _observe_rows(
    lo: int, hi: int, rows: np.ndarray, meas: np.ndarray, tgt: np.ndarray,
    qpos: np.ndarray, qvel: np.ndarray, sensors: np.ndarray, cols: np.ndarray,
    tau_prev: np.ndarray, fresh: np.ndarray, use_prev_tau: bool, update_tau: bool, diverged: np.ndarray,
    clip_index: np.ndarray, clip_time: np.ndarray, step_count: np.ndarray, friction: np.ndarray, mass_scale: np.ndarray,
    offsets: np.ndarray, lengths: np.ndarray, loop: np.ndarray, skill_of_clip: np.ndarray,
    x_ref: np.ndarray, joint_vel: np.ndarray, ext: np.ndarray, starts: np.ndarray, horizon: int,
    params: np.ndarray, reward_params: np.ndarray, reward_at: np.ndarray,
    drift_limit: np.ndarray, base_pos: np.ndarray, origin_xy: np.ndarray, with_reward: bool,
    robot_state: np.ndarray, observation: np.ndarray, privileged: np.ndarray, reference: np.ndarray,
    base_velocity: np.ndarray, foot_contact: np.ndarray, out_clip_index: np.ndarray, out_clip_time: np.ndarray,
    out_skill: np.ndarray, out_step_count: np.ndarray, out_diverged: np.ndarray,
    terms: np.ndarray, total: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
    done: np.ndarray, out32: np.ndarray,
) -> None:  # fmt: skip
    """Rows i = lo .. hi - 1 of :func:`observe_kernel` (env r = rows[i]), with scratch rows meas (MEASUREMENT)
    and tgt (TARGET).

    One call per chunk of rows, the loop inside: a call per row passes ~45 arrays, whose reference counts and
    argument copies cost more than the row's arithmetic (measured: 306 against 135 us for 256 rows, hot).
    """
    width = observation.shape[1]
    n_win = horizon * X_REF_DIM
    for i in range(lo, hi):
        r = rows[i]
        w, x, y, z = qpos[r, cols[_QUAT]], qpos[r, cols[_QUAT + 1]], qpos[r, cols[_QUAT + 2]], qpos[r, cols[_QUAT + 3]]
        r00 = 1.0 - 2.0 * (y * y + z * z)
        r01 = 2.0 * (x * y - w * z)
        r02 = 2.0 * (x * z + w * y)
        r10 = 2.0 * (x * y + w * z)
        r11 = 1.0 - 2.0 * (x * x + z * z)
        r12 = 2.0 * (y * z - w * x)
        r20 = 2.0 * (x * z - w * y)
        r21 = 2.0 * (y * z + w * x)
        r22 = 1.0 - 2.0 * (x * x + y * y)
        vx, vy, vz = qvel[r, cols[_LV]], qvel[r, cols[_LV + 1]], qvel[r, cols[_LV + 2]]
        ox, oy, oz = qvel[r, cols[_OM]], qvel[r, cols[_OM + 1]], qvel[r, cols[_OM + 2]]
        norm = max(np.hypot(r00, r10), 1e-12)
        c, s = r00 / norm, r10 / norm
        v0, v1, v2 = c * vx + s * vy, c * vy - s * vx, r20 * ox + r21 * oy + r22 * oz
        g0, g1, g2 = -r20, -r21, -r22  # r_g
        height = qpos[r, cols[_Z]]
        # the measurement row (MEASUREMENT), which the reward terms read
        meas[_M_V], meas[_M_V + 1], meas[_M_V + 2] = v0, v1, v2
        meas[_M_H] = height
        meas[_M_RG], meas[_M_RG + 1], meas[_M_RG + 2] = g0, g1, g2
        meas[_M_OM], meas[_M_OM + 1], meas[_M_OM + 2] = ox, oy, oz
        for j in range(NUM_JOINTS):
            meas[_M_QJ + j] = qpos[r, cols[_QJ + j]]
            meas[_M_DQ + j] = qvel[r, cols[_DQ + j]]
            tau = sensors[r, cols[_TAU + j]]
            meas[_M_TAU + j] = tau
            meas[_M_DTAU + j] = 0.0 if (fresh[r] or not use_prev_tau) else tau - tau_prev[r, j]
            if update_tau:
                tau_prev[r, j] = tau
        for j in range(ROBOT_STATE_DIM):  # the robot state: its fields as the measurement holds them
            robot_state[i, j] = meas[_STATE_FROM_MEAS[j]]
            observation[i, _O_STATE + j] = meas[_STATE_FROM_MEAS[j]]
        # the reference: window, frame, target
        ci = clip_index[r]
        local = local_time(ci, clip_time[r], lengths, loop)
        g = offsets[ci] + local
        start = starts[ci] + local
        for f in range(horizon):
            for j in range(X_REF_DIM):
                observation[i, _O_WIN + f * X_REF_DIM + j] = ext[start + f, j]
        for j in range(_O_WIN + n_win, _O_WIN + width - ROBOT_STATE_DIM):
            observation[i, j] = 0.0
        for j in range(X_REF_DIM):
            reference[i, j] = x_ref[g, j]
        for j in range(4):
            foot_contact[i, j] = sensors[r, cols[_TOUCH + j]] > 0.0
        trunk_touch = sensors[r, cols[_TOUCH + 4]] > 0.0
        privileged[i, _P_LIN] = r00 * vx + r10 * vy + r20 * vz
        privileged[i, _P_LIN + 1] = r01 * vx + r11 * vy + r21 * vz
        privileged[i, _P_LIN + 2] = r02 * vx + r12 * vy + r22 * vz
        privileged[i, _P_H] = height
        privileged[i, _P_MU] = friction[r]
        privileged[i, _P_MASS] = mass_scale[r]
        for j in range(4):
            privileged[i, _P_FOOT + j] = 1.0 if foot_contact[i, j] else 0.0
        base_velocity[i, 0], base_velocity[i, 1], base_velocity[i, 2] = v0, v1, v2
        out_clip_index[i] = ci
        out_clip_time[i] = clip_time[r]
        out_skill[i] = skill_of_clip[ci]
        out_step_count[i, 0] = step_count[r]
        out_diverged[i, 0] = diverged[r]
        if not with_reward:
            continue
        # the target row (TARGET): x_ref[g] (float64) and dqj_hat = joint_vel[g]; eq. (1)-(6) (envs/rewards.py)
        for j in range(X_REF_DIM):
            tgt[_T_XREF + j] = x_ref[g, j]
        for j in range(NUM_JOINTS):
            tgt[_T_DQJ + j] = joint_vel[g, j]
        if diverged[r]:
            total[i] = 0.0
            for j in range(NUM_TERMS):
                terms[j, i] = 0.0
        else:
            total[i] = rewards.reward_row(meas, tgt, reward_params, reward_at, terms, i)
        # the termination conditions (envs/terminations.py)
        fall = terminations.fell(meas, params, trunk_touch)
        drift = terminations.drifted(meas, tgt, params)
        limit = drift_limit[ci]
        if limit < np.inf:  # the clip's skill has a horizontal drift limit: base_pos is read only then
            x_hat, y_hat = base_pos[g, 0] - origin_xy[r, 0], base_pos[g, 1] - origin_xy[r, 1]
            far = terminations.drifted_from_reference(qpos[r, cols[_XY]], qpos[r, cols[_XY + 1]], x_hat, y_hat, limit)
            drift = drift or far
        terminated[i] = fall or drift or diverged[r]
        clip_end = terminations.clip_ended(clip_time[r], lengths[ci], loop[ci])
        truncated[i] = terminations.timed_out(step_count[r], params) or clip_end
        done[i] = terminated[i] or truncated[i]
        out32[0, i] = total[i]  # float64 -> float32, rounded to nearest as numpy's astype
        for j in range(NUM_TERMS):
            out32[1 + j, i] = terms[j, i]


@njit(cache=True, nogil=True)
def observe_kernel(rows: np.ndarray, *args) -> None:  # noqa: ANN002 (the arguments of _observe_rows after its scratch)
    """Measure, observe, and (``with_reward``) reward and terminate envs ``rows`` (k,), written into the outputs (k rows).

    The numpy oracle's ``_measure`` + ``get_observation`` + ``get_reward`` + ``get_termination`` (tests/oracle/imitation.py),
    for row r = rows[i] of the (B, ...) state arrays:
    - rotation R(q) of the trunk quaternion; r_g = -R[2, :]; trunk-frame velocity R^T v; yaw-frame
      velocity (forward, lateral, yaw rate (R omega)_z); tau and dtau = tau - tau_prev[r] (0 where
      fresh or not ``use_prev_tau``); with ``update_tau`` tau_prev[r] = tau; touch > 0 N.
    - robot_state (k, 30) f32 = q_j, dq_j, omega, r_g; observation (k, 30 + 19 pad) f32: the same 30, the
      window x_ref[t+1 .. t+N] of ``ext`` (E, 19) from row starts[clip] + local t, zeros to the end;
      privileged (k, 10) f32; reference (k, 19) = x_ref[g]; base_velocity (k, 3) f32; foot_contact (k, 4);
      clip index / time, skill, step count (k, 1), diverged (k, 1).
    - terms (5, k) float64 eq. (2)-(6) and total (k,) eq. (1), 0 where diverged; terminated (k,) (fall,
      drift (height, posture, joints; the trunk's horizontal distance from base_pos[g] - origin_xy[r] beyond
      drift_limit[clip], inf: off), diverged) and truncated (k,) (time limit, end of a non-looping clip);
      done (k,) = terminated | truncated; out32 (6, k) float32 = total, then the 5 terms (the env's float32
      outputs without six casts).

    Arguments after ``rows``: those of :func:`_observe_rows` after its scratch arrays, in its order.
    """
    _observe_rows(0, rows.shape[0], rows, np.empty(MEASUREMENT_DIM), np.empty(TARGET_DIM), *args)


@njit(cache=True, nogil=True, parallel=True)
def observe_kernel_parallel(rows: np.ndarray, threads: int, *args) -> None:  # noqa: ANN002
    """:func:`observe_kernel` with its rows split over numba's threads, one chunk for each of ``threads``
    (the caller's numba thread count; the same writes, row by row)."""
    k = rows.shape[0]
    chunks = max(1, min(k, threads))
    for c in prange(chunks):
        lo, hi = c * k // chunks, (c + 1) * k // chunks
        _observe_rows(lo, hi, rows, np.empty(MEASUREMENT_DIM), np.empty(TARGET_DIM), *args)


@njit(cache=True, nogil=True)
def noise_kernel(out: np.ndarray, draw: np.ndarray, scale: np.ndarray, posture: bool) -> None:
    """Table 2's observation noise in place on out (k, >= 30) float32, from standard normals draw (k, 30) float32.

    envs/transforms.py add_observation_noise: q_j, dq_j, omega += draw * std (float32); r_g rotated by the
    rotation vector draw[r_g] * posture (Rodrigues, float64) and renormalized.
    """
    for i in range(out.shape[0]):
        for j in range(ROBOT_STATE_DIM):
            if j < _S_RG or j >= _S_RG + 3:
                out[i, j] += draw[i, j] * scale[j]
        if not posture:
            continue
        k0 = np.float64(draw[i, _S_RG] * scale[_S_RG])
        k1 = np.float64(draw[i, _S_RG + 1] * scale[_S_RG + 1])
        k2 = np.float64(draw[i, _S_RG + 2] * scale[_S_RG + 2])
        v0, v1, v2 = np.float64(out[i, _S_RG]), np.float64(out[i, _S_RG + 1]), np.float64(out[i, _S_RG + 2])
        angle = np.sqrt(k0 * k0 + k1 * k1 + k2 * k2)
        a = max(angle, 1e-12)
        k0, k1, k2 = k0 / a, k1 / a, k2 / a
        cos, sin = np.cos(angle), np.sin(angle)
        dot = (k0 * v0 + k1 * v1 + k2 * v2) * (1.0 - cos)
        r0 = v0 * cos + (k1 * v2 - k2 * v1) * sin + k0 * dot
        r1 = v1 * cos + (k2 * v0 - k0 * v2) * sin + k1 * dot
        r2 = v2 * cos + (k0 * v1 - k1 * v0) * sin + k2 * dot
        n = max(np.sqrt(r0 * r0 + r1 * r1 + r2 * r2), 1e-12)
        out[i, _S_RG], out[i, _S_RG + 1], out[i, _S_RG + 2] = r0 / n, r1 / n, r2 / n


@njit(cache=True, nogil=True)
def episode_start_kernel(
    env_ids: np.ndarray, mass_normal: np.ndarray, mass_std: float, fixed_bodies: np.ndarray,
    size_normal: np.ndarray, size_std: float, fixed_geoms: np.ndarray, band_low: float, band_high: float,
    friction_draw: np.ndarray, u_clip: np.ndarray, clip_cdf: np.ndarray, u_start: np.ndarray,
    clip_index: np.ndarray, clip_time: np.ndarray, step_count: np.ndarray, fresh: np.ndarray,
    friction: np.ndarray, trunk_mass_scale: np.ndarray, trunk_body: int, origin_xy: np.ndarray,
    offsets: np.ndarray, lengths: np.ndarray, loop: np.ndarray, start_span: np.ndarray, base_pos: np.ndarray, base_quat: np.ndarray,
    joint_pos: np.ndarray, base_lin_vel: np.ndarray, base_ang_vel: np.ndarray, joint_vel: np.ndarray,
    root_qpos: np.ndarray, joint_qpos: np.ndarray, root_qvel: np.ndarray, joint_qvel: np.ndarray,
    mass_scale: np.ndarray, size_scale: np.ndarray, qpos: np.ndarray, qvel: np.ndarray,
) -> None:  # fmt: skip
    """The task's episode start for envs env_ids (k,) from the draws made by the caller (Imitation.initialize_episode):

    - scales (k, nbody) / (k, ngeom) = clip(1 + std * normal, band), 1 on fixed entries (mass_normal /
      size_normal of 0 rows: scale 1 everywhere); friction[env] = friction_draw (if k draws);
    - clip = searchsorted(clip_cdf, u_clip, side="right"), start frame floor(u_start * span) (span =
      start_span[clip]: ClipBank.start_span; no u_start: frame 0); clip_index, clip_time, step_count = 0, fresh, trunk mass scale,
      origin_xy[env] = the start frame's base_pos x, y;
    - qpos (k, nq), qvel (k, nv): the reference state at the start frame (Imitation.reference_state).
    """
    k = env_ids.shape[0]
    for i in range(k):
        e = env_ids[i]
        for j in range(mass_scale.shape[1]):
            v = 1.0
            if mass_normal.shape[0] > 0 and not fixed_bodies[j]:
                v = min(max(1.0 + mass_std * mass_normal[i, j], band_low), band_high)
            mass_scale[i, j] = v
        for j in range(size_scale.shape[1]):
            v = 1.0
            if size_normal.shape[0] > 0 and not fixed_geoms[j]:
                v = min(max(1.0 + size_std * size_normal[i, j], band_low), band_high)
            size_scale[i, j] = v
        if mass_normal.shape[0] > 0:
            trunk_mass_scale[e] = mass_scale[i, trunk_body]
        if friction_draw.shape[0] > 0:
            friction[e] = friction_draw[i]
        c = 0
        while c < clip_cdf.shape[0] - 1 and clip_cdf[c] <= u_clip[i]:
            c += 1
        t = 0
        if u_start.shape[0] > 0:
            t = np.int64(np.floor(u_start[i] * start_span[c]))
        clip_index[e], clip_time[e], step_count[e], fresh[e] = c, t, 0, True
        g = offsets[c] + local_time(c, t, lengths, loop)
        origin_xy[e, 0], origin_xy[e, 1] = base_pos[g, 0], base_pos[g, 1]
        qpos[i, :] = 0.0
        qvel[i, :] = 0.0
        for j in range(3):
            qpos[i, root_qpos[j]] = base_pos[g, j] * (1.0 if j == 2 else 0.0)
            qvel[i, root_qvel[j]] = base_lin_vel[g, j]
            qvel[i, root_qvel[3 + j]] = base_ang_vel[g, j]
        for j in range(4):
            qpos[i, root_qpos[3 + j]] = base_quat[g, j]
        for j in range(NUM_JOINTS):
            qpos[i, joint_qpos[j]] = joint_pos[g, j]
            qvel[i, joint_qvel[j]] = joint_vel[g, j]


@njit(cache=True, nogil=True)
def reset_writes_kernel(
    ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, reset_row: np.ndarray, state: np.ndarray,
    warning: np.ndarray, warnings_seen: np.ndarray, qpos_rows: np.ndarray, qvel_rows: np.ndarray, ctrl_rows: np.ndarray,
    actuators: np.ndarray, joint_qpos: np.ndarray,
    mass_scale: np.ndarray, nominal_mass: np.ndarray, nominal_inertia: np.ndarray, body_mass: np.ndarray, body_inertia: np.ndarray,
    size_scale: np.ndarray, nominal_size: np.ndarray, nominal_rbound: np.ndarray, nominal_aabb: np.ndarray,
    geom_size: np.ndarray, geom_rbound: np.ndarray, geom_aabb: np.ndarray,
    mu: np.ndarray, floor_geom: int, geom_friction: np.ndarray,
) -> None:  # fmt: skip
    """BatchedPhysics' reset writes for sorted envs ids (k,) (envs/physics.py reset_envs): geom sizes (size_scale
    (k, ngeom), none if 0 rows), body masses and inertias (mass_scale (k, nbody)), the floor friction (mu (k,)),
    then the state: mj_resetData's row, warnings 0, qpos (k, nq), qvel (k, nv), ctrl = the joint positions."""
    for i in range(ids.shape[0]):
        e = ids[i]
        if size_scale.shape[0] > 0:
            for g in range(size_scale.shape[1]):
                s = size_scale[i, g]
                for j in range(3):
                    geom_size[e, g, j] = nominal_size[g, j] * s
                geom_rbound[e, g] = nominal_rbound[g] * s
                for j in range(3):
                    geom_aabb[e, g, j] = nominal_aabb[g, j]
                    geom_aabb[e, g, 3 + j] = nominal_aabb[g, 3 + j] * s
        if mass_scale.shape[0] > 0:
            for b in range(mass_scale.shape[1]):
                s = mass_scale[i, b]
                body_mass[e, b] = nominal_mass[b] * s
                for j in range(3):
                    body_inertia[e, b, j] = nominal_inertia[b, j] * s
        if mu.shape[0] > 0:
            geom_friction[e, floor_geom, 0] = mu[i]
        state[e, :] = reset_row
        warning[e, :, :] = 0
        warnings_seen[e] = 0
        qpos_rows[e, :] = qpos[i]
        qvel_rows[e, :] = qvel[i]
        for j in range(actuators.shape[0]):
            ctrl_rows[e, actuators[j]] = qpos[i, joint_qpos[j]]


@njit(cache=True, nogil=True)
def controls_kernel(
    ctrl: np.ndarray, actuators: np.ndarray, q_des: np.ndarray, xfrc: np.ndarray, trunk_body: int, wrench: np.ndarray, push: int
) -> None:
    """BatchedPhysics.step's writes before the call: ctrl[:, actuators] = q_des (B, 12); push 1: the trunk's
    xfrc_applied = wrench (B, 6); push 2: cleared to 0; push 0: left as it is."""
    for i in range(q_des.shape[0]):
        for j in range(actuators.shape[0]):
            ctrl[i, actuators[j]] = q_des[i, j]
        if push == 1:
            for j in range(6):
                xfrc[i, trunk_body, j] = wrench[i, j]
        elif push == 2:
            for j in range(6):
                xfrc[i, trunk_body, j] = 0.0


@njit(cache=True, nogil=True)
def divergence_kernel(
    warning: np.ndarray, column: int, warnings_seen: np.ndarray, failed: np.ndarray, qpos: np.ndarray, qvel: np.ndarray
) -> np.ndarray:
    """BatchedPhysics.step's flags after the call, (B,) bool: an env's warning count (warning (B, nwarn, 2)
    summed over column ``column``) rose past warnings_seen (then updated in place), it failed, or the sum
    of its qpos and qvel is not finite (NaN/inf anywhere)."""
    b = warning.shape[0]
    diverged = np.empty(b, dtype=np.bool_)
    for i in range(b):
        count = 0
        for j in range(warning.shape[1]):
            count += warning[i, j, column]
        d = count > warnings_seen[i] or failed[i]
        warnings_seen[i] = count
        total_q, total_v = 0.0, 0.0
        for j in range(qpos.shape[1]):
            total_q += qpos[i, j]
        for j in range(qvel.shape[1]):
            total_v += qvel[i, j]
        diverged[i] = d or not np.isfinite(total_q + total_v)
    return diverged


@njit(cache=True, nogil=True)
def push_reset_kernel(
    env_ids: np.ndarray, u_interval: np.ndarray, dt: float, wait: np.ndarray, left: np.ndarray, wrench: np.ndarray
) -> None:
    """Pushes.reset in place for env_ids (k,): no push (left 0, wrench 0), the next after
    max(1, round(u / dt)) steps (round half to even, as np.round) of the U(interval) draws u (k,) s."""
    for i in range(env_ids.shape[0]):
        e = env_ids[i]
        left[e] = 0
        wrench[e, :] = 0.0
        wait[e] = np.int64(max(1.0, np.rint(u_interval[i] / dt)))


@njit(cache=True, nogil=True)
def sorted_in_range(ids: np.ndarray, n: int) -> bool:
    """Whether ids (k,) increase strictly and lie in [0, n) (then they are sorted and unique)."""
    for i in range(ids.shape[0]):
        if ids[i] < 0 or ids[i] >= n or (i > 0 and ids[i] <= ids[i - 1]):
            return False
    return True


def compiled_in() -> str:
    """The fingerprint of what the kernels compile in from other modules: the layouts, platform/actions.py, the
    reward terms (envs/rewards.py) and the termination conditions (envs/terminations.py)."""
    sources = "".join(hashlib.sha256(Path(m.__file__).read_bytes()).hexdigest()[:16] for m in (actions, rewards, terminations))
    return layouts_fingerprint() + ":" + sources


def _check_cache() -> None:
    """Empty the compiled cache of this module's kernels, of the reward terms and of the termination conditions when
    the layouts, platform/actions.py, envs/rewards.py or envs/terminations.py changed since it was written: numba
    keys its cache on each function's file and bytecode, not on the module constants it compiles in, nor on the
    functions of other files it compiles into a kernel. Their fingerprint is kept beside the cache files (numba's
    own cache folder for this file)."""
    candidates = [*globals().values(), *vars(rewards).values(), *(t.fn for t in rewards.TERMS.values()),
                  *vars(terminations).values()]
    dispatchers = [v for v in candidates if isinstance(v, numba.core.dispatcher.Dispatcher) and v._cache is not None]
    own = [d for d in dispatchers if d.py_func.__module__ == __name__]
    if not own:
        return
    stamp = Path(own[0]._cache.cache_path) / "kernels.layouts"
    want = compiled_in()
    try:
        if stamp.read_text() == want:
            return
    except OSError:
        pass
    try:
        for d in dispatchers:
            d._cache.flush()  # an empty index: the next call compiles and saves anew
        with written_whole(stamp) as tmp:
            tmp.write_text(want)
    except OSError:
        pass  # a read-only cache folder: numba then does not cache here either


_check_cache()
