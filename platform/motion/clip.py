"""The clip format and the one function that derives everything else from it.

A clip stores only: name, source (mocap, sketch, trajopt, synthetic), fps, loop flag,
base position (T, 3) in metres (world, z up), base quaternion (T, 4, w x y z) and joint
positions (T, 12, joint order FR FL RR RL x hip thigh calf). Velocities, the 19-number
reference frames x_ref, foot positions and foot contacts come from :func:`derive`.

``skill`` is an optional label (``locomotion`` by default) that the multi-skill sampler uses.
"""

from __future__ import annotations

import dataclasses
import io
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from platform import go1
from platform.motion.kinematics import feet_in_world
from platform.motion.rotations import (
    quat_log_angular_velocity,
    quat_normalize,
    quat_to_matrix,
)
from platform.files import written_whole
from platform.layouts import X_REF
from platform.motion.inputs import read_bytes

SOURCES = ("mocap", "sketch", "trajopt", "synthetic")
X_REF_DIM = X_REF.dim
#: x_ref's fields as slices (platform/layouts.py X_REF)
V_HAT, RG_HAT, H_HAT, QJ_HAT = (X_REF[name] for name in ("v_hat", "rg_hat", "h_hat", "qj_hat"))
#: A foot whose sphere bottom is lower than this (m) counts as in contact in a reference.
CONTACT_HEIGHT = 0.01
JOINT_LIMIT_TOLERANCE = 1e-3  # rad


class ClipError(ValueError):
    """A malformed clip: the message names the file and the field."""


@dataclasses.dataclass(frozen=True)
class Clip:
    name: str
    source: str
    fps: float
    loop: bool
    base_pos: np.ndarray  # (T, 3)
    base_quat: np.ndarray  # (T, 4) w x y z
    joint_pos: np.ndarray  # (T, 12)
    skill: str = "locomotion"
    #: in memory only (not saved): reference state initialization starts on frames 0 .. start_frames - 1
    #: only (None: every frame a step can follow). A clip continued past its end (``continued_clip``)
    #: keeps its RSI starts on the original frames.
    start_frames: int | None = None

    @property
    def num_frames(self) -> int:
        return int(self.base_pos.shape[0])

    @property
    def start_span(self) -> int:
        """Frames reference state initialization may start on: ``start_frames``, else every frame a step
        can follow (all of a looping clip, all but the last of another)."""
        if self.start_frames is not None:
            return int(self.start_frames)
        return self.num_frames if self.loop else self.num_frames - 1

    @property
    def duration(self) -> float:
        return self.num_frames / self.fps

    def validate(self, origin: str = "<memory>") -> "Clip":
        """Raise ClipError naming ``origin`` and the field if anything is malformed."""
        validate(self, origin)
        return self


@dataclasses.dataclass(frozen=True)
class ClipFeatures:
    """Everything derived from a clip, at the clip's fps. Shapes use T frames."""

    x_ref: np.ndarray  # (T, 19)
    base_lin_vel: np.ndarray  # (T, 3) world frame, m/s
    base_ang_vel: np.ndarray  # (T, 3) trunk frame, rad/s
    joint_vel: np.ndarray  # (T, 12) rad/s
    foot_pos: np.ndarray  # (T, 4, 3) foot-sphere centres, world frame
    foot_contact: np.ndarray  # (T, 4) bool


def _fail(origin: str, field: str, why: str) -> ClipError:
    return ClipError(f"clip {origin}: field '{field}' {why}")


def validate(clip: Clip, origin: str = "<memory>") -> None:
    """Check shapes, finite values, unit quaternions and joint limits."""
    if clip.source not in SOURCES:
        raise _fail(origin, "source", f"is {clip.source!r}; allowed: {', '.join(SOURCES)}")
    if not (np.isfinite(clip.fps) and clip.fps > 0):
        raise _fail(origin, "fps", f"must be a positive number, got {clip.fps}")
    t = clip.base_pos.shape[0] if clip.base_pos.ndim == 2 else -1
    for field, width in (("base_pos", 3), ("base_quat", 4), ("joint_pos", go1.NUM_JOINTS)):
        arr = getattr(clip, field)
        if arr.ndim != 2 or arr.shape[1] != width:
            raise _fail(origin, field, f"must have shape (T, {width}), got {arr.shape}")
        if arr.shape[0] != t:
            raise _fail(origin, field, f"has {arr.shape[0]} frames but base_pos has {t}")
        if not np.all(np.isfinite(arr)):
            bad = int(np.argwhere(~np.isfinite(arr))[0, 0])
            raise _fail(origin, field, f"has a non-finite value at frame {bad}")
    if t < 2:
        raise _fail(origin, "base_pos", f"needs at least 2 frames, got {t}")
    norms = np.linalg.norm(clip.base_quat, axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-3):
        bad = int(np.argmax(np.abs(norms - 1.0)))
        raise _fail(origin, "base_quat", f"is not a unit quaternion at frame {bad} (norm {norms[bad]:.4f})")
    low = clip.joint_pos < go1.JOINT_LOWER - JOINT_LIMIT_TOLERANCE
    high = clip.joint_pos > go1.JOINT_UPPER + JOINT_LIMIT_TOLERANCE
    if np.any(low | high):
        frame, joint = (int(i) for i in np.argwhere(low | high)[0])
        raise _fail(
            origin,
            "joint_pos",
            f"violates the limit of {go1.JOINT_NAMES[joint]} at frame {frame}: "
            f"{clip.joint_pos[frame, joint]:.3f} not in [{go1.JOINT_LOWER[joint]}, {go1.JOINT_UPPER[joint]}]",
        )


def finite_difference(f: np.ndarray, dt: float) -> np.ndarray:
    """d f / dt (T, ...) of samples every dt s: central inside, one-sided at the ends (np.gradient's numbers,
    without its generality)."""
    out = np.empty(f.shape)
    out[1:-1] = (f[2:] - f[:-2]) / (2.0 * dt)
    out[0] = (f[1] - f[0]) / dt
    out[-1] = (f[-1] - f[-2]) / dt
    return out


def reference_frames(base_pos: np.ndarray, base_quat: np.ndarray, joint_pos: np.ndarray, fps: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """x_ref (T, 19) and the velocities it comes from of a frame sequence (T >= 2), by finite differences
    (central inside, one-sided at the ends): (x_ref, base_lin_vel (T, 3) world, base_ang_vel (T, 3) trunk
    frame, joint_vel (T, 12)). Row t depends on frames t - 1, t, t + 1 only (the state machine derives its
    look-ahead a few frames at a time with it, so it is written in few numpy calls)."""
    dt = 1.0 / fps
    quat = quat_normalize(base_quat)
    base_lin_vel = finite_difference(base_pos, dt)
    base_ang_vel = quat_log_angular_velocity(quat, dt)
    joint_vel = finite_difference(joint_pos, dt)
    rot = quat_to_matrix(quat)
    yaw = np.arctan2(rot[:, 1, 0], rot[:, 0, 0])  # the heading: the horizontal part of the trunk x axis
    c, s = np.cos(yaw), np.sin(yaw)
    x_ref = np.empty((len(base_pos), X_REF_DIM))
    x_ref[:, V_HAT.start] = c * base_lin_vel[:, 0] + s * base_lin_vel[:, 1]  # forward
    x_ref[:, V_HAT.start + 1] = -s * base_lin_vel[:, 0] + c * base_lin_vel[:, 1]  # lateral
    x_ref[:, V_HAT.start + 2] = np.einsum("tij,tj->ti", rot, base_ang_vel)[:, 2]  # yaw rate: (R omega)_z
    x_ref[:, RG_HAT] = -rot[:, 2, :]  # gravity in the trunk frame: R^T (0, 0, -1)
    x_ref[:, H_HAT] = base_pos[:, 2:3]
    x_ref[:, QJ_HAT] = joint_pos
    return x_ref, base_lin_vel, base_ang_vel, joint_vel


def derive(clip: Clip) -> ClipFeatures:
    """Velocities, x_ref, foot positions and contacts of a clip, by finite differences."""
    x_ref, base_lin_vel, base_ang_vel, joint_vel = reference_frames(clip.base_pos, clip.base_quat, clip.joint_pos, clip.fps)
    foot_pos = feet_in_world(clip.base_pos, quat_normalize(clip.base_quat), clip.joint_pos)
    foot_contact = foot_pos[..., 2] - go1.FOOT_RADIUS < CONTACT_HEIGHT
    return ClipFeatures(x_ref, base_lin_vel, base_ang_vel, joint_vel, foot_pos, foot_contact)


def save(clip: Clip, path: str | os.PathLike, extra: dict[str, np.ndarray] | None = None, compress: bool = False) -> Path:
    """Write a clip whole (temp file in the same folder, then rename).

    ``extra``: more named arrays to store beside the clip (e.g. a synthesized reference's
    per-frame labels); :func:`load` ignores them. ``compress``: a deflated .npz (np.savez_compressed,
    lossless; :func:`load` reads both kinds).
    """
    clip.validate(str(path))
    path = Path(path)
    if path.is_dir():
        raise ClipError(f"clip {path}: is a folder; expected the path of a .npz file to write")
    with written_whole(path, ".npz.tmp") as tmp, open(tmp, "wb") as f:
        (np.savez_compressed if compress else np.savez)(
            f,
            name=np.array(clip.name),
            source=np.array(clip.source),
            skill=np.array(clip.skill),
            fps=np.array(float(clip.fps)),
            loop=np.array(bool(clip.loop)),
            base_pos=clip.base_pos.astype(np.float64),
            base_quat=clip.base_quat.astype(np.float64),
            joint_pos=clip.joint_pos.astype(np.float64),
            **(extra or {}),
        )
    return path


_REQUIRED = ("name", "source", "fps", "loop", "base_pos", "base_quat", "joint_pos")
#: what :func:`load` reads a file as, for its error messages
NPZ_CLIP = "a clip .npz file (platform/motion/clip.py: name, source, fps, loop, base_pos, base_quat, joint_pos)"


def _text_field(data: Mapping[str, np.ndarray], key: str, path: Path) -> str:
    """A 0-d string field of a clip file."""
    value = data[key]
    if value.ndim != 0 or value.dtype.kind not in "US":
        raise _fail(str(path), key, f"must be a string, got {value.dtype} of shape {value.shape}")
    return str(value)


def _number_field(data: Mapping[str, np.ndarray], key: str, path: Path) -> float:
    """A 0-d real number field of a clip file (a bool or a string is refused, not converted)."""
    value = data[key]
    if value.ndim != 0 or value.dtype.kind not in "iuf":
        raise _fail(str(path), key, f"must be a number, got {value.dtype} of shape {value.shape} ({_shown(value)})")
    return float(value)


def _flag_field(data: Mapping[str, np.ndarray], key: str, path: Path) -> bool:
    """A 0-d boolean field of a clip file: numpy bool, or an integer 0 or 1; a string such as 'False' is
    refused (bool('False') would read as True)."""
    value = data[key]
    if value.ndim == 0 and (value.dtype.kind == "b" or (value.dtype.kind in "iu" and int(value) in (0, 1))):
        return bool(value)
    raise _fail(str(path), key, f"must be a boolean (True/False), got {value.dtype} of shape {value.shape} ({_shown(value)})")


def _array_field(data: Mapping[str, np.ndarray], key: str, path: Path) -> np.ndarray:
    """A real-valued array field of a clip file as float64."""
    value = data[key]
    if value.dtype.kind not in "iuf":
        raise _fail(str(path), key, f"must hold numbers, got {value.dtype}")
    return np.asarray(value, dtype=np.float64)


def _shown(value: np.ndarray) -> str:
    """A short display of a field's value for an error message."""
    return repr(value.item()) if value.ndim == 0 else f"{value.size} values"


def load(path: str | os.PathLike) -> Clip:
    """Read and validate a clip; a malformed file raises ClipError naming file and field."""
    path = Path(path)
    raw = read_bytes(path, "clip", ClipError, NPZ_CLIP)
    if not raw.startswith(b"PK"):  # the zip archive's signature, which every .npz starts with
        raise ClipError(f"clip {path}: not an .npz file (no zip archive, {len(raw)} bytes); expected {NPZ_CLIP}")
    try:
        data = np.load(io.BytesIO(raw), allow_pickle=False)
        files = list(data.files)
        arrays = {k: data[k] for k in files if k in _REQUIRED or k == "skill"}
    except Exception as exc:  # zip, format or pickle errors from a corrupt file
        raise ClipError(f"clip {path}: not a readable .npz clip ({exc}); expected {NPZ_CLIP}") from None
    missing = [k for k in _REQUIRED if k not in files]
    if missing:
        raise ClipError(f"clip {path}: missing field(s) {', '.join(missing)}; a clip needs {', '.join(_REQUIRED)}")
    clip = Clip(
        name=_text_field(arrays, "name", path),
        source=_text_field(arrays, "source", path),
        fps=_number_field(arrays, "fps", path),
        loop=_flag_field(arrays, "loop", path),
        base_pos=_array_field(arrays, "base_pos", path),
        base_quat=_array_field(arrays, "base_quat", path),
        joint_pos=_array_field(arrays, "joint_pos", path),
        skill=_text_field(arrays, "skill", path) if "skill" in arrays else "locomotion",
    )
    return clip.validate(str(path))


def resample(clip: Clip, fps: float = 100.0) -> Clip:
    """Resample to ``fps`` (linear in positions and joints, normalized lerp in quaternions)."""
    if abs(clip.fps - fps) < 1e-9:
        return clip
    t_src = np.arange(clip.num_frames) / clip.fps
    n = max(2, int(np.floor(t_src[-1] * fps + 1e-9)) + 1)
    t_dst = np.arange(n) / fps

    def lerp(arr: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(t_dst, t_src, arr[:, k]) for k in range(arr.shape[1])], axis=-1)

    quat = clip.base_quat.copy()
    flip = np.cumprod(np.concatenate([[1.0], np.sign(np.sum(quat[1:] * quat[:-1], axis=1) + 1e-12)]))
    quat = quat * flip[:, None]
    return dataclasses.replace(
        clip,
        fps=float(fps),
        start_frames=None if clip.start_frames is None else max(1, int(round(clip.start_frames * fps / clip.fps))),
        base_pos=lerp(clip.base_pos),
        base_quat=quat_normalize(lerp(quat)),
        joint_pos=lerp(clip.joint_pos),
    )
