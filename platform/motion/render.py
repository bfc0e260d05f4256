"""Kinematic replay of a clip (or of a recorded episode's states) with MuJoCo's offscreen renderer, as an MP4.

The pose of every frame (base position, base quaternion, joint positions) is written into the
project's MJCF (envs/go1/go1.xml) and the model's forward pass places the bodies: no
time stepping. ``MUJOCO_GL=egl`` renders headless on these machines. Joints are resolved by name
once (the clip's joint order FR FL RR RL x hip thigh calf), never by integer literals.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from tqdm import tqdm

from platform import go1
from platform.motion.clip import Clip
from platform.files import written_whole
from platform.paths import GO1_MJCF as MJCF



def _qpos_indices(model) -> tuple[int, np.ndarray]:  # noqa: ANN001 (mujoco.MjModel)
    """Address of the free joint's qpos and of each joint in the clip's joint order (12,)."""
    import mujoco

    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    if len(free) != 1:
        raise ValueError(f"render: the model needs exactly one free joint, found {len(free)}")
    joints = []
    for name in go1.JOINT_NAMES:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ValueError(f"render: joint {name!r} not found in the model")
        joints.append(model.jnt_qposadr[jid])
    return int(model.jnt_qposadr[free[0]]), np.array(joints)


def _poses(base_pos: np.ndarray, base_quat: np.ndarray, joint_pos: np.ndarray, label: str) -> tuple[np.ndarray, ...]:
    """The three pose arrays as float arrays, checked: (T, 3), (T, 4), (T, 12) with T >= 1."""
    base_pos, base_quat, joint_pos = (np.asarray(a, dtype=float) for a in (base_pos, base_quat, joint_pos))
    n = len(base_pos)
    if n == 0 or base_quat.shape != (n, 4) or base_pos.shape != (n, 3) or joint_pos.shape != (n, len(go1.JOINT_NAMES)):
        raise ValueError(f"render {label}: poses need (T, 3), (T, 4), (T, {len(go1.JOINT_NAMES)}) with T >= 1, got "
                         f"{base_pos.shape}, {base_quat.shape}, {joint_pos.shape}")
    return base_pos, base_quat, joint_pos


def render_clip(
    clip: Clip,
    out: str | os.PathLike,
    mjcf: str | os.PathLike = MJCF,
    fps: float = 50.0,
    width: int = 640,
    height: int = 480,
    camera: str = "track",
    progress: bool = True,
) -> Path:
    """Write an MP4 of the clip's kinematic replay at ``fps`` (frames subsampled from clip.fps).

    ``camera`` names a model camera (the MJCF's trackcom ``track``); if the model has none of that
    name, a free camera follows the trunk.
    """
    return render_poses(clip.base_pos, clip.base_quat, clip.joint_pos, clip.fps, out, mjcf=mjcf, fps=fps,
                        width=width, height=height, camera=camera, label=clip.name, progress=progress)


def render_poses(
    base_pos: np.ndarray,
    base_quat: np.ndarray,
    joint_pos: np.ndarray,
    rate_hz: float,
    out: str | os.PathLike,
    mjcf: str | os.PathLike = MJCF,
    fps: float = 50.0,
    width: int = 640,
    height: int = 480,
    camera: str = "track",
    label: str = "poses",
    beside: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    progress: bool = True,
) -> Path:
    """Write an MP4 (whole: temp file, then rename) of T poses sampled at ``rate_hz``: trunk position (T, 3)
    in m, world frame, trunk quaternion (T, 4) w x y z, joint positions (T, 12) in the clip's joint order, rad;
    the frames subsampled to about ``fps``. A clip's frames, or a recorded episode's states. ``beside``: T more
    poses, the same three arrays, drawn to the right of each frame (e.g. the reference a policy tracked)."""
    import imageio.v2 as imageio
    import mujoco

    sequences = [_poses(base_pos, base_quat, joint_pos, label)]
    if beside is not None:
        sequences.append(_poses(*beside, f"{label} (beside)"))
        if len(sequences[1][0]) != len(sequences[0][0]):
            raise ValueError(f"render {label}: {len(sequences[0][0])} poses, {len(sequences[1][0])} beside them")
    n = len(sequences[0][0])
    model = mujoco.MjModel.from_xml_path(str(mjcf))
    datas = [mujoco.MjData(model) for _ in sequences]
    free_adr, joint_adr = _qpos_indices(model)
    cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    free_cam = mujoco.MjvCamera()
    free_cam.distance, free_cam.elevation, free_cam.azimuth = 1.6, -20.0, 120.0
    step = max(1, int(round(rate_hz / fps)))
    out = Path(out)
    with written_whole(out, ".mp4") as tmp:
        with mujoco.Renderer(model, height=height, width=width) as renderer, imageio.get_writer(
            tmp, fps=rate_hz / step, codec="libx264", macro_block_size=8, format="FFMPEG"
        ) as writer:
            for t in tqdm(range(0, n, step), desc=f"render {label}", disable=not progress):
                images = []
                for data, (pos, quat, joints) in zip(datas, sequences):
                    data.qpos[free_adr : free_adr + 3] = pos[t]
                    data.qpos[free_adr + 3 : free_adr + 7] = quat[t]
                    data.qpos[joint_adr] = joints[t]
                    mujoco.mj_forward(model, data)  # positions, and the subtree CoM the track camera follows
                    if cam_id >= 0:
                        renderer.update_scene(data, camera=cam_id)
                    else:
                        free_cam.lookat[:] = pos[t]
                        renderer.update_scene(data, camera=free_cam)
                    images.append(renderer.render())
                writer.append_data(np.hstack(images))
    return out
