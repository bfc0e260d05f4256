"""A tiny batched TorchRL env writing the project's tracking keys, with hand-known values.

Used by the evaluation tests to check rollouts and metrics against numbers worked out by hand:
- the robot's joints equal the action; the reference joints are all ``REF_JOINT`` (0.1 rad);
- robot velocity (0.5, 0, 0), reference velocity (0.8, 0.4, 0): error norm 0.5 m/s;
- robot gravity (0, 0, -1), reference gravity tilted by ``REF_TILT`` (0.1 rad) about y;
- reward 1 per step; env b terminates on its step ``fall_at[b]`` (1-based, 0 = never), every
  env truncates on step ``episode_steps``.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data.tensor_specs import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from platform import keys

REF_JOINT = 0.1
REF_TILT = 0.1


class TinyTrackingEnv(EnvBase):
    """Batched env, batch_size [B], with the keys of platform/keys.py that run_tracking records."""

    def __init__(self, fall_at: list[int], episode_steps: int = 10) -> None:
        batch = len(fall_at)
        super().__init__(batch_size=torch.Size([batch]))
        self.fall_at = torch.tensor(fall_at)
        self.episode_steps = episode_steps
        self.t = torch.zeros(batch, dtype=torch.int64)
        f = dict(shape=(batch,))
        self.observation_spec = Composite(
            {
                keys.OBSERVATION: Unbounded(shape=(batch, 4)),
                keys.ROBOT_STATE: Unbounded(shape=(batch, 30)),
                keys.REFERENCE: Unbounded(shape=(batch, 19)),
                keys.BASE_VELOCITY: Unbounded(shape=(batch, 3)),
                keys.FOOT_CONTACT: Categorical(2, shape=(batch, 4), dtype=torch.bool),
                keys.CLIP_INDEX: Unbounded(dtype=torch.int64, **f),
                keys.CLIP_TIME: Unbounded(dtype=torch.int64, **f),
            },
            shape=(batch,),
        )
        self.action_spec = Bounded(-1.0, 1.0, shape=(batch, 12))
        self.reward_spec = Unbounded(shape=(batch, 1))

    def _observe(self, action: torch.Tensor) -> dict[str, torch.Tensor]:
        b = self.batch_size[0]
        state = torch.zeros(b, 30)
        state[:, :12] = action
        state[:, 29] = -1.0
        ref = torch.zeros(b, 19)
        ref[:, 0:3] = torch.tensor([0.8, 0.4, 0.0])
        ref[:, 3:6] = torch.tensor([-math.sin(REF_TILT), 0.0, -math.cos(REF_TILT)])
        ref[:, 7:19] = REF_JOINT
        contact = torch.zeros(b, 4, dtype=torch.bool)
        contact[:, [0, 3]] = (self.t % 2 == 0)[:, None]
        return {
            keys.OBSERVATION: torch.zeros(b, 4) + self.t[:, None].float(),
            keys.ROBOT_STATE: state,
            keys.REFERENCE: ref,
            keys.BASE_VELOCITY: torch.tensor([0.5, 0.0, 0.0]).expand(b, 3).clone(),
            keys.FOOT_CONTACT: contact,
            keys.CLIP_INDEX: torch.arange(b),
            keys.CLIP_TIME: self.t.clone(),
        }

    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        reset = torch.ones(self.batch_size, dtype=torch.bool)
        if tensordict is not None and "_reset" in tensordict.keys():
            reset = tensordict.get("_reset").reshape(self.batch_size)
        self.t = torch.where(reset, torch.zeros_like(self.t), self.t)
        out = self._observe(torch.zeros(self.batch_size[0], 12))
        done = torch.zeros(self.batch_size[0], 1, dtype=torch.bool)
        return TensorDict({**out, "done": done, "terminated": done.clone(), "truncated": done.clone()}, self.batch_size)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        self.t = self.t + 1
        out = self._observe(tensordict.get(keys.ACTION))
        terminated = ((self.t == self.fall_at) & (self.fall_at > 0))[:, None]
        truncated = (self.t >= self.episode_steps)[:, None] & ~terminated
        return TensorDict(
            {
                **out,
                keys.REWARD: torch.ones(self.batch_size[0], 1),
                keys.TERMINATED: terminated,
                keys.TRUNCATED: truncated,
                keys.DONE: terminated | truncated,
            },
            self.batch_size,
        )

    def _set_seed(self, seed: int | None) -> None:
        return None
