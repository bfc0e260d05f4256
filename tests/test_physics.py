"""BatchedPhysics: standing, torque clipping, bit-exact batching, randomization, divergence."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from platform import go1
from envs.go1.robot import RobotConfig, load_model
from envs.physics import BatchedPhysics

STAND = go1.STAND_JOINTS


def _q_des_sequence(num_steps: int, num_envs: int, seed: int) -> np.ndarray:
    """(steps, B, 12) stand pose + N(0, 0.3) rad: joints move, feet slip and lift."""
    rng = np.random.default_rng(seed)
    return STAND + 0.3 * rng.standard_normal((num_steps, num_envs, 12))


def _single_env_rollout(
    model: mujoco.MjModel, qpos0: np.ndarray, q_des: np.ndarray, xfrc: np.ndarray, trunk: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference: one MjData, mj_step 4 times per policy step; returns qpos (steps, nq), qvel (steps, nv),
    sensordata (steps, nsensordata)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos0
    mujoco.mj_forward(model, data)
    qpos, qvel, sensors = [], [], []
    for step in range(len(q_des)):
        data.ctrl[:] = q_des[step]
        data.xfrc_applied[trunk] = xfrc[step]
        for _ in range(4):
            mujoco.mj_step(model, data)
        qpos.append(data.qpos.copy())
        qvel.append(data.qvel.copy())
        sensors.append(data.sensordata.copy())
    return np.array(qpos), np.array(qvel), np.array(sensors)


def test_api_shapes_and_rates() -> None:
    physics = BatchedPhysics(None, num_envs=3, threads=1)
    assert physics.qpos.shape == (3, 19) and physics.qvel.shape == (3, 18)
    assert physics.sensordata.shape == (3, physics.index.nsensordata)
    assert physics.sensor("gyro").shape == (3, 3) and physics.sensor("FR_touch").shape == (3, 1)
    assert physics.dt_policy == pytest.approx(0.01)
    assert physics.foot_contact().shape == (3, 4) and physics.trunk_contact().shape == (3,)
    with pytest.raises(KeyError, match="unknown sensor 'gyroscope'"):
        physics.sensor("gyroscope")
    with pytest.raises(ValueError, match=r"q_des|shape"):
        physics.step(np.zeros((2, 12)))
    with pytest.raises(ValueError, match="env.num_envs must be an integer >= 1"):
        BatchedPhysics(None, num_envs=0, threads=1)


def test_nominal_pose_stands_still_for_5_seconds() -> None:
    physics = BatchedPhysics(RobotConfig.from_cfg(None), num_envs=2, threads=1)
    start_height = physics.qpos[:, 2].copy()  # 0.2878 m: the stand keyframe, feet on the ground
    q_des = np.tile(STAND, (2, 1))
    heights = []
    for _ in range(500):  # 5 s at 100 Hz
        assert not physics.step(q_des).any()
        heights.append(physics.qpos[:, 2].copy())
    heights = np.array(heights)
    # PD sag under the 12.7 kg body at kp 150: about 7.6 mm (kp 50 would sag 2.4 cm)
    assert np.abs(heights - start_height).max() < 0.01
    assert np.abs(physics.qvel).max() < 1e-3  # rad/s and m/s: at rest
    # the forward CoM (x 0.0223 m) loads the front legs more: the trunk settles ~7 mm back, then stays
    np.testing.assert_allclose(physics.qpos[:, :2], 0.0, atol=0.01)
    assert physics.foot_contact().all() and not physics.trunk_contact().any()


def test_large_position_error_gives_exactly_the_clipped_torque() -> None:
    physics = BatchedPhysics(None, num_envs=1, threads=1)
    # q_des at the upper range ends (0.863, 4.501, -0.888) from the stand (0, 0.9, -1.8):
    # kp x error = 150 x (0.86, 3.6, 0.91) = (129, 540, 137) N m >> the limits (23.7, 23.7, 35.55)
    physics.step(go1.JOINT_UPPER[None])
    np.testing.assert_array_equal(physics.joint_torque()[0], go1.TORQUE_LIMITS)
    np.testing.assert_array_equal(physics.sensor("FR_calf_torque")[0], [35.55])
    # and at the lower ends (-0.863, -0.686, -2.818), 10 ms later: errors of about -1 rad or more
    physics.step(go1.JOINT_LOWER[None])
    np.testing.assert_array_equal(physics.joint_torque()[0], -go1.TORQUE_LIMITS)


@pytest.mark.parametrize(("threads", "persistent"), [(1, False), (2, False), (2, True)])
def test_batched_stepping_equals_single_env_mj_step_bit_for_bit(threads: int, persistent: bool) -> None:
    num_envs, steps = 6, 60  # 6 > 4: the batched reset path (4 or fewer go env by env)
    physics = BatchedPhysics(None, num_envs=num_envs, threads=threads, persistent=persistent)
    q_des = _q_des_sequence(steps, num_envs, seed=1)
    xfrc = np.zeros((steps, num_envs, 6))
    xfrc[10:20, :, 1] = 40.0  # a 0.1 s sideways push of 40 N
    rng = np.random.default_rng(2)
    mass_scale = rng.normal(1.0, 0.05, (num_envs, physics.index.nbody))
    physics.scale_body_masses(np.arange(num_envs), mass_scale)
    qpos_batch, qvel_batch, sensors_batch = [], [], []
    for step in range(steps):
        physics.step(q_des[step], xfrc[step])
        qpos_batch.append(physics.qpos.copy())
        qvel_batch.append(physics.qvel.copy())
        sensors_batch.append(physics.sensordata.copy())
    qpos_batch, qvel_batch, sensors_batch = np.array(qpos_batch), np.array(qvel_batch), np.array(sensors_batch)
    # the default batch's sensors are mj_step's (all of them describe the last substep); the persistent
    # batch's position/velocity sensors describe the new state instead, its acceleration sensors the same
    same = np.arange(physics.index.nsensordata)
    if persistent:
        lagging = [physics.index.sensors[name] for name in ("gyro", "orientation")]
        same = np.setdiff1d(same, np.concatenate([np.arange(s.start, s.stop) for s in lagging]))
    for env in range(num_envs):
        model = load_model(None)
        model.body_mass[:] *= mass_scale[env]
        model.body_inertia[:] *= mass_scale[env][:, None]
        mujoco.mj_setConst(model, mujoco.MjData(model))
        qpos_ref, qvel_ref, sensors_ref = _single_env_rollout(
            model, physics.stand_qpos, q_des[:, env], xfrc[:, env], physics.index.trunk_body
        )
        np.testing.assert_array_equal(qpos_batch[:, env], qpos_ref, err_msg=f"env {env}")
        np.testing.assert_array_equal(qvel_batch[:, env], qvel_ref, err_msg=f"env {env}")
        np.testing.assert_array_equal(sensors_batch[:, env][:, same], sensors_ref[:, same], err_msg=f"env {env}")
    assert np.abs(qpos_batch[-1, :, :3] - qpos_batch[0, :, :3]).max() > 0.01  # it did move


def test_size_and_friction_changes_between_steps_act_at_the_next_step_exactly() -> None:
    physics = BatchedPhysics(None, num_envs=2, threads=1)
    q_des = np.tile(STAND, (2, 1))
    for _ in range(5):
        physics.step(q_des)
    state = np.array(physics._batch.state[0])  # env 0's integration state before the change
    scale = np.ones((2, physics.index.ngeom))
    scale[:, physics.index.foot_geoms] = 1.3
    physics.scale_geom_sizes(np.arange(2), scale)
    physics.set_floor_friction(np.arange(2), np.array([0.3, 0.3]))
    physics.step(q_des)
    model = load_model(None)  # the same change made by hand on a single model
    model.geom_size[:] *= scale[0][:, None]
    model.geom_rbound[:] *= scale[0]
    model.geom_aabb[:, 3:] *= scale[0][:, None]
    model.geom_friction[physics.index.floor_geom, 0] = 0.3
    data = mujoco.MjData(model)
    mujoco.mj_setState(model, data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    data.ctrl[:] = STAND
    for _ in range(4):
        mujoco.mj_step(model, data)
    np.testing.assert_array_equal(physics.qpos[0], data.qpos)


def test_same_inputs_give_the_same_trajectory_bit_for_bit() -> None:
    q_des = _q_des_sequence(40, 3, seed=3)
    runs = []
    for _ in range(2):
        physics = BatchedPhysics(None, num_envs=3, threads=2)
        states = []
        for step in range(40):
            physics.step(q_des[step])
            states.append(np.concatenate([physics.qpos, physics.qvel, physics.sensordata], axis=1))
        runs.append(np.array(states))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_set_state_resets_only_the_given_envs_and_runs_forward() -> None:
    physics = BatchedPhysics(None, num_envs=3, threads=1)
    for q in _q_des_sequence(20, 3, seed=4):
        physics.step(q)
    before = physics.qpos.copy()
    qpos = np.tile(physics.stand_qpos, (2, 1))
    qpos[:, 2] = [0.5, 0.6]  # in the air: no foot touches
    physics.set_state(np.array([2, 0]), qpos, np.zeros((2, 18)))
    np.testing.assert_array_equal(physics.qpos[[2, 0], 2], [0.5, 0.6])
    np.testing.assert_array_equal(physics.qpos[1], before[1])
    assert not physics.foot_contact()[[0, 2]].any()
    # the orientation sensor (a framequat) already describes the new state: upright
    np.testing.assert_allclose(physics.sensor("orientation")[[0, 2]], [[1, 0, 0, 0]] * 2, atol=1e-12)


def test_trunk_on_the_ground_is_a_trunk_contact() -> None:
    physics = BatchedPhysics(None, num_envs=2, threads=1)
    qpos = np.tile(physics.stand_qpos, (2, 1))
    qpos[1, 2] = 0.055  # env 1: upside down (180 deg about x), box half height 0.057: on its back
    qpos[1, 3:7] = [0.0, 1.0, 0.0, 0.0]
    physics.set_state(np.arange(2), qpos, np.zeros((2, 18)))
    physics.step(np.tile(STAND, (2, 1)))
    np.testing.assert_array_equal(physics.trunk_contact(), [False, True])
    np.testing.assert_array_equal(physics.foot_contact(), [[True] * 4, [False] * 4])


def test_mass_size_friction_scaling_hits_the_models_and_does_not_compound() -> None:
    physics = BatchedPhysics(None, num_envs=3, threads=1)
    ids = np.array([0, 2])
    scale = np.full((2, physics.index.nbody), 1.1)
    for _ in range(2):  # applied twice: still 1.1 x nominal, not 1.21 x
        physics.scale_body_masses(ids, scale)
        physics.scale_geom_sizes(ids, np.full((2, physics.index.ngeom), 1.2))
        physics.set_floor_friction(ids, np.array([0.4, 1.2]))
    np.testing.assert_allclose(physics.body_mass.sum(axis=1), [1.1 * 12.743448, 12.743448, 1.1 * 12.743448])
    feet = physics.index.foot_geoms
    np.testing.assert_allclose(physics.geom_size[:, feet, 0], [[0.023 * 1.2] * 4, [0.023] * 4, [0.023 * 1.2] * 4])
    np.testing.assert_allclose(physics.floor_friction, [0.4, 0.8, 1.2])
    # the physics sees them: the model each env runs on carries its values
    model_2 = physics._batch.get_model(2)
    assert model_2.body_mass.sum() == pytest.approx(1.1 * 12.743448)
    assert model_2.geom_friction[physics.index.floor_geom, 0] == 1.2
    # bigger feet: the trunk stands higher by about 0.2 * 0.023 = 4.6 mm than in env 1
    for _ in range(100):
        physics.step(np.tile(STAND, (3, 1)))
    assert physics.qpos[0, 2] - physics.qpos[1, 2] == pytest.approx(0.0046, abs=1.5e-3)


def test_low_floor_friction_lets_a_pushed_robot_slide_further() -> None:
    physics = BatchedPhysics(None, num_envs=2, threads=1)
    physics.set_floor_friction(np.arange(2), np.array([0.05, 1.2]))
    push = np.zeros((2, 6))
    push[:, 0] = 60.0  # 60 N forward on a 12.7 kg robot: above 0.05 m g = 6 N, below 1.2 m g = 150 N
    for _ in range(30):
        physics.step(np.tile(STAND, (2, 1)), push)
    assert physics.qpos[0, 0] > physics.qpos[1, 0] + 0.05


def test_divergence_is_flagged_and_stays_in_its_env() -> None:
    physics = BatchedPhysics(None, num_envs=4, threads=2)
    qvel = np.zeros((1, 18))
    qvel[0, 8] = 1e12  # a huge joint velocity: MuJoCo's bad-qvel/qacc check fires
    physics.set_state(np.array([1]), physics.stand_qpos[None], qvel)
    q_des = np.tile(STAND, (4, 1))
    q_des[3, 4] = np.nan  # a NaN control: MuJoCo's bad-ctrl check fires
    diverged = physics.step(q_des)
    np.testing.assert_array_equal(diverged, [False, True, False, True])
    assert np.isfinite(physics.qpos[[0, 2]]).all() and np.isfinite(physics.sensordata[[0, 2]]).all()
    qpos = physics.stand_qpos[None].copy()
    qpos[0, 8] = np.nan
    physics.set_state(np.array([2]), qpos, np.zeros((1, 18)))
    diverged = physics.step(np.tile(STAND, (4, 1)))
    assert diverged[2] and not diverged[[0, 1, 3]].any()
    # the caller resets the diverged env: it steps normally again
    physics.set_state(np.array([2]), physics.stand_qpos[None], np.zeros((1, 18)))
    assert not physics.step(np.tile(STAND, (4, 1))).any()
    assert np.isfinite(physics.qpos).all()


def test_render_gives_an_image_of_the_robot() -> None:
    physics = BatchedPhysics(None, num_envs=2, threads=1)
    image = physics.render(1, width=160, height=120)
    assert image.shape == (120, 160, 3) and image.dtype == np.uint8
    assert image.std() > 10  # not a blank frame


def test_bench_env_prints_the_figures_as_its_last_line(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from platform.bench.env import main

    main(["--num-envs", "4", "--threads", "1", "--seconds", "0.4", "--rounds", "2"])
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["obs_dim"] == 638 and result["num_envs"] == 4 and result["threads"] == 1
    assert result["env_steps_per_s"] > 0 and result["raw_steps_per_s"] > 0
    assert result["ratio"] == pytest.approx(result["env_steps_per_s"] / result["raw_steps_per_s"], rel=1e-3)
    # no overlap of the env's work beats its CPU spread over every core: the measured ratio is below that bound
    assert 0 < result["ratio"] <= result["packing_bound_ratio"] * 1.05
    # the env's own work (main thread, outside the physics call) is part of its CPU per step
    assert 0 < result["env_main_thread_ms_outside_physics"] < result["env_cpu_ms_per_step"]
    # outside MuJoCo's C call alone it also counts BatchedPhysics.step's own Python
    assert result["env_main_thread_ms_outside_physics"] < result["env_main_thread_ms_outside_mujoco"]
    # what the figure depends on besides the code: the CPU, bf16, and how busy the host was meanwhile
    assert result["cpu_model"] and result["cpus"] >= 1 and isinstance(result["bf16_native"], bool)
    if "host_busy_share" in result:  # Linux: read from /proc/stat around the run
        assert 0 < result["host_busy_share"] <= 1 and 0 <= result["host_steal_share"] < 1


def test_bad_env_ids_are_errors_naming_them() -> None:
    physics = BatchedPhysics(None, num_envs=3, threads=1)
    state = (np.tile(physics.stand_qpos, (2, 1)), np.zeros((2, 18)))
    with pytest.raises(ValueError, match=r"env_ids must be unique, got \[1, 1\]"):
        physics.set_state(np.array([1, 1]), *state)
    with pytest.raises(ValueError, match=r"env_ids must lie in \[0, 3\), got \[0, 3\]"):
        physics.set_state(np.array([0, 3]), *state)
    with pytest.raises(ValueError, match=r"qpos must have shape \(2, 19\)"):
        physics.set_state(np.array([0, 1]), np.zeros((2, 7)), state[1])
