"""The sweep engine: `-m +exp=horizon_sweep` through Hydra's submitit launcher (the SLURM code path,
run locally, conf/hydra/launcher/local_submitit.yaml), at a tiny budget; each job trains with its own horizon
into its own job dir, tagged on W&B with the experiment and its overrides, and the sweep's log carries no
Hydra deprecation warning (a launcher file named like the plugin's schema would bring one)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from omegaconf import OmegaConf

from platform.learning.logging import WANDB_RUN_ID
from platform.learning.trainer import read_metrics
from tests.test_wandb_dashboard import wandb_records

REPO = Path(__file__).resolve().parents[1]


def test_horizon_sweep_runs_on_local_submitit(tmp_path: Path) -> None:
    sweep_dir = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "platform.train", "-m", "+exp=horizon_sweep", "hydra/launcher=local_submitit",
           "reference.horizon=1,4", "env.num_envs=4", "trainer.rollout_steps=8", "trainer.total_frames=32",
           "trainer.max_minutes=null", "trainer.progress_bar=false", "algo.epochs=1", "logger=wandb",
           "logger.mode=offline", f"hydra.sweep.dir={sweep_dir}", "hydra.sweep.subdir=h${reference.horizon}"]
    out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    # Hydra's deprecation warnings (automatic schema matching among them) point to its upgrade pages
    jobs = "".join(p.read_text(errors="replace") for p in (sweep_dir / ".submitit").rglob("*_log.*"))
    for log in (out.stdout, out.stderr, jobs):
        assert "hydra.cc/docs" not in log and "ConfigStore schema with the same name" not in log, log[-3000:]
    for horizon in (1, 4):
        job = sweep_dir / f"h{horizon}"
        assert OmegaConf.load(job / "config.yaml").reference.horizon == horizon
        assert read_metrics(job)[-1]["frames"] == 32
        run_id = (job / WANDB_RUN_ID).read_text()
        run = next(r["run"] for r in wandb_records(job, run_id) if r["type"] == "run")  # written offline in the job dir
        assert {"horizon_sweep", f"reference.horizon={horizon}", "env.num_envs=4"} <= set(run["tags"]), run["tags"]
        assert run["run_group"] == sweep_dir.name  # a sweep's runs sit together
    assert list((sweep_dir / ".submitit").iterdir()), "jobs went through submitit"
