"""Collection: T policy steps over the batched env, recorded as one (B, T) TensorDict.

A plain loop over ``env.step_and_maybe_reset`` (what TorchRL's SyncDataCollector does inside,
without its per-batch bookkeeping); the bench compares both. Per step: fold the observation
into the running normalizer, actor and critic in sequential mode, step (+ partial auto-reset),
then V(s_{t+1}) on the step's next observation with the carried critic state, for GAE's
bootstrap (a truncated step bootstraps from its true final observation).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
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

    @torch.no_grad()
    def _next_value(self, step: TensorDictBase) -> torch.Tensor:
        """V(s_{t+1}) (B, 1): the critic on the step's next observation, carried critic state."""
        nxt = step.get(keys.NEXT)
        td = nxt.select(keys.OBSERVATION, keys.PRIVILEGED, keys.CRITIC_HIDDEN, keys.CRITIC_CELL, strict=False)
        td.set(keys.IS_INIT, torch.zeros(step.shape[0], 1, dtype=torch.bool))
        return self.ac.critic(td).get(keys.STATE_VALUE)

    @torch.no_grad()
    def collect(self) -> TensorDictBase:
        """T steps of every env: a (B, T) TensorDict of the keys PPO and the logs read."""
        if self.td is None:
            self.reset()
        td, frames = self.td, []
        for _ in range(self.steps):
            self.ac.update_normalizers(td)
            self.ac.actor(td)
            self.ac.critic(td)
            step, td = self.env.step_and_maybe_reset(td)
            step.set((keys.NEXT, keys.STATE_VALUE), self._next_value(step))
            nxt = step.get(keys.NEXT)
            self.stats.add_step(nxt.get(keys.REWARD).reshape(-1), nxt.get(keys.DONE).reshape(-1), _skill_of(step))
            root = step.select(*_ROOT_KEYS, strict=False)
            root.set(keys.NEXT, nxt.select(*_NEXT_KEYS, strict=False))
            frames.append(root.clone())
        self.td = td
        return torch.stack(frames, dim=1)
