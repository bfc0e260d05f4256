"""The batched imitation env's contract: specs, observation layout, RSI, resets, termination, determinism."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from envs import demo_clips
from envs.autoreset import row_resets
from envs.config import compose_config
from envs.factory import make_env
from envs.tasks import TASKS
from platform import keys

PRESETS = ("none", "paper")


def _env(overrides: list[str] = (), clips=None, num_envs: int = 4, seed: int = 0, threads: int = 1):  # noqa: ANN001, ANN202
    cfg = compose_config([f"env.threads={threads}", *overrides])
    return make_env(cfg, clips if clips is not None else demo_clips.demo_clips(), num_envs=num_envs, seed=seed)


def _rollout(env, actions: torch.Tensor) -> list:  # noqa: ANN001
    """Step with step_and_maybe_reset (auto partial resets); return every step's output tensordict."""
    td = env.reset()
    out = []
    for a in actions:
        td.set(keys.ACTION, a)
        step, td = env.step_and_maybe_reset(td)
        out.append(step)
    return out


def assert_same_runs(runs: list, num_envs: int, min_partial: int) -> list[int]:
    """Two runs of [step, reset root, step, ...] TensorDicts: more than ``min_partial`` steps reset
    some but not all envs, and every TensorDict of one equals the other's, key by key (torch.equal).
    Returns the number of resets of each step."""
    resets = [int(s["next", keys.DONE].sum()) for s in runs[0][::2]]
    assert sum(0 < r < num_envs for r in resets) > min_partial  # partial resets happened
    for a, b in zip(*runs):
        assert set(a.keys(True, True)) == set(b.keys(True, True))
        for key in a.keys(True, True):
            assert torch.equal(a[key], b[key]), key
    return resets


@pytest.mark.parametrize("task", sorted(TASKS))
@pytest.mark.parametrize("preset", PRESETS)
def test_check_env_specs_for_every_task_and_preset(task: str, preset: str) -> None:
    env = _env([f"task.name={task}", f"randomization={preset}"])
    check_env_specs(env, seed=0)


def test_observation_is_638_numbers_at_the_defaults() -> None:
    env = _env()
    assert env.observation_spec[keys.OBSERVATION].shape == torch.Size([4, 638])  # 30 + 19 * 32
    td = env.reset()
    assert td[keys.OBSERVATION].shape == (4, 638)
    assert keys.REFERENCE_WINDOW not in td.keys()  # dropped by default: it is the observation's tail


def test_window_holds_frames_t_plus_1_to_t_plus_n_and_the_padding_is_exactly_zero() -> None:
    env = _env(["reference.horizon=8", "randomization=none", "reference.keep_window=true"])
    bank = env.base_env.task.bank
    td = env.reset()
    for _ in range(3):
        td.set(keys.ACTION, torch.zeros(4, 12))
        td = env.step(td)["next"]
        obs = td[keys.OBSERVATION]
        assert obs.shape == (4, 638)
        assert torch.equal(obs[:, 30 + 19 * 8 :], torch.zeros(4, 19 * 24))  # exactly zero, not small
        assert torch.equal(td[keys.REFERENCE_WINDOW][:, 8:], torch.zeros(4, 24, 19))
        clip, t = td[keys.CLIP_INDEX].numpy(), td[keys.CLIP_TIME].numpy()
        expected = bank.x_ref[bank.frame_index(clip, t[:, None] + np.arange(1, 9))]  # (4, 8, 19)
        np.testing.assert_array_equal(obs[:, 30 : 30 + 19 * 8].numpy(), expected.reshape(4, -1))
        np.testing.assert_array_equal(obs[:, :30].numpy(), td[keys.ROBOT_STATE].numpy())  # no noise: none


def test_window_wraps_on_a_looping_clip_and_holds_the_last_frame_of_a_non_looping_one() -> None:
    stand, crouch = demo_clips.stand(seconds=0.5), demo_clips.crouch(seconds=0.3)  # 50 and 30 frames
    bank = _env(clips=[stand, crouch], num_envs=2).base_env.task.bank
    clip = np.array([0, 1])
    index = bank.frame_index(clip, np.array([[49, 50, 51], [28, 29, 30]]))
    np.testing.assert_array_equal(index[0], [49, 0, 1])  # stand: 50 -> 0, 51 -> 1 (wrap)
    np.testing.assert_array_equal(index[1], [50 + 28, 50 + 29, 50 + 29])  # crouch holds frame 29


def test_reference_state_initialization_puts_the_robot_on_the_clip() -> None:
    env = _env(["randomization=none"], num_envs=16)
    base = env.base_env
    td = env.reset()
    bank, physics, index = base.task.bank, base.physics, base.physics.index
    g = bank.frame_index(td[keys.CLIP_INDEX].numpy(), td[keys.CLIP_TIME].numpy())
    assert len(set(td[keys.CLIP_TIME].tolist())) > 4  # random frames, not all at 0
    np.testing.assert_allclose(physics.qpos[:, index.joint_qpos], bank.joint_pos[g], atol=1e-12)
    np.testing.assert_allclose(physics.qpos[:, index.root_qpos[2]], bank.base_pos[g, 2], atol=1e-12)
    np.testing.assert_allclose(physics.qpos[:, index.root_qpos[3:]], bank.base_quat[g], atol=1e-12)
    np.testing.assert_allclose(physics.qvel[:, index.joint_qvel], bank.joint_vel[g], atol=1e-12)
    np.testing.assert_allclose(physics.qvel[:, index.root_qvel[:3]], bank.base_lin_vel[g], atol=1e-12)
    # on the reference, every tracking term of the reward is 1
    _, terms = base.task.get_reward(physics)
    for name in ("r_v", "r_h", "r_b", "r_j"):
        np.testing.assert_allclose(terms[name], 1.0, atol=1e-6, err_msg=name)


def test_init_start_begins_every_episode_at_frame_zero() -> None:
    td = _env(["task.init=start"], num_envs=8).reset()
    assert td[keys.CLIP_TIME].tolist() == [0] * 8
    assert td[keys.STEP_COUNT].tolist() == [[0]] * 8


def test_partial_reset_resets_exactly_the_flagged_envs() -> None:
    env = _env(["randomization=none"], num_envs=6)
    physics = env.base_env.physics
    td = env.reset()
    for _ in range(5):
        td.set(keys.ACTION, torch.zeros(6, 12))
        td = env.step(td)["next"]
    qpos_before = physics.qpos.copy()
    flags = torch.tensor([False, True, False, True, False, False])
    td.set("_reset", flags[:, None])
    out = env.reset(td)
    kept = ~flags.numpy()
    np.testing.assert_array_equal(physics.qpos[kept], qpos_before[kept])  # untouched, bit for bit
    assert not np.array_equal(physics.qpos[1], qpos_before[1])
    assert out[keys.STEP_COUNT][:, 0].tolist() == [5, 0, 5, 0, 5, 5]


def test_time_limit_truncates_without_terminating() -> None:
    env = _env(["randomization=none", "task.episode_seconds=0.05", "task.action_mode=residual"], num_envs=4)
    outs = _rollout(env, torch.zeros(5, 4, 12))
    for step in outs[:4]:
        assert not step["next", keys.DONE].any()
    last = outs[4]["next"]
    assert last[keys.TRUNCATED].all() and not last[keys.TERMINATED].any() and last[keys.DONE].all()


def test_end_of_a_non_looping_clip_truncates() -> None:
    env = _env(["randomization=none", "task.init=start", "task.action_mode=residual"], clips=[demo_clips.crouch(seconds=0.2)])
    outs = _rollout(env, torch.zeros(19, 4, 12))  # 20 frames: steps 1 .. 19 reach frame 19, the last
    assert not any(step["next", keys.DONE].any() for step in outs[:18])
    assert outs[18]["next", keys.TRUNCATED].all() and not outs[18]["next", keys.TERMINATED].any()


def test_a_fall_terminates_without_truncating() -> None:
    env = _env(["randomization=none"], num_envs=2)
    base = env.base_env
    td = env.reset()
    physics = base.physics
    qpos, qvel = physics.qpos.copy(), np.zeros_like(physics.qvel)
    qpos[0, physics.index.root_qpos[2]] = 0.08  # trunk 8 cm above ground: below min_height 0.12
    physics.set_state(np.array([0]), qpos[:1], qvel[:1])
    td.set(keys.ACTION, torch.zeros(2, 12))
    nxt = env.step(td)["next"]
    assert nxt[keys.TERMINATED][:, 0].tolist() == [True, False]
    assert not nxt[keys.TRUNCATED][0]


def test_divergence_is_flagged_terminated_counted_and_never_leaks_nan() -> None:
    env = _env(["randomization=none"], num_envs=3)
    base = env.base_env
    td = env.reset()
    physics = base.physics
    qvel = physics.qvel.copy()
    qvel[1] = 1e12  # an exploding state
    physics.set_state(np.array([1]), physics.qpos[1:2].copy(), qvel[1:2])
    td.set(keys.ACTION, torch.zeros(3, 12))
    step, td = env.step_and_maybe_reset(td)
    nxt = step["next"]
    assert nxt[keys.DIVERGED][:, 0].tolist() == [False, True, False]
    assert nxt[keys.TERMINATED][1] and nxt[keys.REWARD][1] == 0
    assert base.diverged_count == 1
    assert torch.isfinite(nxt[keys.REWARD]).all()
    for key in (keys.OBSERVATION, keys.ROBOT_STATE, keys.PRIVILEGED):
        assert torch.isfinite(nxt[key]).all() and torch.isfinite(td[key]).all(), key
    td.set(keys.ACTION, torch.zeros(3, 12))
    again = env.step(td)["next"]  # the reset env steps on normally
    assert not again[keys.DIVERGED].any() and torch.isfinite(again[keys.OBSERVATION]).all()


def test_same_seed_and_actions_give_the_same_trajectory_bit_for_bit() -> None:
    actions = 0.3 * torch.randn(40, 4, 12, generator=torch.Generator().manual_seed(1))
    runs = [_rollout(_env(["randomization=paper"], seed=7), actions) for _ in range(2)]
    other = _rollout(_env(["randomization=paper"], seed=8), actions)
    for a, b in zip(*runs):
        for key in (keys.OBSERVATION, keys.REWARD, keys.DONE, keys.PRIVILEGED):
            assert torch.equal(a["next", key], b["next", key]), key
    assert not torch.equal(runs[0][-1]["next", keys.OBSERVATION], other[-1]["next", keys.OBSERVATION])


def test_step_outputs_every_documented_key_with_its_shape() -> None:
    env = _env(num_envs=5)
    td = env.reset()
    td.set(keys.ACTION, torch.zeros(5, 12))
    nxt = env.step(td)["next"]
    shapes = {
        keys.ROBOT_STATE: (5, 30),
        keys.PRIVILEGED: (5, 10),
        keys.REFERENCE: (5, 19),
        keys.BASE_VELOCITY: (5, 3),
        keys.FOOT_CONTACT: (5, 4),
        keys.CLIP_INDEX: (5,),
        keys.CLIP_TIME: (5,),
        keys.SKILL_INDEX: (5,),
        keys.DIVERGED: (5, 1),
        keys.REWARD: (5, 1),
        (keys.REWARD_TERMS, "r_j"): (5, 1),
    }
    for key, shape in shapes.items():
        assert nxt[key].shape == shape, key
    # the reward's reference is x_ref at the new clip time
    bank = env.base_env.task.bank
    g = bank.frame_index(nxt[keys.CLIP_INDEX].numpy(), nxt[keys.CLIP_TIME].numpy())
    np.testing.assert_array_equal(nxt[keys.REFERENCE].numpy(), bank.x_ref[g])


def test_clip_weights_steer_the_reset_distribution() -> None:
    env = _env(num_envs=64)
    env.base_env.set_clip_weights([0.0, 1.0, 0.0])  # only the trot
    td = env.reset()
    assert td[keys.CLIP_INDEX].tolist() == [1] * 64


def test_fast_partial_reset_merge_equals_torchrl_merge_with_user_transforms() -> None:
    """The env's k-row merge gives what TorchRL's where() merge gives, also for keys of added transforms."""
    from torchrl.envs import InitTracker, StepCounter

    actions = 1.5 * torch.randn(40, 8, 12, generator=torch.Generator().manual_seed(3))  # wild: falls
    clips = [demo_clips.crouch(seconds=0.15), demo_clips.trot()]  # short crouches end at random times
    runs = []
    for fast in (True, False):
        env = _env(["randomization=paper"], clips=clips, num_envs=8, seed=11)
        env.append_transform(InitTracker())
        env.append_transform(StepCounter())
        env.lean = fast
        runs.append(_rollout(env, actions))
    partial = [bool(s["next", keys.DONE].any() and not s["next", keys.DONE].all()) for s in runs[0]]
    assert sum(partial) > 5  # partial resets happened
    for a, b in zip(*runs):
        assert set(a.keys(True, True)) == set(b.keys(True, True))
        for key in a.keys(True, True):
            assert torch.equal(a[key], b[key]), key


def test_torque_rate_is_zero_on_the_first_step_and_per_policy_step_after() -> None:
    env = _env(["randomization=none"], num_envs=4)
    physics = env.base_env.physics
    td = env.reset()
    taus, r_tau = [], []
    for _ in range(2):
        td.set(keys.ACTION, 0.2 * torch.ones(4, 12))
        td = env.step(td)["next"]
        taus.append(physics.joint_torque().copy())
        r_tau.append(td[keys.REWARD_TERMS, "r_tau"][:, 0].double().numpy())
    size = [0.5 * np.exp(-np.sum((0.05 * t) ** 2, axis=1)) for t in taus]
    # step 1: dtau = 0, so the rate half is 0.5 exp(0) = 0.5
    np.testing.assert_allclose(r_tau[0], size[0] + 0.5, atol=1e-6)
    # step 2: dtau = tau_2 - tau_1, N m per policy step
    rate = 0.5 * np.exp(-np.sum((0.5 * (taus[1] - taus[0])) ** 2, axis=1))
    np.testing.assert_allclose(r_tau[1], size[1] + rate, atol=1e-6)


def test_a_nan_action_is_contained_and_torch_threads_are_restored() -> None:
    env = _env(["randomization=none"], num_envs=3)
    threads = torch.get_num_threads()
    td = env.reset()
    action = torch.zeros(3, 12)
    action[2, 4] = float("nan")
    td.set(keys.ACTION, action)
    step, td = env.step_and_maybe_reset(td)
    assert step["next", keys.DIVERGED][:, 0].tolist() == [False, False, True]
    assert torch.isfinite(step["next", keys.OBSERVATION]).all() and torch.isfinite(td[keys.OBSERVATION]).all()
    assert torch.get_num_threads() == threads  # the env ran on env.torch_threads and gave torch back


def test_lean_partial_reset_equals_torchrl_with_the_trainers_transforms() -> None:
    """The k-row reset (InitTracker + an LSTM's recurrent-state primer, as the trainer appends them,
    and the observation noise of ``paper``) gives TorchRL's generic reset key by key, root and next."""
    from torchrl.envs import InitTracker
    from torchrl.modules import LSTMModule

    lstm = LSTMModule(input_size=4, hidden_size=3, in_key="x", out_key="y")
    actions = 1.5 * torch.randn(40, 8, 12, generator=torch.Generator().manual_seed(3))  # wild: falls
    states = torch.randn(40, 8, 1, 3, generator=torch.Generator().manual_seed(6))  # a policy's recurrent state
    runs = []
    for lean in (True, False):
        env = _env(["randomization=paper"], clips=[demo_clips.crouch(seconds=0.15), demo_clips.trot()], num_envs=8, seed=11)
        env.append_transform(InitTracker(init_key=keys.IS_INIT))
        env.append_transform(lstm.make_tensordict_primer())
        env.lean = lean
        assert row_resets(env) is not None  # every transform has its k-row form
        td, out = env.reset(), []
        for a, h in zip(actions, states):
            td.set(keys.ACTION, a)
            td.set("recurrent_state_h", h)
            step, td = env.step_and_maybe_reset(td)
            out += [step.clone(), td.clone()]  # the step (root and next) and the reset root after it
        runs.append(out)
    resets = assert_same_runs(runs, num_envs=8, min_partial=5)
    # a reset row's recurrent state is zeroed, a kept row keeps the policy's
    i = next(i for i, r in enumerate(resets) if 0 < r < 8)
    done = runs[0][2 * i]["next", keys.DONE].reshape(-1)
    root = runs[0][2 * i + 1]
    assert torch.all(root["recurrent_state_h"][done] == 0)
    assert torch.all(root[keys.IS_INIT][done]) and not torch.any(root[keys.IS_INIT][~done])
