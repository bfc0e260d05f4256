"""`python -m platform.motion {retarget,stats,show,render} ...`: make and inspect clips.

- ``retarget KEYPOINTS.txt --out CLIP.npz [--config FILE] [--force]``: dog keypoints -> Go1 clip; the
  JSON object printed (foot_rmse_m, unreachable_fraction, max_joint_limit_violation_rad,
  min_foot_height_m, frames, ...) is held to the config's bars: a clip that misses one is not written
  and the command exits non-zero naming the figures (``--force`` writes it and lists them).
- ``stats CLIP.npz``: one JSON object of clip statistics (:func:`clip_stats`).
- ``show CLIP_OR_REF --out DIR``: PNG plots (platform/motion/plots.py).
- ``render CLIP --out FILE.mp4``: MP4 of the kinematic replay (platform/motion/render.py).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from platform import go1
from platform.cli import OneLineArgumentParser, bad_input_as_one_line
from platform.motion.clip import Clip, ClipError, derive, load, save
from platform.motion.mocap import MocapError
from platform.motion.plots import contact_runs, write_all
from platform.motion.retarget import RetargetConfig, load_section, retarget_failures, retarget_file
from platform.motion.rotations import quat_to_matrix, yaw_of
from platform.motion.segmentation import SegmentationConfig, label_frames

#: extra arrays of a synthesized reference that ``show`` plots, by the names they may carry
#: (state_machine.save_reference writes ``label_<name>``): numeric (T, k) commands ...
COMMAND_KEYS = ("label_command_velocity", "command_velocity", "commanded_velocity", "command", "commands")
#: ... and (T,) string labels
LABEL_KEYS = ("label_command", "label_state", "state", "states", "labels", "label_label")


def clip_stats(clip: Clip) -> dict[str, Any]:
    """Statistics a user checks a clip by (units in the names).

    forward_displacement_m: trunk displacement along the first frame's heading; max_pitch_deg:
    the largest nose-up angle of the trunk's x axis above the horizontal (min_pitch_deg: the
    lowest, negative is nose down); max_foot_height_m: per foot in joint order, sphere bottom
    above the ground (z = 0); stance_slip_m: mean horizontal path length of a foot during one
    contact phase (stance_slip_max_m: the largest); contact as in clip.derive (bottom < 0.01 m).
    """
    f = derive(clip)
    yaw0 = float(yaw_of(clip.base_quat[0]))
    disp = clip.base_pos[-1, :2] - clip.base_pos[0, :2]
    pitch_up = np.degrees(np.arcsin(np.clip(quat_to_matrix(clip.base_quat)[:, 2, 0], -1.0, 1.0)))
    slips = _stance_slips(f.foot_pos, f.foot_contact)
    return {
        "name": clip.name,
        "source": clip.source,
        "skill": clip.skill,
        "frames": clip.num_frames,
        "fps": clip.fps,
        "duration_s": clip.duration,
        "mean_forward_speed_mps": float(f.x_ref[:, 0].mean()),
        "mean_yaw_rate_radps": float(f.x_ref[:, 2].mean()),
        "forward_displacement_m": float(disp @ np.array([np.cos(yaw0), np.sin(yaw0)])),
        "max_pitch_deg": float(pitch_up.max()),
        "min_pitch_deg": float(pitch_up.min()),
        "mean_height_m": float(clip.base_pos[:, 2].mean()),
        "max_foot_height_m": (f.foot_pos[..., 2] - go1.FOOT_RADIUS).max(axis=0).tolist(),
        "min_foot_height_m": float((f.foot_pos[..., 2] - go1.FOOT_RADIUS).min()),
        "contact_fraction": f.foot_contact.mean(axis=0).tolist(),
        "stance_slip_m": float(np.mean(slips)) if slips else 0.0,
        "stance_slip_max_m": float(np.max(slips)) if slips else 0.0,
    }


def _stance_slips(foot_pos: np.ndarray, contact: np.ndarray) -> list[float]:
    """Horizontal path length (m) of each foot over each of its contact runs."""
    step = np.linalg.norm(np.diff(foot_pos[..., :2], axis=0), axis=-1)  # (T-1, 4)
    return [float(step[a : b - 1, leg].sum()) for leg in range(go1.NUM_LEGS) for a, b in contact_runs(contact[:, leg])]


def load_extras(path: Path) -> dict[str, np.ndarray]:
    """Arrays of an .npz beyond the clip fields (e.g. a reference's per-frame command and state)."""
    with np.load(path, allow_pickle=False) as data:
        return {k: np.asarray(data[k]) for k in data.files}


def _find(extras: dict[str, np.ndarray], keys: tuple[str, ...], frames: int, kind: str) -> np.ndarray | None:
    """The first of ``keys`` present with ``frames`` rows and dtype kind ``kind`` ("f" number, "U" text)."""
    for key in keys:
        arr = extras.get(key)
        if arr is not None and arr.ndim >= 1 and len(arr) == frames:
            if (kind == "f" and np.issubdtype(arr.dtype, np.number)) or (kind == "U" and arr.dtype.kind in "US"):
                return arr
    return None


class RetargetBarError(ValueError):
    """A retargeted clip whose figures miss the config's bars (the message names them)."""


def cmd_retarget(args: argparse.Namespace) -> dict[str, Any]:
    settings = load_section("retarget")
    if args.config is not None:
        settings.update(load_section("retarget", args.config))
    cfg = RetargetConfig.from_mapping(settings)
    result = retarget_file(args.keypoints, cfg)
    failures = retarget_failures(result.metrics, cfg)
    if failures and not args.force:
        print(json.dumps({**result.metrics, "failures": failures, "out": None}))
        raise RetargetBarError(
            f"{args.keypoints}: the clip misses the retarget bars: {'; '.join(failures)}; not written "
            f"(--force writes it anyway)"
        )
    path = save(result.clip, args.out)
    print(f"retargeted {args.keypoints} -> {path} ({result.clip.num_frames} frames at {result.clip.fps:g} Hz)")
    for failure in failures:
        print(f"warning: {args.keypoints}: kept with --force, misses the retarget bar: {failure}", file=sys.stderr)
    return {**result.metrics, "failures": failures, "out": str(path)}


def cmd_stats(args: argparse.Namespace) -> dict[str, Any]:
    return clip_stats(load(args.clip))


def cmd_show(args: argparse.Namespace) -> dict[str, Any]:
    clip = load(args.clip)
    extras = load_extras(Path(args.clip))
    command = _find(extras, COMMAND_KEYS, clip.num_frames, "f")
    labels = _find(extras, LABEL_KEYS, clip.num_frames, "U")
    if labels is None and clip.skill == "locomotion":
        labels = label_frames(clip, SegmentationConfig.load())
    if command is not None and command.ndim == 1:
        command = command[:, None]
    files = write_all(clip, Path(args.out), command=command, labels=None if labels is None else labels.astype(str))
    return {"files": [str(p) for p in files], "command": command is not None, "labels": labels is not None}


def cmd_render(args: argparse.Namespace) -> dict[str, Any]:
    from platform.motion.render import render_clip

    path = render_clip(load(args.clip), args.out, fps=args.fps, width=args.width, height=args.height)
    return {"out": str(path), "bytes": path.stat().st_size}


def _positive(kind: type[float] | type[int]) -> Any:
    """An argparse type: a finite number of ``kind`` greater than 0 (a frame rate, a size in pixels)."""

    def parse(text: str) -> float | int:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a{'n integer' if kind is int else ' number'} > 0, got {text!r}") from None
        if not (np.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
        return value

    return parse


def parser() -> argparse.ArgumentParser:
    p = OneLineArgumentParser(prog="python -m platform.motion", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("retarget", help="dog keypoints (.txt) -> Go1 clip (.npz)")
    r.add_argument("keypoints", type=Path)
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--config", type=Path, help="YAML with a 'retarget' section overriding conf/motion/retarget.yaml")
    r.add_argument("--force", action="store_true", help="write the clip even where it misses the retarget bars")
    r.set_defaults(run=cmd_retarget)
    s = sub.add_parser("stats", help="one JSON object of clip statistics")
    s.add_argument("clip", type=Path)
    s.set_defaults(run=cmd_stats)
    sh = sub.add_parser("show", help="PNG plots of a clip or reference")
    sh.add_argument("clip", type=Path)
    sh.add_argument("--out", type=Path, required=True)
    sh.set_defaults(run=cmd_show)
    rd = sub.add_parser("render", help="MP4 of the kinematic replay")
    rd.add_argument("clip", type=Path)
    rd.add_argument("--out", type=Path, required=True)
    rd.add_argument("--fps", type=_positive(float), default=50.0)
    rd.add_argument("--width", type=_positive(int), default=640)
    rd.add_argument("--height", type=_positive(int), default=480)
    rd.set_defaults(run=cmd_render)
    return p


def main(argv: list[str] | None = None) -> None:
    """Entry of the retarget/stats/show/render subcommands; argv starts with the subcommand."""
    args = parser().parse_args(sys.argv[1:] if argv is None else argv)
    with bad_input_as_one_line(f"python -m platform.motion {args.command}", (ClipError, MocapError, ValueError, OSError)):
        result = args.run(args)
    print(json.dumps(result, allow_nan=False))


if __name__ == "__main__":
    main()
