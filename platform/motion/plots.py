"""Plots of a clip or a synthesized reference: joints, foot heights with the contact pattern
(the paper's Fig. 5c), trunk velocity against the command or the state labels, trunk path.

Each function takes the clip (and what :func:`platform.motion.clip.derive` gives) and writes one
PNG whole (temp file + rename); :func:`write_all` writes them all into a folder.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from platform import go1  # noqa: E402
from platform.motion.clip import Clip, ClipFeatures, derive  # noqa: E402
from platform.files import written_whole

FOOT_COLORS = ("tab:red", "tab:blue", "tab:orange", "tab:green")


def _save(fig: plt.Figure, path: Path) -> Path:
    """Write a figure whole: render into a temp file in the same folder, then rename."""
    try:
        with written_whole(path, ".png.tmp") as tmp:
            fig.savefig(tmp, format="png", dpi=110)
    finally:
        plt.close(fig)
    return path


def _time(clip: Clip) -> np.ndarray:
    return np.arange(clip.num_frames) / clip.fps


def plot_joints(clip: Clip, path: Path) -> Path:
    """Joint positions (rad) against time, one panel per leg, with the joint limits dashed."""
    t = _time(clip)
    fig, axes = plt.subplots(4, 1, figsize=(10, 8), sharex=True)
    for leg, ax in enumerate(axes):
        for k, kind in enumerate(go1.JOINT_KINDS):
            j = 3 * leg + k
            line, = ax.plot(t, clip.joint_pos[:, j], label=kind)
            for limit in (go1.JOINT_LOWER[j], go1.JOINT_UPPER[j]):
                if clip.joint_pos[:, j].min() - 0.3 < limit < clip.joint_pos[:, j].max() + 0.3:
                    ax.axhline(limit, color=line.get_color(), ls="--", lw=0.7)
        ax.set_ylabel(f"{go1.LEGS[leg]} (rad)")
        ax.legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{clip.name}: joint positions")
    fig.tight_layout()
    return _save(fig, path)


def contact_runs(contact: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) frame ranges of each run of True in a (T,) bool array."""
    padded = np.concatenate([[False], contact, [False]]).astype(int)
    edges = np.flatnonzero(np.diff(padded))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist()))


def plot_feet(clip: Clip, features: ClipFeatures, path: Path) -> Path:
    """Foot heights (sphere bottom above ground) and the contact pattern as blocks (Fig. 5c)."""
    t = _time(clip)
    height = features.foot_pos[..., 2] - go1.FOOT_RADIUS
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    for leg in range(go1.NUM_LEGS):
        top.plot(t, height[:, leg], color=FOOT_COLORS[leg], label=go1.LEGS[leg])
        runs = [(a / clip.fps, (b - a) / clip.fps) for a, b in contact_runs(features.foot_contact[:, leg])]
        bottom.broken_barh(runs, (go1.NUM_LEGS - 1 - leg - 0.4, 0.8), color=FOOT_COLORS[leg])
    top.set_ylabel("foot height (m)")
    top.legend(loc="upper right", ncol=4, fontsize=8)
    bottom.set_yticks(range(go1.NUM_LEGS), list(reversed(go1.LEGS)))
    bottom.set_ylim(-0.6, go1.NUM_LEGS - 0.4)
    bottom.set_xlabel("time (s)")
    bottom.set_title("contact (blocks: foot on the ground)", fontsize=9)
    fig.suptitle(f"{clip.name}: feet")
    fig.tight_layout()
    return _save(fig, path)


def _shade_labels(ax: plt.Axes, labels: Sequence[str], fps: float, legend: bool) -> None:
    """Background bands, one colour per state label ("other" grey); a legend names the colours."""
    from matplotlib.patches import Patch

    labels = np.asarray(labels)
    names = sorted(set(labels.tolist()))
    cmap = plt.get_cmap("tab10")
    colour = {n: "0.6" if n == "other" else cmap(i % 10) for i, n in enumerate(names)}
    change = np.concatenate([[0], np.flatnonzero(labels[1:] != labels[:-1]) + 1, [len(labels)]])
    for a, b in zip(change[:-1], change[1:]):
        ax.axvspan(a / fps, b / fps, color=colour[labels[a]], alpha=0.18, lw=0)
    if legend:
        handles = [Patch(color=colour[n], alpha=0.4, label=n) for n in names]
        ax.legend(handles=handles, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=min(len(names), 6), fontsize=7, frameon=False)


def plot_velocity(
    clip: Clip,
    features: ClipFeatures,
    path: Path,
    command: np.ndarray | None = None,
    labels: Sequence[str] | None = None,
) -> Path:
    """Trunk velocity (forward, lateral m/s in the yaw frame; yaw rate rad/s) against the command.

    command: (T, k) with k >= 1 columns in the order forward, lateral, yaw rate (or forward, yaw
    rate when k == 2); labels: (T,) state names shaded in the background.
    """
    t = _time(clip)
    names = ("forward (m/s)", "lateral (m/s)", "yaw rate (rad/s)")
    columns = {0: 0, 1: 1, 2: 2} if command is None or command.shape[1] != 2 else {0: 0, 2: 1}
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    for k, ax in enumerate(axes):
        ax.plot(t, features.x_ref[:, k], label="trunk")
        if command is not None and k in columns and columns[k] < command.shape[1]:
            ax.plot(t, command[:, columns[k]], "k--", label="command")
        if labels is not None:
            _shade_labels(ax, labels, clip.fps, legend=k == 0)
        ax.set_ylabel(names[k])
    if command is not None or labels is None:
        axes[1].legend(handles=axes[1].get_lines()[:2], loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{clip.name}: trunk velocity" + (" vs command" if command is not None else "") + (" (bands: state labels)" if labels is not None else ""))
    fig.tight_layout()
    return _save(fig, path)


def plot_path(clip: Clip, features: ClipFeatures, path: Path) -> Path:
    """Top view of the trunk path and the foot positions while in contact."""
    fig, ax = plt.subplots(figsize=(7, 7))
    ax.plot(clip.base_pos[:, 0], clip.base_pos[:, 1], "k-", lw=1.5, label="trunk")
    for leg in range(go1.NUM_LEGS):
        on = features.foot_contact[:, leg]
        ax.plot(features.foot_pos[on, leg, 0], features.foot_pos[on, leg, 1], ".", ms=2, color=FOOT_COLORS[leg], label=go1.LEGS[leg])
    ax.plot(*clip.base_pos[0, :2], "go", label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=8)
    ax.set_title(f"{clip.name}: top view (feet in contact)")
    fig.tight_layout()
    return _save(fig, path)


def write_all(
    clip: Clip, out_dir: Path, command: np.ndarray | None = None, labels: Sequence[str] | None = None
) -> list[Path]:
    """Write joints.png, feet.png, velocity.png and path.png into out_dir; returns their paths."""
    features = derive(clip)
    out_dir = Path(out_dir)
    return [
        plot_joints(clip, out_dir / "joints.png"),
        plot_feet(clip, features, out_dir / "feet.png"),
        plot_velocity(clip, features, out_dir / "velocity.png", command=command, labels=labels),
        plot_path(clip, features, out_dir / "path.png"),
    ]
