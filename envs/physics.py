"""Batched Go1 physics: B simulations, each with its own model values and MjData, on T threads.

``BatchedPhysics`` steps all B environments ``substeps`` physics steps (400 Hz) per policy step
(100 Hz) in ONE call into MuJoCo's C++ batch API (``mujoco.batch.Batch``: each environment's state
is a row of the batch, loaded into one ``MjData`` per thread for the call; the GIL released,
bit-identical to a loop of ``mj_step`` over one ``MjData`` per environment at any thread count).
The model fields that domain randomization touches (body masses and inertias, geom sizes, the
floor's friction) are per-environment copies ("expanded" fields), always written as nominal value x
scale, so scales never compound.

State and sensors are exposed as batched numpy arrays that stay valid (live views) for the
object's life: ``qpos`` (B, nq), ``qvel`` (B, nv), ``sensordata`` (B, nsensordata). After
``step`` positions and velocities describe the new state and every sensor the last substep, as
after ``mj_step`` (touch, accelerometer, actuator force: that substep's; gyro, framequat: one
substep behind). ``persistent=True`` keeps one ``MjData`` per environment instead, whose
position/velocity sensors then describe the new state (``mjSTAGE_VEL``); the env steps 10-15 % slower
on it (measured: one process, the two engines alternated in 1 s blocks, 10.34 against 8.82 ms per
step of 256 envs). Free-joint conventions: ``qpos[:, root_qpos]`` = trunk
position (world, m) and quaternion (w x y z); ``qvel[:, root_qvel]`` = trunk linear velocity
(world frame, m/s) and angular velocity (trunk frame, rad/s).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np
from mujoco import batch

from envs.go1.robot import RobotConfig, RobotIndex, load_model
from envs.kernels import controls_kernel, divergence_kernel, reset_writes_kernel, sorted_in_range

#: MuJoCo warnings counted as a divergence (every kind: bad qacc/qpos/qvel/ctrl, full buffers, ...).
_WARNING_NUMBER = 1  # column of mjWarningStat.number in Batch.warning (nsim, mjNWARNING, 2)
_STAGE_VEL = mujoco.mjtStage.mjSTAGE_VEL.value
_STAGE_NONE = mujoco.mjtStage.mjSTAGE_NONE.value
_AABB_HALF = slice(3, 6)  # geom_aabb rows: centre (3), half sizes (3)
#: Reset-time batch calls on at most this many envs run one env per call, on the calling thread.
#: Waking the pool costs 0.1-0.3 ms on a busy 2-core machine, one env's mj_forward 0.02-0.04 ms.
#: Measured on 3 envs (us; quiet machine / machine busy with other processes): one pool call
#: set_const 49 / 153, forward 41 / 150; three calls set_const 92 / 95, forward 63 / 61. The
#: pool wins by 0.05 ms when quiet and loses by 0.15 ms under load: env by env is the safe choice.
#: On the default batch on an idle machine, inside the bench's env, the reset calls take 210 us a step on the
#: pool against 246 env by env, and the whole step shows no difference beyond the noise; env by env stays for
#: the loaded case.
_SMALL_CALL = 4


def _env_ids(env_ids: np.ndarray, num_envs: int) -> tuple[np.ndarray, np.ndarray | slice]:
    """Sorted unique env ids (k,) and the index that sorts the caller's rows (a slice if sorted).

    Raises ValueError naming the bad ids (out of range, repeated).
    """
    ids = np.asarray(env_ids, dtype=np.int64).reshape(-1)
    if sorted_in_range(ids, num_envs):  # the usual flatnonzero ids: one compiled check
        return ids, slice(None)
    order: np.ndarray | slice = slice(None)
    if ids.size > 1 and not (ids[1:] > ids[:-1]).all():  # the usual flatnonzero ids skip this
        order = np.argsort(ids, kind="stable")
        ids = ids[order]
        if np.any(ids[1:] == ids[:-1]):
            raise ValueError(f"env_ids must be unique, got {np.asarray(env_ids).tolist()}")
    if ids.size and (ids[0] < 0 or ids[-1] >= num_envs):
        raise ValueError(f"env_ids must lie in [0, {num_envs}), got {np.asarray(env_ids).tolist()}")
    return ids, order


def _rows(value: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``value`` broadcast to ``shape`` as contiguous float64 (as numpy's row write would take it; no copy
    when it already is one)."""
    array = np.ascontiguousarray(value, dtype=np.float64)
    return array if array.shape == shape else np.ascontiguousarray(np.broadcast_to(array, shape))


def _check_friction(mu: np.ndarray) -> None:
    """Floor frictions (k,) must be >= 0 (``min``: 3 us here on a reset's few numbers, ``np.any`` 8 us)."""
    if mu.size and float(mu.min()) < 0:
        raise ValueError(f"floor friction must be >= 0, got {mu.tolist()}")


def _check_shape(name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as float64 with exactly ``shape``; a mismatch is an error naming the argument."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == shape:
        return value  # the usual case, without asarray's call
    array = np.asarray(value, dtype=np.float64)
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    return array


class BatchedPhysics:
    """B Go1 simulations stepped together; see the module docstring for conventions.

    Args:
        robot_cfg: the ``robot`` config node (conf/robot/go1.yaml), a dict or a RobotConfig.
        num_envs: B >= 1.
        threads: T >= 1 stepping threads (the calling thread is one of them).
        substeps: physics steps per policy step (4: 400 Hz physics, 100 Hz policy).
        persistent: one ``MjData`` per environment kept between calls (position/velocity sensors at
            the new state after a step) instead of the default batch's per-thread ``MjData``.
    """

    def __init__(
        self,
        robot_cfg: RobotConfig | Mapping[str, Any] | None,
        num_envs: int,
        threads: int,
        substeps: int = 4,
        *,
        persistent: bool = False,
    ) -> None:
        for key, value in (("env.num_envs", num_envs), ("env.threads", threads), ("substeps", substeps)):
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{key} must be an integer >= 1, got {value!r}")
        self.robot_cfg = RobotConfig.from_cfg(robot_cfg)
        self.model = load_model(self.robot_cfg)
        self.index = RobotIndex.from_model(self.model)
        self.num_envs = int(num_envs)
        self.threads = int(threads)
        self.substeps = int(substeps)
        self.dt_policy = self.substeps * float(self.model.opt.timestep)
        self.persistent = bool(persistent)
        self._batch = batch.Batch(self.model, self.num_envs, self.threads, persistent=self.persistent)
        # stages computed at the new state after a step: none (as mj_step) on the default batch, whose
        # MjData is reloaded from the state row at the next call anyway; a persistent batch continues
        # from mjSTAGE_VEL, so there its position/velocity sensors describe the new state
        self._stage = _STAGE_VEL if self.persistent else _STAGE_NONE
        self._bind_views()
        self._expand_randomized_fields()
        self.stand_qpos = self.model.key_qpos[self.index.stand_key].copy()  # (nq,)
        self._reset_row = self._integration_state_after_reset()  # (nstate,)
        self.set_state(
            np.arange(self.num_envs),
            np.tile(self.stand_qpos, (self.num_envs, 1)),
            np.zeros((self.num_envs, self.index.nv)),
        )
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._render_model: mujoco.MjModel | None = None
        self._render_data: mujoco.MjData | None = None

    # --- construction ----------------------------------------------------------------------------
    def _bind_views(self) -> None:
        """Live batched views of the state rows and of the sensor output (read-only for callers)."""
        b = self._batch
        self._qpos = b.bind("qpos")
        self._qvel = b.bind("qvel")
        self._ctrl = b.bind("ctrl")
        self._xfrc = b.bind("xfrc_applied")  # (B, nbody, 6)
        self.qpos = self._qpos.view()
        self.qvel = self._qvel.view()
        self.qpos.flags.writeable = False
        self.qvel.flags.writeable = False
        self.sensordata = b.bind("sensordata")  # read-only output, refreshed by every call
        self._pushing = False
        # warning count of each env when its last step ended; set_state zeroes it, so that a
        # warning raised by set_state's forward pass (a bad state) flags the next step too
        self._warnings_seen = np.zeros(self.num_envs, dtype=np.int64)
        act = self.index.actuators
        self._act = slice(None) if np.array_equal(act, np.arange(self.index.nu)) else act
        self._actuator_ids = np.asarray(act, dtype=np.int64)
        self._no_wrench = np.zeros((self.num_envs, 6))
        self._joint_qpos_ids = np.asarray(self.index.joint_qpos, dtype=np.int64)

    def _expand_randomized_fields(self) -> None:
        """Per-environment copies of the randomized model fields, and their nominal values."""
        b, m = self._batch, self.model
        self._body_mass = b.expand("body_mass")  # (B, nbody)
        self._body_inertia = b.expand("body_inertia")  # (B, nbody, 3)
        self._geom_size = b.expand("geom_size")  # (B, ngeom, 3)
        self._geom_rbound = b.expand("geom_rbound")  # (B, ngeom)
        self._geom_aabb = b.expand("geom_aabb")  # (B, ngeom, 6)
        self._geom_friction = b.expand("geom_friction")  # (B, ngeom, 3)
        self._dof_damping = b.expand("dof_damping")  # (B, nv), N m s/rad on the leg joints
        self.nominal_joint_damping = m.dof_damping[self.index.joint_qvel].copy()  # (12,)
        self.nominal_body_mass = m.body_mass.copy()
        self.nominal_body_inertia = m.body_inertia.copy()
        self.nominal_geom_size = m.geom_size.copy()
        self.nominal_geom_rbound = m.geom_rbound.copy()
        self.nominal_geom_aabb = m.geom_aabb.copy()
        self.nominal_floor_friction = float(m.geom_friction[self.index.floor_geom, 0])
        # make the fields mj_setConst derives from masses (subtree masses, inverse weights, M0, ...)
        # per-env now, once, rather than at the first randomized reset
        b.set_const()

    def _integration_state_after_reset(self) -> np.ndarray:
        """(nstate,) the batch's state row of a freshly ``mj_resetData``-ed env (time 0, qpos0, zeros)."""
        data = mujoco.MjData(self.model)
        mujoco.mj_resetData(self.model, data)
        row = np.empty(self._batch.nstate)
        mujoco.mj_getState(self.model, data, row, mujoco.mjtState.mjSTATE_INTEGRATION)
        return row

    def _call(self, method: str, ids: np.ndarray) -> None:
        """Run batch call ``method`` (forward, set_const) on sorted unique ids; small calls env by env.

        The ids are checked by the caller (:func:`_env_ids`), so the binding is called directly
        (``Batch._b``, MuJoCo 4's pybind object), without ``Batch``'s per-call id validation
        (about 12 us a call, 6 calls per reset); errors still raise ``SimulationError``.
        """
        raw = getattr(self._batch, "_b", None)
        if raw is None:  # another MuJoCo: the public, validating call
            call = getattr(self._batch, method)
            chunks = [ids] if ids.size > _SMALL_CALL else [ids[i : i + 1] for i in range(ids.size)]
            for chunk in chunks:
                call(chunk)
            return
        call, ids32 = getattr(raw, method), ids.astype(np.int32)
        extra = (int(mujoco.mjtStage.mjSTAGE_ACC.value),) if method == "forward" else ()
        chunks = [ids32] if ids.size > _SMALL_CALL else [ids32[i : i + 1] for i in range(ids.size)]
        for chunk in chunks:
            self._batch._check(chunk, call(chunk, *extra))

    # --- stepping --------------------------------------------------------------------------------
    def step(self, q_des: np.ndarray, xfrc_trunk: np.ndarray | None = None) -> np.ndarray:
        """Advance every env one policy step (``substeps`` physics steps) under PD control.

        Args:
            q_des: (B, 12) desired joint positions (rad, joint order), held over the substeps
                (clipped to the joint ranges by the actuators' ctrlrange).
            xfrc_trunk: (B, 6) world-frame force (N) and torque (N m) on the trunk at its centre
                of mass, held over the substeps; None for no push.

        Returns:
            diverged: (B,) bool, True where a MuJoCo warning fired during the step, MuJoCo raised,
            or the state holds NaN/inf. Those envs are left for the caller to reset (set_state).
        """
        b = self._batch
        q_des = _rows(q_des, (self.num_envs, self.index.nu))
        push = 1 if xfrc_trunk is not None else (2 if self._pushing else 0)
        wrench = _rows(xfrc_trunk, (self.num_envs, 6)) if push == 1 else self._no_wrench
        controls_kernel(self._ctrl, self._actuator_ids, q_des, self._xfrc, int(self.index.trunk_body), wrench, push)
        self._pushing = push == 1
        failed = np.zeros(self.num_envs, dtype=bool)
        try:
            b.step(None, self.substeps, self._stage)
        except batch.SimulationError as error:  # those envs kept their previous state
            failed[error.ids] = True
        return divergence_kernel(b.warning, _WARNING_NUMBER, self._warnings_seen, failed, self._qpos, self._qvel)

    def set_state(self, env_ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Reset envs ``env_ids`` (k,) to the state qpos (k, nq), qvel (k, nv), then mj_forward.

        The reset clears each env's warnings, controls, pushes and solver warm start (as
        ``mj_resetData``); after it, ``qpos``, ``qvel`` and ``sensordata`` describe the new state.
        A state MuJoCo finds bad (NaN, huge values) is replaced by MuJoCo's default state and the
        env is flagged ``diverged`` by the next ``step``.
        """
        ids, order = _env_ids(env_ids, self.num_envs)
        k = ids.size
        qpos = _check_shape("qpos", qpos, (k, self.index.nq))[order]
        qvel = _check_shape("qvel", qvel, (k, self.index.nv))[order]
        if k == 0:
            return
        # the reset, written into the state rows directly (a batch reset call would cost a
        # thread-pool round trip): exactly mj_resetData's state, warnings cleared
        self._batch.state[ids] = self._reset_row
        self._batch.warning[ids] = 0
        self._qpos[ids] = qpos
        self._qvel[ids] = qvel
        self._ctrl[ids[:, None], self.index.actuators] = qpos[:, self.index.joint_qpos]
        self._warnings_seen[ids] = 0
        try:
            self._call("forward", ids)
        except batch.SimulationError as error:
            raise ValueError(f"set_state: MuJoCo rejected the state of envs {error.ids.tolist()}") from error

    def reset_envs(
        self,
        env_ids: np.ndarray,
        qpos: np.ndarray,
        qvel: np.ndarray,
        *,
        mass_scale: np.ndarray | None = None,
        size_scale: np.ndarray | None = None,
        friction: np.ndarray | None = None,
        damping_scale: np.ndarray | None = None,
    ) -> None:
        """:meth:`scale_geom_sizes`, :meth:`scale_body_masses`, :meth:`set_floor_friction`,
        :meth:`scale_joint_damping` (each when given), then :meth:`set_state`, for envs (k,): the same model
        values and state, with the array writes in one
        compiled call (envs/kernels.py) and MuJoCo's set_const (after a mass change) and mj_forward per env."""
        ids, order = _env_ids(env_ids, self.num_envs)
        k, none = ids.size, np.zeros((0, 0))
        qpos = _check_shape("qpos", qpos, (k, self.index.nq))[order]
        qvel = _check_shape("qvel", qvel, (k, self.index.nv))[order]
        mass = none if mass_scale is None else _check_shape("mass_scale", mass_scale, (k, self.index.nbody))[order]
        size = none if size_scale is None else _check_shape("size_scale", size_scale, (k, self.index.ngeom))[order]
        mu = np.zeros(0) if friction is None else _check_shape("friction", friction, (k,))[order]
        _check_friction(mu)
        if k == 0:
            return
        if damping_scale is not None:
            self.scale_joint_damping(env_ids, damping_scale)
        reset_writes_kernel(
            ids, qpos, qvel, self._reset_row, self._batch.state, self._batch.warning, self._warnings_seen,
            self._qpos, self._qvel, self._ctrl, self._actuator_ids, self._joint_qpos_ids,
            mass, self.nominal_body_mass, self.nominal_body_inertia, self._body_mass, self._body_inertia,
            size, self.nominal_geom_size, self.nominal_geom_rbound, self.nominal_geom_aabb,
            self._geom_size, self._geom_rbound, self._geom_aabb, mu, int(self.index.floor_geom), self._geom_friction,
        )  # fmt: skip
        if mass_scale is not None:
            self._call("set_const", ids)  # subtree masses, inverse weights, ... follow the new masses
        try:
            self._call("forward", ids)
        except batch.SimulationError as error:
            raise ValueError(f"set_state: MuJoCo rejected the state of envs {error.ids.tolist()}") from error

    # --- randomization ---------------------------------------------------------------------------
    def scale_body_masses(self, env_ids: np.ndarray, scale: np.ndarray) -> None:
        """Set mass and inertia of every body of envs ``env_ids`` (k,) to nominal x scale (k, nbody)."""
        ids, order = _env_ids(env_ids, self.num_envs)
        scale = _check_shape("scale", scale, (ids.size, self.index.nbody))[order]
        if ids.size == 0:
            return
        self._body_mass[ids] = self.nominal_body_mass * scale
        self._body_inertia[ids] = self.nominal_body_inertia * scale[..., None]
        self._call("set_const", ids)  # subtree masses, inverse weights, ... follow the new masses

    def scale_geom_sizes(self, env_ids: np.ndarray, scale: np.ndarray) -> None:
        """Set the size (and bounding radius, box) of every geom of envs (k,) to nominal x scale (k, ngeom)."""
        ids, order = _env_ids(env_ids, self.num_envs)
        scale = _check_shape("scale", scale, (ids.size, self.index.ngeom))[order]
        if ids.size == 0:
            return
        self._geom_size[ids] = self.nominal_geom_size * scale[..., None]
        self._geom_rbound[ids] = self.nominal_geom_rbound * scale
        aabb = np.tile(self.nominal_geom_aabb, (ids.size, 1, 1))
        aabb[..., _AABB_HALF] *= scale[..., None]
        self._geom_aabb[ids] = aabb

    def set_floor_friction(self, env_ids: np.ndarray, mu: np.ndarray) -> None:
        """Set the floor's sliding friction of envs (k,) to mu (k,) (the floor has contact priority)."""
        ids, order = _env_ids(env_ids, self.num_envs)
        mu = _check_shape("mu", mu, (ids.size,))[order]
        _check_friction(mu)
        self._geom_friction[ids, self.index.floor_geom, 0] = mu

    def scale_joint_damping(self, env_ids: np.ndarray, scale: np.ndarray) -> None:
        """Set the damping of the 12 leg joints of envs (k,) to nominal x scale (k, 12) (>= 0)."""
        ids, order = _env_ids(env_ids, self.num_envs)
        scale = _check_shape("damping scale", scale, (ids.size, self.index.joint_qvel.shape[0]))[order]
        if not np.all(np.isfinite(scale) & (scale >= 0.0)):
            raise ValueError(f"joint damping scales must be finite and >= 0, got min {scale.min()}")
        self._dof_damping[ids[:, None], self.index.joint_qvel[None, :]] = self.nominal_joint_damping * scale

    def models(self) -> list[mujoco.MjModel]:
        """B MjModel copies, model i carrying env i's randomized values (for mujoco.rollout, tools)."""
        return [self._batch.get_model(i) for i in range(self.num_envs)]

    @property
    def body_mass(self) -> np.ndarray:
        """(B, nbody) current per-env body masses (kg), read-only."""
        return self._batch.expanded("body_mass")

    @property
    def geom_size(self) -> np.ndarray:
        """(B, ngeom, 3) current per-env geom sizes (m), read-only."""
        return self._batch.expanded("geom_size")

    @property
    def floor_friction(self) -> np.ndarray:
        """(B,) current per-env sliding friction of the floor, read-only view."""
        return self._batch.expanded("geom_friction")[:, self.index.floor_geom, 0]

    # --- contacts and sensors --------------------------------------------------------------------
    def sensor(self, name: str) -> np.ndarray:
        """(B, dim) live read-only view of sensor ``name`` in sensordata."""
        if name not in self.index.sensors:
            raise KeyError(f"unknown sensor {name!r}; the Go1 model has {sorted(self.index.sensors)}")
        return self.sensordata[:, self.index.sensors[name]]

    def foot_contact(self) -> np.ndarray:
        """(B, 4) bool, joint order FR FL RR RL: the foot's touch sensor reads a normal force > 0."""
        return self.sensordata[:, self.index.foot_touch] > 0.0

    def trunk_contact(self) -> np.ndarray:
        """(B,) bool: the trunk presses on the ground (a fall)."""
        return self.sensordata[:, self.index.trunk_touch] > 0.0

    def joint_torque(self) -> np.ndarray:
        """(B, 12) motor torques (N m, joint order) applied in the last substep, clipped to the limits."""
        return self.sensordata[:, self.index.torque]

    # --- rendering -------------------------------------------------------------------------------
    def render(self, env_index: int = 0, width: int = 640, height: int = 480, camera: str = "track") -> np.ndarray:
        """(height, width, 3) uint8 image of env ``env_index`` (its randomized sizes included)."""
        if not 0 <= env_index < self.num_envs:
            raise ValueError(f"env_index must lie in [0, {self.num_envs}), got {env_index}")
        if self._render_model is None:
            self._render_model = self._batch.get_model(env_index)
            self._render_data = mujoco.MjData(self._render_model)
        model = self._batch.get_model(env_index, self._render_model)
        data = self._batch.get_data(env_index, self._render_data)
        mujoco.mj_forward(model, data)
        key = (width, height)
        if key not in self._renderers:
            self._renderers[key] = mujoco.Renderer(model, height=height, width=width)
        renderer = self._renderers[key]
        renderer.update_scene(data, camera=camera)
        return renderer.render()

    def close(self) -> None:
        """Release the renderers (the batch's threads go with the object)."""
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()
