"""A run's learning curve, <run_dir>/learning_curve.png, drawn from its metrics.jsonl.

Panels: the training reward, r_j, r_v and episode length (each iteration faint, under its trailing mean,
evals.figures.trailing_mean), the periodic evaluation's fall rate and joint RMSE; for a multi-skill run each
skill's episode return, r_j and episode length; where the run logged them (trainer.skills_every), the success
and fall rates of the trials from stand, against the required rate of conf/evaluate.yaml. The trainer draws it
when a run ends; ``python -m platform.evaluate curve RUN`` (a run still training, too) and ``bench learn`` redraw it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from evals.skills import SkillCriteria
from platform.learning.logging import read_metrics
from platform.paths import CONFIG_DIR as CONF

CURVE_KEYS = ("reward", "reward/r_j", "reward/r_v", "episode_length", "eval/fall_rate", "eval/joint_rmse_rad")


def _skills_in(rows: list[dict]) -> list[str]:
    """Skill names with per-skill reward terms in the metrics (e.g. locomotion, kick, jump)."""
    return sorted({k.split("/")[0] for m in rows for k in m if k.endswith("/reward/r_j") and k.count("/") == 2})


def _trial_skills_in(rows: list[dict]) -> list[str]:
    """Skills with in-training trials from stand in the metrics (skills/<skill>_success_rate)."""
    suffix = "_success_rate"
    return sorted({k[len("skills/"):-len(suffix)] for m in rows for k in m if k.startswith("skills/") and k.endswith(suffix)})


def _required_rate() -> float:
    """The success rate a skill must reach (conf/evaluate.yaml skills.required_rate, as bench skills reads it)."""
    return SkillCriteria.from_mapping(OmegaConf.load(CONF / "evaluate.yaml").get("skills")).required_rate


def curve_panels(rows: list[dict]) -> list[tuple[str, list[tuple[str, str | None]]]]:
    """The learning curve's panels, (title, [(metrics key, label)]): CURVE_KEYS; for a multi-skill run each
    skill's episode return, r_j and episode length; where the run logged them (trainer.skills_every), the
    success and fall rates of the trials from stand."""
    panels = [(key, [(key, None)]) for key in CURVE_KEYS]
    skills = _skills_in(rows)
    if len(skills) > 1:
        panels += [(f"{name} per skill", [(f"{s}/{key}", s) for s in skills])
                   for key, name in (("episode_return", "episode return"), ("reward/r_j", "r_j"),
                                     ("episode_length", "episode length"))]
    trials = _trial_skills_in(rows)
    if trials:
        panels += [(f"from stand: {name} (skills_every)", [(f"skills/{s}_{key}", s) for s in trials])
                   for key, name in (("success_rate", "success rate"), ("fall_rate", "fall rate"))]
    return panels


def plot_curve(run_dir: Path) -> Path:
    """<run_dir>/learning_curve.png: training reward, tracking terms and eval figures vs frames,
    plus, for a multi-skill run, each skill's episode return and joint-tracking term r_j, and where the run
    logged them (trainer.skills_every), the success and fall rates of the trials from stand."""
    import matplotlib.pyplot as plt

    from evals.figures import save_figure, trailing_mean

    rows = read_metrics(run_dir)
    titles, panels = zip(*curve_panels(rows))
    required = _required_rate() if any(t.startswith("from stand") for t in titles) else None
    nrows = -(-len(panels) // 3)
    fig, axes = plt.subplots(nrows, 3, figsize=(13, 3.25 * nrows), squeeze=False)
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    for ax, series, title in zip(axes.flat, panels, titles):
        if title.startswith("from stand: success"):
            ax.axhline(required, color="k", ls="--", lw=1, label=f"required {required:.2f}")
        for i, (key, label) in enumerate(series):
            pts = np.array([(m["frames"], m[key]) for m in rows if key in m], dtype=float).reshape(-1, 2)
            if key.startswith(("eval/", "skills/")):  # periodic figures: every point
                ax.plot(pts[:, 0], pts[:, 1], marker=".", label=label)
            elif len(pts):  # per-iteration figures: faint, under their trailing mean
                ax.plot(pts[:, 0], pts[:, 1], color=f"C{i}", alpha=0.2, lw=0.6)
                ax.plot(pts[:, 0], trailing_mean(pts[:, 1]), color=f"C{i}", label=label)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        ax.set_title(title)
        ax.set_xlabel("frames")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, run_dir / "learning_curve.png")


#: the learning-speed figure's panels: (metrics key, title); skills/ keys are the trials from stand
#: (trainer.skills_every), eval/ keys the periodic evaluation episodes (trainer.eval_every)
SPEED_PANELS = (
    ("skills/kick_success_rate", "kick from stand: success rate"),
    ("skills/jump_success_rate", "jump from stand: success rate"),
    ("skills/jump_forward_m_median", "jump from stand: median distance (m)"),
    ("eval/velocity_rmse_mps", "evaluation: velocity RMSE (m/s)"),
    ("eval/joint_rmse_rad", "evaluation: joint RMSE (rad)"),
    ("eval/fall_rate", "evaluation: fall rate"),
)


#: the learning-speed figure's x axes: name -> (label, the value of a metrics row)
SPEED_AXES = {"minutes": ("wall minutes", lambda m: m["wall_s"] / 60.0),
              "frames": ("million env frames", lambda m: m["frames"] / 1e6)}


def plot_speed(groups: dict[str, list[Path]], out: Path, x: str = "minutes") -> Path:
    """``out``, the PNG of :func:`speed_figure`."""
    from evals.figures import save_figure

    return save_figure(speed_figure(groups, x), Path(out))


def speed_figure(groups: dict[str, list[Path]], x: str = "minutes"):  # noqa: ANN201 (a matplotlib Figure)
    """The learning speed of recipes: each SPEED_PANELS figure against wall minutes (``x`` "minutes") or env frames
    ("frames"), one colour per recipe (``groups``: label -> its runs' folders), one line style per run (training
    seed); the required success rate of conf/evaluate.yaml on the success panels. A run missing a figure (no
    skills_every) leaves its panel."""
    xlabel, x_of = SPEED_AXES[x]
    import matplotlib.pyplot as plt

    from evals.figures import trailing_mean

    required = _required_rate()
    fig, axes = plt.subplots(2, 3, figsize=(14, 7), squeeze=False)
    styles = ("-", "--", ":", "-.")
    for ax, (key, title) in zip(axes.flat, SPEED_PANELS):
        if key.endswith("_success_rate"):
            ax.axhline(required, color="k", ls="--", lw=1, label=f"required {required:.2f}")
        for colour, (label, runs) in enumerate(groups.items()):
            for k, run_dir in enumerate(runs):
                pts = np.array([(x_of(m), m[key]) for m in read_metrics(run_dir) if key in m], dtype=float)
                if not len(pts):
                    continue
                style = dict(color=f"C{colour}", ls=styles[k % len(styles)], label=f"{label}: {run_dir.name}")
                if key.startswith("eval/"):  # 16 episodes each: faint, under the trailing mean
                    ax.plot(pts[:, 0], pts[:, 1], color=f"C{colour}", alpha=0.15, lw=0.6)
                    ax.plot(pts[:, 0], trailing_mean(pts[:, 1]), **style)
                else:
                    ax.plot(pts[:, 0], pts[:, 1], marker=".", ms=3, **style)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    for ax in axes.flat[1:]:  # one legend: every run on every panel it has
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), fontsize=8)
    fig.tight_layout(rect=(0, 0.04 + 0.025 * (len(labels) // 4), 1, 1))
    return fig
