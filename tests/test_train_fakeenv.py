"""A tiny TorchRL env with the batched imitation env's keys, for the learning tests.

Not a mock of the physics: a genuine TorchRL EnvBase (specs checked by check_env_specs) whose
dynamics are a point that should follow a target; it lets the trainer's tests run in seconds.
Reward = exp(-|action - target|^2) terms; an episode terminates when the error is large for
several steps and truncates at ``max_steps``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase
from torchrl.envs.utils import check_env_specs

from platform import keys

TERMS = ("r_v", "r_h", "r_b", "r_tau", "r_j")


class TargetEnv(EnvBase):
    """B points in R^12 with a moving target; observation = (state, target, zero padding)."""

    def __init__(self, num_envs: int = 8, obs_pad: int = 8, max_steps: int = 20, num_skills: int = 3, seed: int = 0) -> None:
        super().__init__(batch_size=torch.Size([num_envs]))
        self.max_steps, self.num_skills, self.obs_pad = max_steps, num_skills, obs_pad
        obs_dim = 24 + obs_pad
        b = (num_envs,)
        self.observation_spec = Composite(
            {
                keys.OBSERVATION: Unbounded((*b, obs_dim)),
                keys.PRIVILEGED: Unbounded((*b, 4)),
                keys.SKILL_INDEX: Categorical(num_skills, shape=b, dtype=torch.int64),
                keys.STEP_COUNT: Unbounded((*b, 1), dtype=torch.int64),
            },
            shape=b,
        )
        self.action_spec = Bounded(-10.0, 10.0, (*b, 12))
        self.reward_spec = Composite({keys.REWARD: Unbounded((*b, 1))}, shape=b)
        self.full_observation_spec[keys.REWARD_TERMS] = Composite({t: Unbounded((*b, 1)) for t in TERMS}, shape=b)
        flag = Categorical(2, shape=(*b, 1), dtype=torch.bool)
        self.done_spec = Composite({keys.DONE: flag, keys.TERMINATED: flag.clone(), keys.TRUNCATED: flag.clone()}, shape=b)
        self.state = torch.zeros(num_envs, 12)
        self.target = torch.zeros(num_envs, 12)
        self.steps = torch.zeros(num_envs, 1, dtype=torch.int64)
        self.skill = torch.zeros(num_envs, dtype=torch.int64)
        self.rng = torch.Generator().manual_seed(seed)

    def _set_seed(self, seed: int | None) -> None:
        self.rng.manual_seed(0 if seed is None else int(seed))

    def _obs(self) -> TensorDict:
        pad = torch.zeros(self.batch_size[0], self.obs_pad)
        priv = torch.cat([self.target[:, :3], self.steps.float()], -1)
        return TensorDict(
            {
                keys.OBSERVATION: torch.cat([self.state, self.target, pad], -1),
                keys.PRIVILEGED: priv,
                keys.SKILL_INDEX: self.skill.clone(),
                keys.STEP_COUNT: self.steps.clone(),
                keys.REWARD_TERMS: TensorDict({t: torch.zeros(self.batch_size[0], 1) for t in TERMS}, batch_size=self.batch_size),
            },
            batch_size=self.batch_size,
        )

    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        n = self.batch_size[0]
        mask = torch.ones(n, dtype=torch.bool)
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(n)
        m = mask[:, None]
        self.target = torch.where(m, torch.randn(n, 12, generator=self.rng), self.target)
        self.state = torch.where(m, torch.randn(n, 12, generator=self.rng) * 0.1, self.state)
        self.steps = torch.where(m, torch.zeros_like(self.steps), self.steps)
        self.skill = torch.where(mask, torch.randint(0, self.num_skills, (n,), generator=self.rng), self.skill)
        return self._obs()

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        a = tensordict.get(keys.ACTION)
        err = (a - self.target).square().sum(-1, keepdim=True)
        self.state = 0.5 * self.state + 0.5 * a
        self.target = self.target + 0.05 * torch.randn(self.target.shape, generator=self.rng)
        self.steps = self.steps + 1
        terms = {t: torch.exp(-err * (i + 1) / 12.0) for i, t in enumerate(TERMS)}
        reward = sum(w * terms[t] for w, t in zip((0.2, 0.1, 0.1, 0.2, 0.4), TERMS))
        terminated = err > 40.0
        truncated = (self.steps >= self.max_steps) & ~terminated
        out = self._obs()
        out.set(keys.REWARD_TERMS, TensorDict(terms, batch_size=self.batch_size))
        out.update(
            {
                keys.REWARD: reward,
                keys.TERMINATED: terminated,
                keys.TRUNCATED: truncated,
                keys.DONE: terminated | truncated,
            }
        )
        return out


def test_fake_env_passes_torchrl_spec_check() -> None:
    check_env_specs(TargetEnv(num_envs=4))
