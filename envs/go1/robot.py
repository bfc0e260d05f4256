"""The Go1 robot: load the MJCF, apply the configured gains, resolve names to indices once.

``load_model(cfg)`` compiles ``envs/go1/go1.xml`` and writes the servo gains and joint
parameters of ``conf/robot/go1.yaml`` into it; ``RobotIndex.from_model(model)`` resolves every
name the rest of the code needs (joint qpos/qvel addresses in joint order, trunk body, foot and
floor geoms, sensor slices) into integer arrays, so that no MuJoCo index literal appears in step
code (dm_control's ``named`` access, MuJoCo Playground's ``go1_constants.py``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import yaml

from platform import go1
from platform.paths import CONFIG_DIR
from platform.paths import GO1_MJCF as MJCF_PATH

TRUNK_BODY = "trunk"
TRUNK_GEOM = "trunk"
FLOOR_GEOM = "floor"
ROOT_JOINT = "root"
STAND_KEYFRAME = "stand"
FOOT_TOUCH_SENSORS: tuple[str, ...] = tuple(f"{leg}_touch" for leg in go1.LEGS)
TRUNK_TOUCH_SENSOR = "trunk_touch"
TORQUE_SENSORS: tuple[str, ...] = tuple(name.replace("_joint", "_torque") for name in go1.JOINT_NAMES)
ACTUATOR_NAMES: tuple[str, ...] = tuple(name.replace("_joint", "") for name in go1.JOINT_NAMES)


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """The ``robot`` config group (conf/robot/go1.yaml). Units: N m/rad, N m s/rad, kg m^2, N m."""

    name: str
    mjcf: str | None
    kp: float
    kd: float
    joint_damping: float
    armature: float
    frictionloss: float
    floor_friction: float

    def __post_init__(self) -> None:
        for key in ("kp", "floor_friction"):
            if not getattr(self, key) > 0:
                raise ValueError(f"robot.{key} must be > 0, got {getattr(self, key)!r}")
        for key in ("kd", "joint_damping", "armature", "frictionloss"):
            if not getattr(self, key) >= 0:
                raise ValueError(f"robot.{key} must be >= 0, got {getattr(self, key)!r}")
        if self.name != "go1":
            raise ValueError(f"robot.name: unknown robot {self.name!r}; allowed: 'go1'")

    @classmethod
    def from_cfg(cls, cfg: RobotConfig | Mapping[str, Any] | None) -> RobotConfig:
        """Build from a Hydra node or a dict (None: conf/robot/go1.yaml, the defaults); an unknown or a missing key
        is an error naming it and the allowed keys."""
        if cfg is None:  # plain YAML (no interpolation in it): the simulated robot of the runtime's tests reads it too
            cfg = yaml.safe_load((CONFIG_DIR / "robot" / "go1.yaml").read_text())
        if isinstance(cfg, RobotConfig):
            return cfg
        values = dict(cfg.items())
        allowed = {f.name for f in dataclasses.fields(cls)}
        unknown, missing = sorted(set(values) - allowed), sorted(allowed - set(values))
        if unknown or missing:
            raise ValueError(f"robot: {'unknown' if unknown else 'missing'} key(s) {unknown or missing}; "
                             f"the keys: {sorted(allowed)}")
        return cls(**values)

    @property
    def mjcf_path(self) -> Path:
        """The MJCF file to load (the packaged Go1 unless ``mjcf`` names another)."""
        path = MJCF_PATH if self.mjcf is None else Path(self.mjcf)
        if not path.is_file():
            raise FileNotFoundError(f"robot.mjcf: no MJCF file at {path}")
        return path


def _ids(model: mujoco.MjModel, obj: mujoco.mjtObj, names: tuple[str, ...]) -> np.ndarray:
    """Integer ids (len(names),) of named objects; a missing name is an error naming it."""
    ids = np.array([mujoco.mj_name2id(model, obj, name) for name in names], dtype=np.int64)
    missing = [name for name, i in zip(names, ids) if i < 0]
    if missing:
        raise ValueError(f"MJCF lacks {obj.name[6:].lower()}(s) {missing}")
    return ids


@dataclasses.dataclass(frozen=True)
class RobotIndex:
    """Every MuJoCo index the platform uses, resolved once from names (joint order FR FL RR RL).

    joint_qpos, joint_qvel: (12,) addresses of the leg joints in qpos / qvel.
    root_qpos: (7,) trunk position (3, world, m) then quaternion (4, w x y z) in qpos.
    root_qvel: (6,) trunk linear velocity (3, world frame, m/s) then angular velocity
        (3, trunk frame, rad/s) in qvel (MuJoCo's free-joint convention).
    actuators: (12,) actuator ids in joint order; foot_geoms: (4,); trunk_geom, floor_geom,
    trunk_body: ids. sensors: name -> slice into sensordata. foot_touch (4,), torque (12,):
    sensordata columns of the foot touch sensors and the actuator-force sensors, joint order;
    trunk_touch: the trunk touch sensor's column.
    """

    nq: int
    nv: int
    nu: int
    nbody: int
    ngeom: int
    nsensordata: int
    joint_qpos: np.ndarray
    joint_qvel: np.ndarray
    root_qpos: np.ndarray
    root_qvel: np.ndarray
    actuators: np.ndarray
    trunk_body: int
    trunk_geom: int
    floor_geom: int
    foot_geoms: np.ndarray
    stand_key: int
    sensors: Mapping[str, slice]
    foot_touch: np.ndarray
    trunk_touch: int
    torque: np.ndarray

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> RobotIndex:
        """Resolve the names of platform/go1.py and this module in ``model``."""
        joints = _ids(model, mujoco.mjtObj.mjOBJ_JOINT, go1.JOINT_NAMES)
        root = int(_ids(model, mujoco.mjtObj.mjOBJ_JOINT, (ROOT_JOINT,))[0])
        sensors = {
            model.sensor(i).name: slice(int(model.sensor_adr[i]), int(model.sensor_adr[i] + model.sensor_dim[i]))
            for i in range(model.nsensor)
        }
        for name in (*FOOT_TOUCH_SENSORS, TRUNK_TOUCH_SENSOR, *TORQUE_SENSORS):
            if name not in sensors:
                raise ValueError(f"MJCF lacks sensor {name!r}; it has {sorted(sensors)}")
        return cls(
            nq=model.nq,
            nv=model.nv,
            nu=model.nu,
            nbody=model.nbody,
            ngeom=model.ngeom,
            nsensordata=model.nsensordata,
            joint_qpos=model.jnt_qposadr[joints].astype(np.int64),
            joint_qvel=model.jnt_dofadr[joints].astype(np.int64),
            root_qpos=np.arange(model.jnt_qposadr[root], model.jnt_qposadr[root] + 7),
            root_qvel=np.arange(model.jnt_dofadr[root], model.jnt_dofadr[root] + 6),
            actuators=_ids(model, mujoco.mjtObj.mjOBJ_ACTUATOR, ACTUATOR_NAMES),
            trunk_body=int(_ids(model, mujoco.mjtObj.mjOBJ_BODY, (TRUNK_BODY,))[0]),
            trunk_geom=int(_ids(model, mujoco.mjtObj.mjOBJ_GEOM, (TRUNK_GEOM,))[0]),
            floor_geom=int(_ids(model, mujoco.mjtObj.mjOBJ_GEOM, (FLOOR_GEOM,))[0]),
            foot_geoms=_ids(model, mujoco.mjtObj.mjOBJ_GEOM, go1.FOOT_NAMES),
            stand_key=int(_ids(model, mujoco.mjtObj.mjOBJ_KEY, (STAND_KEYFRAME,))[0]),
            sensors=sensors,
            foot_touch=np.array([sensors[name].start for name in FOOT_TOUCH_SENSORS], dtype=np.int64),
            trunk_touch=sensors[TRUNK_TOUCH_SENSOR].start,
            torque=np.array([sensors[name].start for name in TORQUE_SENSORS], dtype=np.int64),
        )


def apply_config(model: mujoco.MjModel, cfg: RobotConfig) -> None:
    """Write the servo gains and joint parameters of ``cfg`` into ``model`` (in place).

    Position servo as a general actuator: force = kp * ctrl - kp * q - kd * dq, clipped to
    forcerange (the motor torque limits of go1.md, kept from the MJCF).
    """
    index = RobotIndex.from_model(model)
    act = index.actuators
    model.actuator_gainprm[act, 0] = cfg.kp
    model.actuator_biasprm[act, :3] = np.array([0.0, -cfg.kp, -cfg.kd])
    dofs = index.joint_qvel
    model.dof_damping[dofs] = cfg.joint_damping
    model.dof_armature[dofs] = cfg.armature
    model.dof_frictionloss[dofs] = cfg.frictionloss
    model.geom_friction[index.floor_geom, 0] = cfg.floor_friction  # the floor has contact priority
    data = mujoco.MjData(model)
    mujoco.mj_setConst(model, data)  # armature enters the constants derived at compile time


def load_model(cfg: RobotConfig | Mapping[str, Any] | None = None) -> mujoco.MjModel:
    """Compile the Go1 MJCF and apply the robot config (gains, joint parameters, floor friction)."""
    robot_cfg = RobotConfig.from_cfg(cfg)
    model = mujoco.MjModel.from_xml_path(str(robot_cfg.mjcf_path))
    apply_config(model, robot_cfg)
    return model
