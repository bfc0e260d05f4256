"""Kinematic replay of a clip with MuJoCo's offscreen renderer, written as an MP4.

The pose of every frame (base position, base quaternion, joint positions) is written into the
project's MJCF (envs/go1/go1.xml) and the model's forward pass places the bodies: no
time stepping. ``MUJOCO_GL=egl`` renders headless on these machines. Joints are resolved by name
once (DESIGN.md joint order), never by integer literals.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
from tqdm import tqdm

from envs.go1 import constants as go1
from platform.motion.clip import Clip

MJCF = Path(__file__).resolve().parents[2] / "envs" / "go1" / "go1.xml"


def _qpos_indices(model) -> tuple[int, np.ndarray]:  # noqa: ANN001 (mujoco.MjModel)
    """Address of the free joint's qpos and of each joint in DESIGN.md order (12,)."""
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
    import imageio.v2 as imageio
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(mjcf))
    data = mujoco.MjData(model)
    free_adr, joint_adr = _qpos_indices(model)
    cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    free_cam = mujoco.MjvCamera()
    free_cam.distance, free_cam.elevation, free_cam.azimuth = 1.6, -20.0, 120.0
    step = max(1, int(round(clip.fps / fps)))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, suffix=".mp4")
    os.close(fd)
    try:
        with mujoco.Renderer(model, height=height, width=width) as renderer, imageio.get_writer(
            tmp, fps=clip.fps / step, codec="libx264", macro_block_size=8, format="FFMPEG"
        ) as writer:
            for t in tqdm(range(0, clip.num_frames, step), desc=f"render {clip.name}", disable=not progress):
                data.qpos[free_adr : free_adr + 3] = clip.base_pos[t]
                data.qpos[free_adr + 3 : free_adr + 7] = clip.base_quat[t]
                data.qpos[joint_adr] = clip.joint_pos[t]
                mujoco.mj_forward(model, data)  # positions, and the subtree CoM the track camera follows
                if cam_id >= 0:
                    renderer.update_scene(data, camera=cam_id)
                else:
                    free_cam.lookat[:] = clip.base_pos[t]
                    renderer.update_scene(data, camera=free_cam)
                writer.append_data(renderer.render())
        os.replace(tmp, out)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return out
