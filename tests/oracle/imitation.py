"""The numpy oracle of the imitation task: the formulas the compiled kernels must reproduce.

:class:`NumpyImitation` is envs/tasks/imitation.py's ``Imitation`` with its per-step math written in vectorized numpy
over the B envs: the episode start (the domain draws, the clip and start frame, the reference state), q_des, the
measurement, the observation, the reward (tests/oracle/rewards.py), the termination and the pushes' schedule;
:func:`oracle_env` adds the numpy observation noise (tests/oracle/noise.py). It draws the same random
numbers in the same order, so tests/test_env_kernels.py compares the two env by env on rollouts with resets. Build
an env on it with :func:`oracle_env`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from omegaconf import DictConfig

from envs.factory import make_env
from envs.tasks.imitation import Imitation
from envs.tasks.randomization import Pushes, sample_domain
from envs.transforms import ObservationNoise
from platform import actions, go1
from platform.layouts import MEASUREMENT, PRIVILEGED, ROBOT_STATE, TARGET, X_REF
from platform.motion.clip import H_HAT, QJ_HAT, RG_HAT
from tests.oracle import rewards as oracle_rewards
from tests.oracle.noise import NumpyObservationNoise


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



class NumpyPushes(Pushes):
    """Pushes with the schedule's arithmetic in numpy (the same draws in the same order)."""

    def reset(self, env_ids: np.ndarray, rng: np.random.Generator) -> None:
        self.left[env_ids] = 0
        self.wrench[env_ids] = 0.0
        self.wait[env_ids] = self._steps(self.cfg.interval, env_ids.shape[0], rng)

    def step(self, rng: np.random.Generator) -> np.ndarray:
        self.left = np.maximum(self.left - 1, 0)
        self.wrench[self.left == 0] = 0.0
        self.wait -= 1
        return self._start(np.flatnonzero(self.wait <= 0), rng)


class NumpyImitation(Imitation):
    """Imitation with its per-step math in numpy (the module docstring); the constructor takes Imitation's."""

    def __init__(self, **arguments) -> None:  # noqa: ANN003 (Imitation's keyword arguments)
        super().__init__(**arguments)
        self._m: RobotMeasurement | None = None
        self._target: ReferenceTarget | None = None  # reference at the current clip times (cache)

    def bind(self, physics) -> None:  # noqa: ANN001 (BatchedPhysics-like)
        super().bind(physics)
        self._cols = StateColumns.from_index(physics.index)
        self._pushes = NumpyPushes(self.randomization.push, physics.num_envs, self._pushes.dt)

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
        robot_state = ROBOT_STATE.pack({"q_j": m.q_j, "dq_j": m.dq_j, "omega": m.omega, "r_g": m.r_g})
        window = np.zeros((robot_state.shape[0], self.pad_to, X_REF.dim), np.float32)  # zeros after the N frames
        window[:, : self.horizon] = bank.window_at(clip_index, local, self.horizon)
        return {
            "observation": np.concatenate([robot_state, window.reshape(window.shape[0], -1)], axis=1),
            "robot_state": robot_state,
            "reference_window": window,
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
        total, terms = oracle_rewards.compute_reward(self._m, self.target(), self.cfg.reward)
        keep = ~self._diverged
        return total * keep, {name: value * keep for name, value in terms.items()}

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

    def step_rows(self, physics) -> None:  # noqa: ANN001, ARG002
        """No kernel outputs: the env casts what get_reward and get_termination return."""
        return None


def oracle_env(cfg: DictConfig, clips: Sequence, clip_weights: Sequence[float] | None = None, *, num_envs: int,
               seed: int):  # noqa: ANN201 (ImitationTransformedEnv)
    """make_env with the numpy task and the numpy observation noise: the reference the compiled env is tested
    against."""
    env = make_env(cfg, clips, clip_weights, num_envs=num_envs, seed=seed, task_class=NumpyImitation)
    for transform in env.transform:
        if isinstance(transform, ObservationNoise):  # the same transform, its noise arithmetic in numpy
            transform.__class__ = NumpyObservationNoise
    return env
