"""Robots behind one small interface: read the joint and IMU state, write q_des with kp and kd.

A backend provides (:class:`Robot`):

- ``joint_names``: the 12 leg joints in the policy's order (FR FL RR RL x hip thigh calf);
- ``read() -> RobotState``: joint positions (rad) and velocities (rad/s) in that order, the trunk's
  orientation (unit quaternion w x y z, world frame: an IMU's attitude estimate) and angular
  velocity (rad/s, trunk frame: the gyro);
- ``write(q_des, kp, kd)``: PD targets (rad) and gains (N m/rad, N m s/rad) per joint, held until the
  next write; the backend applies tau = kp (q_des - q) - kd dq, clipped to its motor limits, at its
  own rate (a Go1's motor driver takes exactly these per joint);
- ``advance()``: return when one control period has passed (a simulator steps its physics; a robot
  waits for its next tick).

:class:`MujocoRobot` is the simulated backend: any Go1 MJCF whose leg joints carry the project's (and
MuJoCo Menagerie's) names, run at 400 Hz physics with the model's own bodies, contacts and solver
options. Its actuators on the leg joints become torque motors (gain 1, no bias) limited to the motor
torques, and the PD law above is evaluated at every physics step from that step's state. On the
project's model with its Euler integrator that is the training's own servo (a MuJoCo general actuator
with affine bias, whose velocity term Euler integrates explicitly), so the dynamics are the same.
"""

from __future__ import annotations

import collections
import dataclasses
from pathlib import Path
from typing import Protocol

import mujoco
import numpy as np

ROOT_JOINT_TYPE = mujoco.mjtJoint.mjJNT_FREE


def pd_law(q_des: np.ndarray, kp: np.ndarray, kd: np.ndarray, q: np.ndarray, dq: np.ndarray,
           torque_limits: np.ndarray) -> np.ndarray:
    """(..., 12) N m: the motors' PD law tau = kp (q_des - q) - kd dq, clipped to +-torque_limits; any leading
    (batch) shape (platform/deploy/batch.py steps many robots with it)."""
    return np.clip(kp * (q_des - q) - kd * dq, -torque_limits, torque_limits)


class RobotError(ValueError):
    """A model or command the backend cannot run: the message names the file and what is missing."""


@dataclasses.dataclass
class RobotState:
    """One reading of the robot (joint order of the policy)."""

    q_j: np.ndarray  # (12,) rad
    dq_j: np.ndarray  # (12,) rad/s
    quat: np.ndarray  # (4,) trunk orientation, world frame, w x y z
    omega: np.ndarray  # (3,) trunk angular velocity, trunk frame, rad/s


class Robot(Protocol):
    """What the controller needs of a robot (module docstring)."""

    joint_names: tuple[str, ...]

    def read(self) -> RobotState: ...

    def write(self, q_des: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> None: ...

    def pd_torque(self) -> np.ndarray:
        """(12,) N m: the PD law at the current state, tau = kp (q_des - q) - kd dq, clipped to the motor limits."""
        d = self.data
        tau = self._kp * (self._q_des - d.qpos[self.qpos_j]) - self._kd * d.qvel[self.qvel_j]
        return np.clip(tau, -self.torque_limits, self.torque_limits)

    def advance(self) -> None: ...


class MujocoRobot:
    """A Go1 in MuJoCo, PD-controlled by the controller's own law (module docstring).

    Args:
        model: an MJCF path, or a compiled MjModel (edited in place: its leg actuators become motors).
        joint_names: the 12 leg joints, policy order.
        torque_limits: (12,) N m, the motors' limits.
        control_hz: policy rate; ``advance`` runs physics_hz / control_hz physics steps.
        physics_hz: physics rate; the model's own time step is replaced (training runs 400 Hz).
        latency_s: the q_des of a write reaches the motors this much later (rounded to physics steps).
    """

    def __init__(
        self,
        model: str | Path | mujoco.MjModel,
        joint_names: tuple[str, ...],
        torque_limits: np.ndarray,
        *,
        control_hz: float = 100.0,
        physics_hz: float = 400.0,
        latency_s: float = 0.0,
    ) -> None:
        self.source = str(model) if not isinstance(model, mujoco.MjModel) else "<MjModel>"
        if not isinstance(model, mujoco.MjModel):
            path = Path(model)
            if not path.is_file():
                raise RobotError(f"robot model {path}: no such MJCF file")
            try:
                model = mujoco.MjModel.from_xml_path(str(path))
            except ValueError as exc:
                raise RobotError(f"robot model {path}: MuJoCo cannot load it ({str(exc).splitlines()[0]})") from None
        self.model = model
        self.joint_names = tuple(joint_names)
        substeps = physics_hz / control_hz
        if not (physics_hz > 0 and control_hz > 0 and abs(substeps - round(substeps)) < 1e-9):
            raise RobotError(f"robot: physics_hz {physics_hz} must be a positive multiple of control_hz {control_hz}")
        if not (np.isfinite(latency_s) and latency_s >= 0):
            raise RobotError(f"robot: latency must be a finite number of seconds >= 0, got {latency_s}")
        self.substeps = int(round(substeps))
        self.model_timestep = float(model.opt.timestep)  # the model's own, replaced below
        model.opt.timestep = 1.0 / physics_hz
        self.physics_hz, self.control_hz = float(physics_hz), float(control_hz)
        self.latency_steps = int(round(latency_s * physics_hz))
        self._find(model)
        self.torque_limits = np.asarray(torque_limits, dtype=np.float64).reshape(self.nu)
        self._as_motors(model)
        self.data = mujoco.MjData(model)
        self._q_des = np.zeros(self.nu)
        self._kp = np.zeros(self.nu)
        self._kd = np.zeros(self.nu)
        #: written commands not yet in effect: (physics step they take effect on, q_des, kp, kd)
        self._pending: collections.deque[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = collections.deque()
        self._steps = 0  # physics steps since set_state
        self.time_s = 0.0
        self._feet: np.ndarray | None = None

    # --- model ---------------------------------------------------------------------------------------
    def _find(self, model: mujoco.MjModel) -> None:
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in self.joint_names]
        missing = [name for name, i in zip(self.joint_names, ids) if i < 0]
        if missing:
            have = [model.joint(i).name for i in range(model.njnt)]
            raise RobotError(f"robot model {self.source}: lacks the Go1 joint(s) {missing}; it has {have}")
        free = np.flatnonzero(model.jnt_type == ROOT_JOINT_TYPE)
        if free.size != 1:
            raise RobotError(f"robot model {self.source}: needs exactly one free joint (the trunk), has {free.size}")
        root = int(free[0])
        self.trunk_body = int(model.jnt_bodyid[root])
        self.root_qpos = int(model.jnt_qposadr[root])
        self.root_qvel = int(model.jnt_dofadr[root])
        self.joint_ids = np.asarray(ids)
        self.qpos_j = model.jnt_qposadr[self.joint_ids].astype(np.int64)
        self.qvel_j = model.jnt_dofadr[self.joint_ids].astype(np.int64)
        self.nu = len(self.joint_names)
        actuators = np.full(self.nu, -1)
        for a in range(model.nu):
            if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT:
                j = np.flatnonzero(self.joint_ids == model.actuator_trnid[a, 0])
                if j.size:
                    if actuators[j[0]] >= 0:
                        raise RobotError(f"robot model {self.source}: joint {self.joint_names[j[0]]} has two actuators")
                    actuators[j[0]] = a
        if (actuators < 0).any():
            raise RobotError(f"robot model {self.source}: no actuator on joint(s) "
                             f"{[n for n, a in zip(self.joint_names, actuators) if a < 0]}")
        self.actuators = actuators

    def _as_motors(self, model: mujoco.MjModel) -> None:
        """The leg actuators as torque motors: force = ctrl, clipped to +-torque_limits (ctrl and force)."""
        a = self.actuators
        model.actuator_gaintype[a] = mujoco.mjtGain.mjGAIN_FIXED
        model.actuator_gainprm[a] = 0.0
        model.actuator_gainprm[a, 0] = 1.0
        model.actuator_biastype[a] = mujoco.mjtBias.mjBIAS_NONE
        model.actuator_biasprm[a] = 0.0
        model.actuator_dyntype[a] = mujoco.mjtDyn.mjDYN_NONE
        model.actuator_gear[a] = 0.0
        model.actuator_gear[a, 0] = 1.0
        model.actuator_ctrllimited[a] = 1
        model.actuator_ctrlrange[a] = np.stack([-self.torque_limits, self.torque_limits], axis=1)
        model.actuator_forcelimited[a] = 1
        model.actuator_forcerange[a] = np.stack([-self.torque_limits, self.torque_limits], axis=1)

    # --- state ---------------------------------------------------------------------------------------
    def set_state(self, base_pos: np.ndarray, base_quat: np.ndarray, q_j: np.ndarray, lin_vel: np.ndarray | None = None,
                  ang_vel: np.ndarray | None = None, dq_j: np.ndarray | None = None, clear_penetration: bool = True) -> float:
        """Put the robot at a pose (world base position m, quaternion w x y z, joints rad) with velocities
        (world linear m/s, trunk-frame angular rad/s, joints rad/s; zero where None), time 0, the motors off
        until :meth:`hold` or a :meth:`write`.

        clear_penetration: raise the trunk by the deepest penetration of any contact (a model whose feet or
        collision geoms differ from the reference's kinematics starts touching, not inside, the ground).
        Returns the height added (m)."""
        mujoco.mj_resetData(self.model, self.data)
        d = self.data
        d.qpos[self.root_qpos : self.root_qpos + 3] = base_pos
        d.qpos[self.root_qpos + 3 : self.root_qpos + 7] = np.asarray(base_quat) / np.linalg.norm(base_quat)
        d.qpos[self.qpos_j] = q_j
        d.qvel[self.root_qvel : self.root_qvel + 3] = 0.0 if lin_vel is None else lin_vel
        d.qvel[self.root_qvel + 3 : self.root_qvel + 6] = 0.0 if ang_vel is None else ang_vel
        d.qvel[self.qvel_j] = 0.0 if dq_j is None else dq_j
        mujoco.mj_forward(self.model, d)
        lift = 0.0
        if clear_penetration and d.ncon:
            lift = max(0.0, -float(d.contact.dist[: d.ncon].min()))
            if lift > 0:
                d.qpos[self.root_qpos + 2] += lift
                mujoco.mj_forward(self.model, d)
        self._pending.clear()
        self._q_des[:] = q_j
        self._kp[:] = 0.0
        self._kd[:] = 0.0
        self._steps = 0
        self.time_s = 0.0
        return lift

    def read(self) -> RobotState:
        d = self.data
        return RobotState(
            q_j=d.qpos[self.qpos_j].copy(),
            dq_j=d.qvel[self.qvel_j].copy(),
            quat=d.qpos[self.root_qpos + 3 : self.root_qpos + 7].copy(),
            omega=d.qvel[self.root_qvel + 3 : self.root_qvel + 6].copy(),
        )

    # --- simulation-only readings (metrics; a hardware backend has no such ground truth) -----------------
    @property
    def base_pos(self) -> np.ndarray:
        """(3,) trunk position, world (m)."""
        return self.data.qpos[self.root_qpos : self.root_qpos + 3].copy()

    @property
    def base_lin_vel(self) -> np.ndarray:
        """(3,) trunk linear velocity, world frame (m/s)."""
        return self.data.qvel[self.root_qvel : self.root_qvel + 3].copy()

    def _find_feet(self) -> np.ndarray:
        """(4,) foot geom ids, FR FL RR RL: the project's ``FR_foot`` or Menagerie's ``FR``."""
        ids = []
        for leg in ("FR", "FL", "RR", "RL"):
            found = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, name) for name in (f"{leg}_foot", leg)]
            found = [i for i in found if i >= 0]
            if not found:
                raise RobotError(f"robot model {self.source}: no foot geom named {leg}_foot or {leg}")
            ids.append(found[0])
        return np.asarray(ids)

    def feet(self) -> tuple[np.ndarray, np.ndarray]:
        """(contact (4,) bool, height (4,) m): each foot geom touching the world, and its lowest point above
        z = 0 (centre height minus its radius), FR FL RR RL."""
        if self._feet is None:
            self._feet = self._find_feet()
        d, m, feet = self.data, self.model, self._feet
        height = d.geom_xpos[feet, 2] - m.geom_size[feet, 0]
        g1, g2 = d.contact.geom1[: d.ncon], d.contact.geom2[: d.ncon]
        on_world = np.concatenate([g1[m.geom_bodyid[g2] == 0], g2[m.geom_bodyid[g1] == 0]])
        return np.isin(feet, on_world), height

    def trunk_contact(self) -> bool:
        """Whether a geom of the trunk body touches the world (the floor): the training's fall by trunk contact."""
        d, m = self.data, self.model
        if not d.ncon:
            return False
        body1 = m.geom_bodyid[d.contact.geom1[: d.ncon]]
        body2 = m.geom_bodyid[d.contact.geom2[: d.ncon]]
        return bool(np.any(((body1 == self.trunk_body) & (body2 == 0)) | ((body2 == self.trunk_body) & (body1 == 0))))

    # --- control -------------------------------------------------------------------------------------
    def hold(self, q_des: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> None:
        """PD targets in effect from now on, whatever the latency (the motors' state before a first command)."""
        self._pending.clear()
        self._q_des = np.asarray(q_des, dtype=np.float64).reshape(self.nu).copy()
        self._kp, self._kd = self._gains(kp), self._gains(kd)

    def _gains(self, value: float | np.ndarray) -> np.ndarray:
        """Per-joint gains (12,) float64 from a number or an array of 12 (a copy)."""
        if type(value) is np.ndarray and value.shape == (self.nu,):
            return value.astype(np.float64)  # the usual case: astype copies
        return np.broadcast_to(np.asarray(value, dtype=np.float64), (self.nu,)).copy()

    def write(self, q_des: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> None:
        q_des = np.asarray(q_des, dtype=np.float64).reshape(self.nu)
        if not np.all(np.isfinite(q_des)):
            raise RobotError(f"robot: q_des holds a non-finite value: {q_des.tolist()}")
        kp, kd = self._gains(kp), self._gains(kd)
        # latency: the command takes effect at the physics step latency_steps after this one
        self._pending.append((self._steps + self.latency_steps, q_des.copy(), kp, kd))

    def pd_torque(self) -> np.ndarray:
        """(12,) N m: the PD law at the current state, tau = kp (q_des - q) - kd dq, clipped to the motor limits."""
        d = self.data
        return pd_law(self._q_des, self._kp, self._kd, d.qpos[self.qpos_j], d.qvel[self.qvel_j], self.torque_limits)

    def advance(self) -> None:
        """One control period: physics_hz / control_hz steps, the PD law evaluated at each."""
        m, d, pending = self.model, self.data, self._pending
        ctrl = d.ctrl
        for _ in range(self.substeps):
            while pending and pending[0][0] <= self._steps:
                _, self._q_des, self._kp, self._kd = pending.popleft()
            ctrl[self.actuators] = self.pd_torque()
            mujoco.mj_step(m, d)
            self._steps += 1
        self.time_s = self._steps / self.physics_hz
