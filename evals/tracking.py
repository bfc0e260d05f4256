"""The tracking log: what a closed-loop rollout recorded, one episode per row, as numpy arrays.

Numpy only, so that whatever records a rollout (the TorchRL rollout in evals/rollout.py, the
controller runtime's ``python -m platform.play``) is scored by the same metrics (evals/metrics.py,
evals/skills.py).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from envs.robot_state import Q_J, R_G
from platform import actions, go1
from platform.motion.clip import QJ_HAT, RG_HAT, V_HAT, Clip

@dataclasses.dataclass
class TrackingLog:
    """One episode per environment, B environments, T policy steps (dt seconds each).

    Shapes: (B, T, ...) for per-step arrays; ``alive[b, t]`` is True while step ``t`` belongs to
    environment b's first episode. Units: m/s, rad/s, rad, the env's reward units.
    """

    dt: float
    velocity: np.ndarray  # (B, T, 3) robot: forward, lateral (yaw frame, m/s), yaw rate (rad/s)
    reference: np.ndarray  # (B, T, 19) x_ref this step's reward used
    robot_state: np.ndarray  # (B, T, 30) q_j, dq_j, trunk angular velocity, r_g
    action: np.ndarray  # (B, T, 12) the action the policy sent on step t (desired joint positions)
    foot_contact: np.ndarray  # (B, T, 4) bool, FR FL RR RL
    reward: np.ndarray  # (B, T)
    terminated: np.ndarray  # (B, T) bool
    truncated: np.ndarray  # (B, T) bool
    alive: np.ndarray  # (B, T) bool
    clip_index: np.ndarray  # (B, T) int64 (-1 where the env does not report it)
    clip_time: np.ndarray  # (B, T) int64 frame on the clip (-1 where the env does not report it)
    trunk_pos: np.ndarray  # (B, T, 3) trunk position, world frame (m); NaN where the env has no physics
    trunk_quat: np.ndarray  # (B, T, 4) trunk orientation, world frame (w x y z); NaN likewise
    foot_height: np.ndarray  # (B, T, 4) foot sphere's lowest point above z = 0 (m), FR FL RR RL; NaN likewise

    @property
    def num_envs(self) -> int:
        return int(self.reward.shape[0])

    @property
    def num_steps(self) -> int:
        return int(self.reward.shape[1])

    @property
    def velocity_ref(self) -> np.ndarray:
        """(B, T, 3) v_hat: forward, lateral (m/s), yaw rate (rad/s)."""
        return self.reference[..., V_HAT]

    @property
    def joint_pos(self) -> np.ndarray:
        """(B, T, 12) q_j, rad."""
        return self.robot_state[..., Q_J]

    @property
    def joint_ref(self) -> np.ndarray:
        """(B, T, 12) qj_hat, rad."""
        return self.reference[..., QJ_HAT]

    @property
    def r_g(self) -> np.ndarray:
        """(B, T, 3) unit gravity direction in the trunk frame (robot)."""
        return self.robot_state[..., R_G]

    @property
    def rg_hat(self) -> np.ndarray:
        """(B, T, 3) unit gravity direction in the trunk frame (reference)."""
        return self.reference[..., RG_HAT]

    @property
    def trunk_pitch(self) -> np.ndarray:
        """(B, T) trunk pitch (rad), nose up positive: ``pitch_up_rad`` of the robot's r_g."""
        return pitch_up_rad(self.r_g)

    @property
    def fell(self) -> np.ndarray:
        """(B,) bool: the episode ended by termination (fall or drift from the reference)."""
        return np.any(self.terminated & self.alive, axis=1)

    @property
    def episode_steps(self) -> np.ndarray:
        """(B,) int: steps each environment's episode lasted within the rollout."""
        return self.alive.sum(axis=1)


def pitch_up_rad(r_g: np.ndarray) -> np.ndarray:
    """Trunk pitch, nose up positive (rad), from the gravity direction in the trunk frame (..., 3).

    The elevation of the trunk's x axis above the horizontal (the ZYX Euler pitch, and what
    ``python -m platform.motion stats`` calls ``max_pitch_deg``): pitching the nose up by theta
    gives r_g = (-sin theta, ., .), so theta = arcsin(-r_g_x). Unlike atan2(-r_g_x, -r_g_z) it does
    not grow with roll (a 34 degree pitch with 20 degrees of roll stays 34, not 35.7).
    """
    return np.arcsin(np.clip(-r_g[..., 0], -1.0, 1.0))


def concat_logs(logs: list[TrackingLog]) -> TrackingLog:
    """Stack logs of equal length along the environment axis (e.g. several seeds)."""
    if not logs:
        raise ValueError("concat_logs: no logs given")
    steps = {log.num_steps for log in logs}
    if len(steps) != 1:
        raise ValueError(f"concat_logs: logs have different lengths {sorted(steps)}")
    fields = {f.name for f in dataclasses.fields(TrackingLog)} - {"dt"}
    return TrackingLog(dt=logs[0].dt, **{n: np.concatenate([getattr(g, n) for g in logs], axis=0) for n in fields})


@dataclasses.dataclass
class ScenarioEval:
    """One policy on one scenario: a TrackingLog per evaluation seed and the reference's
    per-frame predictability error (F,) (NaN where not computed)."""

    policy: str
    horizon: int
    scenario: str
    study: bool
    seeds: list[int]
    logs: list[TrackingLog]
    frame_error: np.ndarray
    reference: Clip
    action_mode: str  # task.action_mode of the run (platform/actions.py)
    action_scale: float  # task.action_scale, rad per unit action

    def joint_targets(self, log: TrackingLog) -> np.ndarray:
        """(B, T, 12) q_des (rad) the env derived from the action, as envs/tasks/imitation.py does:
        absolute: nominal pose + scale * a; residual: qj_hat[t+1] + scale * a; clipped to the joint ranges."""
        base = actions.action_base(self.action_mode, go1.STAND_JOINTS, log.joint_ref)
        return actions.joint_targets(base, log.action, self.action_scale, go1.JOINT_LOWER, go1.JOINT_UPPER)

    def step_pred_error(self, log: TrackingLog) -> np.ndarray:
        """(B, T) predictability error of the reference frame each step tracked (by clip_time)."""
        frames = self.frame_error.shape[0]
        t = log.clip_time
        fallback = np.broadcast_to(np.arange(1, log.num_steps + 1)[None, :], t.shape)
        idx = np.clip(np.where(t >= 0, t, fallback), 0, frames - 1)
        return self.frame_error[idx]
