"""The 2 x 2 update (runs/ms2h_X) against the 3 x 4 update (runs/ms2h_W), same recipe and seed: the in-training trials from stand.

Reads the two committed in_training_trials.txt files (32 trials per skill every 500 iterations, written from each
run's metrics.jsonl) and writes x_vs_w.png beside this script. `python evals/results/skills_2h_X/plot_x_vs_w.py`
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).resolve().parent


def read(path: Path) -> dict[str, list[float]]:
    cols: dict[str, list[float]] = {"min": [], "kick": [], "jump": [], "fwd": []}
    for line in path.read_text().splitlines():
        f = line.split()
        if len(f) < 12:
            continue
        cols["min"].append(float(f[0]))
        cols["kick"].append(float(f[f.index("kick") + 1]))
        cols["jump"].append(float(f[f.index("jump") + 1]))
        cols["fwd"].append(float(f[f.index("med") + 1]))
    return cols


def main() -> None:
    runs = {"X: 2 epochs x 2 minibatches": read(HERE / "in_training_trials.txt"),
            "W: 3 epochs x 4 minibatches": read(HERE.parent / "skills_2h_W" / "in_training_trials.txt")}
    fig, axes = plt.subplots(1, 3, figsize=(15, 4), constrained_layout=True)
    for (name, c), style in zip(runs.items(), ("-o", "--s")):
        axes[0].plot(c["min"], c["kick"], style, ms=3, label=name)
        axes[1].plot(c["min"], c["jump"], style, ms=3, label=name)
        axes[2].plot(c["min"], c["fwd"], style, ms=3, label=name)
    for ax, title in zip(axes, ("kick success (32 trials)", "jump success (32 trials)", "jump forward, median (m)")):
        ax.set_title(title)
        ax.set_xlabel("training wall time (min)")
        ax.grid(alpha=0.3)
    for ax in axes[:2]:
        ax.axhline(0.9, color="k", lw=0.8, ls=":")
        ax.set_ylim(-0.05, 1.05)
    axes[2].axhline(0.40, color="k", lw=0.8, ls=":")
    axes[0].legend(loc="lower right")
    fig.suptitle("+exp=multi_skill, seed 0, the jump's drift limit from 60 minutes: in-training trials from stand")
    out = HERE / "x_vs_w.png"
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main()
