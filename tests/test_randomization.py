"""Domain randomization (paper Table 2) and pushes follow their configured distributions.

Statistical checks over a large batch: with n samples the standard error of a mean is
std / sqrt(n) and of a standard deviation about std / sqrt(2 n); bounds are ~5 of those.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from envs import demo_clips
from envs.config import NoiseConfig, PushConfig, compose_config
from envs.factory import make_env
from envs.tasks.randomization import Pushes
from envs.transforms import add_observation_noise
from platform import keys

B = 512


@pytest.fixture(scope="module")
def paper_env():  # noqa: ANN201
    env = make_env(compose_config(["randomization=paper"]), demo_clips.demo_clips(), num_envs=B, seed=0)
    env.reset()
    return env


def _check_normal(samples: np.ndarray, mean: float, std: float) -> None:
    n = samples.size
    assert abs(samples.mean() - mean) < 5 * std / np.sqrt(n), samples.mean()
    assert abs(samples.std() - std) < 5 * std / np.sqrt(2 * n), samples.std()


def test_body_masses_are_nominal_times_normal_1_005(paper_env) -> None:  # noqa: ANN001
    physics = paper_env.base_env.physics
    scale = physics.body_mass[:, 1:] / physics.nominal_body_mass[1:]  # (512, 13): every body but the world
    _check_normal(scale, 1.0, 0.05)  # 6656 samples: mean within 0.0031, std within 0.0022
    # inertia follows the mass scale of its body
    np.testing.assert_allclose(
        physics._body_inertia[:, 1:] / physics.nominal_body_inertia[1:], np.repeat(scale[..., None], 3, -1), rtol=1e-9
    )
    trunk = physics.index.trunk_body
    privileged = paper_env.reset()[keys.PRIVILEGED]
    np.testing.assert_allclose(privileged[:, 5].numpy(), physics.body_mass[:, trunk] / physics.nominal_body_mass[trunk], rtol=1e-6)


def test_geom_sizes_are_nominal_times_normal_1_005(paper_env) -> None:  # noqa: ANN001
    physics = paper_env.base_env.physics
    floor = physics.index.floor_geom
    sized = [g for g in range(physics.index.ngeom) if g != floor]
    scale = physics.geom_size[:, sized, 0] / physics.nominal_geom_size[sized, 0]
    _check_normal(scale, 1.0, 0.05)
    np.testing.assert_array_equal(physics.geom_size[:, floor], np.broadcast_to(physics.nominal_geom_size[floor], (B, 3)))


def test_floor_friction_is_uniform_04_12(paper_env) -> None:  # noqa: ANN001
    mu = paper_env.base_env.physics.floor_friction
    assert mu.min() >= 0.4 and mu.max() <= 1.2
    # U(0.4, 1.2): mean 0.8, std 0.8 / sqrt(12) = 0.2309; standard error of the mean 0.0102
    assert abs(mu.mean() - 0.8) < 0.05 and abs(mu.std() - 0.2309) < 0.03
    assert np.histogram(mu, bins=4, range=(0.4, 1.2))[0].min() > B / 4 * 0.7  # flat, not bunched


def test_randomization_is_resampled_for_exactly_the_reset_envs(paper_env) -> None:  # noqa: ANN001
    physics = paper_env.base_env.physics
    td = paper_env.reset()
    mass, mu = physics.body_mass.copy(), physics.floor_friction.copy()
    flags = torch.zeros(B, 1, dtype=torch.bool)
    flags[:10] = True
    td.set("_reset", flags)
    paper_env.reset(td)
    np.testing.assert_array_equal(physics.body_mass[10:], mass[10:])
    np.testing.assert_array_equal(physics.floor_friction[10:], mu[10:])
    assert np.all(physics.body_mass[:10, 1] != mass[:10, 1]) and np.all(physics.floor_friction[:10] != mu[:10])


def test_robust_preset_scales_each_joints_damping_by_uniform_05_25_per_reset() -> None:
    env = make_env(compose_config(["randomization=robust"]), demo_clips.demo_clips(), num_envs=B, seed=0)
    td = env.reset()
    physics = env.base_env.physics
    dofs = physics.index.joint_qvel
    scale = physics._dof_damping[:, dofs] / physics.nominal_joint_damping  # (512, 12)
    # U(0.5, 2.5): mean 1.5, std 2 / sqrt(12) = 0.577; 6144 samples: standard error of the mean 0.0074
    assert scale.min() >= 0.5 and scale.max() <= 2.5
    assert abs(scale.mean() - 1.5) < 0.04 and abs(scale.std() - 0.577) < 0.03
    assert np.histogram(scale, bins=4, range=(0.5, 2.5))[0].min() > scale.size / 4 * 0.8
    # each joint its own draw; the other dofs (the trunk's free joint) keep the model's damping
    assert np.all(scale[:, 0] != scale[:, 1])
    others = np.setdiff1d(np.arange(physics.index.nv), dofs)
    np.testing.assert_array_equal(physics._dof_damping[:, others], np.broadcast_to(physics.model.dof_damping[others], (B, others.size)))
    before = physics._dof_damping.copy()
    flags = torch.zeros(B, 1, dtype=torch.bool)
    flags[:10] = True
    td.set("_reset", flags)
    env.reset(td)
    np.testing.assert_array_equal(physics._dof_damping[10:], before[10:])
    assert np.all(physics._dof_damping[:10, dofs[0]] != before[:10, dofs[0]])


def test_none_preset_keeps_the_nominal_model() -> None:
    env = make_env(compose_config(["randomization=none"]), demo_clips.demo_clips(), num_envs=8, seed=0)
    env.reset()
    physics = env.base_env.physics
    np.testing.assert_array_equal(physics.body_mass, np.broadcast_to(physics.nominal_body_mass, physics.body_mass.shape))
    np.testing.assert_array_equal(physics.floor_friction, np.full(8, physics.nominal_floor_friction))


def test_observation_noise_has_the_configured_spread(paper_env) -> None:  # noqa: ANN001
    td = paper_env.reset()
    noise = (td[keys.OBSERVATION][:, :30] - td[keys.ROBOT_STATE]).double().numpy()
    _check_normal(noise[:, 0:12], 0.0, 0.002)  # joint positions, rad (6144 samples)
    _check_normal(noise[:, 12:24], 0.0, 0.3)  # joint velocities, rad/s
    _check_normal(noise[:, 24:27], 0.0, 0.3)  # trunk angular velocity, rad/s
    bank = paper_env.base_env.task.bank
    window = bank.window(td[keys.CLIP_INDEX].numpy(), td[keys.CLIP_TIME].numpy(), 32)
    np.testing.assert_array_equal(td[keys.OBSERVATION][:, 30:].numpy(), window.reshape(B, -1))  # reference untouched


def test_posture_noise_rotates_r_g_by_the_configured_angle() -> None:
    n = 20000
    r_g = torch.zeros(n, 30, dtype=torch.float64)
    r_g[:, 27:30] = torch.tensor([0.3, -0.2, -0.9327379053088815], dtype=torch.float64)  # a unit vector
    noisy = add_observation_noise(r_g, NoiseConfig(joint_pos=0.0, joint_vel=0.0, posture=0.1, angular_velocity=0.0), torch.Generator().manual_seed(0))[:, 27:30]
    np.testing.assert_allclose(torch.linalg.vector_norm(noisy, dim=1).numpy(), 1.0, atol=1e-12)
    angle = torch.arccos((noisy * r_g[:, 27:30]).sum(1).clamp(-1, 1)).numpy()
    # rotation vector ~ N(0, 0.1^2 I): the angle moved is the norm of its 2 components normal to r_g,
    # a Rayleigh(0.1) variable: mean 0.1 sqrt(pi / 2) = 0.12533, second moment 2 * 0.1^2 = 0.02
    assert abs(angle.mean() - 0.12533) < 0.003
    assert abs((angle**2).mean() - 0.02) < 0.001


def test_pushes_follow_their_schedule_and_bounds() -> None:
    cfg = PushConfig(enabled=True, force_max=30.0, torque_max=5.0, duration=(0.1, 0.1), interval=(1.0, 1.0))
    pushes = Pushes(cfg, num_envs=256, dt=0.01)
    rng = np.random.default_rng(0)
    pushes.reset(np.arange(256), rng)
    wrenches = np.stack([pushes.step(rng).copy() for _ in range(300)])  # (300, 256, 6): 3 s
    pushed = np.abs(wrenches).sum(-1) > 0
    assert not pushed[:99].any()  # the first push starts after the 1 s interval (step 100)
    # each push lasts 0.1 s = 10 steps and the next starts 1 s later: 10 of every 110 steps
    np.testing.assert_allclose(pushed[99:].mean(), 10 / 110, atol=0.02)
    force = np.linalg.norm(wrenches[..., :3], axis=-1)[pushed]
    torque = np.linalg.norm(wrenches[..., 3:], axis=-1)[pushed]
    assert force.max() <= 30.0 and torque.max() <= 5.0
    assert abs(force.mean() - 15.0) < 2.0 and abs(torque.mean() - 2.5) < 0.4  # U(0, max): mean max / 2
    assert np.all(wrenches[..., 2][pushed] == 0.0)  # horizontal forces
