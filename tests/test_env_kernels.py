"""The compiled kernels (envs/kernels.py, the task of envs/tasks/imitation.py) give what the numpy oracle
(tests/oracle/imitation.py) gives."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from envs import demo_clips
from envs.config import NoiseConfig, compose_config
from envs.factory import make_env
from envs.tasks.imitation import Imitation
from envs.transforms import add_observation_noise
from platform import keys
from tests.oracle.imitation import NumpyImitation, oracle_env
from tests.oracle.noise import numpy_observation_noise
from tests.oracle.physics import NumpyPhysics

FLOAT_RTOL = 1e-6


def _run(kernels: bool, overrides: list[str], actions: torch.Tensor, num_envs: int, clips: list | None = None,
         clip_weights: list[float] | None = None) -> list:
    """[reset root, step, reset root, step, ...] TensorDicts of step_and_maybe_reset (partial resets); default
    clips: the demo clips."""
    cfg = compose_config(["env.threads=1", *overrides])
    clips = demo_clips.demo_clips() if clips is None else clips
    build = make_env if kernels else oracle_env
    env = build(cfg, clips, clip_weights, num_envs=num_envs, seed=3)
    assert isinstance(env.base_env.task, NumpyImitation) is not kernels
    td = env.reset()
    out = [td.clone()]
    for a in actions:
        td.set(keys.ACTION, a)
        step, td = env.step_and_maybe_reset(td)
        out += [step.clone(), td.clone()]
    return out


def _assert_close_runs(fast: list, reference: list) -> None:
    """Key by key: floats to rtol 1e-6 (atol 1e-6 for values near 0), every other dtype exactly equal."""
    for a, b in zip(fast, reference):
        assert set(a.keys(True, True)) == set(b.keys(True, True))
        for key in a.keys(True, True):
            x, y = a[key], b[key]
            assert x.dtype == y.dtype and x.shape == y.shape, key
            if x.is_floating_point():
                torch.testing.assert_close(x, y, rtol=FLOAT_RTOL, atol=1e-6, msg=str(key))
            else:
                assert torch.equal(x, y), key


@pytest.mark.parametrize("action_mode", ["absolute", "residual"])
def test_compiled_task_equals_the_numpy_task_on_a_rollout_with_resets(action_mode: str) -> None:
    # N(0, 2^2) actions at scale 0.5 make the robots fall: many partial resets, each with new domain draws
    b, steps = 16, 60
    actions = 2.0 * torch.randn(steps, b, 12, generator=torch.Generator().manual_seed(0))
    overrides = ["randomization=robust", f"task.action_mode={action_mode}"]  # Table 2, pushes, joint damping
    fast, reference = (_run(k, overrides, actions, b) for k in (True, False))
    steps_with = {key: sum(bool(s["next", key].any()) for s in reference[1::2]) for key in (keys.TERMINATED, keys.TRUNCATED)}
    partial = sum(0 < int(s["next", keys.DONE].sum()) < b for s in reference[1::2])
    assert partial >= 10 and steps_with[keys.TERMINATED] >= 5 and steps_with[keys.TRUNCATED] >= 2, (partial, steps_with)
    _assert_close_runs(fast, reference)
    # the noise is on: the policy's robot state differs from the true one, by the same draw on both
    last = fast[-2]["next"]
    assert not torch.equal(last[keys.OBSERVATION][:, :30], last[keys.ROBOT_STATE])


def test_compiled_observation_holds_the_robot_state_and_the_padded_window_it_hands_out() -> None:
    cfg = compose_config(["env.threads=1", "randomization=paper", "reference.horizon=8"])
    env = make_env(cfg, demo_clips.demo_clips(), num_envs=4, seed=0)
    task, physics = env.base_env.task, env.base_env.physics
    obs = task.get_observation(physics)
    buffer, window = obs["observation"], obs["reference_window"]
    assert buffer.shape == (4, 638) and window.shape == (4, 32, 19)
    np.testing.assert_array_equal(buffer[:, :30], obs["robot_state"])
    np.testing.assert_array_equal(buffer[:, 30:].reshape(4, 32, 19), window)
    assert np.shares_memory(window, buffer)  # the window is the observation's tail, not a copy
    assert not np.any(window[:, 8:])  # frames after the horizon are exactly zero
    assert task.get_observation(physics, rows=np.array([1]))["observation"] is not buffer  # a fresh buffer each call


def test_noise_kernel_equals_numpy_noise() -> None:
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((64, 638)).astype(np.float32)
    obs[:, 27:30] /= np.linalg.norm(obs[:, 27:30], axis=1, keepdims=True)
    noise = NoiseConfig(joint_pos=0.002, joint_vel=0.3, posture=0.1, angular_velocity=0.3)
    fast, ref = (
        f(torch.from_numpy(obs), noise, torch.Generator().manual_seed(1)).numpy() for f in (add_observation_noise, numpy_observation_noise)
    )
    np.testing.assert_array_equal(fast[:, :27], ref[:, :27])  # float32 adds of the same draw: bit for bit
    np.testing.assert_allclose(fast[:, 27:30], ref[:, 27:30], rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(fast[:, 30:], obs[:, 30:])  # the window is never noised
    assert np.abs(fast[:, 27:30] - obs[:, 27:30]).max() > 0.01  # and r_g was rotated


def test_the_oracle_is_the_task_with_its_per_step_math_replaced() -> None:
    assert issubclass(NumpyImitation, Imitation)
    replaced = {"initialize_episode", "before_step", "after_step", "get_observation", "get_reward", "get_termination"}
    assert all(getattr(NumpyImitation, name) is not getattr(Imitation, name) for name in replaced)


def test_physics_reset_envs_equals_the_separate_calls_bit_for_bit() -> None:
    from envs.physics import BatchedPhysics

    cfg = compose_config(["env.threads=1"])
    fused, separate = (BatchedPhysics(cfg.robot, num_envs=6, threads=1) for _ in range(2))
    rng = np.random.default_rng(0)
    ids, idx = np.array([4, 1, 3]), fused.index  # unsorted on purpose: rows follow the ids
    mass = np.clip(1 + 0.05 * rng.standard_normal((3, idx.nbody)), 0.5, 1.5)
    size = np.clip(1 + 0.05 * rng.standard_normal((3, idx.ngeom)), 0.5, 1.5)
    mu = rng.uniform(0.4, 1.2, 3)
    qpos = np.tile(fused.stand_qpos, (3, 1)) + 0.01 * rng.standard_normal((3, idx.nq))
    qvel = 0.1 * rng.standard_normal((3, idx.nv))
    fused.reset_envs(ids, qpos, qvel, mass_scale=mass, size_scale=size, friction=mu)
    separate.scale_geom_sizes(ids, size)
    separate.scale_body_masses(ids, mass)
    separate.set_floor_friction(ids, mu)
    separate.set_state(ids, qpos, qvel)
    np.testing.assert_array_equal(fused.body_mass, separate.body_mass)
    np.testing.assert_array_equal(fused.geom_size, separate.geom_size)
    np.testing.assert_array_equal(fused.floor_friction, separate.floor_friction)
    assert fused.body_mass[4, idx.trunk_body] == separate.nominal_body_mass[idx.trunk_body] * mass[0, idx.trunk_body]
    q_des = np.tile(fused.stand_qpos[idx.joint_qpos], (6, 1))
    for _ in range(10):
        assert not fused.step(q_des).any() and not separate.step(q_des).any()
    np.testing.assert_array_equal(fused.qpos, separate.qpos)
    np.testing.assert_array_equal(fused.sensordata, separate.sensordata)
    with pytest.raises(ValueError, match="floor friction must be >= 0"):
        fused.reset_envs(ids, qpos, qvel, friction=-mu)


def test_physics_step_compiled_equals_numpy_with_pushes_and_a_divergence() -> None:
    from envs.physics import BatchedPhysics

    cfg = compose_config(["env.threads=1"])
    fast, ref = BatchedPhysics(cfg.robot, num_envs=4, threads=1), NumpyPhysics(cfg.robot, num_envs=4, threads=1)
    rng = np.random.default_rng(2)
    stand = fast.stand_qpos[fast.index.joint_qpos]
    flags = []
    for t in range(12):
        q_des = stand + 0.3 * rng.standard_normal((4, 12))
        if t == 6:
            q_des[2] = np.nan  # a NaN control: env 2 diverges (MuJoCo's bad-ctrl warning)
        wrench = 20.0 * rng.standard_normal((4, 6)) if t % 4 < 2 else None  # pushes on, then cleared
        a, b = fast.step(q_des, wrench), ref.step(q_des, wrench)
        np.testing.assert_array_equal(a, b)
        flags.append(a)
    np.testing.assert_array_equal(fast.qpos, ref.qpos)
    np.testing.assert_array_equal(fast.sensordata, ref.sensordata)
    assert flags[6].tolist() == [False, False, True, False] and not any(f.any() for f in flags[:6])


def test_parallel_observe_equals_the_serial_kernel_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    # B >= PARALLEL_MIN_ROWS on 2 threads: the full-batch observe runs on numba's threads (a reset's rows stay
    # serial); the threshold lowered so that a small batch takes that path (it splits 80 rows into 2 chunks)
    from envs import kernels

    monkeypatch.setattr(kernels, "PARALLEL_MIN_ROWS", 64)
    b, steps = kernels.PARALLEL_MIN_ROWS + 16, 30
    actions = 2.0 * torch.randn(steps, b, 12, generator=torch.Generator().manual_seed(1))
    runs = []
    for parallel in (True, False):
        env = make_env(compose_config(["env.threads=2", "randomization=paper"]), demo_clips.demo_clips(), num_envs=b, seed=5)
        task = env.base_env.task
        assert task._parallel_threads == 2  # the workqueue layer, 2 MuJoCo threads
        if not parallel:
            task._parallel_threads = 1
        td, out = env.reset(), []
        for a in actions:
            td.set(keys.ACTION, a)
            step, td = env.step_and_maybe_reset(td)
            out += [step.clone(), td.clone()]
        runs.append(out)
    assert sum(bool(s["next", keys.DONE].any()) for s in runs[1][::2]) >= 5
    for x, y in zip(*runs):
        for key in x.keys(True, True):
            assert torch.equal(x[key], y[key]), key


def test_init_start_prob_starts_that_share_at_frame_0_on_both_tasks() -> None:
    b, steps = 16, 40
    actions = 2.0 * torch.randn(steps, b, 12, generator=torch.Generator().manual_seed(2))
    overrides = ["randomization=paper", "task.init_start_prob=0.5"]
    fast, reference = (_run(k, overrides, actions, b) for k in (True, False))
    _assert_close_runs(fast, reference)
    for prob, low, high in ((0.5, 0.4, 0.6), (0.0, 0.0, 0.1)):
        env = make_env(compose_config(["env.threads=1", f"task.init_start_prob={prob}"]), demo_clips.demo_clips(),
                       num_envs=1000, seed=0)
        share = float((env.reset()[keys.CLIP_TIME] == 0).float().mean())
        assert low <= share <= high, (prob, share)


def test_the_envs_reward_and_flags_are_the_tasks_own_values_cast_to_float32() -> None:
    # the kernel writes the env's (B, 1) float32 reward and terms and its bool flags itself (step_rows): exactly
    # get_reward's float64 values rounded to float32 and get_termination's flags, on steps with resets; a subclass
    # that overrides get_reward gets its own values into the env (step_rows steps aside)
    b, steps = 16, 60
    actions = 2.0 * torch.randn(steps, b, 12, generator=torch.Generator().manual_seed(4))
    env = make_env(compose_config(["env.threads=1", "randomization=paper"]), demo_clips.demo_clips(), num_envs=b, seed=2)
    task, physics = env.base_env.task, env.base_env.physics
    td, done_steps = env.reset(), 0
    for a in actions:
        td.set(keys.ACTION, a)
        step, td = env.step_and_maybe_reset(td)
        reward, terms = task.get_reward(physics)
        terminated, truncated = task.get_termination(physics)
        nxt = step["next"]
        assert torch.equal(nxt[keys.REWARD], torch.from_numpy(reward.astype(np.float32)[:, None]))
        for name in task.reward_terms:
            assert torch.equal(nxt[keys.REWARD_TERMS, name], torch.from_numpy(terms[name].astype(np.float32)[:, None])), name
        assert torch.equal(nxt[keys.TERMINATED][:, 0], torch.from_numpy(terminated))
        assert torch.equal(nxt[keys.TRUNCATED][:, 0], torch.from_numpy(truncated))
        assert torch.equal(nxt[keys.DONE][:, 0], torch.from_numpy(terminated | truncated))
        done_steps += bool(nxt[keys.DONE].any())
    assert done_steps >= 5

    class Doubled(Imitation):
        def get_reward(self, physics):  # noqa: ANN001, ANN202
            total, terms = super().get_reward(physics)
            return 2.0 * total, terms

    assert Doubled.step_rows(task, physics) is not None  # the class's own getters: the kernel's rows
    task.__class__ = Doubled
    td.set(keys.ACTION, actions[0])
    step, _ = env.step_and_maybe_reset(td)
    reward, _ = Imitation.get_reward(task, physics)
    assert task.step_rows(physics) is None
    assert torch.equal(step["next", keys.REWARD], torch.from_numpy((2.0 * reward).astype(np.float32)[:, None]))
