"""The imitation task with its per-step math in compiled kernels (envs/kernels.py): the default of make_env.

:class:`CompiledImitation` is :class:`envs.tasks.imitation.Imitation` (same protocol, same outputs, same
random draws) with ``before_step`` (q_des, the push schedule), the measurement, ``get_observation``,
``get_reward`` and ``get_termination`` each one numba call over the envs instead of tens of numpy calls.
``after_step`` computes everything a step outputs in that one call; the getters hand out its arrays
(fresh every step). The numpy class stays the reference: tests/test_env_kernels.py compares the two.

The observation buffer: the kernel writes the robot state and the reference window straight into a
(k, observation(pad_to).dim) float32 array, the layout of keys.OBSERVATION (platform/layouts.py), and ``reference_window`` is a view
of its window columns; :meth:`assembled_observation` gives that buffer back, so that ReferenceWindow
(envs/transforms.py) need not copy the window again.
"""

from __future__ import annotations

import numpy as np

from envs import kernels, rewards
from platform import go1
from envs.reference import start_draws
from envs.config import RandomizationConfig, ReferenceConfig, TaskConfig
from envs.reference import ClipBank
from envs.tasks import register
from envs.tasks.imitation import Imitation
from envs.tasks.randomization import SCALE_BAND, joint_damping_scales
from envs.rewards import TERMS
from platform.layouts import PRIVILEGED, ROBOT_STATE, STATE_COLUMNS, WINDOW, X_REF, observation


def _columns(index, touch: np.ndarray) -> np.ndarray:  # noqa: ANN001 (RobotIndex)
    """The kernels' ``cols`` (STATE_COLUMNS.dim,) int64: each quantity's columns in qpos / qvel / sensordata."""
    parts = {
        "base_z": [index.root_qpos[2]], "quat": index.root_qpos[3:], "q_j": index.joint_qpos,
        "lin_vel": index.root_qvel[:3], "omega": index.root_qvel[3:], "dq_j": index.joint_qvel, "tau": index.torque,
        "touch": touch, "base_xy": index.root_qpos[:2],
    }  # fmt: skip
    return STATE_COLUMNS.pack({k: np.asarray(v, dtype=np.int64).reshape(1, -1) for k, v in parts.items()}, np.int64)[0]


class CompiledImitation(Imitation):
    """:class:`Imitation` on compiled kernels; the constructor takes Imitation's arguments."""

    def bind(self, physics) -> None:  # noqa: ANN001 (BatchedPhysics-like)
        super().bind(physics)
        self._params = kernels.pack_params(self.cfg, self.episode_steps)
        self._reward_params, self._reward_at = rewards.pack(self.cfg.reward)
        self._ext, self._starts = self.bank.extended_frames(self.horizon)
        self._assembled: list[tuple[np.ndarray, np.ndarray]] = []
        self._col_array = _columns(physics.index, self._touch)
        if tuple(self.reward_terms) != tuple(TERMS):  # step_rows gives the kernel's terms in TERMS order
            raise ValueError(f"CompiledImitation: reward_terms must be {tuple(TERMS)}, got {tuple(self.reward_terms)}")
        index = physics.index
        self._reference_columns = tuple(
            np.asarray(c, dtype=np.int64) for c in (index.root_qpos, index.joint_qpos, index.root_qvel, index.joint_qvel)
        )
        self._tau_prev = np.zeros((physics.num_envs, go1.NUM_JOINTS))
        self._have_tau = False  # the numpy class's "prev_tau is None": dtau = 0 for every env
        self._all_rows = np.arange(physics.num_envs)
        # a full batch of at least kernels.PARALLEL_MIN_ROWS envs is observed on the physics' T threads
        # (envs/kernels.py observe_kernel_parallel; the MuJoCo pool is idle while it runs); smaller batches and a
        # reset's few rows stay on the calling thread
        self._parallel_threads = kernels.parallel_threads(getattr(physics, "threads", 1))
        self._outputs: tuple[dict, np.ndarray, dict, np.ndarray, np.ndarray, tuple] | None = None

    # --- stepping -------------------------------------------------------------------------------
    def before_step(self, action: np.ndarray, physics, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray | None]:  # noqa: ANN001
        """Imitation.before_step: q_des (B, 12) and the push wrench (B, 6) or None, in compiled calls."""
        s, bank = self._state, self.bank
        q_des = kernels.q_des_kernel(
            np.ascontiguousarray(action, dtype=np.float64), go1.STAND_JOINTS, self.cfg.action_mode == "residual",
            float(self.cfg.action_scale), go1.JOINT_LOWER, go1.JOINT_UPPER, s.clip_index, s.clip_time,
            bank.offsets, bank.lengths, bank.loop, bank.x_ref,
        )  # fmt: skip
        wrench = self._pushes.step_compiled(rng) if self.randomization.push.enabled else None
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
        """Imitation.initialize_episode with the same draws in the same order; on a BatchedPhysics the
        scales, clip, start frame, reference state and the physics' writes are two compiled calls."""
        if not hasattr(physics, "reset_envs"):  # another physics (the dm_control door's view): numpy's path
            super().initialize_episode(physics, env_ids, rng)
        else:
            self._start_episodes(physics, env_ids, rng)
        self._m = None  # the numpy class's measurement is not used here
        if env_ids.shape[0] == physics.num_envs:  # as Imitation: everyone measured afresh, dtau = 0
            self._outputs = self._observe(physics, self._all_rows, use_prev_tau=False, with_reward=True)
            self._have_tau = True
            self._stale = False

    def _advance(self, physics, diverged: np.ndarray) -> None:  # noqa: ANN001
        """Imitation._advance with the clip-time and step-count increments and the divergence count in one
        compiled call (three numpy calls there)."""
        s = self._state
        self._target = None
        self._diverged = diverged
        if kernels.advance_kernel(s.clip_time, s.step_count, diverged):
            bad = np.flatnonzero(diverged)
            self.diverged_count += int(bad.size)
            self._set_reference_state(physics, bad)

    def _start_episodes(self, physics, env_ids: np.ndarray, rng: np.random.Generator) -> None:  # noqa: ANN001
        """Start episodes on envs env_ids (k,) of a BatchedPhysics: the draws, then the two kernels."""
        cfg, s, bank, index, k = self.randomization, self._state, self.bank, physics.index, env_ids.shape[0]
        empty = np.zeros((0, 0))
        # the draws of sample_domain, the clip choice, sample_start (Imitation.initialize_episode's order)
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
        self._target = None
        physics.reset_envs(
            env_ids, qpos, qvel,
            mass_scale=mass_scale if cfg.mass_std > 0 else None,
            size_scale=size_scale if cfg.size_std > 0 else None,
            friction=friction if cfg.friction is not None else None,
            damping_scale=damping,
        )  # fmt: skip
        if self.randomization.push.enabled:
            self._pushes.reset_compiled(env_ids, rng)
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
        at = layout.offset(WINDOW)
        window = buffer[:, at : at + X_REF.dim * self.horizon].reshape(k, self.horizon, X_REF.dim)
        obs = {"robot_state": obs.pop("robot_state"), "reference_window": window, **obs}  # observation_shapes' order
        self._assembled = [*self._assembled[-1:], (window, buffer)]
        return obs, total, dict(zip(TERMS, terms)), terminated, truncated, (out32, flags)

    def assembled_observation(self, window: np.ndarray) -> np.ndarray | None:
        """The (k, observation(pad_to).dim) float32 buffer of one of the last two observations whose
        ``reference_window`` is ``window`` (the same object): that observation's robot state and window, zeros
        after the window's N frames (keys.OBSERVATION's layout); None otherwise. Given
        once: a second call for the same window gets None (each buffer is one output's, noised in place)."""
        for i, (view, buffer) in enumerate(self._assembled):
            if view is window:
                del self._assembled[i]
                return buffer
        return None

    # --- outputs ----------------------------------------------------------------------------------
    def get_observation(self, physics, rows: np.ndarray | None = None) -> dict[str, np.ndarray]:  # noqa: ANN001
        """Imitation.get_observation: the last step's outputs (all envs), or envs ``rows`` (k,) observed now."""
        if rows is not None:
            return self._observe(physics, np.asarray(rows, dtype=np.int64), use_prev_tau=False, with_reward=False)[0]
        if self._stale or self._outputs is None:  # after a partial reset, observing everyone: re-measure
            self._outputs = self._observe(physics, self._all_rows, use_prev_tau=False, with_reward=True)
            self._have_tau, self._stale = True, False
        return dict(self._outputs[0])

    def get_reward(self, physics) -> tuple[np.ndarray, dict[str, np.ndarray]]:  # noqa: ANN001
        """Imitation.get_reward: eq. (1) total (B,) and each term (B,), 0 where diverged."""
        if self._outputs is None:
            self.get_observation(physics)
        return self._outputs[1], dict(self._outputs[2])

    def get_termination(self, physics) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
        """Imitation.get_termination: (terminated (B,), truncated (B,)) bool."""
        if self._outputs is None:
            self.get_observation(physics)
        return self._outputs[3], self._outputs[4]

    def step_rows(self, physics) -> tuple[np.ndarray, np.ndarray] | None:  # noqa: ANN001
        """The last step's outputs as the env emits them: (rewards (6, B, 1) float32: get_reward's total, then
        its terms in ``reward_terms`` order, each cast to float32; flags (3, B, 1) bool: terminated,
        truncated, done), written by the observe kernel, so the env makes no casts. None on a subclass that
        overrides get_reward or get_termination: the env then casts what those return."""
        cls = type(self)
        if cls.get_reward is not CompiledImitation.get_reward or cls.get_termination is not CompiledImitation.get_termination:
            return None
        if self._outputs is None:
            self.get_observation(physics)
        return self._outputs[5]


@register("imitation")
def imitation(
    *,
    task: TaskConfig,
    reference: ReferenceConfig,
    randomization: RandomizationConfig,
    bank: ClipBank,
    clip_weights: np.ndarray | None = None,
    kernels: bool = True,
) -> Imitation:
    """The paper's imitation task (its variants: task.init, task.action_mode, ...).

    kernels: the per-step math in compiled kernels (this module, the default); False: envs/tasks/imitation.py's
    numpy implementation, the reference (the same outputs and draws, slower).
    """
    arguments = {"task": task, "reference": reference, "randomization": randomization, "bank": bank, "clip_weights": clip_weights}
    if kernels:
        return CompiledImitation(**arguments)
    return Imitation(**arguments)
