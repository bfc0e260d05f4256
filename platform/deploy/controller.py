"""The controller: user commands in, PD targets out, at the policy's rate (100 Hz).

Every tick (:meth:`Controller.step`), as the training env steps (envs/tasks/imitation.py):

1. the commands that arrived since the last tick go to the animation state machine
   (platform/motion/state_machine.py), which re-plans its look-ahead from the current frame;
2. the reference window: x_ref of the next N frames t+1 .. t+N from the machine's look-ahead;
3. the observation in the training layout (policy.json's, :class:`Observer`): the robot state
   (joint positions and velocities, trunk angular velocity, gravity direction from the IMU's
   orientation) and the window, zero-padded to pad_to frames; no noise;
4. the ONNX policy (its LSTM state carried from tick to tick) gives the action;
5. q_des = qj_hat[t+1] + action_scale * a (residual; nominal pose + ... for absolute), clipped to
   the joint ranges, is written to the robot with the policy's kp and kd, and the robot advances
   one control period;
6. the state machine emits frame t+1, the frame this tick tracked.

Commands may arrive from any thread (:meth:`Controller.command`); they take effect at the next tick.
"""

from __future__ import annotations

import collections
import dataclasses
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from platform import actions
from platform.deploy.policy import OnnxPolicy
from platform.deploy.robot import MujocoRobot, Robot, RobotState
from platform.deploy.spec import PolicyFileError, PolicySpec
from platform.layouts import ROBOT_STATE, WINDOW, X_REF
from platform.motion.clip import QJ_HAT, X_REF_DIM, Clip, derive
from platform.motion.folder import load_library
from platform.motion.rotations import gravity_in_body, gravity_in_trunk
from platform.motion.state_machine import JOINTS, POS, QUAT, STAND, CommandError, StateMachine

#: x_ref's fields by name, as policy.json's frame_layout names them (platform/layouts.py X_REF)
FRAME_FIELDS: dict[str, slice] = X_REF.slices()
#: the robot-state fields the observer fills (platform/layouts.py ROBOT_STATE)
STATE_FIELDS = tuple(ROBOT_STATE)
WINDOW_FIELD = WINDOW


def _slice(offset_size: tuple[int, int]) -> slice:
    return slice(int(offset_size[0]), int(offset_size[0]) + int(offset_size[1]))


class Observer:
    """Builds the policy's observation (obs_dim,) float32 from a robot reading and a reference window,
    at the offsets policy.json gives; refuses a layout it does not know how to fill."""

    def __init__(self, spec: PolicySpec) -> None:
        names = set(spec.layout)
        expected = set(STATE_FIELDS) | {WINDOW_FIELD}
        if names != expected:
            raise PolicyFileError(f"{spec.root / 'policy.json'}: observation layout has fields {sorted(names)}; "
                                  f"this runtime fills {sorted(expected)} (a policy from another layout)")
        frame = {name: _slice(v) for name, v in spec.frame_layout.items()}
        if frame != FRAME_FIELDS:
            raise PolicyFileError(f"{spec.root / 'policy.json'}: reference frame layout {spec.frame_layout} differs from "
                                  f"this runtime's x_ref ({ {k: (v.start, v.stop - v.start) for k, v in FRAME_FIELDS.items()} })")
        self.spec = spec
        self.state = {name: spec.field(name) for name in STATE_FIELDS}
        self.window = spec.field(WINDOW_FIELD)
        if self.window.stop - self.window.start != X_REF_DIM * spec.pad_to:
            raise PolicyFileError(f"{spec.root / 'policy.json'}: field {WINDOW_FIELD} has "
                                  f"{self.window.stop - self.window.start} numbers, pad_to x {X_REF_DIM} = {X_REF_DIM * spec.pad_to}")
        self.horizon = spec.horizon

    def __call__(self, state: RobotState, window: np.ndarray) -> np.ndarray:
        """The observation (obs_dim,) float32 for robot ``state`` and x_ref ``window`` (N, 19) of frames t+1 .. t+N;
        (B, obs_dim) for a batch of readings (state arrays (B, ...)) sharing one window. A fresh array, the padded
        frames zero."""
        q_j = np.asarray(state.q_j)
        obs = np.zeros(q_j.shape[:-1] + (self.spec.obs_dim,), dtype=np.float32)
        obs[..., self.state["q_j"]] = q_j
        obs[..., self.state["dq_j"]] = state.dq_j
        obs[..., self.state["omega"]] = state.omega
        quat = np.asarray(state.quat, dtype=np.float64)
        obs[..., self.state["r_g"]] = gravity_in_trunk(quat.reshape(-1, 4)).reshape(quat.shape[:-1] + (3,))  # as the training task
        n = self.horizon * X_REF_DIM
        obs[..., self.window.start : self.window.start + n] = np.asarray(window)[: self.horizon].reshape(n)
        return obs


def joint_targets(spec: PolicySpec, window: np.ndarray, action: np.ndarray) -> np.ndarray:
    """q_des (..., 12) rad of actions (..., 12), as the training task maps them (envs/tasks/imitation.py before_step):
    residual: qj_hat[t+1] (the window's first frame) + action_scale * a; absolute: the default pose + action_scale * a;
    clipped to the joint ranges."""
    base = actions.action_base(spec.action_mode, spec.default_pose, window[0, QJ_HAT])
    return actions.joint_targets(base, np.asarray(action, dtype=np.float64), spec.action_scale, spec.joint_lower, spec.joint_upper)


@dataclasses.dataclass
class Tick:
    """What one controller tick did (the reference frame it tracked, the targets it wrote)."""

    step: int  # ticks since reset (this one included)
    time_s: float  # controller time after the tick
    reference: np.ndarray  # (19,) x_ref of frame t+1: what the robot should match after the tick
    frame: np.ndarray  # (19,) the state machine's frame t+1: base_pos (3), base_quat (4), joints (12)
    action: np.ndarray  # (12,) the policy's output
    q_des: np.ndarray  # (12,) rad, written to the robot
    label: dict[str, Any]  # the state machine's clip, kind, label and the command in force
    commands: list[str]  # the commands applied at this tick
    policy_s: float  # seconds in the ONNX call
    compute_s: float  # seconds from the tick's start to the write (state machine, window, observation, policy, targets)


class Controller:
    """One policy folder driving one robot (module docstring).

    Args:
        policy: an exported policy folder (platform/export.py) or a loaded OnnxPolicy.
        robot: the backend (platform/deploy/robot.py).
        seed: the state machine's seed (its starting frame among the first loop's exit points).
        start: the state it starts in.
        threads: onnxruntime's threads for the policy (1: the controller's budget is per core).
    """

    def __init__(self, policy: str | Path | OnnxPolicy, robot: Robot, *, seed: int = 0, start: str = STAND,
                 threads: int = 1) -> None:
        self.policy = policy if isinstance(policy, OnnxPolicy) else OnnxPolicy(policy, threads=threads)
        self.spec = self.policy.spec
        self.robot = robot
        if tuple(robot.joint_names) != tuple(self.spec.joint_names):
            raise PolicyFileError(f"robot joints {list(robot.joint_names)} differ from the policy's {list(self.spec.joint_names)}")
        self.library = load_library(self.spec.library_dir)
        unknown = sorted(set(self.spec.states) - set(self.library.states)) + sorted(set(self.spec.skills) - {"locomotion"} - set(self.library.skills))
        if unknown:
            raise PolicyFileError(f"{self.spec.root / 'policy.json'}: trained on {unknown}, which its library lacks")
        self.seed, self.start = int(seed), start
        self.observer = Observer(self.spec)
        self.dt = 1.0 / self.spec.control_hz
        self._lock = threading.Lock()
        self._queue: collections.deque[str] = collections.deque()
        self.reset()

    @property
    def commands(self) -> list[str]:
        """What :meth:`command` accepts: the policy's states, then its skills (the state machine's names)."""
        skills = [s for s in self.library.skills if s in self.spec.skills]
        return [s for s in self.library.states if s in self.spec.states] + skills

    def command(self, name: str) -> None:
        """Queue a command (a state or a skill) for the next tick; an unknown one is a CommandError."""
        if name not in self.commands:
            raise CommandError(f"controller: unknown command {name!r}; allowed: {', '.join(self.commands)}")
        with self._lock:
            self._queue.append(name)

    def reset(self, robot_state: bool = True, command: str | None = None) -> None:
        """A fresh state machine (in ``start``) and policy state; with ``robot_state`` (simulation), the
        robot put at the machine's first frame with the reference's velocities. ``command``: issued before
        the first frame (as :func:`platform.motion.state_machine.synthesize` issues a script's first item)."""
        self.sm = StateMachine(self.library, seed=self.seed, start=self.start)
        if command is not None:
            if command not in self.commands:
                raise CommandError(f"controller: unknown command {command!r}; allowed: {', '.join(self.commands)}")
            self.sm.command(command)
        self.policy.reset()
        first = self.sm.step()
        self.commanded = command if command is not None else self.start  # the last command given
        self.steps = 0
        self.time_s = 0.0
        self.last: Tick | None = None
        with self._lock:
            self._queue.clear()
        if robot_state and isinstance(self.robot, MujocoRobot):
            place_at_reference(self.robot, first, self.sm.frames_ahead(2), self.spec)

    def restart_from_reference(self) -> None:
        """After a fall in simulation: the robot back on the reference's current frame, the policy state zeroed
        (as the training env resets an episode); the state machine and its commands go on."""
        if not isinstance(self.robot, MujocoRobot):
            raise RuntimeError("controller: restart_from_reference needs a simulated robot")
        place_at_reference(self.robot, self.sm.last_frame, self.sm.frames_ahead(2), self.spec)
        self.policy.reset()

    def compute(self, state: RobotState) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str], float]:
        """The tick's computation for a robot reading: (window (N, 19), action (12,), q_des (12,), commands
        applied, policy seconds). Applies the queued commands to the state machine."""
        with self._lock:
            applied = list(self._queue)
            self._queue.clear()
        for name in applied:
            self.sm.command(name)
            self.commanded = name
        window = self.sm.window(self.spec.horizon)
        obs = self.observer(state, window)
        t0 = time.perf_counter()
        action = self.policy(obs)
        policy_s = time.perf_counter() - t0
        return window, action, joint_targets(self.spec, window, action), applied, policy_s

    def step(self) -> Tick:
        """One tick (module docstring); returns what it did."""
        t0 = time.perf_counter()
        window, action, q_des, applied, policy_s = self.compute(self.robot.read())
        self.robot.write(q_des, self.spec.kp, self.spec.kd)
        compute_s = time.perf_counter() - t0
        self.robot.advance()
        frame = self.sm.step()
        self.steps += 1
        self.time_s = self.steps * self.dt
        self.last = Tick(self.steps, self.time_s, window[0].copy(), frame, action, q_des, self.sm.label(), applied,
                         policy_s, compute_s)
        return self.last

    def status(self) -> dict[str, Any]:
        """The controller's state for a display: time, the last command given, the state machine's goal (a skill,
        once begun, falls back to stand), the clip playing, trunk pitch (deg, nose up)."""
        state = self.robot.read()
        r_g = gravity_in_body(np.asarray(state.quat, dtype=np.float64))
        label = self.last.label if self.last is not None else {"clip": self.start, "kind": "state", "label": self.start, "command": self.start}
        return {"time_s": round(self.time_s, 3), "step": self.steps, "command": self.commanded, "goal": label["command"],
                "label": label["label"], "clip": label["clip"], "kind": label["kind"],
                "pitch_deg": float(np.degrees(np.arcsin(np.clip(-r_g[0], -1, 1))))}


def reference_velocities(frames: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(world linear m/s, trunk-frame angular rad/s, joint rad/s) of the first of ``frames`` (k >= 2, 19),
    by the clip format's own finite differences (:func:`platform.motion.clip.derive`)."""
    quat = frames[:, QUAT] / np.linalg.norm(frames[:, QUAT], axis=1, keepdims=True)
    features = derive(Clip("reference", "synthetic", fps, False, frames[:, POS], quat, frames[:, JOINTS]))
    return features.base_lin_vel[0], features.base_ang_vel[0], features.joint_vel[0]


def place_at_reference(robot: MujocoRobot, frame: np.ndarray, ahead: np.ndarray, spec: PolicySpec) -> float:
    """Put a simulated robot on a reference frame (19,) with the reference's velocities (``ahead``: the next
    frames), clear of the ground, its motors holding the frame's joints with the policy's gains until
    the first command. Returns the height added to clear penetration (m)."""
    lin, ang, dq = reference_velocities(np.concatenate([frame[None], ahead]), spec.control_hz)
    lift = robot.set_state(frame[POS], frame[QUAT], frame[JOINTS], lin, ang, dq)
    robot.hold(frame[JOINTS], spec.kp, spec.kd)
    return lift
