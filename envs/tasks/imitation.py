"""The imitation task (paper section 3.5), batched over B environments, dm_control's task protocol.

One implementation serves both doors: the batched TorchRL env (envs/batched_env.py) and the single dm_control
``control.Environment`` (envs/dm_control_env.py, B = 1). The per-step math (q_des, the measurement, the
observation, the reward of envs/rewards.py, the termination) runs in compiled kernels (envs/kernels.py), one call
over the B envs; the episode starts draw with numpy's Generator and write in two compiled calls. A numpy
implementation of the same protocol is the oracle the tests compare against (tests/oracle/imitation.py).

Protocol (as dm_control's ``base.Task``, with explicit env ids and random generator for batching):
``initialize_episode(physics, env_ids, rng)``, ``before_step(action, physics, rng) -> (q_des, wrench)``,
``after_step(physics, diverged)``, ``get_observation(physics)``, ``get_reward(physics)``,
``get_termination(physics)``. ``after_step`` computes everything a step outputs in one kernel call; the getters
hand out its arrays (fresh every step).

Timing: an episode starts at clip frame t0 (reference state initialization). The observation
at clip time t holds the robot state and the reference frames t+1 .. t+N; the action moves
the robot for 0.01 s, the clip time becomes t+1 and the reward compares the robot with x_ref[t+1]
(keys.REFERENCE).

The observation: the kernel writes the robot state and the reference window, zero-padded to pad_to frames,
straight into a fresh (k, observation(pad_to).dim) float32 array every call, the layout of keys.OBSERVATION
(platform/layouts.py): ``observation``. ``reference_window`` (k, pad_to, 19) is a view of its window columns.

``physics`` is anything with the BatchedPhysics surface used here: ``num_envs``, ``index``
(envs.go1.robot.RobotIndex), ``qpos`` (B, nq), ``qvel`` (B, nv), ``sensordata`` (B, nsensordata),
``set_state``, ``reset_envs``, ``scale_joint_damping``, ``nominal_floor_friction``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from envs import kernels, rewards
from envs.config import ConfigError, RandomizationConfig, ReferenceConfig, TaskConfig
from envs.reference import POLICY_FPS, ClipBank, normalize_weights, start_draws
from envs.rewards import TERMS
from envs.robot_state import DQ_J, OMEGA, Q_J, R_G, ROBOT_STATE_DIM  # noqa: F401 (importers read them here too)
from envs.tasks import register
from envs.tasks.randomization import SCALE_BAND, Pushes, joint_damping_scales
from platform import go1
from platform.layouts import PRIVILEGED, ROBOT_STATE, STATE_COLUMNS, WINDOW, X_REF, observation
from platform.motion.clip import X_REF_DIM

PRIVILEGED_DIM = PRIVILEGED.dim  # the privileged state (keys.PRIVILEGED): platform/layouts.py PRIVILEGED


def _columns(index, touch: np.ndarray) -> np.ndarray:  # noqa: ANN001 (RobotIndex)
    """The kernels' ``cols`` (STATE_COLUMNS.dim,) int64: each quantity's columns in qpos / qvel / sensordata."""
    parts = {
        "base_z": [index.root_qpos[2]], "quat": index.root_qpos[3:], "q_j": index.joint_qpos,
        "lin_vel": index.root_qvel[:3], "omega": index.root_qvel[3:], "dq_j": index.joint_qvel, "tau": index.torque,
        "touch": touch, "base_xy": index.root_qpos[:2],
    }  # fmt: skip
    return STATE_COLUMNS.pack({k: np.asarray(v, dtype=np.int64).reshape(1, -1) for k, v in parts.items()}, np.int64)[0]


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
        self.diverged_count = 0
        self._drift_limits = base_drift_limits(task.termination.max_base_drift, bank)  # (C,) m, inf: off
        self.drift_limit = self._drift_limits  # what applies now (set_base_drift)
        self._state: EpisodeState | None = None
        self._stale = False  # a partial reset happened since the last full measurement
        self._diverged: np.ndarray | None = None

    # --- shapes (the env builds its specs from these) -------------------------------------------
    def observation_shapes(self) -> dict[str, tuple[tuple[int, ...], type]]:
        """Per-env shape and numpy dtype of every entry of :meth:`get_observation`."""
        return {
            "observation": ((observation(self.pad_to).dim,), np.float32),
            "robot_state": ((ROBOT_STATE_DIM,), np.float32),
            "reference_window": ((self.pad_to, X_REF_DIM), np.float32),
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
        """Allocate the per-env state and the kernels' constants for ``physics.num_envs`` environments."""
        self._state = EpisodeState.zeros(physics.num_envs, physics.nominal_floor_friction)
        self._pushes = Pushes(self.randomization.push, physics.num_envs, 1.0 / POLICY_FPS)
        index = physics.index
        self._fixed_bodies = np.arange(index.nbody) == 0  # the world body
        self._fixed_geoms = np.arange(index.ngeom) == index.floor_geom
        self._diverged = np.zeros(physics.num_envs, dtype=bool)
        # touch columns of the 4 feet (joint order), then the trunk's: one comparison per measurement
        self._touch = np.concatenate([np.asarray(index.foot_touch).reshape(-1), np.asarray(index.trunk_touch).reshape(-1)])
        self._params = kernels.pack_params(self.cfg, self.episode_steps)
        self._reward_params, self._reward_at = rewards.pack(self.cfg.reward)
        self._ext, self._starts = self.bank.extended_frames(self.horizon)
        self._col_array = _columns(index, self._touch)
        self._reference_columns = tuple(
            np.asarray(c, dtype=np.int64) for c in (index.root_qpos, index.joint_qpos, index.root_qvel, index.joint_qvel)
        )
        self._tau_prev = np.zeros((physics.num_envs, go1.NUM_JOINTS))
        self._have_tau = False  # no torque measured yet: dtau = 0 for every env
        self._all_rows = np.arange(physics.num_envs)
        # a full batch of at least kernels.PARALLEL_MIN_ROWS envs is observed on the physics' T threads
        # (envs/kernels.py observe_kernel_parallel; the MuJoCo pool is idle while it runs); smaller batches and a
        # reset's few rows stay on the calling thread
        self._parallel_threads = kernels.parallel_threads(getattr(physics, "threads", 1))
        self._outputs: tuple[dict, np.ndarray, dict, np.ndarray, np.ndarray, tuple] | None = None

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

    # --- stepping -------------------------------------------------------------------------------
    def before_step(self, action: np.ndarray, physics, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray | None]:  # noqa: ANN001
        """Map the action (B, 12) to q_des (B, 12) rad (platform/actions.py joint_targets: clipped to the joint
        ranges) and the push wrench (B, 6) or None, in compiled calls."""
        s, bank = self._state, self.bank
        q_des = kernels.q_des_kernel(
            np.ascontiguousarray(action, dtype=np.float64), go1.STAND_JOINTS, self.cfg.action_mode == "residual",
            float(self.cfg.action_scale), go1.JOINT_LOWER, go1.JOINT_UPPER, s.clip_index, s.clip_time,
            bank.offsets, bank.lengths, bank.loop, bank.x_ref,
        )  # fmt: skip
        wrench = self._pushes.step(rng) if self.randomization.push.enabled else None
        return q_des, wrench

    def after_step(self, physics, diverged: np.ndarray) -> None:  # noqa: ANN001
        """Advance the clip time, put diverged envs back on their reference, then measure, observe, reward
        and terminate every env in one kernel call (the getters return its arrays)."""
        self._advance(physics, diverged)
        self._outputs = self._observe(physics, self._all_rows, use_prev_tau=self._have_tau, with_reward=True)
        self._have_tau = True
        self._state.fresh[:] = False
        self._stale = False

    def initialize_episode(self, physics, env_ids: np.ndarray, rng: np.random.Generator) -> None:  # noqa: ANN001
        """Reset env_ids (k,): sample the domain, a clip and a start frame, and set the robot there (the draws,
        then two compiled calls)."""
        self._start_episodes(physics, env_ids, rng)
        if env_ids.shape[0] == physics.num_envs:  # everyone measured afresh, dtau = 0
            self._outputs = self._observe(physics, self._all_rows, use_prev_tau=False, with_reward=True)
            self._have_tau = True
            self._stale = False

    def _advance(self, physics, diverged: np.ndarray) -> None:  # noqa: ANN001
        """after_step's bookkeeping: clip time and step count + 1 and the divergence count in one compiled call;
        diverged envs (B,) back on their reference (counted)."""
        s = self._state
        self._diverged = diverged
        if kernels.advance_kernel(s.clip_time, s.step_count, diverged):
            bad = np.flatnonzero(diverged)
            self.diverged_count += int(bad.size)
            self._set_reference_state(physics, bad)

    def _start_episodes(self, physics, env_ids: np.ndarray, rng: np.random.Generator) -> None:  # noqa: ANN001
        """Start episodes on envs env_ids (k,) of a BatchedPhysics: the draws, then the two kernels."""
        cfg, s, bank, index, k = self.randomization, self._state, self.bank, physics.index, env_ids.shape[0]
        empty = np.zeros((0, 0))
        # the draws of envs/tasks/randomization.py sample_domain, the clip choice, ClipBank.sample_start, in that order
        mass_normal = rng.standard_normal((k, index.nbody)) if cfg.mass_std > 0 else empty
        size_normal = rng.standard_normal((k, index.ngeom)) if cfg.size_std > 0 else empty
        friction = rng.uniform(cfg.friction[0], cfg.friction[1], size=k) if cfg.friction is not None else np.zeros(0)
        damping = joint_damping_scales(cfg, k, rng)
        u_clip = rng.random(k)
        u_start = start_draws(rng, k, self.cfg.init_start_prob) if self.cfg.init == "random" else np.zeros(0)
        mass_scale, size_scale = np.empty((k, index.nbody)), np.empty((k, index.ngeom))
        qpos, qvel = np.empty((k, index.nq)), np.empty((k, index.nv))
        kernels.episode_start_kernel(
            np.asarray(env_ids, dtype=np.int64), mass_normal, float(cfg.mass_std), self._fixed_bodies,
            size_normal, float(cfg.size_std), self._fixed_geoms, SCALE_BAND[0], SCALE_BAND[1],
            friction, u_clip, self._clip_cdf, u_start,
            s.clip_index, s.clip_time, s.step_count, s.fresh, s.friction, s.trunk_mass_scale, int(index.trunk_body), s.origin_xy,
            bank.offsets, bank.lengths, bank.loop, bank.start_span, bank.base_pos, bank.base_quat, bank.joint_pos,
            bank.base_lin_vel, bank.base_ang_vel, bank.joint_vel, *self._reference_columns,
            mass_scale, size_scale, qpos, qvel,
        )  # fmt: skip
        physics.reset_envs(
            env_ids, qpos, qvel,
            mass_scale=mass_scale if cfg.mass_std > 0 else None,
            size_scale=size_scale if cfg.size_std > 0 else None,
            friction=friction if cfg.friction is not None else None,
            damping_scale=damping,
        )  # fmt: skip
        if self.randomization.push.enabled:
            self._pushes.reset(env_ids, rng)
        self._diverged[env_ids] = False
        self._stale = True

    def _observe(self, physics, rows: np.ndarray, *, use_prev_tau: bool, with_reward: bool) -> tuple:  # noqa: ANN001
        """One kernel call for envs ``rows`` (k,): (observation dict, total (k,), terms {name: (k,)},
        terminated (k,), truncated (k,)); the last four are only filled ``with_reward``."""
        k, s, bank = rows.shape[0], self._state, self.bank
        f32 = np.float32
        obs = {
            "robot_state": np.empty((k, ROBOT_STATE.dim), f32),
            "privileged": np.empty((k, PRIVILEGED.dim), f32),
            "reference": np.empty((k, X_REF.dim), f32),
            "base_velocity": np.empty((k, 3), f32),
            "foot_contact": np.empty((k, 4), np.bool_),
            "clip_index": np.empty(k, np.int64),
            "clip_time": np.empty(k, np.int64),
            "skill_index": np.empty(k, np.int64),
            "step_count": np.empty((k, 1), np.int64),
            "diverged": np.empty((k, 1), np.bool_),
        }
        layout = observation(self.pad_to)
        buffer = np.empty((k, layout.dim), f32)
        terms, total = np.empty((kernels.NUM_TERMS, k)), np.empty(k)
        # the env's (k, 1) outputs: total + terms as float32, and terminated / truncated / done
        out32, flags = np.empty((1 + kernels.NUM_TERMS, k, 1), f32), np.empty((3, k, 1), np.bool_)
        terminated, truncated = flags[0, :, 0], flags[1, :, 0]
        kernel, lead = kernels.observe_kernel, (rows,)
        if self._parallel_threads > 1 and k >= kernels.PARALLEL_MIN_ROWS:
            kernels.use_threads(self._parallel_threads)
            kernel, lead = kernels.observe_kernel_parallel, (rows, self._parallel_threads)
        kernel(
            *lead, physics.qpos, physics.qvel, physics.sensordata, self._col_array,
            self._tau_prev, s.fresh, use_prev_tau, with_reward, self._diverged,
            s.clip_index, s.clip_time, s.step_count, s.friction, s.trunk_mass_scale,
            bank.offsets, bank.lengths, bank.loop, bank.skill_index,
            bank.x_ref, bank.joint_vel, self._ext, self._starts, self.horizon,
            self._params, self._reward_params, self._reward_at, self.drift_limit, bank.base_pos, s.origin_xy, with_reward,
            obs["robot_state"], buffer, obs["privileged"], obs["reference"], obs["base_velocity"], obs["foot_contact"],
            obs["clip_index"], obs["clip_time"], obs["skill_index"], obs["step_count"], obs["diverged"],
            terms, total, terminated, truncated, flags[2, :, 0], out32[:, :, 0],
        )  # fmt: skip
        window = buffer[:, layout[WINDOW]].reshape(k, self.pad_to, X_REF.dim)
        obs = {"observation": buffer, "robot_state": obs.pop("robot_state"), "reference_window": window, **obs}  # observation_shapes' order
        return obs, total, dict(zip(TERMS, terms)), terminated, truncated, (out32, flags)

    # --- outputs ----------------------------------------------------------------------------------
    def get_observation(self, physics, rows: np.ndarray | None = None) -> dict[str, np.ndarray]:  # noqa: ANN001
        """All per-step outputs (see :meth:`observation_shapes`), numpy, batch first: the last step's (all envs),
        or envs ``rows`` (k,) observed now (each entry then has k rows), e.g. the envs just reset."""
        if rows is not None:
            return self._observe(physics, np.asarray(rows, dtype=np.int64), use_prev_tau=False, with_reward=False)[0]
        if self._stale or self._outputs is None:  # after a partial reset, observing everyone: re-measure
            self._outputs = self._observe(physics, self._all_rows, use_prev_tau=False, with_reward=True)
            self._have_tau, self._stale = True, False
        return dict(self._outputs[0])

    def get_reward(self, physics) -> tuple[np.ndarray, dict[str, np.ndarray]]:  # noqa: ANN001
        """Eq. (1) total (B,) and each term (B,) (envs/rewards.py), 0 for envs that diverged this step."""
        if self._outputs is None:
            self.get_observation(physics)
        return self._outputs[1], dict(self._outputs[2])

    def get_termination(self, physics) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
        """(terminated (B,), truncated (B,)) bool: falls, drift or divergence; time limit or clip end."""
        if self._outputs is None:
            self.get_observation(physics)
        return self._outputs[3], self._outputs[4]

    def step_rows(self, physics) -> tuple[np.ndarray, np.ndarray] | None:  # noqa: ANN001
        """The last step's outputs as the env emits them: (rewards (6, B, 1) float32: get_reward's total, then
        its terms in ``reward_terms`` order, each cast to float32; flags (3, B, 1) bool: terminated,
        truncated, done), written by the observe kernel, so the env makes no casts. None on a subclass that
        overrides get_reward or get_termination: the env then casts what those return."""
        cls = type(self)
        if cls.get_reward is not Imitation.get_reward or cls.get_termination is not Imitation.get_termination:
            return None
        if self._outputs is None:
            self.get_observation(physics)
        return self._outputs[5]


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


@register("imitation")
def imitation(
    *,
    task: TaskConfig,
    reference: ReferenceConfig,
    randomization: RandomizationConfig,
    bank: ClipBank,
    clip_weights: np.ndarray | None = None,
) -> Imitation:
    """The paper's imitation task (its variants: task.init, task.action_mode, ...)."""
    return Imitation(task=task, reference=reference, randomization=randomization, bank=bank, clip_weights=clip_weights)
