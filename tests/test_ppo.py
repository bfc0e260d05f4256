"""PPO pieces on hand-worked numbers: GAE with truncation vs termination, the std schedule, the lr rule."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict

from platform import keys
from tests.conftest import config_group
from platform.learning.policy import GaussianStd, RunningNorm, build_actor_critic, std_ceiling
from platform.learning.ppo import PPO


def _gae(next_value: list[float], done: list[bool], terminated: list[bool]) -> list[float]:
    """Advantages of a 3-step trajectory: rewards 1, V(s_t) = 0.5, gamma 0.9, lambda 0.8."""
    ac = build_actor_critic(config_group("model", "model=mlp"), obs_dim=4, action_dim=2)
    ppo = PPO(config_group("algo", gamma=0.9, lmbda=0.8), ac)
    col = lambda xs, dtype=torch.float32: torch.tensor(xs, dtype=dtype).reshape(1, 3, 1)  # noqa: E731
    td = TensorDict(
        {
            keys.STATE_VALUE: col([0.5, 0.5, 0.5]),
            keys.NEXT: {
                keys.REWARD: col([1.0, 1.0, 1.0]),
                keys.STATE_VALUE: col(next_value),
                keys.DONE: col(done, torch.bool),
                keys.TERMINATED: col(terminated, torch.bool),
            },
        },
        batch_size=[1, 3],
    )
    return ppo.compute_advantages(td).get(keys.ADVANTAGE).flatten().tolist()


def test_gae_without_episode_end() -> None:
    # delta_t = r + 0.9 V(s_t+1) - V(s_t): 0.95, 0.95, 1 + 0.9 * 2.0 - 0.5 = 2.3
    # A_2 = 2.3; A_1 = 0.95 + 0.72 * 2.3 = 2.606; A_0 = 0.95 + 0.72 * 2.606 = 2.82632
    assert _gae([0.5, 0.5, 2.0], [False] * 3, [False] * 3) == pytest.approx([2.82632, 2.606, 2.3], abs=1e-5)


def test_gae_bootstraps_on_truncation() -> None:
    # step 1 hits the time limit; its next value is V(final observation) = 1.0, still bootstrapped:
    # delta_1 = 1 + 0.9 * 1.0 - 0.5 = 1.4, and the trace stops there: A_1 = 1.4
    # A_0 = 0.95 + 0.72 * 1.4 = 1.958; A_2 = 2.3 (a new episode)
    assert _gae([0.5, 1.0, 2.0], [False, True, False], [False] * 3) == pytest.approx([1.958, 1.4, 2.3], abs=1e-5)


def test_gae_cuts_the_return_on_termination() -> None:
    # step 1 is a fall: no bootstrap, delta_1 = 1 - 0.5 = 0.5; A_0 = 0.95 + 0.72 * 0.5 = 1.31
    assert _gae([0.5, 1.0, 2.0], [False, True, False], [False, True, False]) == pytest.approx([1.31, 0.5, 2.3], abs=1e-5)


def test_std_schedule_runs_from_one_to_a_tenth() -> None:
    assert std_ceiling(0.0, 1.0, 0.1, "exponential") == pytest.approx(1.0)
    assert std_ceiling(0.5, 1.0, 0.1, "exponential") == pytest.approx(math.sqrt(0.1))  # 0.316
    assert std_ceiling(1.0, 1.0, 0.1, "exponential") == pytest.approx(0.1)
    assert std_ceiling(0.5, 1.0, 0.1, "linear") == pytest.approx(0.55)
    assert std_ceiling(3.0, 1.0, 0.1, "linear") == pytest.approx(0.1)  # progress is clamped to [0, 1]


def test_std_is_trainable_below_the_ceiling_and_ends_at_the_floor() -> None:
    head = GaussianStd(action_dim=3, std_init=1.0, std_final=0.1)
    assert head.std().tolist() == pytest.approx([1.0] * 3)
    with torch.no_grad():
        head.log_std.copy_(torch.log(torch.tensor([0.5, 2.0, 0.01])))
    head.set_ceiling(0.8)  # 0.5 stays (learned), 2.0 is capped at 0.8, 0.01 is floored at 0.1
    assert head.std().tolist() == pytest.approx([0.5, 0.8, 0.1])
    head.set_ceiling(std_ceiling(1.0, 1.0, 0.1, "exponential"))
    assert head.std().tolist() == pytest.approx([0.1] * 3)
    loss = head.std().sum()
    loss.backward()
    assert head.log_std.grad is not None  # the parameter is in the graph


def test_running_norm_matches_batch_statistics() -> None:
    x = torch.randn(1000, 3) * torch.tensor([1.0, 5.0, 0.0]) + torch.tensor([2.0, -1.0, 0.0])
    norm = RunningNorm(3)
    for chunk in x.split(128):
        norm.update(chunk)
    assert norm.mean.tolist() == pytest.approx(x.mean(0).tolist(), abs=1e-4)
    assert norm.var.tolist() == pytest.approx(x.var(0, unbiased=False).tolist(), rel=1e-3, abs=1e-6)
    assert norm(torch.zeros(1, 3))[0, 2] == 0.0  # a constant (zero-padded) input stays exactly 0


def test_running_norm_normalizes_and_clamps_without_touching_its_input() -> None:
    norm = RunningNorm(3, clip=2.0)
    norm.update(torch.tensor([[0.0, 1.0, 4.0], [2.0, 3.0, 4.0]]))  # mean (1, 2, 4), var (1, 1, 0)
    x = torch.tensor([[1.5, 10.0, 4.0], [-9.0, 2.0, 5.0]])
    kept = x.clone()
    expected = ((x - norm.mean) / torch.sqrt(norm.var + norm.eps)).clamp(-2.0, 2.0)
    assert torch.equal(norm(x), expected)  # the in-place passes give the formula's numbers, bit for bit
    assert torch.equal(x, kept)  # the observation the env wrote is left as it was
    assert norm(x)[0].tolist() == pytest.approx([0.5, 2.0, 0.0], abs=1e-4)  # 8 sigma clamped to 2
    x.requires_grad_(True)
    norm(x).sum().backward()  # an input that needs gradients takes the out-of-place path
    assert x.grad[0].tolist() == pytest.approx([1.0, 0.0, 100.0], rel=1e-4)  # 1 / sqrt(var + eps); clamped: 0


def test_adaptive_lr_follows_the_kl_rule() -> None:
    ac = build_actor_critic(config_group("model", "model=mlp"), obs_dim=4, action_dim=2)
    ppo = PPO(config_group("algo", lr=1e-3, desired_kl=0.01), ac)
    ppo._adapt_lr(0.05)  # > 2 * 0.01: lr / 1.5
    assert ppo.lr == pytest.approx(1e-3 / 1.5)
    ppo._adapt_lr(0.001)  # < 0.01 / 2: lr * 1.5
    assert ppo.lr == pytest.approx(1e-3)
    ppo._adapt_lr(0.01)  # in band: unchanged
    assert ppo.optimizer.param_groups[0]["lr"] == pytest.approx(1e-3)


def test_normalization_can_be_switched_off() -> None:
    ac = build_actor_critic(config_group("model", "model=mlp", normalize_observations=False), obs_dim=3, action_dim=2)
    ac.update_normalizers(TensorDict({keys.OBSERVATION: torch.full((8, 3), 5.0)}, [8]))
    assert ac.obs_norm.mean.tolist() == [0.0, 0.0, 0.0]  # statistics untouched: the identity map
