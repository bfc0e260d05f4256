"""The report's figures, after the paper's Figs. 5-9 (matplotlib, Agg backend, PNG files).

Every function takes plain arrays or evaluation objects, writes one PNG whole (temp + rename)
and returns its path.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from platform import go1  # noqa: E402
from evals.tracking import ScenarioEval  # noqa: E402
from evals.metrics import METRICS  # noqa: E402
from evals.rollout import pitch_up_rad  # noqa: E402
from platform.files import written_whole  # noqa: E402
from platform.motion.clip import QJ_HAT, derive  # noqa: E402

FR_JOINTS = (0, 1, 2)  # FR hip abduction, thigh, calf (joint order FR FL RR RL)
FR_NAMES = ("FR abduction", "FR hip (thigh)", "FR knee (calf)")
LEG_NAMES = ("FR", "FL", "HR", "HL")
METRIC_LABELS = {"velocity": "velocity RMSE (m/s)", "joint": "joint RMSE (rad)", "posture": "posture RMSE (rad)"}
BIN_COLORS = ("tab:green", "tab:orange", "tab:red", "tab:gray")
CURVE_SMOOTHING = 50  # iterations in the trailing mean drawn over a per-iteration training curve


def save_figure(fig: plt.Figure, path: Path) -> Path:
    """Write ``fig`` to ``path`` whole and close it."""
    path = Path(path)
    try:
        with written_whole(path, ".png.tmp") as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    finally:
        plt.close(fig)
    return path


def _shade_bins(ax: plt.Axes, edges: Sequence[float], names: Sequence[str]) -> None:
    for k, name in enumerate(names):
        ax.axhspan(edges[k], edges[k + 1], color=BIN_COLORS[k % len(BIN_COLORS)], alpha=0.08, lw=0)
        ax.text(0.995, edges[k + 1], f" {name} ", transform=ax.get_yaxis_transform(), ha="right", va="top", fontsize=7)


def fig7_predictability(
    x_ref: np.ndarray,
    errors: np.ndarray,
    predict: Any,
    n_in: int,
    instants: dict[str, int],
    edges: Sequence[float],
    bin_names: Sequence[str],
    path: Path,
    dt: float = 0.01,
    transitions: np.ndarray | None = None,
) -> Path:
    """Fig. 7: (a) prediction error over time; (b, c) predicted vs actual FR joints at the instants.

    Args:
        x_ref: (T, 19) the reference; errors: (T,) its per-step prediction error.
        predict: callable (W, n_in, 19) -> (W, M, 19), the fitted model's ``predict``.
        instants: label -> step, e.g. {"periodic": 1341, "transition": 992}.
        transitions: optional (T,) bool, frames the state machine spent in a transition clip (shaded).
    """
    fig = plt.figure(figsize=(11, 7))
    grid = fig.add_gridspec(2, len(instants), height_ratios=(1, 1.2), hspace=0.35)
    ax = fig.add_subplot(grid[0, :])
    t = np.arange(len(errors)) * dt
    ax.plot(t, errors, lw=1.0, color="k")
    _shade_bins(ax, edges, bin_names)
    if transitions is not None and np.any(transitions):
        ax.fill_between(t, 0, 1, where=transitions[: len(t)], transform=ax.get_xaxis_transform(),
                        color="tab:blue", alpha=0.12, lw=0, label="transition clip")
        ax.legend(fontsize=7, loc="upper left")
    ax.set(xlabel="time (s)", ylabel="prediction error", title="(a) predictability of the reference")
    ax.set_ylim(0, max(float(np.nanmax(errors)) * 1.05 if np.isfinite(errors).any() else 0.0, edges[-1]))
    for k, (label, step) in enumerate(instants.items()):
        ax.axvline(step * dt, color=f"C{k + 1}", ls="--", lw=1)
        _plot_window(fig.add_subplot(grid[1, k]), x_ref, predict, n_in, step, f"({chr(98 + k)}) {label}, T = {step * dt:.2f} s", dt)
    return save_figure(fig, path)


def _plot_window(ax: plt.Axes, x_ref: np.ndarray, predict: Any, n_in: int, step: int, title: str, dt: float) -> None:
    given_idx = np.clip(np.arange(step - n_in + 1, step + 1), 0, len(x_ref) - 1)
    pred = predict(x_ref[given_idx][None])[0]
    m = pred.shape[0]
    future_idx = np.clip(np.arange(step + 1, step + m + 1), 0, len(x_ref) - 1)
    tt = (np.arange(step - 10, step + m + 1)).clip(0, len(x_ref) - 1)
    for j, (joint, name) in enumerate(zip(FR_JOINTS, FR_NAMES)):
        col = QJ_HAT.start + joint
        ax.plot(tt * dt, x_ref[tt, col], color=f"C{j}", lw=1.2, label=f"{name} actual")
        ax.plot(future_idx * dt, pred[:, col], color=f"C{j}", ls="--", lw=1.5, label=f"{name} predicted")
        ax.plot(given_idx * dt, x_ref[given_idx, col], "o", color=f"C{j}", ms=3)
    ax.set(xlabel="time (s)", ylabel="joint position (rad)", title=title)
    ax.legend(fontsize=6, ncol=2, loc="center left")


def fig8_horizon(tables: dict[str, Any], bin_names: Sequence[str], path: Path) -> Path:
    """Fig. 8: RMSE of velocity, joints and posture against horizon, one line per bin (bars: seeds)."""
    horizons = tables["horizons"]
    fig, axes = plt.subplots(1, len(METRICS), figsize=(13, 3.8), layout="constrained")
    for ax, metric in zip(axes, METRICS):
        for k, name in enumerate(bin_names):
            y = np.array([_num(tables["rmse"][metric][str(h)][name]) for h in horizons])
            err = np.array([_num(tables["rmse_std_seeds"][metric][str(h)][name]) for h in horizons])
            ax.errorbar(horizons, y, yerr=np.nan_to_num(err), marker="o", capsize=3, color=BIN_COLORS[k], label=name)
        ax.set_xscale("log", base=2)
        ax.set_xticks(horizons, [str(h) for h in horizons])
        ax.set(xlabel="reference horizon N (frames)", ylabel=METRIC_LABELS[metric], title=f"({chr(97 + METRICS.index(metric))}) {metric}")
        ax.grid(alpha=0.3)
    axes[0].legend(title="predictability", fontsize=8)
    return save_figure(fig, path)


def _num(v: float | None) -> float:
    return float("nan") if v is None else float(v)


def fig9_kick(short: ScenarioEval, long: ScenarioEval, path: Path) -> Path:
    """Fig. 9: kick with a short and a long horizon: trunk pitch and FR joint targets vs reference
    (episode 0 of the first seed of each)."""
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6), layout="constrained")
    ref_log = short.logs[0]
    for ev, style in ((short, "-"), (long, "--")):
        log = ev.logs[0]
        alive = log.alive[0]
        t = np.arange(log.num_steps)[alive] * log.dt
        label = f"N = {ev.horizon}"
        axes[0].plot(t, np.degrees(pitch_up_rad(log.r_g[0, alive])), style, label=label)
        targets = ev.joint_targets(log)[0, alive]
        for j, joint in enumerate(FR_JOINTS):
            axes[j + 1].plot(t, targets[:, joint], style, label=f"{label} target q_des")
    t_ref = np.arange(ref_log.num_steps)[ref_log.alive[0]] * ref_log.dt
    ref = ref_log.reference[0, ref_log.alive[0]]
    axes[0].plot(t_ref, np.degrees(pitch_up_rad(ref[:, 3:6])), "k:", label="reference")
    axes[0].set(title="(a) trunk pitch", ylabel="pitch, nose up (deg)")
    for j, joint in enumerate(FR_JOINTS):
        axes[j + 1].plot(t_ref, ref[:, QJ_HAT.start + joint], "k:", label="reference")
        axes[j + 1].set(title=f"({chr(98 + j)}) {FR_NAMES[j]}", ylabel="position (rad)")
    for ax in axes:
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=7)
    return save_figure(fig, path)


def fig5_gait(ev: ScenarioEval, path: Path) -> Path:
    """Fig. 5: forward trunk velocity vs reference, and the robot's foot contacts (blocks) against
    the reference's foot heights (curves); episode 0 of the first seed."""
    log = ev.logs[0]
    alive = log.alive[0]
    t = np.arange(log.num_steps)[alive] * log.dt
    feats = derive(ev.reference)
    height = feats.foot_pos[..., 2] - go1.FOOT_RADIUS
    idx = np.clip(np.where(log.clip_time[0] >= 0, log.clip_time[0], np.arange(1, log.num_steps + 1)), 0, len(height) - 1)
    fig, (ax_v, ax_c) = plt.subplots(2, 1, figsize=(11, 6), sharex=True, gridspec_kw={"height_ratios": (1, 1.3)})
    ax_v.plot(t, log.velocity[0, alive, 0], label="robot")
    ax_v.plot(t, log.velocity_ref[0, alive, 0], "k--", label="reference")
    ax_v.set(ylabel="forward velocity (m/s)", title=f"(b) {ev.scenario}, N = {ev.horizon}")
    ax_v.legend(fontsize=8)
    for leg in range(4):
        base = 3 - leg
        contact = log.foot_contact[0, alive, leg]
        ax_c.fill_between(t, base, base + 0.8 * contact, step="mid", color=f"C{leg}", alpha=0.5, lw=0)
        ax_c.plot(t, base + np.clip(height[idx[alive], leg] / 0.1, 0, 1) * 0.8, "k", lw=0.8)
    ax_c.set_yticks([3.4, 2.4, 1.4, 0.4], LEG_NAMES)
    ax_c.set(xlabel="time (s)", title="(c) foot contacts (blocks: robot; curves: reference foot height, 0-10 cm)")
    return save_figure(fig, path)


def fig6_learning(curves: dict[str, list[dict[str, float]]], skills: Sequence[str], path: Path) -> Path:
    """Fig. 6: learning curves (per-skill episode return, or mean reward) against frames, per run, each under
    its CURVE_SMOOTHING-iteration trailing mean."""
    fig, axes = plt.subplots(1, len(skills), figsize=(4.5 * len(skills), 3.5), squeeze=False, layout="constrained")
    for ax, skill in zip(axes[0], skills):
        for i, (run, rows) in enumerate(curves.items()):  # one colour per run in every panel
            key = f"{skill}/episode_return"
            pts = [(r["frames"], r[key]) for r in rows if key in r and "frames" in r]
            if not pts:
                continue
            x, y = np.array(pts).T
            ax.plot(x, trailing_mean(y), label=run, color=f"C{i % 10}")
        ax.set(xlabel="frames", ylabel="episode return", title=skill)
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7)
    return save_figure(fig, path)


def trailing_mean(values: np.ndarray, window: int = CURVE_SMOOTHING) -> np.ndarray:
    """Mean of each value and the up to ``window - 1`` before it (fewer at the start): (N,) -> (N,)."""
    values = np.asarray(values, dtype=float)
    sums = np.cumsum(np.concatenate([[0.0], values]))
    counts = np.minimum(np.arange(1, len(values) + 1), window)
    return (sums[1:] - sums[np.arange(len(values)) + 1 - counts]) / counts
