"""Dog motion-capture keypoint files (../shared/mocap/README.md) and their axis conversion.

A ``*_joint_pos.txt`` file holds one frame per line at 60 fps: 27 skeleton joints x (x, y, z)
world positions in metres, comma-separated, in the capture tool's axes (Unity: left-handed,
y up, z the initial direction of travel). :func:`load_keypoints` parses it and converts the
points to the project's right-handed frame (z up, x forward, y left).

The conversion for the Unity axes (x right, y up, z forward) is
``(x, y, z)_project = (z_u, -x_u, y_u)``: a reflection (determinant -1), which is what turns a
left-handed frame into a right-handed one. It is verified on the turns of dog_walk09 listed in
the README: the left turn (frames ~1085-1124) comes out with a positive yaw rate, the right
turn (~2404-2450) with a negative one (tests/test_retarget.py).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from platform.motion.inputs import read_text

NUM_KEYPOINTS = 27
CAPTURE_FPS = 60.0

#: Maps from capture axes to the project's (x forward, y left, z up): rows are project axes.
AXES: dict[str, np.ndarray] = {
    # Unity, left-handed: x right, y up, z forward.
    "unity_left_handed": np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    # a right-handed y-up capture with z forward: x is then left.
    "right_handed_y_up": np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
}


class MocapError(ValueError):
    """A malformed keypoint file: the message names the file, the line and what is wrong."""


@dataclasses.dataclass(frozen=True)
class Keypoints:
    """Captured keypoints in the project frame.

    positions: (T, 27, 3) metres, world, z up, x the initial direction of travel.
    fps: frames per second of ``positions``.
    """

    name: str
    positions: np.ndarray
    fps: float = CAPTURE_FPS

    @property
    def num_frames(self) -> int:
        return int(self.positions.shape[0])


def convert_axes(points: np.ndarray, axes: str = "unity_left_handed") -> np.ndarray:
    """Capture-frame points (..., 3) -> project frame (..., 3)."""
    if axes not in AXES:
        raise MocapError(f"unknown capture axes {axes!r}; allowed: {', '.join(AXES)}")
    return np.einsum("ij,...j->...i", AXES[axes], points)


def _parse_line(text: str, path: Path, line_no: int) -> np.ndarray:
    fields = [f.strip() for f in text.split(",")]
    if fields and fields[-1] == "":
        fields = fields[:-1]  # tolerate a trailing comma
    if len(fields) != 3 * NUM_KEYPOINTS:
        raise MocapError(
            f"{path}: line {line_no}: expected {3 * NUM_KEYPOINTS} comma-separated numbers "
            f"(27 joints x xyz), got {len(fields)}"
        )
    try:
        values = np.array([float(f) for f in fields])
    except ValueError:
        bad = next(i for i, f in enumerate(fields) if not _is_float(f))
        raise MocapError(f"{path}: line {line_no}: field {bad + 1} is {fields[bad]!r}, not a number") from None
    if not np.all(np.isfinite(values)):
        bad = int(np.argwhere(~np.isfinite(values))[0, 0])
        raise MocapError(f"{path}: line {line_no}: field {bad + 1} is not finite ({fields[bad]})")
    return values


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


#: what :func:`read_keypoint_file` reads a file as, for its error messages
KEYPOINT_TEXT = "a text file of frames, one a line, 81 comma-separated numbers each (27 joints x xyz, ../shared/mocap/README.md)"


def read_keypoint_file(path: str | os.PathLike) -> np.ndarray:
    """Raw keypoints (T, 27, 3) in the capture's own axes; MocapError on a malformed file."""
    path = Path(path)
    text = read_text(path, "keypoint file", MocapError, KEYPOINT_TEXT)
    rows = [_parse_line(line, path, line_no) for line_no, line in enumerate(text.split("\n"), start=1) if line.strip()]
    if len(rows) < 2:
        raise MocapError(f"{path}: needs at least 2 frames, got {len(rows)}; expected {KEYPOINT_TEXT}")
    return np.stack(rows).reshape(-1, NUM_KEYPOINTS, 3)


def check_keypoints(keypoints: Keypoints, max_abs_m: float, max_speed_mps: float, roles: Mapping[int, str] | None = None) -> None:
    """MocapError naming the frame (0-based) and keypoint of the first impossible value: a non-finite
    coordinate, one farther than ``max_abs_m`` from the origin along an axis (m), or a keypoint moving
    faster than ``max_speed_mps`` between two frames (m/s: a wild frame jumps in and out). ``roles``
    names keypoints in the message (e.g. {10: "toe FR"})."""
    pos = keypoints.positions
    roles = roles or {}
    label = lambda k: f"keypoint {k}" + (f" ({roles[k]})" if k in roles else "")  # noqa: E731
    where = f"keypoints of {keypoints.name}"
    if pos.ndim != 3 or pos.shape[1:] != (NUM_KEYPOINTS, 3) or len(pos) < 2:
        raise MocapError(f"{where}: positions must have shape (T >= 2, {NUM_KEYPOINTS}, 3), got {pos.shape}")
    bad = ~np.isfinite(pos).all(axis=-1)
    if bad.any():
        t, k = (int(i) for i in np.argwhere(bad)[0])
        raise MocapError(f"{where}: frame {t}, {label(k)}: non-finite coordinate {pos[t, k].tolist()}")
    far = np.abs(pos).max(axis=-1) > max_abs_m
    if far.any():
        t, k = (int(i) for i in np.argwhere(far)[0])
        raise MocapError(
            f"{where}: frame {t}, {label(k)}: coordinate {np.abs(pos[t, k]).max():.4g} m from the origin; "
            f"allowed: within {max_abs_m:g} m ({int(far.sum())} keypoint(s) beyond it in all)"
        )
    speed = np.linalg.norm(np.diff(pos, axis=0), axis=-1) * keypoints.fps  # (T - 1, 27) m/s
    fast = speed > max_speed_mps
    if fast.any():
        t, k = (int(i) for i in np.argwhere(fast)[0])
        raise MocapError(
            f"{where}: frame {t + 1}, {label(k)}: jumps {speed[t, k] / keypoints.fps:.4g} m from frame {t} "
            f"({speed[t, k]:.4g} m/s); allowed: at most {max_speed_mps:g} m/s ({int(fast.sum())} jump(s) in all)"
        )


def load_keypoints(
    path: str | os.PathLike, axes: str = "unity_left_handed", fps: float = CAPTURE_FPS
) -> Keypoints:
    """Parse a ``*_joint_pos.txt`` file and convert it to the project frame."""
    path = Path(path)
    name = path.name.removesuffix(".txt").removesuffix("_joint_pos")
    return Keypoints(name=name, positions=convert_axes(read_keypoint_file(path), axes), fps=fps)
