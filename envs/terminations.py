"""The episode's termination conditions (`task.termination`): each condition one named row function, defined once.

A condition maps one env's measurement ``m`` (a platform/layouts.py MEASUREMENT row), its reference target ``ref``
(a TARGET row) and the constants ``params`` (a KERNEL_PARAMS array: envs/kernels.py pack_params fills it from
conf/task/imitation.yaml) to a bool. A fall or a drift terminates the episode, as a divergence of the physics does;
the time limit and the end of a non-looping clip truncate it. The env kernel (envs/kernels.py, the observe kernel)
composes these for each env, and numba compiles them into it; the numpy oracle (tests/oracle/imitation.py) is the
independent copy the kernel is tested against.

A condition evaluates all its comparisons and joins them with ``|``, not ``or``: no branch per comparison. Measured
on 256 rows that cross the thresholds at random (2-core machine, hot caches): the observe kernel takes 116 us with
``or``, 102 us with ``|``, 100 us with the conditions written inline; on rows that cross none, the same 98 us.

Notation follows the paper: h (trunk height, m), r_g (unit gravity direction in the trunk frame), q_j (joint
positions, rad); hats are the reference.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from envs.rewards import squared_error
from platform.layouts import KERNEL_PARAMS, MEASUREMENT, TARGET

# where each quantity sits in a measurement row, a target row and the constants (numba compiles them in)
_H, _RG, _QJ = (MEASUREMENT.offset(n) for n in ("height", "r_g", "q_j"))
_H_HAT, _RG_HAT, _QJ_HAT = (TARGET.offset(n) for n in ("h_hat", "rg_hat", "qj_hat"))
_MIN_H, _COS_TILT, _TRUNK, _MAX_H, _MAX_B, _MAX_Q, _STEPS = (
    KERNEL_PARAMS.offset(n) for n in ("min_height", "cos_max_tilt", "trunk_contact", "max_height_error",
                                      "max_posture_error_sq", "max_joint_error_sq", "episode_steps"))  # fmt: skip
NUM_JOINTS = MEASUREMENT.field("q_j").size


@njit(cache=True, nogil=True, inline="always")
def fell(m: np.ndarray, params: np.ndarray, trunk_touch: bool) -> bool:
    """A fall: h < min_height (m); or the trunk z axis tilted beyond max_tilt (rad) from world z, i.e.
    -r_g[z] = cos(tilt) < cos_max_tilt; or, where ``params`` switches trunk_contact on (1), the trunk touches
    something (``trunk_touch``: its touch sensor reads > 0 N)."""
    return (m[_H] < params[_MIN_H]) | (-m[_RG + 2] < params[_COS_TILT]) | ((params[_TRUNK] > 0.0) & trunk_touch)


@njit(cache=True, nogil=True, inline="always")
def drifted(m: np.ndarray, ref: np.ndarray, params: np.ndarray) -> bool:
    """A drift from the reference: |h - h_hat| > max_height_error (m); or ||r_g - rg_hat||^2 >
    max_posture_error_sq (max_posture_error squared); or sum_j (q_j - qj_hat)^2 > max_joint_error_sq (rad^2:
    12 max_joint_error^2, an RMS joint error beyond max_joint_error rad)."""
    e_h = m[_H] - ref[_H_HAT]
    e_b = squared_error(m, _RG, ref, _RG_HAT, 3)
    e_q = squared_error(m, _QJ, ref, _QJ_HAT, NUM_JOINTS)
    return (abs(e_h) > params[_MAX_H]) | (e_b > params[_MAX_B]) | (e_q > params[_MAX_Q])


@njit(cache=True, nogil=True, inline="always")
def drifted_from_reference(x: float, y: float, x_hat: float, y_hat: float, limit: float) -> bool:
    """The horizontal drift limit (`task.termination.max_base_drift`, per skill): the trunk's horizontal position
    (x, y) and the reference's (x_hat, y_hat), both in m from the episode's start, further apart than ``limit``
    (m). An infinite limit is off (never a drift)."""
    dx, dy = x - x_hat, y - y_hat
    return limit < np.inf and dx * dx + dy * dy > limit * limit


@njit(cache=True, nogil=True, inline="always")
def timed_out(step_count: int, params: np.ndarray) -> bool:
    """The time limit: the episode has run episode_steps policy steps (``step_count`` >= episode_steps)."""
    return step_count >= params[_STEPS]


@njit(cache=True, nogil=True, inline="always")
def clip_ended(clip_time: int, length: int, loop: bool) -> bool:
    """The end of the clip: a non-looping clip of ``length`` frames at its last frame (clip time >= L - 1); a
    looping clip never ends (it wraps)."""
    return (not loop) and clip_time >= length - 1
