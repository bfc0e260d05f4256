"""Every fixed-size layout of the platform, defined once by named fields.

A :class:`Layout` is an ordered tuple of :class:`Field` (name, size, meaning and unit); offsets, slices,
the total size and the integer offsets the numba kernels read are derived from it, so that reordering or
resizing a field here moves every reader with it:

- :data:`ROBOT_STATE`: the robot's part of the policy's observation (its first numbers);
- :data:`X_REF`: one reference frame x_ref, as clips derive it and the observation's window holds it;
- :func:`observation`: the policy's observation, the robot state then ``pad_to`` reference frames;
- :data:`PRIVILEGED`: the critic's privileged state;
- :data:`MOTION_FRAME`: one frame of the state machine's pose output;
- :data:`MEASUREMENT` and :data:`TARGET`: one env's measurement and reference target, as the reward terms read them;
- :data:`STATE_COLUMNS` and :data:`KERNEL_PARAMS`: the env kernels' column table and constants.

The lowest floor of the project (numpy only): ``python -m platform.layouts`` prints every layout as a
markdown table (the package guides carry that output).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import sys
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np

from platform.files import written_whole


@dataclasses.dataclass(frozen=True)
class Field:
    """One named run of ``size`` numbers in a layout; ``doc`` says what they are and their unit."""

    name: str
    size: int
    doc: str = ""


class Layout:
    """Named fields laid end to end: ``layout["q_j"]`` is the field's slice, ``layout.offset("q_j")`` its first
    index, ``layout.dim`` the total size. Immutable; equal when the names and sizes are."""

    def __init__(self, name: str, fields: Sequence[Field]) -> None:
        names = [f.name for f in fields]
        if len(set(names)) != len(names):
            raise ValueError(f"layout {name}: repeated field names in {names}")
        if any(f.size < 1 for f in fields):
            raise ValueError(f"layout {name}: every field needs a size >= 1, got {[(f.name, f.size) for f in fields]}")
        self.name = name
        self.fields: tuple[Field, ...] = tuple(fields)
        offsets, at = {}, 0
        for f in self.fields:
            offsets[f.name] = at
            at += f.size
        self._offsets = offsets
        self.dim = at

    def __getitem__(self, name: str) -> slice:
        start = self.offset(name)
        return slice(start, start + self.field(name).size)

    def __contains__(self, name: object) -> bool:
        return name in self._offsets

    def __iter__(self) -> Iterator[str]:
        return iter(self._offsets)

    def __len__(self) -> int:
        return len(self.fields)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Layout) and self.spans() == other.spans()

    def __hash__(self) -> int:
        return hash(tuple(self.spans().items()))

    def __repr__(self) -> str:
        return f"Layout({self.name!r}, {', '.join(f'{f.name}:{f.size}' for f in self.fields)}; dim {self.dim})"

    def field(self, name: str) -> Field:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(f"layout {self.name} has no field {name!r}; its fields: {list(self._offsets)}")

    def offset(self, name: str) -> int:
        if name not in self._offsets:
            self.field(name)  # raises the KeyError that names the fields
        return self._offsets[name]

    def slices(self) -> dict[str, slice]:
        """Field name -> slice, in order."""
        return {name: self[name] for name in self._offsets}

    def spans(self) -> dict[str, tuple[int, int]]:
        """Field name -> (offset, size), in order (the form policy.json records)."""
        return {f.name: (self._offsets[f.name], f.size) for f in self.fields}

    def pack(self, parts: Mapping[str, np.ndarray], dtype: type = np.float32) -> np.ndarray:
        """One (B, dim) array of ``dtype`` from each field's (B, size) (or (B,) for a size-1 field) array, by name."""
        missing = [name for name in self._offsets if name not in parts]
        if missing:
            raise KeyError(f"layout {self.name}: no array for fields {missing}")
        first = np.asarray(parts[self.fields[0].name])
        out = np.empty((first.shape[0], self.dim), dtype=dtype)
        for f in self.fields:
            start = self._offsets[f.name]
            out[:, start : start + f.size] = np.asarray(parts[f.name]).reshape(first.shape[0], f.size)
        return out

    def markdown(self) -> str:
        """The layout as a markdown table: field, indices, size, meaning."""
        lines = [f"`{self.name}` ({self.dim} numbers)", "", "| field | indices | size | meaning |", "|---|---|---|---|"]
        for f in self.fields:
            o = self._offsets[f.name]
            lines.append(f"| `{f.name}` | {o}-{o + f.size - 1} | {f.size} | {f.doc} |")
        return "\n".join(lines) + "\n"


#: the robot state, the first numbers of the policy's observation (keys.ROBOT_STATE)
ROBOT_STATE = Layout("robot_state", [
    Field("q_j", 12, "joint positions (rad), joint order FR FL RR RL x hip thigh calf"),
    Field("dq_j", 12, "joint velocities (rad/s)"),
    Field("omega", 3, "trunk angular velocity, trunk frame (rad/s)"),
    Field("r_g", 3, "unit gravity direction in the trunk frame"),
])  # fmt: skip

#: one reference frame x_ref (platform/motion/clip.py derive), the paper's section 3.3
X_REF = Layout("x_ref", [
    Field("v_hat", 3, "forward, lateral velocity in the yaw frame (m/s), yaw rate (rad/s)"),
    Field("rg_hat", 3, "unit gravity direction in the trunk frame"),
    Field("h_hat", 1, "trunk height (m)"),
    Field("qj_hat", 12, "joint positions (rad)"),
])  # fmt: skip

#: the name of the observation's reference-window field (frames t+1 .. t+N, zero-padded to pad_to)
WINDOW = "reference_window"


@functools.lru_cache(maxsize=None)  # one Layout per pad_to: the env reads it every step
def observation(pad_to: int) -> Layout:
    """The policy's observation: :data:`ROBOT_STATE`, then ``pad_to`` frames of :data:`X_REF` (the window
    t+1 .. t+N, zeros after N: the paper's zero padding, so that every horizon shares one input size)."""
    if int(pad_to) < 1:
        raise ValueError(f"observation: pad_to must be >= 1, got {pad_to}")
    return Layout(f"observation(pad_to={int(pad_to)})", [
        *ROBOT_STATE.fields,
        Field(WINDOW, X_REF.dim * int(pad_to), f"{int(pad_to)} frames of x_ref ({X_REF.dim} numbers each), t+1 first"),
    ])  # fmt: skip


#: the critic's privileged state (keys.PRIVILEGED)
PRIVILEGED = Layout("privileged", [
    Field("lin_vel_trunk", 3, "trunk linear velocity, trunk frame (m/s)"),
    Field("height", 1, "trunk height (m)"),
    Field("friction", 1, "floor sliding friction of this episode"),
    Field("trunk_mass_scale", 1, "sampled mass scale of the trunk body"),
    Field("foot_contact", 4, "foot contact 0/1, FR FL RR RL"),
])  # fmt: skip

#: one frame of the state machine's pose output (platform/motion/state_machine.py)
MOTION_FRAME = Layout("motion_frame", [
    Field("base_pos", 3, "trunk position, world (m)"),
    Field("base_quat", 4, "trunk orientation, w x y z"),
    Field("joint_pos", 12, "joint positions (rad)"),
])  # fmt: skip

#: one env's measurement after a policy step: the env kernel writes it once per row, and the reward terms
#: (envs/rewards.py) read it
MEASUREMENT = Layout("measurement", [
    Field("v", 3, "forward, lateral velocity in the yaw frame (m/s), yaw rate (rad/s)"),
    Field("height", 1, "trunk height (m)"),
    Field("r_g", 3, "unit gravity direction in the trunk frame"),
    Field("q_j", 12, "joint positions (rad)"),
    Field("dq_j", 12, "joint velocities (rad/s)"),
    Field("omega", 3, "trunk angular velocity, trunk frame (rad/s)"),
    Field("tau", 12, "actuator torques at the last physics substep (N m)"),
    Field("dtau", 12, "torque change since the previous policy step (N m per 0.01 s)"),
])  # fmt: skip

#: what the reward compares a measurement with: the reference frame x_ref at the step's clip time, then its joint
#: velocities
TARGET = Layout("target", [*X_REF.fields, Field("dqj_hat", 12, "reference joint velocities (rad/s)")])

#: the env kernels' column table (envs/tasks/imitation.py builds it): where each quantity sits in MuJoCo's
#: qpos / qvel / sensordata rows
STATE_COLUMNS = Layout("state_columns", [
    Field("base_z", 1, "qpos: trunk height"),
    Field("quat", 4, "qpos: trunk quaternion"),
    Field("q_j", 12, "qpos: joint positions"),
    Field("lin_vel", 3, "qvel: trunk linear velocity (world)"),
    Field("omega", 3, "qvel: trunk angular velocity (trunk frame)"),
    Field("dq_j", 12, "qvel: joint velocities"),
    Field("tau", 12, "sensordata: actuator torques"),
    Field("touch", 5, "sensordata: touch of the four feet, then the trunk"),
    Field("base_xy", 2, "qpos: trunk x, y"),
])  # fmt: skip

#: the env kernels' termination constants, one float64 each (envs/kernels.py pack_params fills them by name; the
#: reward's parameters are the terms' own: envs/rewards.py)
KERNEL_PARAMS = Layout("kernel_params", [
    Field("min_height", 1, "fall: trunk lower than this (m)"),
    Field("cos_max_tilt", 1, "fall: trunk z axis below this cosine of tilt"),
    Field("trunk_contact", 1, "fall on trunk contact: 1, else 0"),
    Field("max_height_error", 1, "drift: |h - h_hat| beyond this (m)"),
    Field("max_posture_error_sq", 1, "drift: |r_g - rg_hat|^2 beyond this"),
    Field("max_joint_error_sq", 1, "drift: sum of squared joint errors beyond this (rad^2)"),
    Field("episode_steps", 1, "time limit in policy steps"),
])  # fmt: skip

#: every layout above, by name (observation at the default pad_to of conf/reference)
LAYOUTS: tuple[Layout, ...] = (ROBOT_STATE, X_REF, PRIVILEGED, MOTION_FRAME, MEASUREMENT, TARGET, STATE_COLUMNS, KERNEL_PARAMS)


def fingerprint() -> str:
    """A short hash of every layout's names and sizes: the numba cache of the env kernels, which bakes these offsets
    in, is dropped when it changes (envs/kernels.py)."""
    text = repr([(lay.name, list(lay.spans().items())) for lay in LAYOUTS])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


#: the markers around the generated tables in a markdown file (docs/design.md)
DOC_BEGIN, DOC_END = "<!-- layouts: python -m platform.layouts -->", "<!-- /layouts -->"


def markdown() -> str:
    """The tables of the layouts a reader of the observation needs, at the default pad_to (32)."""
    return "\n".join(lay.markdown() for lay in (ROBOT_STATE, X_REF, observation(32), PRIVILEGED, MOTION_FRAME))


def with_tables(text: str) -> str:
    """``text`` with the part between :data:`DOC_BEGIN` and :data:`DOC_END` replaced by :func:`markdown`."""
    if DOC_BEGIN not in text or DOC_END not in text:
        raise ValueError(f"no {DOC_BEGIN} ... {DOC_END} block to fill")
    head, rest = text.split(DOC_BEGIN, 1)
    _, tail = rest.split(DOC_END, 1)
    return f"{head}{DOC_BEGIN}\n{markdown()}{DOC_END}{tail}"


if __name__ == "__main__":
    if sys.argv[1:2] == ["--update"] and len(sys.argv) == 3:
        target = Path(sys.argv[2])
        text = with_tables(target.read_text())
        with written_whole(target) as tmp:
            tmp.write_text(text)
        print(f"{target}: layout tables written")
    else:
        print(markdown(), end="")
