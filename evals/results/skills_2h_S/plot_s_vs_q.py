"""The 2 x 2 update (algo.epochs=2 algo.minibatches=2, runs/ms2h_S) against the 3 x 4 default (runs/ms2h_Q): kick and jump success from stand
(100 trials, seed 0, randomization paper) at checkpoints, against training wall time.

python evals/results/skills_2h_S/plot_s_vs_q.py   (reads runs/ms2h_S, runs/ms2h_Q and the JSON files here)
"""
import json
import sys
from pathlib import Path

sys.path.insert(0, ".")
sys.modules.pop("platform", None)
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]


def minutes(run: Path) -> dict[int, float]:
    return {m["iteration"]: m["wall_s"] / 60 for m in map(json.loads, (run / "metrics.jsonl").read_text().splitlines())}


def s_rows() -> list[dict]:
    rows = []
    for path in sorted(HERE.glob("bench_skills_it*.json")) + [HERE / "bench_skills.json"]:
        if path.is_file() and "seed" not in path.stem and "ema" not in path.stem:
            rows.append(json.loads(path.read_text()))
    return sorted(rows, key=lambda r: r["iteration"])


q = json.loads((ROOT / "evals/results/skills_2h_Q/bench_skills_curve.json").read_text())["rows"]
s = s_rows()
fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
for ax, skill in zip(axes, ("kick", "jump")):
    for name, rows, run in (("Q: 3 epochs x 4 minibatches", q, "ms2h_Q"), ("S: 2 epochs x 2 minibatches", s, "ms2h_S")):
        wall = minutes(ROOT / "runs" / run)
        ax.plot([wall.get(r["iteration"], float("nan")) for r in rows], [r[f"{skill}_success_rate"] for r in rows], "o-", label=name)
    ax.axhline(0.9, color="k", ls="--", lw=1)
    if skill == "jump":
        ax.axhline(1.0, color="grey", ls=":", lw=1.5, label="replay (action 0): 100/100")
    ax.set(title=f"{skill} from stand, 100 trials, seed 0", xlabel="training wall time (min)", ylim=(-0.03, 1.03))
    ax.grid(alpha=0.3)
axes[0].set_ylabel("success rate")
axes[1].legend(loc="lower right", fontsize=8)
fig.tight_layout()
fig.savefig(HERE / "s_vs_q.png", dpi=110)
print(HERE / "s_vs_q.png")
