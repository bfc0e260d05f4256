"""The sweep engine: `-m +exp=horizon_sweep` through Hydra's submitit launcher (the SLURM code path,
run locally), at a tiny budget; each job trains with its own horizon into its own job dir."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from omegaconf import OmegaConf

from platform.learning.trainer import read_metrics

REPO = Path(__file__).resolve().parents[1]


def test_horizon_sweep_runs_on_submitit_local(tmp_path: Path) -> None:
    sweep_dir = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "platform.train", "-m", "+exp=horizon_sweep", "hydra/launcher=submitit_local",
           "reference.horizon=1,4", "env.num_envs=4", "trainer.rollout_steps=8", "trainer.total_frames=32",
           "trainer.max_minutes=null", "trainer.progress_bar=false", "algo.epochs=1", "logger=wandb",
           "logger.mode=offline", f"hydra.sweep.dir={sweep_dir}", "hydra.sweep.subdir=h${reference.horizon}"]
    out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    for horizon in (1, 4):
        job = sweep_dir / f"h{horizon}"
        assert OmegaConf.load(job / "config.yaml").reference.horizon == horizon
        assert read_metrics(job)[-1]["frames"] == 32
        assert list((job / "wandb").glob("offline-run-*")), "the W&B run is written offline in the job dir"
    assert list((sweep_dir / ".submitit").iterdir()), "jobs went through submitit"
