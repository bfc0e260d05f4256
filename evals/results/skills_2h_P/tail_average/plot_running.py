"""A 2-hour multi-skill run's (runs/ms2h_P) kick and jump success: each checkpoint's moving average (bench_skills_curve.json) against the tail
average from iteration 4750 up to that checkpoint (running_seed0.json). Writes running_seed0.png beside it.

    python evals/results/skills_2h_P/tail_average/plot_running.py
"""
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

HERE = Path(__file__).resolve().parent
curve = json.loads((HERE.parent / "bench_skills_curve.json").read_text())["rows"]
tail = json.loads((HERE / "running_seed0.json").read_text())["rows"]
fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
for ax, skill in zip(axes, ("kick", "jump")):
    ax.plot([r["iteration"] for r in curve], [r[f"{skill}_success"] for r in curve], "o-", color="0.55",
            label="checkpoint (its EMA weights)")
    ax.plot([r["to"] for r in tail], [r[f"{skill}_success"] for r in tail], "s-", color="C0",
            label="tail average from iteration 4750 (60 min)")
    ax.axhline(90, color="C3", ls="--", lw=1, label="target: 90 of 100")
    ax.axvline(4750, color="0.8", lw=1)
    ax.set_title(f"run P, {skill} from stand, 100 trials, seed 0")
    ax.set_xlabel("training iteration (9,474 = 120 min)")
    ax.set_ylim(-3, 103)
axes[0].set_ylabel("successes of 100")
axes[0].legend(loc="lower left", fontsize=8)
fig.tight_layout()
fig.savefig(HERE / "running_seed0.png", dpi=110)
print(HERE / "running_seed0.png")
