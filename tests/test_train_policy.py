"""The LSTM policy: recurrent state resets for exactly the envs whose episode began, and the
training (recurrent) mode reproduces the step-by-step (collection) mode over whole trajectories."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import InteractionType, set_interaction_type
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import set_recurrent_mode

from platform import keys
from tests.conftest import config_group
from platform.learning.policy import _LeanParts, build_actor_critic

B, T, OBS = 3, 6, 10
# episode starts: env 0 restarts at t = 3, env 1 never, env 2 at t = 1 and t = 4
IS_INIT = torch.zeros(B, T, 1, dtype=torch.bool)
IS_INIT[:, 0] = True
IS_INIT[0, 3] = IS_INIT[2, 1] = IS_INIT[2, 4] = True


def _ac(encoder: int = 0):
    torch.manual_seed(0)
    ac = build_actor_critic(config_group("model", precision="fp32", encoder=encoder), obs_dim=OBS, action_dim=2)  # exact comparisons
    ac.obs_norm.update(torch.randn(100, OBS))
    return ac


def _sequential(ac, obs: torch.Tensor, is_init: torch.Tensor) -> torch.Tensor:
    """loc (b, t, 2) stepping one time step at a time, carrying the hidden state, as a rollout does."""
    b = obs.shape[0]
    h = torch.full((b, 2, 64), 7.0)  # garbage: must be ignored where is_init
    c = torch.full((b, 2, 64), -7.0)
    locs = []
    for t in range(obs.shape[1]):
        td = TensorDict({keys.OBSERVATION: obs[:, t], keys.IS_INIT: is_init[:, t],
                         keys.POLICY_HIDDEN: h, keys.POLICY_CELL: c}, [b])
        ac.actor(td)
        locs.append(td[keys.LOC])
        h, c = td[keys.NEXT, *keys.POLICY_HIDDEN], td[keys.NEXT, *keys.POLICY_CELL]
    return torch.stack(locs, 1)


@torch.no_grad()
def test_hidden_state_resets_for_exactly_the_envs_that_began_an_episode() -> None:
    ac = _ac()
    obs = torch.randn(B, T, OBS)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        loc = _sequential(ac, obs, IS_INIT)
        # env 0 from t = 3 on must equal a fresh episode on obs[0, 3:]
        fresh = _sequential(ac, obs[:1, 3:], torch.ones(1, 3, 1, dtype=torch.bool) & (torch.arange(3) == 0).view(1, 3, 1))
        # env 1 (no restart) must keep its memory: differs from a fresh start at t = 3
        fresh1 = _sequential(ac, obs[1:2, 3:], torch.ones(1, 3, 1, dtype=torch.bool) & (torch.arange(3) == 0).view(1, 3, 1))
    assert torch.allclose(loc[0, 3:], fresh[0], atol=1e-6)
    assert not torch.allclose(loc[1, 3:], fresh1[0], atol=1e-4)


@pytest.mark.parametrize("encoder", [0, 4])
@torch.no_grad()
def test_recurrent_mode_reproduces_the_rollout(encoder: int) -> None:
    ac = _ac(encoder)
    obs = torch.randn(B, T, OBS)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        loc_seq = _sequential(ac, obs, IS_INIT)
        td = TensorDict({keys.OBSERVATION: obs, keys.IS_INIT: IS_INIT,
                         keys.POLICY_HIDDEN: torch.zeros(B, T, 2, 64), keys.POLICY_CELL: torch.zeros(B, T, 2, 64)}, [B, T])
        with set_recurrent_mode(True):
            ac.actor(td)
    assert torch.allclose(td[keys.LOC], loc_seq, atol=1e-5)


def test_deterministic_actor_gives_the_mean_and_stochastic_samples_around_it() -> None:
    ac = _ac()
    td = TensorDict({keys.OBSERVATION: torch.randn(4, OBS), keys.IS_INIT: torch.ones(4, 1, dtype=torch.bool),
                     keys.POLICY_HIDDEN: torch.zeros(4, 2, 64), keys.POLICY_CELL: torch.zeros(4, 2, 64)}, [4])
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        a = ac.actor(td.clone())
    assert torch.equal(a[keys.ACTION], a[keys.LOC])
    # sampling named for this thread: TorchRL's losses set the interaction type process-wide while they
    # run, so a test must not rely on what another thread's (an earlier test's) loss left set
    with torch.no_grad(), set_interaction_type(InteractionType.RANDOM, thread_local=True):
        s = ac.actor(td.clone())
    assert (s[keys.ACTION] - s[keys.LOC]).abs().max() > 1e-3  # std 1.0 at the start
    assert s[keys.SAMPLE_LOG_PROB].shape == (4,)


def test_the_input_projection_is_a_rank_limited_lstm_input_matrix() -> None:
    # model.encoder = E: each LSTM reads Linear(D -> E) of the normalized observation; the LSTM's
    # input size is E, the critic has its own projection, and a bf16 input runs (and returns) bf16
    ac = build_actor_critic(config_group("model", encoder=5), obs_dim=OBS, action_dim=2)
    lstms = [m.lstm for m in ac.actor.modules() if hasattr(m, "lstm")] + [m.lstm for m in ac.critic.modules() if hasattr(m, "lstm")]
    assert [lstm.input_size for lstm in lstms] == [5, 5]
    projections = [m for m in ac.modules().modules() if type(m).__name__ == "InputProjection"]
    assert len(projections) == 2 and projections[0] is not projections[1]
    assert projections[0].linear.weight.shape == (5, OBS)
    y = projections[0](torch.randn(7, OBS).to(torch.bfloat16))
    assert y.dtype == torch.bfloat16 and y.shape == (7, 5)
    plain = build_actor_critic(config_group("model", encoder=0), obs_dim=OBS, action_dim=2)
    assert not any(type(m).__name__ == "InputProjection" for m in plain.modules().modules())


@pytest.mark.parametrize(
    "options",
    [dict(encoder=0), dict(encoder=4), dict(encoder=4, privileged_critic=True), dict(name="mlp")],
    ids=["lstm", "encoder", "privileged", "mlp"],
)
@torch.no_grad()
def test_the_lean_rollout_step_gives_the_modules_numbers_from_the_same_draws(options: dict) -> None:
    """ActorCritic.rollout_step (plain tensor ops) == actor(td) then critic(td): same actions from the
    same random draws, same log-probabilities, values and next recurrent states, bit for bit."""
    torch.manual_seed(0)
    priv = 3 if options.get("privileged_critic") else 0
    ac = build_actor_critic(config_group("model", precision="fp32", **options), obs_dim=OBS, action_dim=2, privileged_dim=priv)
    ac.obs_norm.update(torch.randn(100, OBS))
    if ac.priv_norm is not None:
        ac.priv_norm.update(torch.randn(100, priv))
    b = 5
    source = {keys.OBSERVATION: torch.randn(b, OBS), keys.IS_INIT: torch.tensor([[True], [False], [False], [True], [False]])}
    if priv:
        source[keys.PRIVILEGED] = torch.randn(b, priv)
    if ac.recurrent:
        for key in (keys.POLICY_HIDDEN, keys.POLICY_CELL, keys.CRITIC_HIDDEN, keys.CRITIC_CELL):
            source[key] = torch.randn(b, 2, 64)
    td = TensorDict(source, [b])
    assert _LeanParts.of(ac) is not None  # these networks take the lean path
    lean, modules = td.clone(), td.clone()
    with set_interaction_type(InteractionType.RANDOM, thread_local=True):
        torch.manual_seed(1)
        ac.rollout_step(lean)
        torch.manual_seed(1)
        ac.actor(modules)
        ac.critic(modules)
    written = [keys.ACTION, keys.SAMPLE_LOG_PROB, keys.STATE_VALUE]
    if ac.recurrent:
        written += [(keys.NEXT, *k) for k in (keys.POLICY_HIDDEN, keys.POLICY_CELL, keys.CRITIC_HIDDEN, keys.CRITIC_CELL)]
    for key in written:
        assert torch.equal(lean[key], modules[key]), key
    # the value of a carried state (the rollout's V(s_{t+1}) after a truncation)
    carried = td.clone()
    carried.set(keys.IS_INIT, torch.zeros(b, 1, dtype=torch.bool))
    assert torch.equal(ac.critic_values(td.clone()), ac.critic(carried)[keys.STATE_VALUE])
    ac.lean = False  # the modules themselves
    assert torch.equal(ac.critic_values(td.clone()), ac.critic(carried.clone())[keys.STATE_VALUE])
