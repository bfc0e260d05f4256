"""SIGKILL mid-training, then `resume=<run_dir>`: the run goes on from its last checkpoint with the
same frame count and, same seed on one thread, the same metrics as an uninterrupted run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from platform.learning.checkpoint import load_checkpoint
from platform.learning.trainer import read_metrics

REPO = Path(__file__).resolve().parents[1]
ITERS = 16
ARGS = ["+exp=locomotion", "env.num_envs=4", "env.threads=1", "trainer.torch_threads=1", "trainer.rollout_steps=8",
        f"trainer.total_frames={32 * ITERS}", "trainer.checkpoint_every=2", "trainer.progress_bar=false",
        "algo.epochs=2", "algo.minibatches=2", "logger=none", "seed=3"]
# trainer.failure_sampling's clip weights, which a resume must restore; a tight joint-error rule makes episodes
# end early within the tiny budget, so that the weights move before the checkpoint the resume starts from
FAILURES = ["trainer.failure_sampling=3.0", "task.termination.max_joint_error=0.08"]
TIMING = {"wall_s", "frames_per_s", "collect_s", "update_s", "iteration_s"}


def _train(run_dir: Path, *extra: str) -> subprocess.Popen:
    """platform.train with ARGS (+ extra) in run_dir, in the background."""
    cmd = [sys.executable, "-m", "platform.train", *ARGS, f"hydra.run.dir={run_dir}", *extra]
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _without_timing(metrics: list[dict]) -> list[dict]:
    return [{k: v for k, v in m.items() if k not in TIMING} for m in metrics]


# the weight averages (EMA; the tail average from a quarter of the budget on), which a resume must restore
AVERAGES = ["trainer.ema_decay=0.9", "trainer.swa_start=0.25"]


@pytest.mark.parametrize("extra", [["trainer.overlap=false", "model.encoder=0"],
                                   ["trainer.overlap=true", "model.encoder=8", *FAILURES, *AVERAGES]],
                         ids=["plain", "overlap"])
def test_sigkill_then_resume_continues_like_an_uninterrupted_run(tmp_path: Path, extra: list[str]) -> None:
    # trainer.overlap: the update runs on a second thread; its results must not depend on the timing
    reference = _train(tmp_path / "uninterrupted", *extra)
    killed_dir = tmp_path / "killed"
    victim = _train(killed_dir, *extra)
    ckpt = killed_dir / "checkpoints" / "ckpt_000004.pt"
    deadline = time.time() + 400
    while not ckpt.exists() and victim.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait()
    assert victim.returncode == -signal.SIGKILL, "the run finished before it could be killed"
    done_before = read_metrics(killed_dir)
    assert len(done_before) < ITERS

    resumed = subprocess.run([sys.executable, "-m", "platform.train", f"resume={killed_dir}", "trainer.progress_bar=false",
                              f"hydra.run.dir={tmp_path / 'resume_job'}"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stdout[-2000:] + resumed.stderr[-2000:]
    assert reference.wait(timeout=600) == 0, reference.stdout.read()[-2000:]

    after = read_metrics(killed_dir)
    start = int(resumed.stdout.split("iteration ")[1].split(",")[0])  # "resumed ... iteration K, F frames"
    assert start >= 4 and start % 2 == 0  # a checkpoint iteration
    assert [m["iteration"] for m in after] == list(range(1, ITERS + 1))  # nothing lost, nothing twice
    assert after[start]["frames"] == 32 * (start + 1)  # the frame count goes on from the checkpoint
    uninterrupted = read_metrics(tmp_path / "uninterrupted")
    assert _without_timing(after[start:]) == _without_timing(uninterrupted[start:])
    if AVERAGES[1] in extra:  # the averages go on from the checkpoint too: the final ones are bit for bit the same
        final = [load_checkpoint(d, "last")[0] for d in (killed_dir, tmp_path / "uninterrupted")]
        assert final[0]["swa_updates"] == final[1]["swa_updates"] == 13  # the batches that reached 4/16 .. 16/16
        for key in ("model_ema", "model_swa"):
            for name, value in final[1][key].items():
                assert torch.equal(final[0][key][name], value), (key, name)
