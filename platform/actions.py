"""The action map: a policy's action ``a`` (..., 12) to the joint targets ``q_des`` (rad) of the PD servos.

    q_des = clip(base + action_scale * a, joint_lower, joint_upper)
    base  = the default pose (task.action_mode absolute) | qj_hat[t+1], the reference's next joints (residual)

One copy for every user of it: the tests' numpy oracle of the task (tests/oracle/imitation.py), the task's numba kernel
(envs/kernels.py compiles :func:`joint_targets`), the evaluation's torques and the controller runtime
(platform/deploy/controller.py). numpy only, so the runtime imports it without the training stack.
"""

from __future__ import annotations

import numpy as np

#: task.action_mode's values
ACTION_MODES = ("absolute", "residual")


def joint_targets(base: np.ndarray, action: np.ndarray, scale: float, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """q_des (..., 12) rad = clip(base + scale * action, lower, upper); a NaN action gives a NaN target (as np.clip),
    which the physics then reports as a divergence. numba compiles this function as it is (envs/kernels.py)."""
    return np.clip(base + scale * action, lower, upper)


def action_base(mode: str, default_pose: np.ndarray, next_reference_joints: np.ndarray) -> np.ndarray:
    """The base the action adds to: the default pose (``absolute``) or qj_hat[t+1] (``residual``), in rad."""
    if mode == "absolute":
        return default_pose
    if mode == "residual":
        return next_reference_joints
    raise ValueError(f"action_mode={mode!r}; allowed: {', '.join(ACTION_MODES)}")
