"""``policy.json``: what a controller must know to run an exported policy (``python -m platform.export``).

A policy folder holds ``policy.onnx`` (the actor: normalizer, input projection, LSTM, head; the Gaussian
mean, no sampling), ``policy.json`` (this module's :class:`PolicySpec`) and ``library/`` (the motion
library the policy trained on: graph.json and the clips, for the animation state machine).

The observation layout, the action mapping and the joint order are written by the exporter from the
training code's own constants (envs/tasks/imitation.py, platform/motion/clip.py, the run's config); a
controller reads them from here and never types them again. :func:`layout_fingerprint` hashes the
fields that decide what the network's input and output mean; the exporter writes it into the ONNX
file's metadata too, so a policy.json and an ONNX file from different exports do not load together.

This module imports the standard library, numpy and the project's layouts only (a controller imports it without torch).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from platform.actions import ACTION_MODES
from platform.files import written_whole
from platform.layouts import ROBOT_STATE, WINDOW, X_REF

SPEC_FILE = "policy.json"
ONNX_FILE = "policy.onnx"
LIBRARY_DIR = "library"
FORMAT = "go1-motor-skills-policy"
VERSION = 1
NUM_JOINTS = 12
#: the observation's fields (platform/layouts.py observation; their offsets come from each policy.json)
OBS_FIELDS = (*ROBOT_STATE, WINDOW)
#: one reference frame's fields (platform/layouts.py X_REF)
FRAME_FIELDS = tuple(X_REF)
_JOINT_ARRAYS = ("default_pose", "kp", "kd", "torque_limits", "joint_lower", "joint_upper")


class PolicyFileError(ValueError):
    """A missing or malformed policy file; the one-line message names the file and the field."""


@dataclasses.dataclass(frozen=True, eq=False)
class PolicySpec:
    """An exported policy's interface. Arrays are (12,) float64 in joint order (``joint_names``; read-only as load_spec gives them).

    Compared by identity (it holds arrays); ``a.to_json() == b.to_json()`` compares two by value."""

    root: Path  # the policy folder
    joint_names: tuple[str, ...]  # FR FL RR RL x hip thigh calf
    default_pose: np.ndarray  # rad: the absolute action's base (the nominal stand)
    kp: np.ndarray  # N m / rad
    kd: np.ndarray  # N m s / rad
    torque_limits: np.ndarray  # N m
    joint_lower: np.ndarray  # rad
    joint_upper: np.ndarray  # rad
    action_mode: str  # residual: q_des = qj_hat[t+1] + scale * a; absolute: default_pose + scale * a; clipped to the joint range
    action_scale: float  # rad per unit action
    obs_dim: int
    layout: dict[str, tuple[int, int]]  # observation field -> (offset, size)
    frame_layout: dict[str, tuple[int, int]]  # reference frame field -> (offset, size)
    horizon: int  # N: reference frames t+1 .. t+N in the window
    pad_to: int  # the window's frames, zero rows beyond N
    control_hz: float  # policy steps per second (one reference frame each)
    physics_hz: float  # simulator steps per second the policy was trained at (the PD law's rate)
    lstm_layers: int
    lstm_hidden: int
    skills: tuple[str, ...]  # the skills the policy trained on
    states: tuple[str, ...]  # the state machine's states it trained on
    training: dict[str, Any]  # config, commit, iteration, frames, weights, run_dir

    @property
    def onnx_path(self) -> Path:
        return self.root / ONNX_FILE

    @property
    def library_dir(self) -> Path:
        return self.root / LIBRARY_DIR

    @property
    def frame_size(self) -> int:
        return sum(size for _, size in self.frame_layout.values())

    def field(self, name: str) -> slice:
        """The observation slice of layout field ``name`` (e.g. ``obs[spec.field("q_j")]``)."""
        offset, size = self.layout[name]
        return slice(offset, offset + size)

    def to_json(self) -> dict[str, Any]:
        """The JSON object :func:`write_spec` writes (``root`` is where it lies, not part of it)."""
        out: dict[str, Any] = {"format": FORMAT, "version": VERSION, "layout_fingerprint": layout_fingerprint(self)}
        for f in dataclasses.fields(self):
            if f.name == "root":
                continue
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                value = [float(v) for v in value]
            elif isinstance(value, tuple):
                value = list(value)
            elif f.name in ("layout", "frame_layout"):
                value = {k: [int(o), int(s)] for k, (o, s) in value.items()}
            out[f.name] = value
        return out


def layout_fingerprint(spec: PolicySpec) -> str:
    """16 hex digits of a SHA-256 over what decides the network's input and output meaning: obs_dim,
    layout, frame_layout, horizon, pad_to, action mode and scale, joint names."""
    key = {
        "obs_dim": int(spec.obs_dim),
        "layout": {k: [int(o), int(s)] for k, (o, s) in spec.layout.items()},
        "frame_layout": {k: [int(o), int(s)] for k, (o, s) in spec.frame_layout.items()},
        "horizon": int(spec.horizon),
        "pad_to": int(spec.pad_to),
        "action_mode": spec.action_mode,
        "action_scale": float(spec.action_scale),
        "joint_names": list(spec.joint_names),
    }
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def write_spec(policy_dir: str | Path, spec: PolicySpec) -> Path:
    """Write ``policy_dir/policy.json`` whole (a temp file in the folder, then renamed); returns its path."""
    path = Path(policy_dir) / SPEC_FILE
    with written_whole(path, ".json.tmp") as tmp:
        tmp.write_text(json.dumps(spec.to_json(), indent=1) + "\n")
    return path


# --- reading and checking ------------------------------------------------------------------------


class _Reader:
    """Typed reads of one policy.json object; every failure names the file and the field."""

    def __init__(self, path: Path, data: dict[str, Any]) -> None:
        self.path, self.data = path, data

    def fail(self, field: str, why: str) -> PolicyFileError:
        return PolicyFileError(f"{self.path}: field '{field}' {why}")

    def get(self, field: str) -> Any:
        if field not in self.data:
            raise self.fail(field, "is missing")
        return self.data[field]

    def integer(self, field: str, minimum: int = 1) -> int:
        value = self.get(field)
        if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
            raise self.fail(field, f"must be an integer >= {minimum}, got {value!r}")
        return value

    def positive(self, field: str) -> float:
        value = self.get(field)
        if not _is_number(value) or not math.isfinite(value) or value <= 0:
            raise self.fail(field, f"must be a finite number > 0, got {value!r}")
        return float(value)

    def names(self, field: str, length: int | None = None) -> tuple[str, ...]:
        value = self.get(field)
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            raise self.fail(field, f"must be a list of names, got {value!r}")
        if length is not None and len(value) != length:
            raise self.fail(field, f"must name {length} joints, got {len(value)}")
        if len(set(value)) != len(value):
            raise self.fail(field, f"has repeated names: {value}")
        return tuple(value)

    def joint_array(self, field: str) -> np.ndarray:
        value = self.get(field)
        if not isinstance(value, list) or len(value) != NUM_JOINTS or not all(_is_number(v) for v in value):
            got = f"{len(value)} entries" if isinstance(value, list) else repr(value)
            raise self.fail(field, f"must be a list of {NUM_JOINTS} numbers (one per joint), got {got}")
        arr = np.asarray(value, dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            raise self.fail(field, f"has a non-finite value at joint {int(np.argmin(np.isfinite(arr)))}")
        arr.setflags(write=False)
        return arr

    def layout(self, field: str, required: tuple[str, ...], total: int) -> dict[str, tuple[int, int]]:
        """A {name: [offset, size]} object holding exactly ``required``, non-overlapping, covering 0 .. total."""
        value = self.get(field)
        if not isinstance(value, dict):
            raise self.fail(field, f"must be an object of name: [offset, size], got {value!r}")
        missing, extra = [k for k in required if k not in value], sorted(set(value) - set(required))
        if missing or extra:
            raise self.fail(field, f"must hold exactly {list(required)}; missing {missing}, unknown {extra}")
        out: dict[str, tuple[int, int]] = {}
        for name in required:
            entry = value[name]
            if (not isinstance(entry, list) or len(entry) != 2 or not all(isinstance(v, int) and not isinstance(v, bool) for v in entry)
                    or entry[0] < 0 or entry[1] < 1):
                raise self.fail(f"{field}.{name}", f"must be [offset >= 0, size >= 1], got {entry!r}")
            if entry[0] + entry[1] > total:
                raise self.fail(f"{field}.{name}", f"= {entry} ends at {entry[0] + entry[1]}, past the size {total}")
            out[name] = (entry[0], entry[1])
        ordered = sorted(out.items(), key=lambda item: item[1][0])
        for (a, (oa, sa)), (b, (ob, _)) in zip(ordered, ordered[1:]):
            if oa + sa > ob:
                raise self.fail(field, f"'{a}' [{oa}, {sa}] overlaps '{b}' starting at {ob}")
        covered = sum(size for _, size in out.values())
        if covered != total:
            raise self.fail(field, f"covers {covered} numbers, not the size {total}")
        return dict(ordered)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def load_spec(policy_dir: str | Path) -> PolicySpec:
    """Read and check ``policy_dir/policy.json``; anything missing or malformed raises PolicyFileError
    naming the file and the field."""
    root = Path(policy_dir)
    path = root / SPEC_FILE
    if not path.is_file():
        raise PolicyFileError(f"{path}: no such file ({root} is not a policy folder; write one with python -m platform.export RUN_DIR --out {root})")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise PolicyFileError(f"{path}: not readable JSON ({err})") from err
    if not isinstance(data, dict):
        raise PolicyFileError(f"{path}: must hold a JSON object, got {type(data).__name__}")
    r = _Reader(path, data)
    if r.get("format") != FORMAT:
        raise r.fail("format", f"is {data['format']!r}, not {FORMAT!r}: not an exported go1 policy")
    if r.get("version") != VERSION:
        raise r.fail("version", f"is {data['version']!r}; this reader knows version {VERSION}")
    spec = _read_fields(root, r)
    if r.get("layout_fingerprint") != layout_fingerprint(spec):
        raise r.fail("layout_fingerprint", f"is {data['layout_fingerprint']!r} but the file's layout gives "
                                           f"{layout_fingerprint(spec)!r}: the layout was edited after export")
    return spec


def _read_fields(root: Path, r: _Reader) -> PolicySpec:
    arrays = {name: r.joint_array(name) for name in _JOINT_ARRAYS}
    if not np.all(arrays["joint_lower"] < arrays["joint_upper"]):
        raise r.fail("joint_lower", "must be below joint_upper at every joint")
    mode = r.get("action_mode")
    if mode not in ACTION_MODES:
        raise r.fail("action_mode", f"is {mode!r}; allowed: {', '.join(ACTION_MODES)}")
    obs_dim = r.integer("obs_dim")
    frame_layout = r.layout("frame_layout", FRAME_FIELDS, _frame_size(r))
    horizon, pad_to = r.integer("horizon"), r.integer("pad_to")
    if horizon > pad_to:
        raise r.fail("horizon", f"= {horizon} exceeds pad_to = {pad_to}")
    layout = r.layout("layout", OBS_FIELDS, obs_dim)
    window = pad_to * sum(size for _, size in frame_layout.values())
    if layout["reference_window"][1] != window:
        raise r.fail("layout.reference_window", f"has size {layout['reference_window'][1]}, not pad_to x frame size = {window}")
    training = r.get("training")
    if not isinstance(training, dict):
        raise r.fail("training", f"must be an object, got {training!r}")
    return PolicySpec(
        root=root, joint_names=r.names("joint_names", NUM_JOINTS), **arrays, action_mode=mode,
        action_scale=r.positive("action_scale"), obs_dim=obs_dim, layout=layout, frame_layout=frame_layout,
        horizon=horizon, pad_to=pad_to, control_hz=r.positive("control_hz"), physics_hz=r.positive("physics_hz"),
        lstm_layers=r.integer("lstm_layers"), lstm_hidden=r.integer("lstm_hidden"), skills=r.names("skills"),
        states=r.names("states"), training=training,
    )


def _frame_size(r: _Reader) -> int:
    """The frame size the frame layout must cover: the sum of its sizes, checked for overlaps by the layout read."""
    value = r.get("frame_layout")
    try:
        return int(sum(entry[1] for entry in value.values()))
    except (AttributeError, TypeError, IndexError):
        raise r.fail("frame_layout", f"must be an object of name: [offset, size], got {value!r}") from None
