"""The Go1 MJCF against ../shared/reference/go1.md: masses, joint ranges, motors, contacts, gains."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from platform import go1
from envs.go1.robot import RobotConfig, RobotIndex, load_model


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return load_model(RobotConfig.from_cfg(None))


def test_total_mass_is_the_published_sum(model: mujoco.MjModel) -> None:
    # go1.md: trunk 5.204 + 4 x (hip 0.68 + thigh 1.009 + calf 0.195862) = 12.743448 kg
    assert model.body_mass.sum() == pytest.approx(12.743448, abs=1e-3)
    assert model.body("trunk").mass[0] == pytest.approx(5.204)
    assert model.body("RL_calf").mass[0] == pytest.approx(0.195862)


def test_published_inertia_of_the_trunk(model: mujoco.MjModel) -> None:
    trunk = model.body("trunk")
    np.testing.assert_allclose(trunk.ipos, [0.0223, 0.002, -0.0005])
    # MuJoCo may reorder the principal axes; the set of principal moments is what go1.md gives
    np.testing.assert_allclose(np.sort(trunk.inertia), np.sort([0.0716565, 0.0630105, 0.0168101]), rtol=1e-6)


def test_every_joint_range_is_the_published_one(model: mujoco.MjModel) -> None:
    published = {"hip": (-0.863, 0.863), "thigh": (-0.686, 4.501), "calf": (-2.818, -0.888)}  # go1.md
    for name in go1.JOINT_NAMES:
        kind = name.split("_")[1]
        joint = model.joint(name)
        np.testing.assert_array_equal(joint.range, published[kind], err_msg=name)
        assert joint.limited[0] == 1, name


def test_joint_axes_hip_about_x_thigh_and_calf_about_y(model: mujoco.MjModel) -> None:
    for name in go1.JOINT_NAMES:
        expected = [1, 0, 0] if "_hip_" in name else [0, 1, 0]
        np.testing.assert_array_equal(model.joint(name).axis, expected, err_msg=name)


def test_motor_torque_limits_and_configured_gains(model: mujoco.MjModel) -> None:
    index = RobotIndex.from_model(model)
    limits = np.tile([23.7, 23.7, 35.55], 4)  # go1.md, per leg hip, thigh, calf
    np.testing.assert_array_equal(model.actuator_forcerange[index.actuators], np.stack([-limits, limits], 1))
    cfg = RobotConfig.from_cfg(None)
    np.testing.assert_array_equal(model.actuator_gainprm[index.actuators, 0], cfg.kp)
    np.testing.assert_array_equal(model.actuator_biasprm[index.actuators, :3], [[0.0, -cfg.kp, -cfg.kd]] * 12)
    # actuator i drives joint i of the joint order
    np.testing.assert_array_equal(model.actuator_trnid[index.actuators, 0], [model.joint(n).id for n in go1.JOINT_NAMES])


def test_gains_come_from_the_config() -> None:
    model = load_model(dataclasses.replace(RobotConfig.from_cfg(None), kp=40.0, kd=1.5, frictionloss=0.0))
    assert model.actuator_gainprm[0, 0] == 40.0
    np.testing.assert_array_equal(model.actuator_biasprm[0, :3], [0.0, -40.0, -1.5])
    assert model.dof_frictionloss[RobotIndex.from_model(model).joint_qvel].max() == 0.0


def test_physics_options(model: mujoco.MjModel) -> None:
    assert model.opt.timestep == 0.0025
    assert model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL


def test_only_feet_and_trunk_collide_and_only_with_the_floor(model: mujoco.MjModel) -> None:
    index = RobotIndex.from_model(model)
    colliders = {index.trunk_geom, *index.foot_geoms.tolist()}

    def can_touch(a: int, b: int) -> bool:
        return bool(model.geom_contype[a] & model.geom_conaffinity[b] or model.geom_contype[b] & model.geom_conaffinity[a])

    for g in range(model.ngeom):
        if g == index.floor_geom:
            continue
        assert can_touch(g, index.floor_geom) == (g in colliders), model.geom(g).name
        for h in range(model.ngeom):
            if h != index.floor_geom:
                assert not can_touch(g, h), (model.geom(g).name, model.geom(h).name)
    assert (model.geom_condim[list(colliders)] == 3).all()
    np.testing.assert_array_equal(model.geom_size[index.foot_geoms, 0], 0.023)


def test_stand_keyframe_puts_the_feet_on_the_ground(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    index = RobotIndex.from_model(model)
    mujoco.mj_resetDataKeyframe(model, data, index.stand_key)
    mujoco.mj_forward(model, data)
    np.testing.assert_array_equal(data.qpos[index.joint_qpos], go1.STAND_JOINTS)
    # sphere bottoms at z = 0 within 0.1 mm: trunk 0.2878 = 0.426 cos(0.9) + 0.023
    feet_bottom = data.geom_xpos[index.foot_geoms, 2] - 0.023
    np.testing.assert_allclose(feet_bottom, 0.0, atol=1e-4)


def test_sensor_layout(model: mujoco.MjModel) -> None:
    index = RobotIndex.from_model(model)
    dims = {name: s.stop - s.start for name, s in index.sensors.items()}
    assert dims["gyro"] == 3 and dims["orientation"] == 4 and dims["accelerometer"] == 3
    assert len(index.foot_touch) == 4 and len(index.torque) == 12


def test_robot_config_errors_name_the_key() -> None:
    defaults = dataclasses.asdict(RobotConfig.from_cfg(None))  # conf/robot/go1.yaml
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['kpp'\].*the keys"):
        RobotConfig.from_cfg({**defaults, "kpp": 3.0})
    without_kd = {k: v for k, v in defaults.items() if k != "kd"}
    with pytest.raises(ValueError, match=r"missing key\(s\) \['kd'\]"):  # no default of its own: the YAML's
        RobotConfig.from_cfg(without_kd)
    with pytest.raises(ValueError, match="robot.kp must be > 0"):
        RobotConfig.from_cfg({**defaults, "kp": -1.0})
    with pytest.raises(FileNotFoundError, match="robot.mjcf"):
        load_model({**defaults, "mjcf": "/nonexistent/go1.xml"})
