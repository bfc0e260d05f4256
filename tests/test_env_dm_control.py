"""One task, two doors: the dm_control Environment and the batched TorchRL env agree step for step."""

from __future__ import annotations

import numpy as np
import torch
from dm_control.rl import control
from torchrl.envs import DMControlWrapper
from torchrl.envs.utils import check_env_specs

from envs import demo_clips
from envs.config import compose_config
from envs.factory import make_dm_control_env, make_env
from platform import keys


def test_both_doors_give_the_same_observations_and_rewards_for_the_same_actions_and_seed() -> None:
    cfg = compose_config(["randomization=none", "env.threads=1"])
    clips = demo_clips.demo_clips()
    dm_env = make_dm_control_env(cfg, clips, seed=5)
    assert isinstance(dm_env, control.Environment)
    torch_env = make_env(cfg, clips, num_envs=1, seed=5)
    ts, td = dm_env.reset(), torch_env.reset()
    assert ts.observation[keys.OBSERVATION].shape == (638,)
    np.testing.assert_array_equal(ts.observation[keys.OBSERVATION], td[keys.OBSERVATION][0].numpy())
    actions = 0.3 * torch.randn(60, 12, generator=torch.Generator().manual_seed(0))
    for action in actions:
        ts = dm_env.step(action.numpy().astype(np.float64))
        td.set(keys.ACTION, action[None])
        td = torch_env.step(td)["next"]
        np.testing.assert_allclose(ts.observation[keys.OBSERVATION], td[keys.OBSERVATION][0].numpy(), rtol=0, atol=1e-6)
        np.testing.assert_allclose(ts.reward, td[keys.REWARD][0, 0].item(), rtol=0, atol=1e-6)
        assert ts.last() == bool(td[keys.DONE][0, 0])
        if ts.last():
            break
    terms = dm_env.task.get_reward_terms(dm_env.physics)
    for name, value in terms.items():
        np.testing.assert_allclose(value, td[keys.REWARD_TERMS, name][0, 0].item(), atol=1e-6)


def test_torchrl_dmcontrol_wrapper_accepts_the_dm_control_door() -> None:
    env = DMControlWrapper(make_dm_control_env(compose_config(["randomization=paper"]), demo_clips.demo_clips(), seed=0))
    check_env_specs(env, seed=0)
    rollout = env.rollout(20)
    assert rollout["next", keys.OBSERVATION].shape[-1] == 638
    assert torch.isfinite(rollout["next", "reward"]).all()
