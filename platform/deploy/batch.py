"""Many simulated robots at once: B trials of one command script, one reference window and one policy call per tick.

For one script the animation state machine's reference is the same for every trial, so B robots share ONE
reference window per tick and ONE batched onnxruntime call (B, obs_dim) per tick, the policy's LSTM state
(layers, B, hidden) carried row by row; only the robots differ (each trial's model may be a randomized copy,
its pushes and observation noise its own). ``python -m platform.bench sim2sim`` runs its trials with this.

- :func:`load_robot`: an MJCF as a :class:`~platform.deploy.robot.MujocoRobot` (its checks: the Go1's joint names,
  one actuator per leg joint, a free joint; its feet found by the backend's own rule) with a contact sensor per
  foot and one on the trunk, each against the world body: the batch reads no contact list, and sensors read,
  never act (the dynamics are the model's).
- :class:`BatchedMujocoRobots`: B simulations in MuJoCo's batch API (``mujoco.batch.Batch``: one call steps the B
  on T threads with the GIL released; state as (B, ...) arrays), each on the model prepared by MujocoRobot (leg
  actuators as torque motors, 400 Hz) or on one model per trial; the PD law of the robot backend
  (:func:`~platform.deploy.robot.pd_law`) evaluated for the B at every physics step; latency as MujocoRobot's; a
  trunk wrench (pushes); a motor strength. Placed on a reference frame by each model's MujocoRobot
  (``place_at_reference``: lifted by the deepest contact penetration).
- :class:`BatchedController`: a :class:`~platform.deploy.controller.Controller` (its state machine, checks, observer
  layout and ONNX policy) ticking the B robots.

With one model, no latency and strength 1, row i follows the states of a MujocoRobot given row i's targets to
float precision (tests/test_sim2sim.py). Imports numpy, mujoco and the runtime's modules only.
"""

from __future__ import annotations

import collections
import copy
import dataclasses
from pathlib import Path
from typing import Any, Callable, Sequence

import mujoco
import numpy as np
from mujoco import batch as mj_batch

from platform.deploy.controller import Controller, joint_targets, place_at_reference
from platform.deploy.policy import OnnxPolicy
from platform.deploy.robot import MujocoRobot, RobotError, RobotState, pd_law
from platform.deploy.spec import PolicySpec
from platform.motion.state_machine import JOINTS, STAND, CommandError

#: names of the contact sensors :func:`load_robot` adds (one per foot, FR FL RR RL, then the trunk's)
SENSOR_PREFIX = "batch_contact_"
LEGS = ("FR", "FL", "RR", "RL")
_CONTACT_FOUND = 1  # the contact sensor's data bits: "found" (the number of matching contacts)
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def _contact_sensor(mjspec: mujoco.MjSpec, name: str, objtype: mujoco.mjtObj, objname: str) -> None:
    """A contact sensor ``name``: how many contacts the geom or body ``objname`` has with the world body's geoms."""
    sensor = mjspec.add_sensor()
    sensor.name = SENSOR_PREFIX + name
    sensor.type = mujoco.mjtSensor.mjSENS_CONTACT
    sensor.objtype, sensor.objname = objtype, objname
    sensor.reftype, sensor.refname = mujoco.mjtObj.mjOBJ_BODY, "world"
    sensor.intprm[0], sensor.intprm[1], sensor.intprm[2] = _CONTACT_FOUND, 0, 1  # found; no reduction; one slot


def load_robot(path: str | Path, joint_names: Sequence[str], torque_limits: np.ndarray, *,
               configure: Callable[[mujoco.MjModel], None] | None = None, control_hz: float = 100.0,
               physics_hz: float = 400.0, latency_s: float = 0.0) -> MujocoRobot:
    """The MJCF ``path`` as a MujocoRobot with contact sensors on its feet and trunk (module docstring).

    A model without the Go1's joints, their actuators or a foot geom (``FR_foot`` or ``FR``, ...) is a RobotError
    naming the file and what it lacks. ``configure``: applied to the compiled model before the backend prepares it
    (the project's model: the policy's training robot settings)."""
    probe = MujocoRobot(path, joint_names, torque_limits, control_hz=control_hz, physics_hz=physics_hz)
    feet = [probe.model.geom(int(i)).name for i in probe._find_feet()]
    trunk = probe.model.body(probe.trunk_body).name
    if not trunk:
        raise RobotError(f"robot model {path}: the trunk body (the free joint's) has no name; contact sensors need one")
    mjspec = mujoco.MjSpec.from_file(str(path))
    for leg, geom in zip(LEGS, feet):
        _contact_sensor(mjspec, leg, mujoco.mjtObj.mjOBJ_GEOM, geom)
    _contact_sensor(mjspec, "trunk", mujoco.mjtObj.mjOBJ_BODY, trunk)
    model = mjspec.compile()
    if configure is not None:
        configure(model)
    robot = MujocoRobot(model, joint_names, torque_limits, control_hz=control_hz, physics_hz=physics_hz, latency_s=latency_s)
    robot.source = str(path)
    return robot


def _sensor_adr(model: mujoco.MjModel, source: str) -> np.ndarray:
    """(5,) sensordata addresses of the contact sensors: FR FL RR RL, trunk."""
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, SENSOR_PREFIX + n) for n in (*LEGS, "trunk")]
    if min(ids) < 0:
        raise RobotError(f"robot model {source}: no contact sensors {SENSOR_PREFIX}*: load it with platform.deploy.batch.load_robot")
    return model.sensor_adr[ids].astype(np.int64)


class BatchedMujocoRobots:
    """B Go1 simulations stepped together (module docstring).

    Args:
        robot: the prepared robot (:func:`load_robot`): its model, joints, motors, rates and latency.
        num: B, the trials.
        models: one model per trial (copies of ``robot.model`` with other values, e.g. randomized), or None: every
            trial on a copy of ``robot.model``.
        motor_strength: s > 0: the motors realize s times the PD law's torque, up to s times their limits (the same as
            kp, kd and the torque limits scaled by s).
        threads: MuJoCo's stepping threads.
    """

    def __init__(self, robot: MujocoRobot, num: int, *, models: Sequence[mujoco.MjModel] | None = None,
                 motor_strength: float = 1.0, threads: int = 1) -> None:
        if not (isinstance(num, (int, np.integer)) and num >= 1):
            raise ValueError(f"batched robots: num must be an integer >= 1, got {num!r}")
        if not (np.isfinite(motor_strength) and motor_strength > 0):
            raise ValueError(f"batched robots: motor_strength must be a number > 0, got {motor_strength}")
        models = [copy.copy(robot.model)] if models is None else list(models)
        if len(models) not in (1, num):
            raise ValueError(f"batched robots: give one model per trial ({num}) or none, got {len(models)}")
        self.num, self.source, self.joint_names = int(num), robot.source, robot.joint_names
        self.substeps, self.control_hz, self.physics_hz = robot.substeps, robot.control_hz, robot.physics_hz
        self.latency_steps, self.model_timestep = robot.latency_steps, robot.model_timestep
        self.motor_strength = float(motor_strength)
        self.torque_limits = self.motor_strength * robot.torque_limits
        # each model prepared by the backend (its motors' limits s x the robot's) and kept for placing the trials
        self.rows = [MujocoRobot(m, robot.joint_names, self.torque_limits, control_hz=robot.control_hz,
                                 physics_hz=robot.physics_hz) for m in models]
        for row in self.rows:
            row.source = robot.source
        first = self.rows[0]
        self.qpos_j, self.qvel_j, self.actuators = first.qpos_j, first.qvel_j, first.actuators
        self.root_qpos, self.root_qvel, self.trunk_body = first.root_qpos, first.root_qvel, first.trunk_body
        self._sensors = _sensor_adr(first.model, robot.source)
        feet = first._find_feet()
        self.foot_radius = np.stack([np.broadcast_to(r.model.geom_size[feet, 0], (4,)) for r in self.rows])
        self._feet = feet
        self._batch = mj_batch.Batch(first.model, self.num, int(threads))
        if len(self.rows) > 1:
            self._batch.set_models([r.model for r in self.rows])
        b = self._batch
        self._qpos, self._qvel, self._ctrl, self._xfrc = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl"), b.bind("xfrc_applied")
        self._sensordata, self._geom_xpos = b.bind("sensordata"), b.bind("geom_xpos")  # outputs: bound before any call
        self._pending: collections.deque[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = collections.deque()
        self._q_des = np.zeros((self.num, len(self.joint_names)))
        self._kp = np.zeros(len(self.joint_names))
        self._kd = np.zeros(len(self.joint_names))
        self._steps = 0
        self.time_s = 0.0

    @property
    def models(self) -> list[mujoco.MjModel]:
        """The trials' models (one shared, or one per trial)."""
        return [r.model for r in self.rows]

    # --- state -----------------------------------------------------------------------------------------
    def place(self, frame: np.ndarray, ahead: np.ndarray, spec: PolicySpec) -> np.ndarray:
        """Every trial on reference frame (19,) with its velocities (``ahead``: the next frames), by each model's
        MujocoRobot (``place_at_reference``: lifted by its deepest contact penetration), the motors holding the
        frame's joints with the policy's gains, time 0, no wrench. Returns the height added per trial (B,) m."""
        lifts = np.empty(len(self.rows))
        rows = np.empty((len(self.rows), self._batch.nstate))
        for i, row in enumerate(self.rows):
            lifts[i] = place_at_reference(row, frame, ahead, spec)
            mujoco.mj_getState(row.model, row.data, rows[i], _STATE)
        self._batch.state[:] = rows if len(self.rows) == self.num else rows[0]
        self._xfrc[:] = 0.0
        self._batch.forward()  # contacts and positions of the placed state, for a reading before the first tick
        self.hold(np.broadcast_to(frame[JOINTS], self._q_des.shape), spec.kp, spec.kd)
        self._steps, self.time_s = 0, 0.0
        return np.broadcast_to(lifts, (self.num,)).copy()

    def read(self) -> RobotState:
        """The B readings: q_j, dq_j (B, 12), quat (B, 4) w x y z world, omega (B, 3) trunk frame; copies."""
        qpos, qvel, r, v = self._qpos, self._qvel, self.root_qpos, self.root_qvel
        return RobotState(q_j=qpos[:, self.qpos_j], dq_j=qvel[:, self.qvel_j], quat=qpos[:, r + 3 : r + 7].copy(),
                          omega=qvel[:, v + 3 : v + 6].copy())

    @property
    def base_pos(self) -> np.ndarray:
        """(B, 3) trunk positions, world (m)."""
        return self._qpos[:, self.root_qpos : self.root_qpos + 3].copy()

    @property
    def base_lin_vel(self) -> np.ndarray:
        """(B, 3) trunk linear velocities, world frame (m/s)."""
        return self._qvel[:, self.root_qvel : self.root_qvel + 3].copy()

    def feet(self) -> tuple[np.ndarray, np.ndarray]:
        """(contact (B, 4) bool, height (B, 4) m), FR FL RR RL: as MujocoRobot.feet (a foot geom touching a geom of
        the world body; its centre height minus its radius), from the last physics step."""
        contact = self._sensordata[:, self._sensors[:4]] > 0
        return contact, self._geom_xpos[:, self._feet, 2] - self.foot_radius

    def trunk_contact(self) -> np.ndarray:
        """(B,) bool: a geom of the trunk body touches a geom of the world body (as MujocoRobot.trunk_contact)."""
        return self._sensordata[:, self._sensors[4]] > 0

    # --- control ---------------------------------------------------------------------------------------
    def hold(self, q_des: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> None:
        """PD targets (B, 12) in effect from now on, whatever the latency."""
        self._pending.clear()
        self._q_des = np.array(q_des, dtype=np.float64).reshape(self._q_des.shape)
        self._kp, self._kd = np.asarray(kp, dtype=np.float64).copy(), np.asarray(kd, dtype=np.float64).copy()

    def write(self, q_des: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> None:
        """PD targets (B, 12) rad and gains (12,), in effect latency_steps physics steps from now (as MujocoRobot.write)."""
        q_des = np.array(q_des, dtype=np.float64).reshape(self._q_des.shape)
        if not np.all(np.isfinite(q_des)):
            raise RobotError(f"robot: q_des holds a non-finite value in rows {np.flatnonzero(~np.isfinite(q_des).all(1)).tolist()}")
        self._pending.append((self._steps + self.latency_steps, q_des, np.asarray(kp, np.float64), np.asarray(kd, np.float64)))

    def advance(self, wrench: np.ndarray | None = None, active: np.ndarray | None = None) -> None:
        """One control period: substeps physics steps of the ``active`` trials ((B,) bool; None: all), the PD law
        evaluated for the B at each; ``wrench`` (B, 6): world force (N) and torque (N m) on each trunk meanwhile."""
        self._xfrc[:, self.trunk_body] = 0.0 if wrench is None else wrench
        ids = None if active is None or active.all() else np.flatnonzero(active)
        if ids is not None and ids.size == 0:
            return
        s, pending = self.motor_strength, self._pending
        for _ in range(self.substeps):
            while pending and pending[0][0] <= self._steps:
                _, self._q_des, self._kp, self._kd = pending.popleft()
            self._ctrl[:, self.actuators] = pd_law(self._q_des, s * self._kp, s * self._kd, self._qpos[:, self.qpos_j],
                                                   self._qvel[:, self.qvel_j], self.torque_limits)
            self._batch.step(ids)
            self._steps += 1
        self.time_s = self._steps / self.physics_hz


@dataclasses.dataclass
class BatchTick:
    """What one batched tick did: the reference frame every trial tracked, the B actions and targets."""

    step: int  # ticks since reset (this one included)
    reference: np.ndarray  # (19,) x_ref of frame t+1
    frame: np.ndarray  # (19,) the state machine's frame t+1
    action: np.ndarray  # (B, 12)
    q_des: np.ndarray  # (B, 12) rad
    label: dict[str, Any]  # the state machine's clip, kind, label and command in force


class BatchedController:
    """A Controller's state machine, observer and policy driving B simulated robots, one window and one policy
    call (B, obs_dim) per tick (module docstring). ``policy``: a folder or a loaded OnnxPolicy."""

    def __init__(self, policy: str | Path | OnnxPolicy, robots: BatchedMujocoRobots, *, seed: int = 0,
                 start: str = STAND) -> None:
        self.controller = Controller(policy, robots.rows[0], seed=seed, start=start)
        self.robots, self.spec = robots, self.controller.spec
        self.observer = self.controller.observer

    @property
    def commands(self) -> list[str]:
        return self.controller.commands

    @property
    def sm(self) -> Any:
        """The state machine (platform/motion/state_machine.py)."""
        return self.controller.sm

    def reset(self, command: str | None = None) -> np.ndarray:
        """A fresh state machine (``command`` issued before its first frame), the B LSTM states zero, every robot
        on the first frame; returns the heights added to clear penetration (B,) m."""
        c = self.controller
        c.reset(robot_state=False, command=command)
        c.policy.reset(np.ones(self.robots.num, dtype=bool))  # the (layers, B, hidden) state, zero
        return self.robots.place(c.sm.last_frame, c.sm.frames_ahead(2), self.spec)

    def command(self, name: str) -> None:
        """A command (a state or a skill) for the next tick; an unknown one is a CommandError."""
        if name not in self.commands:
            raise CommandError(f"controller: unknown command {name!r}; allowed: {', '.join(self.commands)}")
        self.controller.sm.command(name)
        self.controller.commanded = name

    def step(self, *, noise: Callable[[np.ndarray], None] | None = None, wrench: np.ndarray | None = None,
             active: np.ndarray | None = None) -> BatchTick:
        """One tick for the B robots: the window, the observation (``noise`` edits it in place, (B, obs_dim)), one
        policy call, q_des, the write, one control period of the ``active`` robots with ``wrench``; the frame t+1."""
        c, spec = self.controller, self.spec
        window = c.sm.window(spec.horizon)
        obs = self.observer(self.robots.read(), window)
        if noise is not None:
            noise(obs)
        action = c.policy(obs)
        q_des = joint_targets(spec, window, action)
        self.robots.write(q_des, spec.kp, spec.kd)
        self.robots.advance(wrench=wrench, active=active)
        frame = c.sm.step()
        c.steps += 1
        c.time_s = c.steps * c.dt
        return BatchTick(c.steps, window[0].copy(), frame, action, q_des, c.sm.label())
