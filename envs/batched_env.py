"""The batched imitation environment: ONE TorchRL ``EnvBase`` with ``batch_size=[B]``.

It holds :class:`envs.physics.BatchedPhysics` (B MuJoCo models and datas, stepped on T
threads in one call) and a task (envs/tasks, dm_control's task protocol, vectorized over B).
Specs are built from the task's :meth:`observation_shapes`, so no size is typed twice.

Per step the env emits (keys in platform/keys.py): OBSERVATION (B, 30 + 19 * pad_to) (the policy's
input: the robot state, then the reference frames t+1 .. t+N zero-padded to pad_to frames, the layout
of platform/layouts.py), ROBOT_STATE (B, 30), PRIVILEGED (B, 10), REFERENCE (B, 19), BASE_VELOCITY
(B, 3), FOOT_CONTACT (B, 4), CLIP_INDEX / CLIP_TIME / SKILL_INDEX (B,), STEP_COUNT (B, 1), DIVERGED
(B, 1), REWARD (B, 1), REWARD_TERMS/<term> (B, 1), DONE / TERMINATED / TRUNCATED (B, 1); with
``keep_window`` also REFERENCE_WINDOW (B, pad_to, 19), a view of the observation's window.

:class:`ImitationTransformedEnv` is TorchRL's ``TransformedEnv`` with two of its public methods
specialized for this env, each falling back to TorchRL's own where its conditions fail: ``step`` (the base
env's and the transforms' ``_step`` without TorchRL's generic copies and checks) and ``maybe_reset`` (the
k-row auto-reset of envs/autoreset.py). ``step_and_maybe_reset`` is TorchRL's, which calls both.

Seeding: one numpy Generator drives every random choice of the task (clips, start frames,
domain, pushes) and one torch Generator (``torch_generator``) drives the observation noise
transform; ``set_seed`` reseeds both, so the same seed and actions give the same trajectory.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Composite, Unbounded
from torchrl.envs import EnvBase, TransformedEnv

from envs.autoreset import maybe_reset_rows, row_resets, unchecked
from platform import keys
from platform.go1 import NUM_JOINTS

#: task observation name -> TensorDict key (the task speaks plain names, the env the project's keys)
OBSERVATION_KEYS: dict[str, str] = {
    "observation": keys.OBSERVATION,
    "robot_state": keys.ROBOT_STATE,
    "reference_window": keys.REFERENCE_WINDOW,
    "privileged": keys.PRIVILEGED,
    "reference": keys.REFERENCE,
    "base_velocity": keys.BASE_VELOCITY,
    "foot_contact": keys.FOOT_CONTACT,
    "clip_index": keys.CLIP_INDEX,
    "clip_time": keys.CLIP_TIME,
    "skill_index": keys.SKILL_INDEX,
    "step_count": keys.STEP_COUNT,
    "diverged": keys.DIVERGED,
}
_TORCH_DTYPE = {np.float32: torch.float32, np.int64: torch.int64, np.bool_: torch.bool}


def _leaf_spec(shape: tuple[int, ...], dtype: torch.dtype) -> Unbounded | Binary:
    if dtype is torch.bool:
        return Binary(n=shape[-1], shape=shape, dtype=torch.bool)
    return Unbounded(shape=shape, dtype=dtype)


class ImitationEnv(EnvBase):
    """B Go1 robots tracking reference clips; see the module docstring for the keys.

    Args:
        physics: a BatchedPhysics with ``num_envs`` = B.
        task: a registered task (envs.tasks.make_task), not yet bound.
        seed: seed of the task's and the noise's random generators.
        keep_window: also emit REFERENCE_WINDOW (its numbers are the observation's tail; every extra key costs
            TorchRL time per step).
    """

    _batch_locked = True

    def __init__(self, physics, task, *, seed: int | None = None, keep_window: bool = False) -> None:  # noqa: ANN001
        super().__init__(batch_size=torch.Size([physics.num_envs]), device="cpu")
        #: the task's outputs the env emits (task name -> key), in the task's order
        self._emitted = {
            name: OBSERVATION_KEYS[name] for name in task.observation_shapes() if keep_window or name != "reference_window"
        }
        self.physics = physics
        self.task = task
        self.num_envs = physics.num_envs
        self.torch_generator = torch.Generator()
        self._np_rng = np.random.default_rng(seed)
        self._set_seed(seed)
        task.bind(physics)
        self._make_specs()
        self._all_ids = np.arange(self.num_envs)
        self._last_obs: dict[str, np.ndarray] | None = None

    # --- specs -----------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        b = self.num_envs
        observation = {
            OBSERVATION_KEYS[name]: _leaf_spec((b, *shape), _TORCH_DTYPE[dtype])
            for name, (shape, dtype) in self.task.observation_shapes().items()
            if name in self._emitted
        }
        observation[keys.REWARD_TERMS] = Composite(
            {name: Unbounded(shape=(b, 1)) for name in self.task.reward_terms}, shape=(b,)
        )
        self.observation_spec = Composite(observation, shape=(b,))
        self.action_spec = Unbounded(shape=(b, NUM_JOINTS))
        self._action_shape = torch.Size((b, NUM_JOINTS))  # what step_entries accepts (the kernels index rows of 12)
        self.reward_spec = Unbounded(shape=(b, 1))
        flag = lambda: Binary(n=1, shape=(b, 1), dtype=torch.bool)  # noqa: E731
        self.full_done_spec = Composite(
            {keys.DONE: flag(), keys.TERMINATED: flag(), keys.TRUNCATED: flag()}, shape=(b,)
        )

    # --- TorchRL API -----------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            seed = int(np.random.SeedSequence().entropy % (2**63))
        self._np_rng = np.random.default_rng(seed)
        self.torch_generator.manual_seed(int(seed))

    @property
    def diverged_count(self) -> int:
        """How many env-steps diverged (and were put back on their reference) since construction."""
        return self.task.diverged_count

    def set_base_drift(self, enabled: bool) -> None:
        """Switch task.termination.max_base_drift on (its configured limits) or off, for the steps that follow."""
        self.task.set_base_drift(enabled)

    def set_clip_weights(self, clip_weights) -> None:  # noqa: ANN001 (sequence of C floats or None)
        """Per-clip sampling weights (C,) for later resets (e.g. per-skill weights spread over clips)."""
        self.task.set_clip_weights(None if clip_weights is None else np.asarray(clip_weights, dtype=np.float64))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:  # noqa: ANN003
        reset = None if tensordict is None else tensordict.get("_reset", None)
        ids = self._all_ids if reset is None else np.flatnonzero(reset.reshape(-1).numpy())
        self.task.initialize_episode(self.physics, ids, self._np_rng)
        if ids.shape[0] == self.num_envs or self._last_obs is None:
            out = self._outputs()
        else:
            out = self._outputs_after_partial_reset(ids)
        zeros = torch.zeros((self.num_envs, 1), dtype=torch.bool)
        out.set(keys.DONE, zeros)
        out.set(keys.TERMINATED, zeros.clone())
        out.set(keys.TRUNCATED, zeros.clone())
        terms = out.get(keys.REWARD_TERMS)
        for name in self.task.reward_terms:
            terms.set(name, torch.zeros((self.num_envs, 1)))
        return out

    def reset_row_entries(self, ids: np.ndarray) -> dict:
        """Reset envs ``ids`` (k,) and return only their outputs, as a flat dict {key: (k, ...) tensor}: what
        :meth:`_reset` gives for these rows (observations, done flags and reward terms 0, the terms under
        (REWARD_TERMS, name)), without the other B - k rows (envs/autoreset.py merges them)."""
        self.task.initialize_episode(self.physics, ids, self._np_rng)
        k = ids.shape[0]
        entries = self._tensors(self.task.get_observation(self.physics, rows=ids))
        zeros = np.zeros((3, k, 1), dtype=bool)
        entries[keys.DONE], entries[keys.TERMINATED], entries[keys.TRUNCATED] = torch.from_numpy(zeros).unbind(0)
        terms = torch.zeros((len(self.task.reward_terms), k, 1)).unbind(0)
        entries.update({(keys.REWARD_TERMS, name): term for name, term in zip(self.task.reward_terms, terms)})
        return entries

    def _outputs_after_partial_reset(self, ids: np.ndarray) -> TensorDictBase:
        """Outputs with rows ``ids`` observed afresh and the other rows as of the last step (copies).

        Only the reset rows are measured and observed (TorchRL keeps the others from the input).
        """
        rows = self.task.get_observation(self.physics, rows=ids)
        obs = {}
        for name, value in self._last_obs.items():
            fresh = value.copy()
            fresh[ids] = rows[name]
            obs[name] = fresh
        return self._wrap(obs)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._wrap(*self.step_entries(tensordict.get(keys.ACTION)))

    def step_entries(self, action: torch.Tensor) -> tuple[dict[str, np.ndarray], dict[str, torch.Tensor], dict[str, torch.Tensor]]:
        """One policy step from action (B, 12): (the task's observation arrays, by task name; the
        reward terms {name: (B, 1)}; REWARD, TERMINATED, TRUNCATED, DONE (B, 1)), before any wrapping.
        An action of another shape or a non-floating dtype is a ValueError naming both."""
        if action.shape != self._action_shape or not action.dtype.is_floating_point:
            raise ValueError(
                f"action: expected a floating-point tensor of shape {tuple(self._action_shape)} (B, {NUM_JOINTS}), "
                f"got {action.dtype} of shape {tuple(action.shape)}"
            )
        action = action.detach().cpu().numpy().astype(np.float64)
        q_des, wrench = self.task.before_step(action, self.physics, self._np_rng)
        diverged = self.physics.step(q_des, wrench)
        self.task.after_step(self.physics, diverged)
        obs = self.task.get_observation(self.physics)
        step_rows = getattr(self.task, "step_rows", None)
        rows = None if step_rows is None else step_rows(self.physics)
        if rows is not None:  # the compiled task wrote the (B, 1) float32 and bool outputs itself
            rewards, done = rows
            flags = {
                keys.REWARD: torch.from_numpy(rewards[0]),
                keys.TERMINATED: torch.from_numpy(done[0]),
                keys.TRUNCATED: torch.from_numpy(done[1]),
                keys.DONE: torch.from_numpy(done[2]),
            }
            return obs, {name: torch.from_numpy(rewards[1 + i]) for i, name in enumerate(self.task.reward_terms)}, flags
        reward, terms = self.task.get_reward(self.physics)
        terminated, truncated = self.task.get_termination(self.physics)
        f32 = lambda v: torch.from_numpy(v.astype(np.float32)[:, None])  # noqa: E731 (B,) -> (B, 1)
        flags = {
            keys.REWARD: f32(reward),
            keys.TERMINATED: torch.from_numpy(terminated[:, None]),
            keys.TRUNCATED: torch.from_numpy(truncated[:, None]),
            keys.DONE: torch.from_numpy((terminated | truncated)[:, None]),
        }
        return obs, {name: f32(value) for name, value in terms.items()}, flags

    def _outputs(self) -> TensorDictBase:
        """The task's observation entries as a (B,) TensorDict (with an empty REWARD_TERMS node)."""
        return self._wrap(self.task.get_observation(self.physics))

    def _tensors(self, obs: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        """The emitted entries of a task observation, as tensors sharing its arrays, by key."""
        return {key: torch.from_numpy(obs[name]) for name, key in self._emitted.items()}

    def _wrap(self, obs: dict[str, np.ndarray], terms: dict[str, torch.Tensor] | None = None, extra: dict[str, torch.Tensor] | None = None) -> TensorDictBase:
        """One (B,) TensorDict of the observation entries, REWARD_TERMS (``terms``, or empty) and ``extra``.

        Unchecked (envs/autoreset.py ``unchecked``): every shape here is the env's own. The device is the env's, so
        that setting it as "next" moves nothing (a device-less TensorDict would be copied by ``set``'s device check:
        about 0.1 ms a step).
        """
        # fresh arrays each step, never written in place afterwards; set in __dict__: nn.Module's __setattr__
        # (EnvBase is one) costs 10-20 us a step for this plain attribute
        self.__dict__["_last_obs"] = obs
        source = self._tensors(obs)
        source[keys.REWARD_TERMS] = unchecked(terms or {}, self.batch_size, self.device)
        if extra:
            source.update(extra)
        return unchecked(source, self.batch_size, self.device)

    def render(self, env_index: int = 0, width: int = 640, height: int = 480, camera: str = "track") -> np.ndarray:
        """(H, W, 3) uint8 frame of environment ``env_index``."""
        return self.physics.render(env_index, width, height, camera)

    def close(self, *, raise_if_closed: bool = True) -> None:
        self.physics.close()
        super().close(raise_if_closed=raise_if_closed)


@contextlib.contextmanager
def torch_threads(threads: int) -> Iterator[None]:
    """Run the block with ``torch.set_num_threads(threads)`` (0: leave torch's setting), then restore it."""
    before = torch.get_num_threads()
    if threads <= 0 or threads == before:
        yield
        return
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class ImitationTransformedEnv(TransformedEnv):
    """The transformed imitation env; stepping and resets use ``step_threads`` torch threads.

    TorchRL's bookkeeping around a step (step_mdp, partial-reset merges) is many small torch ops
    on (B, 638) tensors; split over torch's OpenMP threads they fight MuJoCo's stepping threads
    for the cores (measured on this 2-core machine: 14-24 ms instead of 5 ms of overhead per step
    at B = 256). One thread inside the env is much faster; the policy keeps torch's setting.

    ``lean`` (default True; False: TorchRL's own step and reset, the same TensorDicts, slower) switches the
    specialized ``step`` and ``maybe_reset`` of the module docstring.
    """

    def __init__(self, env: EnvBase, transform, *, step_threads: int = 1) -> None:  # noqa: ANN001
        super().__init__(env, transform)
        self.step_threads = step_threads
        self.lean = True

    def step(self, tensordict: TensorDictBase) -> TensorDictBase:
        with torch_threads(self.step_threads):
            if self._lean_step_applies(tensordict):
                return self._lean_step(tensordict)
            return super().step(tensordict)

    def _lean_step_applies(self, tensordict: TensorDictBase) -> bool:
        """TorchRL's step reduces to :meth:`_lean_step` here: transforms with a known k-row reset (none with an
        inverse, none writing into the root in ``_step``), no partial step ("_step"), the env's batch size."""
        return (
            self.lean
            and tensordict.batch_size == self.batch_size
            and "_step" not in tensordict.keys()
            and row_resets(self) is not None
        )

    def _lean_step(self, tensordict: TensorDictBase) -> TensorDictBase:
        """TorchRL's EnvBase.step + TransformedEnv._step for this env, without their generic cases.

        The base env steps the input, the transforms' ``_step`` fill the "next" entries, and "next"
        is set on the input (returned). TorchRL hands both a shallow copy (the output of the
        inverse transforms); here no transform has an inverse and none writes into the root in
        ``_step``, nor does the base env, so the copy is skipped. The reward is already (B, 1) and
        every done key is present, so TorchRL's shape and done completion are no-ops here (the
        tests compare every key with TorchRL's path).
        """
        next_preset = tensordict.get("next", None)  # e.g. an LSTM's next recurrent state
        next_tensordict = self.base_env._step(tensordict)
        if next_preset is not None:  # TorchRL: merged before the transforms, env outputs first
            next_tensordict.update(next_preset.exclude(*next_tensordict.keys(True, True)))
        next_tensordict = self.transform._step(tensordict, next_tensordict)
        if next_preset is not None:  # and again after them (EnvBase.step)
            next_tensordict.update(next_preset.exclude(*next_tensordict.keys(True, True)))
        tensordict.set("next", next_tensordict)
        return tensordict

    def reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:  # noqa: ANN003
        with torch_threads(self.step_threads):
            return super().reset(tensordict, **kwargs)

    def step_and_maybe_reset(self, tensordict: TensorDictBase) -> tuple[TensorDictBase, TensorDictBase]:
        """TorchRL's step_and_maybe_reset (which calls :meth:`step` and :meth:`maybe_reset`) on the env's torch threads."""
        with torch_threads(self.step_threads):
            return super().step_and_maybe_reset(tensordict)

    def maybe_reset(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Reset the done envs of ``tensordict`` (a step_mdp output): envs/autoreset.py's k-row reset, else TorchRL's."""
        out = maybe_reset_rows(self, tensordict) if self.lean else None
        return super().maybe_reset(tensordict) if out is None else out
