"""The dm_control door: the SAME batched task as a genuine ``dm_control.rl.control.Environment`` (B = 1).

``make_dm_control_env(cfg, clips, seed)`` (re-exported by envs.factory) builds a
``dm_control.mujoco.Physics`` from the same MJCF and robot config as BatchedPhysics, and a
``base.Task`` adapter (:class:`ImitationTaskAdapter`) that calls the batched task with one
environment through :class:`SinglePhysics`, a batch-of-one view exposing the BatchedPhysics
surface the task reads. ``n_sub_steps`` = 4 (400 Hz physics, 100 Hz control). Use it with
dm_control's viewer (``from dm_control import viewer; viewer.launch(env)``) or TorchRL's
``DMControlWrapper``.

Observation dict: the task's entries (observation (30 + 19 * pad_to), robot_state, reference_window padded to
pad_to, ...), the observation noised by the same function as the TorchRL transform. The episode ends as in the
batched env: termination gives discount 0, truncation (time limit, end of a non-looping clip) discount 1.
Divergence raises dm_control's PhysicsError (its own convention; the batched env recovers instead).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
import torch
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco.wrapper import MjModel as DmMjModel
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs
from omegaconf import DictConfig

from envs.config import has_noise, parse_env_settings
from envs.tasks import build_task
from platform.go1 import NUM_JOINTS
from envs.go1.robot import RobotConfig, RobotIndex, load_model
from envs.transforms import add_observation_noise
from platform.motion.clip import Clip

SUBSTEPS = 4


class SinglePhysics:
    """A batch-of-one view of a dm_control Physics with the BatchedPhysics surface (B = 1)."""

    num_envs = 1

    def __init__(self, physics: dm_mujoco.Physics) -> None:
        self.physics = physics
        model = physics.model.ptr
        self.index = RobotIndex.from_model(model)
        self.nominal_body_mass = model.body_mass.copy()
        self.nominal_body_inertia = model.body_inertia.copy()
        self.nominal_geom_size = model.geom_size.copy()
        self.nominal_geom_rbound = model.geom_rbound.copy()
        self.nominal_geom_aabb = model.geom_aabb.copy()
        self.nominal_joint_damping = model.dof_damping[self.index.joint_qvel].copy()  # (12,) N m s/rad
        self.nominal_floor_friction = float(model.geom_friction[self.index.floor_geom, 0])

    @property
    def _model(self) -> mujoco.MjModel:
        return self.physics.model.ptr

    @property
    def _data(self) -> mujoco.MjData:
        return self.physics.data.ptr

    @property
    def qpos(self) -> np.ndarray:  # (1, nq)
        return self._data.qpos[None]

    @property
    def qvel(self) -> np.ndarray:  # (1, nv)
        return self._data.qvel[None]

    @property
    def sensordata(self) -> np.ndarray:  # (1, nsensordata)
        return self._data.sensordata[None]

    def set_state(self, env_ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """As BatchedPhysics.set_state for env 0: reset, write the state, controls = joint positions, mj_forward."""
        if len(env_ids) == 0:
            return
        model, data = self._model, self._data
        mujoco.mj_resetData(model, data)
        data.qpos[:] = qpos[0]
        data.qvel[:] = qvel[0]
        data.ctrl[self.index.actuators] = qpos[0, self.index.joint_qpos]
        mujoco.mj_forward(model, data)

    def reset_envs(
        self, env_ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, *, mass_scale: np.ndarray | None = None,
        size_scale: np.ndarray | None = None, friction: np.ndarray | None = None, damping_scale: np.ndarray | None = None,
    ) -> None:  # fmt: skip
        """As BatchedPhysics.reset_envs for env 0: the geom sizes, masses, floor friction and joint damping (each
        when given, in that order: mj_setConst after the masses reads the sizes), then :meth:`set_state`."""
        if len(env_ids) == 0:
            return
        if size_scale is not None:
            self.scale_geom_sizes(env_ids, size_scale)
        if mass_scale is not None:
            self.scale_body_masses(env_ids, mass_scale)
        if friction is not None:
            self.set_floor_friction(env_ids, friction)
        if damping_scale is not None:
            self.scale_joint_damping(env_ids, damping_scale)
        self.set_state(env_ids, qpos, qvel)

    def scale_body_masses(self, env_ids: np.ndarray, scale: np.ndarray) -> None:
        model = self._model
        model.body_mass[:] = self.nominal_body_mass * scale[0]
        model.body_inertia[:] = self.nominal_body_inertia * scale[0][:, None]
        mujoco.mj_setConst(model, self._data)

    def scale_geom_sizes(self, env_ids: np.ndarray, scale: np.ndarray) -> None:
        model = self._model
        model.geom_size[:] = self.nominal_geom_size * scale[0][:, None]
        model.geom_rbound[:] = self.nominal_geom_rbound * scale[0]
        aabb = self.nominal_geom_aabb.copy()
        aabb[:, 3:6] *= scale[0][:, None]
        model.geom_aabb[:] = aabb

    def set_floor_friction(self, env_ids: np.ndarray, mu: np.ndarray) -> None:
        self._model.geom_friction[self.index.floor_geom, 0] = mu[0]

    def scale_joint_damping(self, env_ids: np.ndarray, scale: np.ndarray) -> None:
        self._model.dof_damping[self.index.joint_qvel] = self.nominal_joint_damping * scale[0]

    def foot_contact(self) -> np.ndarray:  # (1, 4) bool
        return self.sensordata[:, self.index.foot_touch] > 0.0

    def trunk_contact(self) -> np.ndarray:  # (1,) bool
        return self.sensordata[:, self.index.trunk_touch] > 0.0

    def apply(self, q_des: np.ndarray, wrench: np.ndarray | None) -> None:
        """Write q_des (1, 12) into the servos and the trunk wrench (1, 6) (or zero) into xfrc_applied."""
        data = self._data
        data.ctrl[self.index.actuators] = q_des[0]
        data.xfrc_applied[self.index.trunk_body] = 0.0 if wrench is None else wrench[0]

    def diverged(self) -> np.ndarray:
        """(1,) bool: non-finite state (MuJoCo warnings already raise PhysicsError in dm_control)."""
        finite = np.isfinite(self._data.qpos).all() and np.isfinite(self._data.qvel).all()
        return np.array([not finite])


class ImitationTaskAdapter(base.Task):
    """dm_control ``base.Task`` calling a batched task (envs/tasks) with B = 1."""

    def __init__(self, task, noise, seed: int | None) -> None:  # noqa: ANN001
        super().__init__(random=seed)
        self.task = task
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.torch_generator = torch.Generator()
        self.torch_generator.manual_seed(int(seed) if seed is not None else 0)
        self._view: SinglePhysics | None = None

    def _bind(self, physics: dm_mujoco.Physics) -> SinglePhysics:
        if self._view is None or self._view.physics is not physics:
            self._view = SinglePhysics(physics)
            self.task.bind(self._view)
        return self._view

    def initialize_episode(self, physics: dm_mujoco.Physics) -> None:
        self.task.initialize_episode(self._bind(physics), np.zeros(1, dtype=np.int64), self.rng)

    def before_step(self, action: np.ndarray, physics: dm_mujoco.Physics) -> None:
        view = self._bind(physics)
        action = np.asarray(action)
        if action.shape != (NUM_JOINTS,) or action.dtype.kind != "f":
            raise ValueError(f"action: expected a floating-point array of shape ({NUM_JOINTS},), got {action.dtype} of shape {action.shape}")
        q_des, wrench = self.task.before_step(action.astype(np.float64)[None], view, self.rng)
        view.apply(q_des, wrench)

    def after_step(self, physics: dm_mujoco.Physics) -> None:
        view = self._bind(physics)
        self.task.after_step(view, view.diverged())

    def action_spec(self, physics: dm_mujoco.Physics) -> specs.Array:  # noqa: ARG002
        return specs.Array((NUM_JOINTS,), np.float64, name="action")

    def observation_spec(self, physics: dm_mujoco.Physics) -> dict[str, specs.Array]:  # noqa: ARG002
        """Shapes and dtypes from the task (no size typed twice)."""
        return {name: specs.Array(shape, dtype, name=name) for name, (shape, dtype) in self.task.observation_shapes().items()}

    def get_observation(self, physics: dm_mujoco.Physics) -> dict[str, np.ndarray]:
        obs = self.task.get_observation(self._bind(physics))
        if self.noise is not None:
            obs["observation"] = add_observation_noise(torch.from_numpy(obs["observation"]), self.noise, self.torch_generator).numpy()
        return {name: value[0].copy() for name, value in obs.items()}

    def get_reward(self, physics: dm_mujoco.Physics) -> float:
        total, _ = self.task.get_reward(self._bind(physics))
        return float(total[0])

    def get_reward_terms(self, physics: dm_mujoco.Physics) -> dict[str, float]:
        """Each reward term of the last step, by name."""
        _, terms = self.task.get_reward(self._bind(physics))
        return {name: float(value[0]) for name, value in terms.items()}

    def get_termination(self, physics: dm_mujoco.Physics) -> float | None:
        terminated, truncated = self.task.get_termination(self._bind(physics))
        if terminated[0]:
            return 0.0
        return 1.0 if truncated[0] else None


def make_dm_control_env(cfg: DictConfig, clips: Sequence[Clip], seed: int | None = None) -> control.Environment:
    """A single dm_control ``control.Environment`` running the configured task on ``clips``."""
    settings = parse_env_settings(cfg)
    seed = cfg.get("seed") if seed is None else seed
    task = build_task(settings, clips, None)
    physics = dm_mujoco.Physics.from_model(DmMjModel(load_model(RobotConfig.from_cfg(cfg.get("robot")))))
    noise = settings.randomization.noise if has_noise(settings.randomization.noise) else None
    adapter = ImitationTaskAdapter(task, noise, seed)
    return control.Environment(physics, adapter, n_sub_steps=SUBSTEPS, legacy_step=False)
