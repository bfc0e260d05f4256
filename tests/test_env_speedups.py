"""The env's fast paths give what the plain formulas and TorchRL give (envs/README.md, "How it works")."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import EnvBase

from envs import demo_clips
from envs.autoreset import write_rows
from envs.config import compose_config
from envs.factory import make_env
from envs.reference import build_clip_bank
from tests.oracle.imitation import rotation_matrices
from platform.motion.rotations import gravity_in_trunk, velocity_in_yaw_frame, world_to_trunk
from platform import keys
from tests.test_env_contract import assert_same_runs


@pytest.mark.parametrize("horizon", [1, 8, 32])
def test_strided_window_equals_the_frame_index_gather(horizon: int) -> None:
    bank = build_clip_bank([demo_clips.stand(), demo_clips.trot(), demo_clips.crouch(seconds=0.15)])
    rng = np.random.default_rng(0)
    clip = rng.integers(0, bank.num_clips, 300)
    time = rng.integers(0, 3 * int(bank.lengths.max()), 300)  # past the clip end: wrap or hold
    steps = np.arange(1, horizon + 1)
    expected = bank.x_ref[bank.frame_index(clip, time[:, None] + steps)]
    np.testing.assert_array_equal(bank.window(clip, time, horizon), expected)


def test_window_of_a_non_looping_clip_holds_its_last_frame_by_hand() -> None:
    bank = build_clip_bank([demo_clips.crouch(seconds=0.15)])
    last = int(bank.lengths[0]) - 1
    assert not bank.loop[0]
    window = bank.window(np.array([0]), np.array([last - 1]), 3)[0]  # frames L-1, L-1 (held), L-1 (held)
    np.testing.assert_array_equal(window, bank.x_ref[[last, last, last]])


def test_rotation_matrices_give_r_g_trunk_velocity_and_yaw_frame_velocity() -> None:
    # hand-worked: a 90 degree yaw, q = (cos 45, 0, 0, sin 45): R = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    half = np.sqrt(0.5)
    rot = rotation_matrices(np.array([[half, 0.0, 0.0, half]]))[0]
    np.testing.assert_allclose(rot, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(-rot[2], [0, 0, -1], atol=1e-15)  # r_g: gravity straight down the trunk z
    # a world x velocity seen from a trunk facing world y: it moves to the trunk's right, (0, -1, 0)
    np.testing.assert_allclose(rot.T @ [1.0, 0.0, 0.0], [0, -1, 0], atol=1e-15)
    # random unit quaternions: the same numbers as the per-quantity formulas and MuJoCo
    rng = np.random.default_rng(1)
    quat = rng.standard_normal((64, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    v, omega = rng.standard_normal((64, 3)), rng.standard_normal((64, 3))
    rot = rotation_matrices(quat)
    np.testing.assert_allclose(-rot[:, 2], gravity_in_trunk(quat), atol=1e-14)
    np.testing.assert_allclose(np.einsum("bji,bj->bi", rot, v), world_to_trunk(quat, v), atol=1e-14)
    heading = rot[:, :2, 0] / np.linalg.norm(rot[:, :2, 0], axis=1, keepdims=True)
    yaw_frame = np.stack(
        [heading[:, 0] * v[:, 0] + heading[:, 1] * v[:, 1], heading[:, 0] * v[:, 1] - heading[:, 1] * v[:, 0]], -1
    )
    np.testing.assert_allclose(yaw_frame, velocity_in_yaw_frame(quat, v, omega)[:, :2], atol=1e-14)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat[0])
    np.testing.assert_allclose(rot[0].ravel(), mat, atol=1e-15)


def test_clip_sampling_draws_exactly_what_rng_choice_draws() -> None:
    env = make_env(compose_config(["env.threads=1"]), demo_clips.demo_clips(), num_envs=64, seed=3)
    task = env.base_env.task
    task.set_clip_weights(np.array([0.2, 0.5, 0.3]))
    rng, twin = np.random.default_rng(9), np.random.default_rng(9)
    ids = np.arange(64)
    task.initialize_episode(env.base_env.physics, ids, rng)
    # the same draws in the order initialize_episode makes them: domain first, then the clips
    from envs.tasks.randomization import sample_domain

    sample_domain(task.randomization, 64, task._fixed_bodies, task._fixed_geoms, twin)
    expected = twin.choice(3, size=64, p=task.clip_probs)
    np.testing.assert_array_equal(task._state.clip_index, expected)


def test_row_merge_follows_torchrls_rules_by_hand() -> None:
    """Reset rows take the reset values; keys only in the reset get 0 in the kept rows; keys only
    in the input get 0 in the reset rows; nested keys alike; the input is not written into."""
    root = TensorDict(
        {"a": torch.arange(8.0).reshape(4, 2), "c": torch.ones(4, 1), "n": TensorDict({"x": torch.full((4,), 5)}, [4])}, [4]
    )
    rows = TensorDict(
        {"a": -torch.ones(2, 2), "b": torch.full((2, 1), 7.0), "n": TensorDict({"x": torch.zeros(2, dtype=torch.int64), "y": torch.ones(2)}, [2])},
        [2],
    )
    before = root.clone()
    out = write_rows(root, dict(rows.items(True, True)), np.array([1, 3]))
    assert torch.equal(out["a"], torch.tensor([[0.0, 1.0], [-1, -1], [4, 5], [-1, -1]]))
    assert torch.equal(out["b"], torch.tensor([[0.0], [7], [0], [7]]))  # only in the reset
    assert torch.equal(out["c"], torch.tensor([[1.0], [0], [1], [0]]))  # only in the input
    assert torch.equal(out["n", "x"], torch.tensor([5, 0, 5, 0]))
    assert torch.equal(out["n", "y"], torch.tensor([0.0, 1, 0, 1]))
    assert all(torch.equal(before[k], root[k]) for k in before.keys(True, True))


def test_steady_state_steps_take_the_lean_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every step_and_maybe_reset from a reset on runs the env's lean step and its k-row reset, not TorchRL's
    generic step and reset (its outputs carry the env's device, so no step needs TorchRL's device move)."""
    generic = {"step": 0, "reset": 0}
    step, reset = EnvBase.step, EnvBase.reset

    def counted(name, fn):  # noqa: ANN001, ANN202
        return lambda self, *a, **k: generic.__setitem__(name, generic[name] + 1) or fn(self, *a, **k)

    env = make_env(compose_config(["env.threads=1", "randomization=paper"]), demo_clips.demo_clips(), num_envs=8, seed=0)
    td = env.reset()
    monkeypatch.setattr(EnvBase, "step", counted("step", step))
    monkeypatch.setattr(EnvBase, "reset", counted("reset", reset))
    assert td.device == torch.device("cpu")
    resets = 0
    for _ in range(10):
        td.set(keys.ACTION, 1.5 * torch.randn(8, 12))
        out, td = env.step_and_maybe_reset(td)
        resets += int(out["next", keys.DONE].sum())
    assert resets > 0  # the k-row reset ran
    assert generic == {"step": 0, "reset": 0}
    assert td.device == torch.device("cpu")


@pytest.mark.parametrize("policy", ["none", "lstm"])
def test_lean_step_and_row_reset_equal_torchrls_path(policy: str) -> None:
    """The lean step and the k-row reset give TorchRL's generic TensorDicts, key by key (torch.equal, 1 thread),
    on a rollout with partial resets under randomization=paper: the env's own transforms alone ("none"), and with
    the trainer's InitTracker and a real LSTMModule policy's recurrent-state primer, which writes its next
    recurrent state into "next" before the step as the trainer's actor does ("lstm")."""
    from tensordict.nn import TensorDictModule, TensorDictSequential
    from torchrl.envs import InitTracker
    from torchrl.modules import LSTMModule

    runs = []
    for lean in (True, False):
        torch.manual_seed(0)
        env = make_env(compose_config(["env.threads=1", "randomization=paper"]), [demo_clips.crouch(seconds=0.15), demo_clips.trot()], num_envs=8, seed=11)
        env.lean = lean
        if policy == "lstm":
            lstm = LSTMModule(input_size=30, hidden_size=8, in_key=keys.ROBOT_STATE, out_key="features")
            head = TensorDictModule(torch.nn.Linear(8, 12), in_keys=["features"], out_keys=["raw"])
            wild = TensorDictModule(lambda x: 3.0 * torch.tanh(x), in_keys=["raw"], out_keys=[keys.ACTION])  # falls
            act = TensorDictSequential(lstm, head, wild)  # sequential (step by step) by default
            env.append_transform(InitTracker(init_key=keys.IS_INIT))
            env.append_transform(lstm.make_tensordict_primer())
        else:
            actions = 1.5 * torch.randn(30, 8, 12)  # wild: falls
            act = lambda td, _a=iter(actions): td.set(keys.ACTION, next(_a))  # noqa: E731
        td, out = env.reset(), []
        with torch.no_grad():
            for _ in range(30):
                act(td)
                if policy == "lstm":
                    assert "next" in td.keys()  # the preset next the lean step must merge
                step, td = env.step_and_maybe_reset(td)
                out += [step.clone(), td.clone()]
        runs.append(out)
    assert_same_runs(runs, num_envs=8, min_partial=3)
