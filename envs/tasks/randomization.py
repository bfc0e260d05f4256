"""Domain randomization of the simulated robot and ground (paper Table 2) and random trunk pushes.

Sampled per episode, at reset, for exactly the environments being reset (``env_ids``):
per-body mass (and inertia) scale ~ N(1, mass_std), per-geom size scale ~ N(1, size_std),
floor friction ~ U(low, high), each leg joint's damping scale ~ U(low, high). Scales multiply the model's NOMINAL values (the physics keeps
copies), so they never compound across episodes. The world body and the floor plane keep scale 1.

Pushes: each environment waits an interval ~ U(interval) s, then a wrench is applied to the trunk
for a duration ~ U(duration) s: a horizontal force of magnitude ~ U(0, force_max) N in a uniform
direction, and a torque of magnitude ~ U(0, torque_max) N m about a uniformly random axis.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from envs.config import PushConfig, RandomizationConfig
from platform.go1 import NUM_JOINTS
from envs.kernels import push_reset_kernel, push_schedule_kernel

#: Scales are clipped to this band so that a far tail sample can never make a mass or size <= 0.
SCALE_BAND = (0.5, 1.5)


@dataclasses.dataclass(frozen=True)
class DomainSample:
    """One draw for k environments: mass_scale (k, nbody), size_scale (k, ngeom), friction (k,) or None,
    damping_scale (k, 12) (leg joints, the robot's joint order) or None."""

    mass_scale: np.ndarray
    size_scale: np.ndarray
    friction: np.ndarray | None
    damping_scale: np.ndarray | None = None


def _scales(rng: np.random.Generator, std: float, shape: tuple[int, int], keep: np.ndarray) -> np.ndarray:
    """N(1, std) scales (k, n); columns where ``keep`` (n,) is True stay exactly 1."""
    if std == 0.0:
        return np.ones(shape)
    scale = np.clip(1.0 + std * rng.standard_normal(shape), *SCALE_BAND)
    scale[:, keep] = 1.0
    return scale


def sample_domain(
    cfg: RandomizationConfig,
    k: int,
    fixed_bodies: np.ndarray,
    fixed_geoms: np.ndarray,
    rng: np.random.Generator,
) -> DomainSample:
    """Draw Table 2's model parameters for k environments.

    fixed_bodies (nbody,) / fixed_geoms (ngeom,) bool: entries that are never scaled (world, floor).
    """
    mass = _scales(rng, cfg.mass_std, (k, fixed_bodies.shape[0]), fixed_bodies)
    size = _scales(rng, cfg.size_std, (k, fixed_geoms.shape[0]), fixed_geoms)
    friction = None
    if cfg.friction is not None:
        low, high = cfg.friction
        friction = rng.uniform(low, high, size=k)
    return DomainSample(mass, size, friction, joint_damping_scales(cfg, k, rng))


def joint_damping_scales(cfg: RandomizationConfig, k: int, rng: np.random.Generator) -> np.ndarray | None:
    """(k, 12) scales of the leg joints' damping ~ U(cfg.joint_damping), or None (no draw) where it is not randomized."""
    if cfg.joint_damping is None:
        return None
    return rng.uniform(cfg.joint_damping[0], cfg.joint_damping[1], size=(k, NUM_JOINTS))


class Pushes:
    """Per-environment push schedule, advanced once per policy step; all state is (B,) arrays."""

    def __init__(self, cfg: PushConfig, num_envs: int, dt: float) -> None:
        self.cfg = cfg
        self.dt = dt
        self.wait = np.zeros(num_envs, dtype=np.int64)  # policy steps until the next push starts
        self.left = np.zeros(num_envs, dtype=np.int64)  # policy steps the current push still lasts
        self.wrench = np.zeros((num_envs, 6))  # world force (N) and torque (N m) on the trunk

    def _steps(self, span: tuple[float, float], k: int, rng: np.random.Generator) -> np.ndarray:
        return np.maximum(1, np.round(rng.uniform(span[0], span[1], size=k) / self.dt)).astype(np.int64)

    def reset(self, env_ids: np.ndarray, rng: np.random.Generator) -> None:
        """A fresh schedule for env_ids (k,): no push now, the first after max(1, round(U(interval) / dt)) steps
        (one draw, the writes in one compiled call: envs/kernels.py push_reset_kernel)."""
        u = rng.uniform(self.cfg.interval[0], self.cfg.interval[1], size=env_ids.shape[0])
        push_reset_kernel(np.asarray(env_ids, dtype=np.int64), u, self.dt, self.wait, self.left, self.wrench)

    def _sample_wrench(self, k: int, rng: np.random.Generator) -> np.ndarray:
        angle = rng.uniform(0.0, 2.0 * np.pi, size=k)
        force = rng.uniform(0.0, self.cfg.force_max, size=k)
        axis = rng.standard_normal((k, 3))
        axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
        torque = rng.uniform(0.0, self.cfg.torque_max, size=k)[:, None] * axis
        return np.concatenate([np.stack([force * np.cos(angle), force * np.sin(angle), np.zeros(k)], -1), torque], 1)

    def step(self, rng: np.random.Generator) -> np.ndarray:
        """Advance one policy step (the schedule's arithmetic in one compiled call: envs/kernels.py
        push_schedule_kernel: a finished push's wrench is zeroed, the waits count down); the pushes that start
        now draw their wrench and duration. Returns the wrench (B, 6) to apply during the step."""
        return self._start(push_schedule_kernel(self.wait, self.left, self.wrench), rng)

    def _start(self, start: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Start the pushes of envs ``start`` (n,) (their wrench and duration, the wait after); the wrench (B, 6)."""
        if start.size:
            self.wrench[start] = self._sample_wrench(start.size, rng)
            self.left[start] = self._steps(self.cfg.duration, start.size, rng)
            self.wait[start] = self.left[start] + self._steps(self.cfg.interval, start.size, rng)
        return self.wrench
