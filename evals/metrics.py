"""Tracking errors per step, their RMSE, and the RMSE per predictability bin (the paper's Fig. 8).

Per-step errors (B, T), the definitions every figure and table of the report uses:
- velocity (m/s): the Euclidean norm of the (forward, lateral) velocity error in the yaw frame,
  ``|v_xy - v_hat_xy|``; the yaw rate is reported on its own (rad/s), not mixed into m/s;
- joint (rad): the root mean square over the 12 joints, ``sqrt(mean_j (q_j - qj_hat)^2)``;
- posture (rad): the angle between the robot's and the reference's gravity directions in the
  trunk frame, ``arccos(r_g . rg_hat)`` (the paper's section 5.5, as an angle).
An RMSE is ``sqrt(mean of e_t^2)`` over the steps that count (alive, and in the mask or bin).

One diagnostic splits the velocity error by time scale: ``velocity_drift_error`` is the norm of the
velocity error vector averaged over a centred window (0.3 s: about one stride of a trot), so it keeps
the slow part (the robot walking too fast or too slow, or veering) and drops the oscillation within a
stride (the instantaneous trunk velocity of a legged robot swings with every footfall, while the
reference's finite-difference velocity is smooth). The headline ``velocity_rmse_mps`` is not changed.
Another gives its sign: ``forward_velocity_bias_mps``, the mean forward error (negative: the robot walks
slower than its reference), overall and on the steps whose reference walks slowly (0.1-0.5 m/s).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from evals.tracking import TrackingLog

METRICS = ("velocity", "joint", "posture")
SLOW_SPEED = (0.1, 0.5)  # m/s: the reference's forward speed of the slow walks (the library's "slow" states: 0.4)


def velocity_error(log: TrackingLog) -> np.ndarray:
    """(B, T) m/s: norm of the forward/lateral velocity error."""
    return np.linalg.norm(log.velocity[..., :2] - log.velocity_ref[..., :2], axis=-1)


def velocity_drift_error(log: TrackingLog, window_s: float = 0.3) -> np.ndarray:
    """(B, T) m/s: norm of the (forward, lateral) velocity error averaged over a centred window of
    ``window_s`` (steps t - w//2 .. t + w - w//2 - 1, w = round(window_s / dt)), over the alive steps
    of the window only (an episode's end is never averaged with what follows it)."""
    w = max(1, int(round(window_s / log.dt)))
    err = (log.velocity[..., :2] - log.velocity_ref[..., :2]) * log.alive[..., None]  # (B, T, 2)
    alive = log.alive.astype(np.float64)
    steps = err.shape[1]
    lo = np.clip(np.arange(steps) - w // 2, 0, steps)
    hi = np.clip(np.arange(steps) + (w - w // 2), 0, steps)
    c_err = np.concatenate([np.zeros_like(err[:, :1]), np.cumsum(err, axis=1)], axis=1)  # (B, T + 1, 2)
    c_alive = np.concatenate([np.zeros_like(alive[:, :1]), np.cumsum(alive, axis=1)], axis=1)
    count = c_alive[:, hi] - c_alive[:, lo]
    mean = (c_err[:, hi] - c_err[:, lo]) / np.maximum(count, 1.0)[..., None]
    return np.linalg.norm(mean, axis=-1)


def forward_velocity_bias(log: TrackingLog, mask: np.ndarray, speed: tuple[float, float] | None = None) -> float:
    """m/s: mean of (v_forward - v_hat_forward) over the counted steps (``mask``), optionally only where
    the reference's forward speed lies in ``speed`` = [low, high); NaN if no step counts."""
    err = log.velocity[..., 0] - log.velocity_ref[..., 0]
    if speed is not None:
        mask = mask & (log.velocity_ref[..., 0] >= speed[0]) & (log.velocity_ref[..., 0] < speed[1])
    n = int(mask.sum())
    return float(np.sum(np.where(mask, err, 0.0)) / n) if n else float("nan")


def yaw_rate_error(log: TrackingLog) -> np.ndarray:
    """(B, T) rad/s: absolute yaw-rate error."""
    return np.abs(log.velocity[..., 2] - log.velocity_ref[..., 2])


def joint_error(log: TrackingLog) -> np.ndarray:
    """(B, T) rad: RMS over the 12 joints of q_j - qj_hat."""
    return np.sqrt(np.mean((log.joint_pos - log.joint_ref) ** 2, axis=-1))


def posture_error(log: TrackingLog) -> np.ndarray:
    """(B, T) rad: angle arccos(r_g . rg_hat) between the two (normalized) gravity directions."""
    r_g = log.r_g / np.maximum(np.linalg.norm(log.r_g, axis=-1, keepdims=True), 1e-9)
    rg_hat = log.rg_hat / np.maximum(np.linalg.norm(log.rg_hat, axis=-1, keepdims=True), 1e-9)
    return np.arccos(np.clip(np.sum(r_g * rg_hat, axis=-1), -1.0, 1.0))


def step_errors(log: TrackingLog) -> dict[str, np.ndarray]:
    """The three Fig. 8 errors per step, {metric: (B, T)}."""
    return {"velocity": velocity_error(log), "joint": joint_error(log), "posture": posture_error(log)}


def rmse(errors: np.ndarray, mask: np.ndarray | None = None) -> float:
    """sqrt(mean(errors^2)) over the True entries of ``mask`` (all if None); NaN if none count."""
    errors = np.asarray(errors, dtype=np.float64)
    mask = np.ones(errors.shape, dtype=bool) if mask is None else np.broadcast_to(mask, errors.shape)
    n = int(mask.sum())
    return float(np.sqrt(np.sum(np.where(mask, errors, 0.0) ** 2) / n)) if n else float("nan")


def _combined_mask(log: TrackingLog, mask: np.ndarray | None) -> np.ndarray:
    return log.alive if mask is None else log.alive & np.broadcast_to(mask, log.alive.shape)


def tracking_metrics(log: TrackingLog, mask: np.ndarray | None = None) -> dict[str, float]:
    """Summary figures of a rollout.

    Args:
        log: the rollout (B envs x T steps).
        mask: optional (B, T) or (T,) bool: which steps count (combined with ``log.alive``).
    Returns:
        fall_rate (fraction of the B episodes that terminated: fall or drift), velocity_rmse_mps,
        velocity_drift_rmse_mps (the 0.3 s-averaged velocity error: module docstring), forward_velocity_bias_mps
        and slow_forward_velocity_bias_mps (its sign, overall and at reference speeds 0.1-0.5 m/s), yaw_rate_rmse_radps, joint_rmse_rad, posture_rmse_rad, mean_reward (per counted step),
        steps (counted), episodes (B), mean_episode_s.
    """
    m = _combined_mask(log, mask)
    counted = int(m.sum())
    return {
        "fall_rate": float(np.mean(log.fell)) if log.num_envs else float("nan"),
        "velocity_rmse_mps": rmse(velocity_error(log), m),
        "velocity_drift_rmse_mps": rmse(velocity_drift_error(log), m),
        "forward_velocity_bias_mps": forward_velocity_bias(log, m),
        "slow_forward_velocity_bias_mps": forward_velocity_bias(log, m, SLOW_SPEED),
        "yaw_rate_rmse_radps": rmse(yaw_rate_error(log), m),
        "joint_rmse_rad": rmse(joint_error(log), m),
        "posture_rmse_rad": rmse(posture_error(log), m),
        "mean_reward": float(np.sum(np.where(m, log.reward, 0.0)) / counted) if counted else float("nan"),
        "steps": counted,
        "episodes": log.num_envs,
        "mean_episode_s": float(np.mean(log.episode_steps) * log.dt),
    }


def assign_bins(pred_error: np.ndarray, edges: Sequence[float]) -> np.ndarray:
    """Bin index per step: k where edges[k] <= e < edges[k+1]; -1 below edges[0]; K (= len(edges)-1)
    at or above edges[-1] (the paper's bins stop at 0.60: such steps are counted apart, in no bin);
    NaN (no prediction available) gives -1.
    """
    edges = np.asarray(edges, dtype=np.float64)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError(f"bin edges must be a strictly increasing list of >= 2 numbers, got {edges.tolist()}")
    e = np.asarray(pred_error, dtype=np.float64)
    idx = np.searchsorted(edges, e, side="right") - 1  # e in [edges[k], edges[k+1]) -> k
    idx = np.where(e >= edges[-1], edges.size - 1, idx)
    return np.where(np.isnan(e), -1, idx).astype(np.int64)


def rmse_by_bin(
    errors: np.ndarray,
    bins_per_step: np.ndarray,
    edges: Sequence[float],
    mask: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """RMSE of ``errors`` per predictability bin.

    Args:
        errors: (B, T) or (T,) per-step tracking errors.
        bins_per_step: the predictability error of each step (same shape, or (T,) broadcast over B).
        edges: K+1 increasing bin edges, e.g. (0.0, 0.05, 0.30, 0.60).
        mask: optional bool, broadcastable to ``errors``: which steps count.
    Returns:
        (rmse (K,), counts (K,)): NaN where a bin holds no step; steps outside [edges[0], edges[-1])
        are in no bin.
    """
    errors = np.asarray(errors, dtype=np.float64)
    idx = np.broadcast_to(assign_bins(bins_per_step, edges), errors.shape)
    valid = np.ones(errors.shape, bool) if mask is None else np.broadcast_to(mask, errors.shape)
    k = len(edges) - 1
    values = np.full(k, np.nan)
    counts = np.zeros(k, dtype=np.int64)
    for b in range(k):  # K = 3 bins: a loop over bins, not over steps
        sel = valid & (idx == b)
        counts[b] = int(sel.sum())
        values[b] = rmse(errors, sel)
    return values, counts

