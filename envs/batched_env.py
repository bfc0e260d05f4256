"""The batched imitation environment: ONE TorchRL ``EnvBase`` with ``batch_size=[B]``.

It holds E1's :class:`envs.physics.BatchedPhysics` (B MuJoCo models and datas, stepped on T
threads in one call) and a task (envs/tasks, dm_control's task protocol, vectorized over B).
Specs are built from the task's :meth:`observation_shapes`, so no size is typed twice.

Per step the env emits (keys in platform/keys.py): ROBOT_STATE (B, 30), REFERENCE_WINDOW
(B, N, 19) (frames t+1 .. t+N; the ReferenceWindow transform pads it and assembles
OBSERVATION), PRIVILEGED (B, 10), REFERENCE (B, 19), BASE_VELOCITY (B, 3), FOOT_CONTACT (B, 4),
CLIP_INDEX / CLIP_TIME / SKILL_INDEX (B,), STEP_COUNT (B, 1), DIVERGED (B, 1), REWARD (B, 1),
REWARD_TERMS/<term> (B, 1), DONE / TERMINATED / TRUNCATED (B, 1).

Seeding: one numpy Generator drives every random choice of the task (clips, start frames,
domain, pushes) and one torch Generator (``torch_generator``) drives the observation noise
transform; ``set_seed`` reseeds both, so the same seed and actions give the same trajectory.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Composite, Unbounded
from torchrl.envs import EnvBase, InitTracker, StepCounter, TensorDictPrimer, TransformedEnv
from torchrl.envs.transforms import Compose, Transform
from torchrl.envs.utils import _replace_last

from envs.transforms import ObservationNoise, ReferenceWindow, assemble_observation
from platform.go1 import NUM_JOINTS
from envs.transforms import mark_assembled
from platform import keys

#: task observation name -> TensorDict key (the task speaks plain names, the env the project's keys)
OBSERVATION_KEYS: dict[str, str] = {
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
    """

    _batch_locked = True

    def __init__(self, physics, task, *, seed: int | None = None) -> None:  # noqa: ANN001
        super().__init__(batch_size=torch.Size([physics.num_envs]), device="cpu")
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

    def reset_rows(self, ids: np.ndarray) -> TensorDictBase:
        """Reset envs ``ids`` (k,) and return only their outputs, a TensorDict of batch size [k].

        What :meth:`_reset` gives for these rows (observations, done flags and reward terms 0),
        without the other B - k rows: the lean partial reset of ImitationTransformedEnv merges them.
        """
        entries = self.reset_row_entries(ids)
        k = ids.shape[0]
        terms = {key[1]: entries.pop(key) for key in [key for key in entries if isinstance(key, tuple)]}
        entries[keys.REWARD_TERMS] = TensorDict._new_unsafe(terms, batch_size=(k,), device=self.device)
        return TensorDict._new_unsafe(entries, batch_size=(k,), device=self.device)

    def reset_row_entries(self, ids: np.ndarray) -> dict:
        """:meth:`reset_rows` as a flat dict {key: (k, ...) tensor}; reward terms under (REWARD_TERMS, name)."""
        self.task.initialize_episode(self.physics, ids, self._np_rng)
        k = ids.shape[0]
        obs = self.task.get_observation(self.physics, rows=ids)
        entries = {OBSERVATION_KEYS[n]: torch.from_numpy(v) for n, v in obs.items()}
        self._mark_assembled(obs, entries)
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

    def _wrap(self, obs: dict[str, np.ndarray], terms: dict[str, torch.Tensor] | None = None, extra: dict[str, torch.Tensor] | None = None) -> TensorDictBase:
        """One (B,) TensorDict of the observation entries, REWARD_TERMS (``terms``, or empty) and ``extra``.

        Built with TensorDict's unchecked constructor: every shape here is the env's own. The
        device is the env's, so that setting it as "next" moves nothing (a device-less TensorDict
        would be copied by ``set``'s device check: about 0.1 ms a step).
        """
        # fresh arrays each step, never written in place afterwards; set in __dict__: nn.Module's __setattr__
        # (EnvBase is one) costs 10-20 us a step for this plain attribute
        self.__dict__["_last_obs"] = obs
        source = {OBSERVATION_KEYS[name]: torch.from_numpy(value) for name, value in obs.items()}
        self._mark_assembled(obs, source)
        source[keys.REWARD_TERMS] = TensorDict._new_unsafe(terms or {}, batch_size=self.batch_size, device=self.device)
        if extra:
            source.update(extra)
        return TensorDict._new_unsafe(source, batch_size=self.batch_size, device=self.device)

    def _mark_assembled(self, obs: dict[str, np.ndarray], tensors: dict[str, torch.Tensor]) -> None:
        """If the task wrote this observation straight into keys.OBSERVATION's layout (the compiled task,
        envs/tasks/imitation.py), mark the window tensor so that ReferenceWindow takes that buffer as is."""
        find = getattr(self.task, "assembled_observation", None)
        window = obs.get("reference_window")
        buffer = None if find is None or window is None else find(window)
        if buffer is not None:
            mark_assembled(tensors[keys.REFERENCE_WINDOW], tensors[keys.ROBOT_STATE], torch.from_numpy(buffer))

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
    """

    def __init__(self, env: EnvBase, transform, *, step_threads: int = 1) -> None:  # noqa: ANN001
        super().__init__(env, transform)
        self.step_threads = step_threads
        self.fast_reset_merge = True  # False: TorchRL's own _update_during_reset (same result, slower)
        self.fused_step = True  # False: the lean step + step_mdp + maybe_reset (same result, slower)

    def step(self, tensordict: TensorDictBase) -> TensorDictBase:
        with torch_threads(self.step_threads):
            if self._lean_step_applies(tensordict):
                return self._lean_step(tensordict)
            return super().step(tensordict)

    def _lean_step_applies(self, tensordict: TensorDictBase) -> bool:
        """TorchRL's step reduces to :meth:`_lean_step` here: known transforms (none with an inverse),
        no partial step ("_step"), the env's batch size (a preset "next", as an LSTM policy writes
        its next recurrent state, is merged as TorchRL merges it). Where a fused plan exists, its
        :meth:`_FusedPlan.lean_step_applies` is the same check without the transform lookups."""
        return (
            self.fast_reset_merge
            and tensordict.batch_size == self.batch_size
            and "_step" not in tensordict.keys()
            and self._row_resets() is not None
        )

    def _lean_step(self, tensordict: TensorDictBase) -> TensorDictBase:
        """TorchRL's EnvBase.step + TransformedEnv._step for this env, without their generic cases.

        The base env steps the input, the transforms' ``_step`` fill the "next" entries, and "next"
        is set on the input (returned). TorchRL hands both a shallow copy (the output of the
        inverse transforms); here no transform has an inverse and none writes into the root in
        ``_step`` (ReferenceWindow, ObservationNoise, InitTracker, StepCounter and
        TensorDictPrimer only read it), nor does the base env, so the copy is skipped. The reward
        is already (B, 1) and every done key is present, so TorchRL's shape and done completion
        are no-ops here (the k-row reset tests compare every key with TorchRL's path).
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
        """TorchRL's step_and_maybe_reset; on the lean path without its generic cases (device moves,
        post-step_mdp hooks, native auto-reset, compilation), which do not apply here."""
        if self.step_threads <= 0 or torch.get_num_threads() == self.step_threads:  # no context manager needed
            return self._lean_step_and_maybe_reset(tensordict)
        with torch_threads(self.step_threads):
            return self._lean_step_and_maybe_reset(tensordict)

    def _lean_step_and_maybe_reset(self, tensordict: TensorDictBase) -> tuple[TensorDictBase, TensorDictBase]:
        """:meth:`step_and_maybe_reset` under the env's torch threads (not EnvBase's own _step_and_maybe_reset)."""
        plan = self._fused_plan() if self.fused_step and self.fast_reset_merge else None
        # TransformedEnv's device property asks every transform (4 us): a plan holds it for its transforms
        device = plan.device if plan is not None else self.device
        if (
            tensordict.device != device
            or self.__dict__.get("_torchrl_native_autoreset", False)
            or self.__dict__.get("_compiled_step_and_maybe_reset") is not None
            or not (
                plan.lean_step_applies(tensordict)
                if plan is not None
                else self._lean_step_applies(tensordict)
            )
        ):
            return super().step_and_maybe_reset(tensordict)
        if plan is not None:
            return self._fused_step_and_maybe_reset(tensordict, plan, device)
        tensordict = self._lean_step(tensordict)
        tensordict, tensordict_ = self._post_step_mdp_hooks(tensordict, self._step_mdp(tensordict))
        return tensordict, self.maybe_reset(tensordict_)

    def _transform_key(self) -> tuple[int, ...]:
        """The ids of the base env and of the leaf transforms, in order: the key of the plan caches (a
        changed transform list gives a new plan). Read through nn.Module's registry: ``self.transform``,
        ``self.base_env`` and ``Compose.transforms`` go through Module.__getattr__, tens of us a step on a
        busy machine."""
        modules = self._modules
        return (id(modules.get("base_env")), *(id(t) for t in _flat_transforms(modules.get("_transform"))))

    def _fused_plan(self) -> _FusedPlan | None:
        """The fused step's plan for the current transforms (cached), or None where it does not apply."""
        key = self._transform_key()
        cache = self.__dict__.get("_fused_plan_cache")
        if cache is None or cache[0] != key:
            cache = (key, _FusedPlan.of(self))
            self.__dict__["_fused_plan_cache"] = cache
        return cache[1]

    def _fused_step_and_maybe_reset(
        self, tensordict: TensorDictBase, plan: _FusedPlan, device: torch.device
    ) -> tuple[TensorDictBase, TensorDictBase]:
        """:meth:`step_and_maybe_reset` in one pass over flat dicts {key: tensor} (nested keys as
        tuples): the base env's step, each transform's ``_step`` effect, the preset "next" merge,
        step_mdp and the k-row reset merge, with one unchecked TensorDict per level for "next" and
        one for the new root. The same TensorDicts as TorchRL's path, key by key (tested); only
        for the transforms :class:`_FusedPlan` knows."""
        base = plan.base_env
        b = base.num_envs
        preset = tensordict.get("next", None)  # e.g. an LSTM's next recurrent state
        obs, terms, flags = base.step_entries(tensordict.get(keys.ACTION))
        base.__dict__["_last_obs"] = obs  # as _wrap: a plain attribute, without nn.Module's __setattr__
        nxt = {OBSERVATION_KEYS[name]: torch.from_numpy(value) for name, value in obs.items()}
        base._mark_assembled(obs, nxt)
        nxt.update({(keys.REWARD_TERMS, name): value for name, value in terms.items()})
        nxt.update(flags)
        preset_flat = None if preset is None else dict(preset.items(True, True))
        if preset_flat:  # TorchRL: merged before the transforms (env outputs first) and again after
            nxt.update({k: v for k, v in preset_flat.items() if k not in nxt})
        for apply in plan.steps:
            apply(tensordict, nxt)
        if preset_flat:
            nxt.update({k: v for k, v in preset_flat.items() if k not in nxt})
        tensordict.set("next", _nested_td(nxt, base.batch_size, device))
        # step_mdp: the root's entries but the excluded ones, then the next entries it carries
        root = _flat_entries(tensordict, plan.exclude_from_root, ())
        root.update({k: nxt[k] for k in plan.keys_from_next if k in nxt})
        ids = np.flatnonzero(flags[keys.DONE].numpy().reshape(-1))
        if ids.size == 0:
            return tensordict, _nested_td(root, base.batch_size, device)
        if ids.size == b:  # a full reset: TorchRL's own
            return tensordict, self.maybe_reset(_nested_td(root, base.batch_size, device))
        rows = base.reset_row_entries(ids)
        for reset_rows in plan.row_resets:
            rows = reset_rows(rows)
        merged = {key: _merged_leaf(value, rows.pop(key, None), ids) for key, value in root.items()}
        for key, value in rows.items():  # only in the reset rows: the kept rows get 0
            merged[key] = _merged_leaf(value.new_zeros((b, *value.shape[1:])), value, ids)
        return tensordict, _nested_td(merged, base.batch_size, device)

    def maybe_reset(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Reset the done envs of ``tensordict`` (a step_mdp output), in one k-row pass when possible.

        The lean path (``fast_reset_merge`` and every transform one of ReferenceWindow,
        ObservationNoise, InitTracker, StepCounter without max_steps, a non-random TensorDictPrimer
        with constant defaults) resets just the k done rows (:meth:`ImitationEnv.reset_rows`),
        applies each transform's reset effect to those k rows, and writes them into copies of
        the input's entries: exactly TorchRL's result (tested key by key), without its reset
        call chain, full-batch reset outputs and where() merge. Otherwise TorchRL's own path.
        """
        row_resets = self._row_resets() if self.fast_reset_merge else None
        done = tensordict.get(keys.DONE, None)
        if row_resets is None or done is None or list(self.reset_keys) != ["_reset"]:
            return super().maybe_reset(tensordict)
        ids = np.flatnonzero(done.numpy())  # (a CPU bool tensor) numpy: 2 us, torch nonzero: 10-30 us
        k = ids.shape[0]
        if k == 0:
            return tensordict
        if k == self.base_env.num_envs:
            return super().maybe_reset(tensordict)
        rows = self.base_env.reset_row_entries(ids)
        for reset_rows in row_resets:
            rows = reset_rows(rows)
        return _write_rows(tensordict, rows, torch.from_numpy(ids))

    def _row_resets(self) -> list[Callable[[dict], dict]] | None:
        """Each transform's reset effect on the k reset rows (a flat dict {key: (k, ...) tensor}, see
        :meth:`ImitationEnv.reset_row_entries`), in order; None if one has no known k-row form."""
        key = self._transform_key()
        cache = self.__dict__.get("_row_resets_cache")
        if cache is None or cache[0] != key:
            fns = [_row_reset_of(t, self) for t in _flat_transforms(self.transform)]
            cache = (key, None if any(f is None for f in fns) else fns)
            self.__dict__["_row_resets_cache"] = cache
        return cache[1]

    def _reset_proc_data(self, tensordict: TensorDictBase | None, tensordict_reset: TensorDictBase) -> TensorDictBase:
        """TorchRL's partial-reset merge without its where() over every key and all B rows.

        Same result as ``_update_during_reset`` for a root-level ``_reset``: reset rows take the
        reset values (keys missing from the reset output get 0 there), the other rows keep the
        input's. The input's tensors are never written into (they may be the last step's "next"
        entries): each entry is a copy of the input's with the k reset rows written in, and the
        input's entries are then rebound to these.
        """
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if not self.fast_reset_merge or reset is None or list(self.reset_keys) != ["_reset"] or bool(reset.all()):
            return super()._reset_proc_data(tensordict, tensordict_reset)
        self._reset_check_done(tensordict, tensordict_reset)
        tensordict.pop("_reset")
        mask = reset.reshape(-1)
        ids = mask.nonzero().squeeze(-1)
        fresh = set(tensordict_reset.keys(True, True))
        for key in fresh:
            value, current = tensordict_reset.get(key), tensordict.get(key, None)
            if current is None:  # only in the reset output: TorchRL pads the kept rows with 0
                merged = torch.zeros_like(value)
            else:
                merged = current.clone()  # a memcpy; then k rows: cheaper than indexing B - k rows
            merged[ids] = value[ids]
            tensordict_reset.set(key, merged)
        for key in set(tensordict.keys(True, True)) - fresh:
            merged = tensordict.get(key).clone()
            merged[ids] = 0
            tensordict_reset.set(key, merged)
        return tensordict.update(tensordict_reset)  # rebinds the input's entries (TorchRL returns the input)


def _flat_transforms(transform: Transform | None) -> list[Transform]:
    """The leaf transforms of a (nested) Compose, in application order (none for None)."""
    if transform is None:
        return []
    if isinstance(transform, Compose):
        # Compose.transforms is a ModuleList: its registry rather than two Module.__getattr__ calls
        return [leaf for t in transform._modules["transforms"]._modules.values() for leaf in _flat_transforms(t)]
    return [transform]


def _rows_of(rows: dict) -> int:
    """k, the number of reset rows of a flat row dict (its done flag is always there)."""
    return rows[keys.DONE].shape[0]


def _row_reset_of(transform: Transform, env: TransformedEnv) -> Callable[[dict], dict] | None:
    """The reset effect of ``transform`` on the k reset rows, a flat dict {key: (k, ...) tensor} (what
    TorchRL's reset + merge leaves in those rows), or None if the transform has no known k-row form
    (TorchRL's path is used)."""
    if transform.in_keys_inv:  # an inverse transform: TorchRL's path
        return None
    if hasattr(transform, "reset_rows"):  # the project's transforms (envs/transforms.py)
        return transform.reset_rows
    if type(transform) is InitTracker and list(transform.reset_keys) == ["_reset"]:
        init_key = transform.init_keys[0]
        return lambda rows: {**rows, init_key: torch.ones((_rows_of(rows), 1), dtype=torch.bool)}
    if type(transform) is StepCounter and transform.max_steps is None and list(transform.reset_keys) == ["_reset"]:
        count_key = transform.step_count_keys[0]
        return lambda rows: {**rows, count_key: torch.zeros((_rows_of(rows), 1), dtype=torch.int64)}
    if type(transform) is TensorDictPrimer and not transform.random and not transform.call_before_env_reset:
        defaults = transform.default_value
        if callable(defaults) or not all(isinstance(v, (int, float)) for v in defaults.values()):
            return None
        specs = {key: env.observation_spec[key] for key in transform.primers.keys(True, True)}

        def primed(rows: dict) -> dict:
            k = _rows_of(rows)
            return {**rows, **{key: torch.full((k, *spec.shape[1:]), defaults[key], dtype=spec.dtype) for key, spec in specs.items()}}

        return primed
    return None


def _write_rows(tensordict: TensorDictBase, rows: TensorDictBase | dict, ids: torch.Tensor) -> TensorDictBase:
    """A copy of ``tensordict`` (B rows) whose rows ``ids`` (k,) are taken from ``rows`` (k rows: a
    TensorDict, or a flat dict {key: tensor} with nested keys as tuples).

    TorchRL's partial-reset merge: entries only in ``rows`` get 0 in the other rows, entries only
    in ``tensordict`` get 0 in the reset rows. The input's tensors are never written into (they
    are the last step's "next" entries). One pass over the keys, numpy copies and row writes (a
    fraction of torch's indexing cost), and one unchecked TensorDict per level.
    """
    flat = dict(rows.items(True, True)) if isinstance(rows, TensorDictBase) else dict(rows)
    fresh = {(key,) if isinstance(key, str) else tuple(key): value for key, value in flat.items()}
    out = _merged_rows(tensordict, fresh, ids.numpy(), ())
    for key, value in fresh.items():  # only in the reset rows: the kept rows get 0
        zeros = value.new_zeros((tensordict.shape[0], *value.shape[1:]))
        _nested_set(out, key, _merged_leaf(zeros, value, ids.numpy()))
    return out


def _merged_rows(td: TensorDictBase, fresh: dict, ids: np.ndarray, prefix: tuple) -> TensorDictBase:
    """td with rows ids merged from ``fresh`` (popping the keys it uses), recursively."""
    source = {}
    for key, value in td.items():
        if isinstance(value, TensorDictBase):
            source[key] = _merged_rows(value, fresh, ids, (*prefix, key))
        else:
            source[key] = _merged_leaf(value, fresh.pop((*prefix, key), None), ids)
    return TensorDict._new_unsafe(source, batch_size=td.batch_size, device=td.device)


def _nested_set(td: TensorDictBase, key: tuple, value: torch.Tensor) -> None:
    """Set a leaf at a nested key, making unchecked sub-TensorDicts on the way."""
    for name in key[:-1]:
        sub = td.get(name, None)
        if sub is None:
            sub = TensorDict._new_unsafe({}, batch_size=td.batch_size[:1], device=td.device)
            td.set(name, sub)
        td = sub
    td.set(key[-1], value)


def _merged_leaf(value: torch.Tensor, fresh: torch.Tensor | None, ids: np.ndarray) -> torch.Tensor:
    """A copy of value (B, ...) with rows ids set to fresh (k, ...), or to 0 where fresh is None."""
    if value.requires_grad or (fresh is not None and fresh.requires_grad):  # no numpy view: torch
        merged = value.detach().clone()
        merged[torch.from_numpy(ids)] = 0 if fresh is None else fresh.detach().to(merged.dtype)
        return merged
    merged = value.numpy().copy()
    merged[ids] = 0 if fresh is None else fresh.numpy()
    return torch.from_numpy(merged)


def _flat_key(key: str | tuple) -> str | tuple:
    """A nested key as the flat dicts here spell it: a str at the top level, else a tuple."""
    return key[0] if isinstance(key, tuple) and len(key) == 1 else key


def _key_tree_leaves(tree: dict, prefix: tuple = ()) -> list:
    """The leaf keys (flat, see :func:`_flat_key`) of one of step_mdp's key trees ({name: None | subtree})."""
    out = []
    for name, sub in tree.items():
        out += [_flat_key((*prefix, name))] if sub is None else _key_tree_leaves(sub, (*prefix, name))
    return out


def _flat_entries(td: TensorDictBase, exclude: dict, prefix: tuple) -> dict:
    """td's leaves {flat key: tensor} without the keys of step_mdp's exclusion tree (None: the whole key)."""
    out = {}
    for name, value in td.items():
        sub = exclude.get(name, False)
        if sub is None:
            continue
        if isinstance(value, TensorDictBase):
            out.update(_flat_entries(value, sub or {}, (*prefix, name)))
        else:
            out[_flat_key((*prefix, name))] = value
    return out


def _nested_td(flat: dict, batch_size: torch.Size, device: torch.device) -> TensorDictBase:
    """One unchecked TensorDict per level from {flat key: tensor}."""
    top: dict = {}
    subs: dict = {}
    for key, value in flat.items():
        if isinstance(key, str):
            top[key] = value
        else:
            subs.setdefault(key[0], {})[_flat_key(key[1:])] = value
    for name, sub in subs.items():
        top[name] = _nested_td(sub, batch_size, device)
    return TensorDict._new_unsafe(top, batch_size=batch_size, device=device)


class _FusedPlan:
    """What the fused step does for a TransformedEnv's transforms: each one's ``_step`` effect on the
    flat "next" dict (in order), its k-row reset, and step_mdp's key lists, flattened once.

    Known transforms: ReferenceWindow, ObservationNoise, InitTracker (root ``_reset`` only) and
    non-random TensorDictPrimer with constant defaults (what make_env and the trainer add), with
    no post-step_mdp hooks. Anything else: :meth:`of` gives None and the lean path runs.
    """

    def __init__(
        self, steps: list, row_resets: list, exclude_from_root: dict, keys_from_next: list, device: torch.device,
        base_env: ImitationEnv, batch_size: torch.Size,
    ) -> None:  # fmt: skip
        self.steps = steps
        self.row_resets = row_resets
        self.exclude_from_root = exclude_from_root
        self.keys_from_next = keys_from_next
        self.device = device  # the TransformedEnv's (its known transforms leave the base env's device as is)
        # held here: TransformedEnv's base_env and batch_size go through nn.Module.__getattr__ (tens of us a step)
        self.base_env = base_env
        self.batch_size = batch_size

    def lean_step_applies(self, tensordict: TensorDictBase) -> bool:
        """ImitationTransformedEnv._lean_step_applies for the env of this plan: a plan exists only while that
        env's fast_reset_merge is on and its transforms have k-row resets, so the batch size and "_step" are
        what is left to check."""
        return tensordict.batch_size == self.batch_size and "_step" not in tensordict.keys()

    @classmethod
    def of(cls, env: ImitationTransformedEnv) -> _FusedPlan | None:
        row_resets = env._row_resets()
        leaves = _flat_transforms(env.transform)
        if row_resets is None or not env.base_env.task.reward_terms or env.base_env._post_step_mdp_hooks is not None:
            return None
        steps = []
        for t in leaves:
            if type(t)._post_step_mdp_hooks is not Transform._post_step_mdp_hooks:
                return None
            step = _fused_step_of(t, env)
            if step is None:
                return None
            steps.append(step)
        mdp = env._step_mdp
        if not (mdp.keep_other and not mdp.exclude_action):
            return None
        return cls(
            steps, row_resets, mdp.exclude_from_root, _key_tree_leaves(mdp.keys_from_next), env.device, env.base_env, env.batch_size
        )


def _fused_step_of(transform: Transform, env: TransformedEnv) -> Callable[[TensorDictBase, dict], None] | None:
    """The ``_step`` effect of a known transform on the flat "next" dict (given the root), or None."""
    if type(transform) is ReferenceWindow:

        def window(root: TensorDictBase, nxt: dict) -> None:  # noqa: ARG001
            frames = nxt[keys.REFERENCE_WINDOW]
            if frames.shape[-2] != transform.horizon:
                raise ValueError(f"ReferenceWindow: the env gives {frames.shape[-2]} frames, expected horizon {transform.horizon}")
            padded, nxt[keys.OBSERVATION] = assemble_observation(
                nxt[keys.ROBOT_STATE], frames, transform.pad_to, with_window=transform.keep_window
            )
            if transform.keep_window:
                nxt[keys.REFERENCE_WINDOW] = padded
            else:
                del nxt[keys.REFERENCE_WINDOW]

        return window
    if isinstance(transform, ObservationNoise):  # a subclass changes only ``noised`` (the tests' numpy oracle)

        def noise(root: TensorDictBase, nxt: dict) -> None:  # noqa: ARG001
            nxt[keys.OBSERVATION] = transform.noised(nxt[keys.OBSERVATION], transform.in_place)

        return noise
    if type(transform) is InitTracker and list(transform.reset_keys) == ["_reset"]:
        init_keys = [_flat_key(k) for k in transform.init_keys]
        shapes = [env.full_done_spec[_replace_last(k, "done")].shape[len(env.batch_size) :] for k in transform.init_keys]

        def init(root: TensorDictBase, nxt: dict) -> None:  # noqa: ARG001
            for key, shape in zip(init_keys, shapes):
                if key not in nxt:
                    nxt[key] = torch.zeros((env.batch_size[0], *shape), dtype=torch.bool)

        return init
    if type(transform) is TensorDictPrimer and not transform.random and not transform.call_before_env_reset:
        primed = [_flat_key(k) for k in transform.primers.keys(True, True)]

        def prime(root: TensorDictBase, nxt: dict) -> None:
            for key in primed:
                if key not in nxt:
                    nxt[key] = root.get(key)

        return prime
    return None
