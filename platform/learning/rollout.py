"""Collection: T policy steps over the batched env, recorded as one (B, T) TensorDict.

A plain loop over ``env.step_and_maybe_reset`` (what TorchRL's Collector (SyncDataCollector) does inside,
without its per-batch bookkeeping; `bench train` measures both). Per step: actor and critic in
sequential mode (``ActorCritic.rollout_step``: the modules' numbers in plain tensor ops; the observation
normalizer is frozen during a rollout; the trainer folds the whole batch into it after the PPO update,
so collection and update see the same normalizer), step (+ partial auto-reset). Each step's tensors are
kept in per-key lists (the env and the policy write fresh tensors every step) and stacked once into the
batch: 6 against 16 ms per collection of 24 steps for selecting, cloning and stacking whole TensorDicts
(tests/test_train_rollout.py: the same batch, key by key). For GAE, V(s_{t+1}) is
the next recorded value, except for a truncated env, V(final observation), and at the end, V(s_T): the
inputs of those (the final observations and the critic states they follow) are kept during the loop
and valued in ONE critic call after it (the parameters and the normalizer do not change in between).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import InteractionType, set_interaction_type
from torchrl.envs import EnvBase

from platform import keys
from platform.learning.policy import ActorCritic

_ROOT_KEYS = (
    keys.OBSERVATION,
    keys.PRIVILEGED,
    keys.IS_INIT,
    keys.ACTION,
    keys.SAMPLE_LOG_PROB,
    keys.STATE_VALUE,
    keys.POLICY_HIDDEN,
    keys.POLICY_CELL,
    keys.CRITIC_HIDDEN,
    keys.CRITIC_CELL,
)
_NEXT_KEYS = (
    keys.REWARD,
    keys.DONE,
    keys.TERMINATED,
    keys.TRUNCATED,
    keys.STATE_VALUE,
    keys.REWARD_TERMS,
    keys.SKILL_INDEX,
    keys.CLIP_INDEX,  # the trainer's per-clip termination counts (trainer.failure_sampling)
)


class EpisodeStats:
    """Per-skill sums of finished episodes' returns and lengths, accumulated without syncs."""

    def __init__(self, num_envs: int, num_skills: int) -> None:
        self.num_skills = num_skills
        self.ret = torch.zeros(num_envs)
        self.length = torch.zeros(num_envs)
        self.clear()

    def clear(self) -> None:
        self.ret_sum = torch.zeros(self.num_skills)
        self.len_sum = torch.zeros(self.num_skills)
        self.count = torch.zeros(self.num_skills)

    def reset_running(self) -> None:
        self.ret.zero_()
        self.length.zero_()

    def add_step(self, reward: torch.Tensor, done: torch.Tensor, skill: torch.Tensor) -> None:
        """reward (B,), done (B,) bool, skill (B,) int64 of the step just taken."""
        self.ret += reward
        self.length += 1.0
        d = done.float()
        skill = skill.clamp(0, self.num_skills - 1)
        self.ret_sum.index_add_(0, skill, self.ret * d)
        self.len_sum.index_add_(0, skill, self.length * d)
        self.count.index_add_(0, skill, d)
        self.ret *= 1.0 - d
        self.length *= 1.0 - d


def _skill_of(step: TensorDictBase) -> torch.Tensor:
    nxt = step.get(keys.NEXT)
    skill = nxt.get(keys.SKILL_INDEX, None)
    if skill is None:
        skill = step.get(keys.SKILL_INDEX, None)
    if skill is None:
        return torch.zeros(step.shape[0], dtype=torch.int64)
    return skill.reshape(step.shape[0]).long()


class Rollout:
    """Steps env with the actor-critic; keeps the env's current TensorDict between calls."""

    def __init__(self, env: EnvBase, ac: ActorCritic, steps: int, stats: EpisodeStats) -> None:
        self.env, self.ac, self.steps, self.stats = env, ac, steps, stats
        self.td: TensorDictBase | None = None

    def reset(self) -> None:
        """A full reset of every env (start of training, and after each checkpoint)."""
        self.td = self.env.reset()
        self.stats.reset_running()

    @staticmethod
    def _critic_inputs(step: TensorDictBase, rows: torch.Tensor | None = None) -> TensorDictBase:
        """What V(s_{t+1}) reads of the step's next entries: observation (+ privileged) and the carried
        critic state, for envs ``rows`` (all when None). The env writes fresh tensors every step, so
        these stay valid after the loop goes on."""
        nxt = step.get(keys.NEXT)
        td = nxt.select(keys.OBSERVATION, keys.PRIVILEGED, keys.CRITIC_HIDDEN, keys.CRITIC_CELL, strict=False)
        return td[rows] if rows is not None else td

    @staticmethod
    def _next_values(values: torch.Tensor, done: torch.Tensor, last_value: torch.Tensor,
                     final_values: list[tuple]) -> torch.Tensor:
        """("next", state_value) (B, T, 1) of the batch's values (B, T, 1) and dones (B, T, 1): V(s_{t+1}) =
        the value recorded at t + 1 (same observation, same critic state, same parameters), except where the
        episode ended (truncated: V(final observation), computed at that step; terminated: unused, set 0) and
        at the last step (V(s_T), one critic call per rollout)."""
        following = torch.cat([values[:, 1:], last_value.unsqueeze(1)], 1)
        following = torch.where(done, torch.zeros_like(following), following)
        for t, (rows, final) in enumerate(final_values):
            if rows is not None:
                following[rows, t] = final
        return following

    @torch.no_grad()
    def collect(self) -> TensorDictBase:
        """T steps of every env: a (B, T) TensorDict of the keys PPO and the logs read.

        The actor samples (InteractionType.RANDOM) for this thread alone: TorchRL's losses set the
        interaction type process-wide in every forward, which with trainer.overlap runs on a second
        thread during this loop."""
        with set_interaction_type(InteractionType.RANDOM, thread_local=True):
            return self._collect()

    def _collect(self) -> TensorDictBase:
        if self.td is None:
            self.reset()
        td, finals, inputs = self.td, [], []
        recorded: list = []  # the leaf keys of _ROOT_KEYS and ("next", _NEXT_KEYS) the env and policy write
        columns: list[list[torch.Tensor]] = []  # per recorded key, its tensor at every step (fresh each step)
        for _ in range(self.steps):
            self.ac.rollout_step(td)
            step, td = self.env.step_and_maybe_reset(td)
            nxt = step.get(keys.NEXT)
            truncated = nxt.get(keys.TRUNCATED).reshape(-1) & ~nxt.get(keys.TERMINATED).reshape(-1)
            rows = truncated.nonzero().flatten() if bool(truncated.any()) else None
            if rows is not None:
                inputs.append(self._critic_inputs(step, rows))
            finals.append(rows)
            self.stats.add_step(nxt.get(keys.REWARD).reshape(-1), nxt.get(keys.DONE).reshape(-1), _skill_of(step))
            if not recorded:
                recorded = self._recorded_keys(step)
                columns = [[] for _ in recorded]
            for column, key in zip(columns, recorded):
                column.append(step.get(key))
        inputs.append(self._critic_inputs(step))
        values = self.ac.critic_values(torch.cat(inputs, 0))  # the final observations, then s_T of every env
        last = values[values.shape[0] - td.shape[0]:]
        cuts = iter(torch.split(values[: values.shape[0] - td.shape[0]], [r.numel() for r in finals if r is not None]))
        batch = TensorDict(batch_size=[td.shape[0], self.steps])
        for column, key in zip(columns, recorded):  # one copy of each key's steps: the (B, T) batch
            batch.set(key, torch.stack(column, 1))
        batch.set((keys.NEXT, keys.STATE_VALUE), self._next_values(
            batch.get(keys.STATE_VALUE), batch.get((keys.NEXT, keys.DONE)), last,
            [(rows, next(cuts) if rows is not None else None) for rows in finals]))
        self.td = td
        return batch

    @staticmethod
    def _recorded_keys(step: TensorDictBase) -> list:
        """The leaf keys a batch holds: _ROOT_KEYS and ("next", _NEXT_KEYS) where the step has them (nested
        groups such as the reward terms by their leaves), without ("next", state_value), which the batch
        computes."""
        root = step.select(*_ROOT_KEYS, strict=False)
        root.set(keys.NEXT, step.get(keys.NEXT).select(*_NEXT_KEYS, strict=False).exclude(keys.STATE_VALUE))
        return list(root.keys(include_nested=True, leaves_only=True))
