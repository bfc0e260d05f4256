"""The imitation task (paper section 3.5), batched over B environments, dm_control's task protocol.

One implementation serves both doors: the batched TorchRL env (envs/batched_env.py) and the
single dm_control ``control.Environment`` (envs/dm_control_env.py, B = 1). All math is numpy,
vectorized over B; no per-environment Python loop.

Protocol (as dm_control's ``base.Task``, with explicit env ids and random generator for batching):
``initialize_episode(physics, env_ids, rng)``, ``before_step(action, physics, rng) -> (q_des, wrench)``,
``after_step(physics, diverged)``, ``get_observation(physics)``, ``get_reward(physics)``,
``get_termination(physics)``.

Timing: an episode starts at clip frame t0 (reference state initialization). The observation
at clip time t holds the robot state and the reference frames t+1 .. t+N; the action moves
the robot for 0.01 s, the clip time becomes t+1 and the reward compares the robot with x_ref[t+1]
(keys.REFERENCE).

``physics`` is anything with the BatchedPhysics surface used here: ``num_envs``, ``index``
(envs.go1.robot.RobotIndex), ``qpos`` (B, nq), ``qvel`` (B, nv), ``sensordata`` (B, nsensordata),
``set_state``, ``scale_body_masses``, ``scale_geom_sizes``, ``set_floor_friction``, ``scale_joint_damping``,
``foot_contact()``, ``trunk_contact()``, ``nominal_floor_friction``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from envs.config import ConfigError, RandomizationConfig, ReferenceConfig, TaskConfig
from platform import actions, go1
from envs.robot_state import DQ_J, OMEGA, Q_J, R_G, ROBOT_STATE_DIM  # noqa: F401 (importers read them here too)
from envs.reference import POLICY_FPS, ClipBank, normalize_weights
from envs.tasks.randomization import Pushes, sample_domain
from envs.rewards import TERMS, compute_reward, pack
from platform.layouts import MEASUREMENT, PRIVILEGED, ROBOT_STATE, TARGET, X_REF
from platform.motion.clip import H_HAT, QJ_HAT, RG_HAT, X_REF_DIM

PRIVILEGED_DIM = PRIVILEGED.dim  # the privileged state (keys.PRIVILEGED): platform/layouts.py PRIVILEGED


@dataclasses.dataclass(frozen=True)
class RobotMeasurement:
    """What the task reads from the simulator after a policy step (B envs, float64).

    q_j, dq_j: (B, 12) rad, rad/s; omega: (B, 3) trunk angular velocity, trunk frame, rad/s;
    r_g: (B, 3) unit gravity direction, trunk frame; height: (B,) m (trunk origin z);
    v: (B, 3) forward and lateral velocity in the yaw frame (m/s) and yaw rate (rad/s);
    lin_vel_trunk: (B, 3) m/s, trunk frame; tau: (B, 12) N m, actuator torques at the last
    physics substep; dtau: (B, 12) N m per policy step, the change of tau since the previous step;
    foot_contact: (B, 4) bool; trunk_contact: (B,) bool.
    """

    q_j: np.ndarray
    dq_j: np.ndarray
    omega: np.ndarray
    r_g: np.ndarray
    height: np.ndarray
    v: np.ndarray
    lin_vel_trunk: np.ndarray
    tau: np.ndarray
    dtau: np.ndarray
    foot_contact: np.ndarray
    trunk_contact: np.ndarray

    def rows(self) -> np.ndarray:
        """(B, MEASUREMENT.dim) float64: the measurement rows the reward terms read (envs/rewards.py)."""
        return MEASUREMENT.pack({name: getattr(self, name) for name in MEASUREMENT}, np.float64)


@dataclasses.dataclass(frozen=True)
class ReferenceTarget:
    """The reference the reward compares against: x_ref (B, 19) and joint velocities dq_j_hat (B, 12) rad/s."""

    x_ref: np.ndarray
    dq_j_hat: np.ndarray

    def rows(self) -> np.ndarray:
        """(B, TARGET.dim) float64: the target rows the reward terms read."""
        return TARGET.pack({**{name: self.x_ref[:, X_REF[name]] for name in X_REF}, "dqj_hat": self.dq_j_hat}, np.float64)


def _quat_to_matrix_coefficients() -> np.ndarray:
    """(16, 9) C such that R(q).ravel() = (q q^T).ravel() @ C + I.ravel() for a unit quaternion (w x y z)."""
    c = np.zeros((4, 4, 3, 3))
    w, x, y, z = range(4)
    for (a, b), entries in {
        (y, y): {(0, 0): -2, (2, 2): -2},
        (z, z): {(0, 0): -2, (1, 1): -2},
        (x, x): {(1, 1): -2, (2, 2): -2},
        (x, y): {(0, 1): 2, (1, 0): 2},
        (w, z): {(0, 1): -2, (1, 0): 2},
        (x, z): {(0, 2): 2, (2, 0): 2},
        (w, y): {(0, 2): 2, (2, 0): -2},
        (y, z): {(1, 2): 2, (2, 1): 2},
        (w, x): {(1, 2): -2, (2, 1): 2},
    }.items():
        for (i, j), value in entries.items():
            c[a, b, i, j] = value
    return c.reshape(16, 9)


_QUAT_TO_MATRIX = _quat_to_matrix_coefficients()
_EYE9 = np.eye(3).ravel()


def rotation_matrices(quat: np.ndarray) -> np.ndarray:
    """R(q) (B, 3, 3) of unit quaternions (B, 4) (w x y z), body to world: three numpy calls for all B."""
    qq = np.einsum("bi,bj->bij", quat, quat).reshape(-1, 16)
    return (np.matmul(qq, _QUAT_TO_MATRIX) + _EYE9).reshape(-1, 3, 3)


def as_slice(index: np.ndarray) -> slice | np.ndarray:
    """A contiguous ascending index array as a slice (a view instead of a gather), else unchanged."""
    index = np.asarray(index)
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index


@dataclasses.dataclass(frozen=True)
class StateColumns:
    """Where the task's quantities sit in qpos / qvel / sensordata (slices when contiguous)."""

    base_z: int
    quat: slice | np.ndarray
    q_j: slice | np.ndarray
    lin_vel: slice | np.ndarray
    omega: slice | np.ndarray
    dq_j: slice | np.ndarray
    tau: slice | np.ndarray

    @classmethod
    def from_index(cls, index) -> StateColumns:  # noqa: ANN001 (RobotIndex)
        return cls(
            base_z=int(index.root_qpos[2]),
            quat=as_slice(index.root_qpos[3:]),
            q_j=as_slice(index.joint_qpos),
            lin_vel=as_slice(index.root_qvel[:3]),
            omega=as_slice(index.root_qvel[3:]),
            dq_j=as_slice(index.joint_qvel),
            tau=as_slice(index.torque),
        )


@dataclasses.dataclass
class EpisodeState:
    """Per-environment task state (B,): which clip, where on it, how long, and the sampled domain."""

    clip_index: np.ndarray  # (B,) int64
    clip_time: np.ndarray  # (B,) int64, frame on the clip (100 Hz)
    step_count: np.ndarray  # (B,) int64, policy steps since the episode began
    fresh: np.ndarray  # (B,) bool: reset since the last step (dtau = 0 on the episode's first step)
    friction: np.ndarray  # (B,) floor friction of the episode
    trunk_mass_scale: np.ndarray  # (B,)
    origin_xy: np.ndarray  # (B, 2) m: the reference's trunk x, y where the robot was put at (0, 0) (RSI, divergence reset)

    def select(self, rows: np.ndarray) -> EpisodeState:
        """The state of envs ``rows`` (k,) (copies)."""
        return EpisodeState(*(getattr(self, f.name)[rows] for f in dataclasses.fields(self)))

    @classmethod
    def zeros(cls, num_envs: int, friction: float) -> EpisodeState:
        z = np.zeros(num_envs, dtype=np.int64)
        return cls(z.copy(), z.copy(), z.copy(), np.ones(num_envs, dtype=bool), np.full(num_envs, friction), np.ones(num_envs),
                   np.zeros((num_envs, 2)))


class Imitation:
    """Track reference clips: RSI, the eq. (1)-(6) reward, falls/drift termination, time limits."""

    def __init__(
        self,
        *,
        task: TaskConfig,
        reference: ReferenceConfig,
        randomization: RandomizationConfig,
        bank: ClipBank,
        clip_weights: np.ndarray | None = None,
    ) -> None:
        self.cfg = task
        self.horizon = reference.horizon
        self.pad_to = reference.pad_to  # the observation's frames (the compiled task writes its buffer)
        self.randomization = randomization
        self.bank = bank
        self.clip_probs = normalize_weights(clip_weights, bank.num_clips)
        self.episode_steps = int(round(task.episode_seconds * POLICY_FPS))
        self._reward_params, self._reward_at = pack(task.reward)  # eq. (1)'s weights and the terms' parameters
        self.diverged_count = 0
        self._drift_limits = base_drift_limits(task.termination.max_base_drift, bank)  # (C,) m, inf: off
        self.drift_limit = self._drift_limits  # what applies now (set_base_drift)
        self._state: EpisodeState | None = None
        self._m: RobotMeasurement | None = None
        self._stale = False  # a partial reset happened since the last full measurement
        self._target: ReferenceTarget | None = None  # reference at the current clip times (cache)
        self._diverged: np.ndarray | None = None

    # --- shapes (the env builds its specs from these) -------------------------------------------
    def observation_shapes(self) -> dict[str, tuple[tuple[int, ...], type]]:
        """Per-env shape and numpy dtype of every entry of :meth:`get_observation`."""
        return {
            "robot_state": ((ROBOT_STATE_DIM,), np.float32),
            "reference_window": ((self.horizon, X_REF_DIM), np.float32),
            "privileged": ((PRIVILEGED_DIM,), np.float32),
            "reference": ((X_REF_DIM,), np.float32),
            "base_velocity": ((3,), np.float32),
            "foot_contact": ((4,), np.bool_),
            "clip_index": ((), np.int64),
            "clip_time": ((), np.int64),
            "skill_index": ((), np.int64),
            "step_count": ((1,), np.int64),
            "diverged": ((1,), np.bool_),
        }

    reward_terms: tuple[str, ...] = tuple(TERMS)

    @property
    def clip_probs(self) -> np.ndarray:
        """Per-clip sampling probabilities (C,) of later resets."""
        return self._clip_probs

    @clip_probs.setter
    def clip_probs(self, probs: np.ndarray) -> None:
        self._clip_probs = probs
        self._clip_cdf = probs.cumsum()
        self._clip_cdf /= self._clip_cdf[-1]

    def set_base_drift(self, enabled: bool) -> None:
        """Apply task.termination.max_base_drift (its limits per clip) from the next step on, or not (inf)."""
        self.drift_limit = self._drift_limits if enabled else np.full_like(self._drift_limits, np.inf)

    @property
    def has_base_drift(self) -> bool:
        """Whether task.termination.max_base_drift limits any clip of the bank."""
        return bool(np.isfinite(self._drift_limits).any())

    def set_clip_weights(self, clip_weights: np.ndarray | None) -> None:
        """Change the per-clip sampling weights (C,) used by later resets."""
        self.clip_probs = normalize_weights(clip_weights, self.bank.num_clips)

    # --- episode start --------------------------------------------------------------------------
    def bind(self, physics) -> None:  # noqa: ANN001 (BatchedPhysics-like)
        """Allocate the per-env state for ``physics.num_envs`` environments."""
        self._state = EpisodeState.zeros(physics.num_envs, physics.nominal_floor_friction)
        self._pushes = Pushes(self.randomization.push, physics.num_envs, 1.0 / POLICY_FPS)
        index = physics.index
        self._fixed_bodies = np.arange(index.nbody) == 0  # the world body
        self._fixed_geoms = np.arange(index.ngeom) == index.floor_geom
        self._diverged = np.zeros(physics.num_envs, dtype=bool)
        self._cols = StateColumns.from_index(index)
        # touch columns of the 4 feet (joint order), then the trunk's: one comparison per measurement
        self._touch = np.concatenate([np.asarray(index.foot_touch).reshape(-1), np.asarray(index.trunk_touch).reshape(-1)])

    def initialize_episode(self, physics, env_ids: np.ndarray, rng: np.random.Generator) -> None:  # noqa: ANN001
        """Reset env_ids (k,): sample the domain, a clip and a start frame, and set the robot there."""
        s = self._state
        self._randomize_domain(physics, env_ids, rng)
        # exactly rng.choice(C, size=k, p=clip_probs) (numpy's own recipe: the same draws), without its checks
        clips = self._clip_cdf.searchsorted(rng.random(env_ids.shape[0]), side="right")
        s.clip_index[env_ids] = clips
        s.clip_time[env_ids] = self.bank.sample_start(clips, rng, self.cfg.init == "random", self.cfg.init_start_prob)
        s.step_count[env_ids] = 0
        s.fresh[env_ids] = True
        self._target = None
        self._set_reference_state(physics, env_ids)
        if self.randomization.push.enabled:
            self._pushes.reset(env_ids, rng)
        self._diverged[env_ids] = False
        if env_ids.shape[0] == physics.num_envs:
            self._m = self._measure(physics)
        else:  # measured lazily: get_observation(physics, rows=env_ids) observes just these
            self._stale = True

    def _randomize_domain(self, physics, env_ids: np.ndarray, rng: np.random.Generator) -> None:  # noqa: ANN001
        cfg = self.randomization
        sample = sample_domain(cfg, env_ids.shape[0], self._fixed_bodies, self._fixed_geoms, rng)
        if cfg.size_std > 0:  # first: mj_setConst (after the masses) reads the geom sizes too
            physics.scale_geom_sizes(env_ids, sample.size_scale)
        if cfg.mass_std > 0:
            physics.scale_body_masses(env_ids, sample.mass_scale)
            self._state.trunk_mass_scale[env_ids] = sample.mass_scale[:, physics.index.trunk_body]
        if sample.friction is not None:
            physics.set_floor_friction(env_ids, sample.friction)
            self._state.friction[env_ids] = sample.friction
        if sample.damping_scale is not None:
            physics.scale_joint_damping(env_ids, sample.damping_scale)

    def reference_state(self, clip_index: np.ndarray, clip_time: np.ndarray, nq: int, nv: int, index) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
        """Simulator state (qpos (k, nq), qvel (k, nv)) of the reference at (clip_index, clip_time) (k,).

        Base position (x, y set to 0: every env has its own world), quaternion, joint positions;
        base linear velocity (world), angular velocity (trunk frame), joint velocities.
        """
        g = self.bank.frame_index(clip_index, clip_time)
        qpos = np.zeros((g.shape[0], nq))
        qvel = np.zeros((g.shape[0], nv))
        qpos[:, index.root_qpos[:3]] = self.bank.base_pos[g] * np.array([0.0, 0.0, 1.0])
        qpos[:, index.root_qpos[3:]] = self.bank.base_quat[g]
        qpos[:, index.joint_qpos] = self.bank.joint_pos[g]
        qvel[:, index.root_qvel[:3]] = self.bank.base_lin_vel[g]
        qvel[:, index.root_qvel[3:]] = self.bank.base_ang_vel[g]
        qvel[:, index.joint_qvel] = self.bank.joint_vel[g]
        return qpos, qvel

    def _set_reference_state(self, physics, env_ids: np.ndarray) -> None:  # noqa: ANN001
        s, index = self._state, physics.index
        qpos, qvel = self.reference_state(s.clip_index[env_ids], s.clip_time[env_ids], index.nq, index.nv, index)
        s.origin_xy[env_ids] = self.bank.base_pos[self.bank.frame_index(s.clip_index[env_ids], s.clip_time[env_ids]), :2]
        physics.set_state(env_ids, qpos, qvel)

    # --- stepping -----------------------------------------------------------------------------------
    def next_reference_joints(self) -> np.ndarray:
        """qj_hat at clip time t+1 (B, 12): the residual action's base."""
        s = self._state
        return self.bank.x_ref[self.bank.frame_index(s.clip_index, s.clip_time + 1), QJ_HAT].astype(np.float64)

    def before_step(self, action: np.ndarray, physics, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray | None]:  # noqa: ANN001
        """Map the action (B, 12) to q_des (B, 12) rad, clipped to the joint ranges, and the push wrench (B, 6) or None.

        absolute: q_des = nominal pose + action_scale * a; residual: q_des = qj_hat[t+1] + action_scale * a.
        """
        next_joints = self.next_reference_joints() if self.cfg.action_mode == "residual" else None
        base = actions.action_base(self.cfg.action_mode, go1.STAND_JOINTS, next_joints)
        q_des = actions.joint_targets(base, action, self.cfg.action_scale, go1.JOINT_LOWER, go1.JOINT_UPPER)
        wrench = self._pushes.step(rng) if self.randomization.push.enabled else None
        return q_des, wrench

    def after_step(self, physics, diverged: np.ndarray) -> None:  # noqa: ANN001
        """Advance the clip time; put diverged envs (B,) back on their reference (counted), then measure."""
        prev_tau = None if self._m is None else self._m.tau
        self._advance(physics, diverged)
        self._m = self._measure(physics, prev_tau=prev_tau)
        self._state.fresh[:] = False
        self._stale = False

    def _advance(self, physics, diverged: np.ndarray) -> None:  # noqa: ANN001
        """after_step's bookkeeping: clip time and step count + 1; diverged envs (B,) back on their reference (counted)."""
        s = self._state
        s.clip_time += 1
        s.step_count += 1
        self._target = None
        self._diverged = diverged
        bad = np.flatnonzero(diverged)
        if bad.size:
            self.diverged_count += int(bad.size)
            self._set_reference_state(physics, bad)

    def _measure(self, physics, prev_tau: np.ndarray | None = None, rows: np.ndarray | None = None) -> RobotMeasurement:  # noqa: ANN001
        """Read the robot (all B envs, or ``rows`` (k,)); dtau = tau - prev_tau, 0 where fresh or prev_tau is None.

        One copy of each state array (the physics' live views change on the next reset), and one
        rotation matrix per env for r_g, the trunk-frame velocity and the yaw-frame velocity
        (the same quantities as :func:`gravity_in_trunk`, :func:`world_to_trunk` and
        :func:`velocity_in_yaw_frame`, in fewer numpy calls).
        """
        col = self._cols
        if rows is None:
            qpos, qvel, sensors = physics.qpos.copy(), physics.qvel.copy(), physics.sensordata
        else:
            qpos, qvel, sensors = physics.qpos[rows], physics.qvel[rows], physics.sensordata[rows]
        lin_vel, omega = qvel[:, col.lin_vel], qvel[:, col.omega]
        tau = sensors[:, col.tau].copy()
        if prev_tau is None:
            dtau = np.zeros_like(tau)
        else:
            dtau = tau - prev_tau
            dtau[self._state.fresh] = 0.0
        touch = sensors[:, self._touch] > 0.0
        rot = rotation_matrices(qpos[:, col.quat])
        r_g = -rot[:, 2]
        hx, hy = rot[:, 0, 0], rot[:, 1, 0]  # heading: the horizontal part of the trunk x axis
        norm = np.maximum(np.hypot(hx, hy), 1e-12)  # 0 only with the trunk x axis vertical
        c, s = hx / norm, hy / norm
        vx, vy = lin_vel[:, 0], lin_vel[:, 1]
        v = np.stack([c * vx + s * vy, c * vy - s * vx, np.einsum("bi,bi->b", rot[:, 2], omega)], axis=-1)
        return RobotMeasurement(
            q_j=qpos[:, col.q_j],
            dq_j=qvel[:, col.dq_j],
            omega=omega,
            r_g=r_g,
            height=qpos[:, col.base_z],
            v=v,
            lin_vel_trunk=np.einsum("bji,bj->bi", rot, lin_vel),
            tau=tau,
            dtau=dtau,
            foot_contact=touch[:, :4],
            trunk_contact=touch[:, 4],
        )

    # --- outputs ----------------------------------------------------------------------------------------
    def _frames(self) -> tuple[np.ndarray, np.ndarray]:
        """(local clip time, global frame) (B,) of every env at its current clip time (cached per step)."""
        if self._target is None:
            s = self._state
            local = self.bank.local_time(s.clip_index, s.clip_time)
            g = self.bank.offsets[s.clip_index] + local
            self._target = ReferenceTarget(self.bank.x_ref[g].astype(np.float64), self.bank.joint_vel[g])
            self._local_frame = local, g
        return self._local_frame

    def target(self) -> ReferenceTarget:
        """The reference at the current clip time: x_ref (B, 19) and dq_j_hat (B, 12) (cached per step)."""
        self._frames()
        return self._target

    def get_observation(self, physics, rows: np.ndarray | None = None) -> dict[str, np.ndarray]:  # noqa: ANN001
        """All per-step outputs (see :meth:`observation_shapes`), numpy, batch first.

        rows: observe only these envs (k,) (each entry then has k rows), e.g. the envs just reset.
        """
        st, bank = self._state, self.bank
        if rows is None:
            if self._stale:  # after a partial reset, observing everyone: re-measure
                self._m, self._stale = self._measure(physics), False
            m, (local, g) = self._m, self._frames()
            clip_index, clip_time, step_count = st.clip_index.copy(), st.clip_time.copy(), st.step_count.copy()
            friction, mass_scale, diverged = st.friction, st.trunk_mass_scale, self._diverged.copy()
        else:
            m = self._measure(physics, rows=rows)
            clip_index, clip_time, step_count = st.clip_index[rows], st.clip_time[rows], st.step_count[rows]
            friction, mass_scale, diverged = st.friction[rows], st.trunk_mass_scale[rows], self._diverged[rows]
            local = bank.local_time(clip_index, clip_time)
            g = bank.offsets[clip_index] + local
        return {
            "robot_state": ROBOT_STATE.pack({"q_j": m.q_j, "dq_j": m.dq_j, "omega": m.omega, "r_g": m.r_g}),
            "reference_window": bank.window_at(clip_index, local, self.horizon),
            "privileged": PRIVILEGED.pack({"lin_vel_trunk": m.lin_vel_trunk, "height": m.height, "friction": friction,
                                           "trunk_mass_scale": mass_scale, "foot_contact": m.foot_contact}),
            "reference": bank.x_ref[g],
            "base_velocity": m.v.astype(np.float32),
            "foot_contact": m.foot_contact,
            "clip_index": clip_index,
            "clip_time": clip_time,
            "skill_index": bank.skill_index[clip_index],
            "step_count": step_count[:, None],
            "diverged": diverged[:, None],
        }

    def get_reward(self, physics) -> tuple[np.ndarray, dict[str, np.ndarray]]:  # noqa: ANN001, ARG002
        """Eq. (1) total (B,) and each term (B,); 0 for envs that diverged this step."""
        return compute_reward(self._m.rows(), self.target().rows(), self._reward_params, self._reward_at, ~self._diverged)

    def get_termination(self, physics) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001, ARG002
        """(terminated (B,), truncated (B,)) bool: falls, drift or divergence; time limit or clip end."""
        c, m, s = self.cfg.termination, self._m, self._state
        x_ref = self.target().x_ref
        fall = (m.height < c.min_height) | (-m.r_g[:, 2] < np.cos(c.max_tilt))
        if c.trunk_contact:
            fall |= m.trunk_contact
        joint_err, posture_err = m.q_j - x_ref[:, QJ_HAT], m.r_g - x_ref[:, RG_HAT]
        drift = (
            (np.abs(m.height - x_ref[:, H_HAT.start]) > c.max_height_error)
            | (np.einsum("bi,bi->b", posture_err, posture_err) > c.max_posture_error**2)  # |error| > max
            | (np.einsum("bi,bi->b", joint_err, joint_err) > joint_err.shape[1] * c.max_joint_error**2)  # rms > max
        )
        limited = np.isfinite(self.drift_limit[s.clip_index])
        if limited.any():  # the trunk's horizontal drift from the reference, both from the episode's origin
            _, g = self._frames()
            away = physics.qpos[:, physics.index.root_qpos[:2]] - (self.bank.base_pos[g, :2] - s.origin_xy)
            drift |= limited & (np.einsum("bi,bi->b", away, away) > self.drift_limit[s.clip_index] ** 2)
        terminated = fall | drift | self._diverged
        clip_end = ~self.bank.loop[s.clip_index] & (s.clip_time >= self.bank.last_frame(s.clip_index))
        truncated = (s.step_count >= self.episode_steps) | clip_end
        return terminated, truncated


def base_drift_limits(max_base_drift: dict[str, float] | None, bank: ClipBank) -> np.ndarray:
    """(C,) float64: each clip's task.termination.max_base_drift (m) by its skill, inf where off.

    Raises ConfigError for a skill the bank does not know, or for a skill with a looping clip (its reference
    trunk position jumps back at each wrap, so the drift from it is not defined).
    """
    limits = np.full(bank.num_clips, np.inf)
    for skill, limit in (max_base_drift or {}).items():
        if skill not in bank.skills:
            raise ConfigError(f"task.termination.max_base_drift.{skill}: unknown skill; skills: {', '.join(bank.skills)}")
        clips = bank.skill_index == bank.skills.index(skill)
        if (clips & bank.loop).any():
            raise ConfigError(f"task.termination.max_base_drift.{skill}: skill {skill!r} has looping clips; the drift "
                              "limit is for non-looping clips (kick, jump) only")
        limits[clips] = float(limit)
    return limits
