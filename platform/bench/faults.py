"""`python -m platform.bench faults --tries 10`: SIGKILL a tiny training at random moments, resume it, check its files.

Each try starts a tiny training (exp/locomotion, 4 envs x 8 steps, a checkpoint every iteration, the CSV logger) in a
fresh folder and kills it with SIGKILL: at a random moment after its first iteration ("random"), or as soon as a
checkpoint's temp file shows after the first k checkpoints (a checkpoint being written: "checkpoint"; the kill may land
just after the write, which the figures count apart). Then ``resume=`` runs it to its end (where the kill came before
any checkpoint, the same command again: a fresh start), and the try passes when metrics.jsonl and metrics.csv
hold iterations 1..N once each, in order, with the same frames, the last checkpoint is iteration N, and no temp file
(``.*.tmp``) is left in the folder or its checkpoints/. The last line printed is a JSON object of the counts.
"""

from __future__ import annotations

import csv
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from platform.learning.checkpoint import CKPT_RE, list_checkpoints
from platform.learning.logging import read_metrics
from platform.cli import OneLineArgumentParser
from platform.paths import REPO

ITERATIONS = 6  # iterations of each tiny training (32 frames each)
TINY = ["+exp=locomotion", "env.num_envs=4", "env.threads=1", "trainer.rollout_steps=8",
        f"trainer.total_frames={32 * ITERATIONS}", "trainer.checkpoint_every=1", "trainer.progress_bar=false",
        "trainer.learning_curve=false", "algo.epochs=1", "algo.minibatches=2", "logger=csv", "trainer.max_minutes=null"]
MODES = ("random", "checkpoint")
POLL_S = 0.0005  # how often the folder is looked at for the moment to kill


def start(*extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "platform.train", *extra]
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "WANDB_MODE": "offline"})


def temp_files(run_dir: Path) -> list[Path]:
    return [p for d in (run_dir, run_dir / "checkpoints") if d.is_dir() for p in d.glob(".*.tmp")]


def kill_when(proc: subprocess.Popen, run_dir: Path, mode: str, rng: random.Random, timeout_s: float) -> dict[str, Any]:
    """Waits for the moment ``mode`` names, then SIGKILLs ``proc``; what the kill hit."""
    metrics, deadline = run_dir / "metrics.jsonl", time.time() + timeout_s
    while proc.poll() is None and not (metrics.is_file() and metrics.stat().st_size > 0) and time.time() < deadline:
        time.sleep(0.01)
    if mode == "random":
        time.sleep(rng.uniform(0.0, 1.0))  # the tiny run's remaining iterations take about 1-2 s
    else:  # a write after the first k checkpoints
        k = rng.randint(1, ITERATIONS - 2)
        while proc.poll() is None and len(list_checkpoints(run_dir)) < k and time.time() < deadline:
            time.sleep(POLL_S)
        while proc.poll() is None and not temp_files(run_dir) and time.time() < deadline:
            time.sleep(POLL_S)
    during_write = bool([p for p in temp_files(run_dir) if p.parent.name == "checkpoints"])
    if proc.poll() is None:
        proc.send_signal(signal.SIGKILL)
    proc.wait()
    return {"killed": proc.returncode == -signal.SIGKILL, "during_checkpoint_write": during_write,
            "iterations_before": len(read_metrics(run_dir)) if metrics.is_file() else 0}


def check_folder(run_dir: Path, iterations: int) -> dict[str, bool]:
    """The run folder's files after a finished run of ``iterations``: contiguous metrics, no temp file."""
    rows = read_metrics(run_dir)
    with (run_dir / "metrics.csv").open(newline="") as f:
        csv_rows = list(csv.DictReader(f))
    expected = list(range(1, iterations + 1))
    last = list_checkpoints(run_dir)
    return {
        "jsonl_contiguous": [r["iteration"] for r in rows] == expected,
        "csv_contiguous": [int(r["iteration"]) for r in csv_rows] == expected
        and [int(r["frames"]) for r in csv_rows] == [r["frames"] for r in rows],
        "last_checkpoint": bool(last) and int(CKPT_RE.search(last[-1].name).group(1)) == iterations,
        "no_temp_files": not temp_files(run_dir),
    }


def one_try(run_dir: Path, mode: str, rng: random.Random, timeout_s: float = 300.0) -> dict[str, Any]:
    """A tiny training in ``run_dir`` killed at ``mode``'s moment, resumed to its end, its folder checked."""
    victim = start( *TINY, f"hydra.run.dir={run_dir}")
    kill = kill_when(victim, run_dir, mode, rng, timeout_s)
    again = ([f"resume={run_dir}", f"hydra.run.dir={run_dir.parent / (run_dir.name + '_resume_job')}"]
             if list_checkpoints(run_dir) else [*TINY, f"hydra.run.dir={run_dir}"])
    resumed = subprocess.run([sys.executable, "-m", "platform.train", *again], cwd=REPO, capture_output=True, text=True,
                             timeout=timeout_s)
    result = {"mode": mode, **kill, "resumed": resumed.returncode == 0, "resumed_with": "resume=" if "resume" in again[0] else "rerun"}
    if resumed.returncode != 0:
        result["error"] = (resumed.stdout + resumed.stderr)[-600:]
        return result
    return {**result, **check_folder(run_dir, ITERATIONS)}


def campaign(tries: int, seed: int, root: Path) -> dict[str, Any]:
    rng = random.Random(seed)
    start = time.perf_counter()
    results = [one_try(root / f"try_{i:02d}", MODES[i % len(MODES)], rng) for i in range(tries)]
    checks = ("resumed", "jsonl_contiguous", "csv_contiguous", "last_checkpoint", "no_temp_files")
    return {
        "tries": tries,
        "killed": sum(r["killed"] for r in results),
        "killed_during_checkpoint_write": sum(r["killed"] and r["during_checkpoint_write"] for r in results),
        "resumed_from_a_checkpoint": sum(r["resumed_with"] == "resume=" for r in results),  # the rest: killed before one
        **{check: sum(bool(r.get(check)) for r in results) for check in checks},
        "passed": sum(all(r.get(c) for c in checks) for r in results),
        "failures": [r for r in results if not all(r.get(c) for c in checks)],
        "seconds": round(time.perf_counter() - start, 1),
    }


def main(argv: list[str]) -> None:
    p = OneLineArgumentParser(prog="python -m platform.bench faults", description=__doc__)
    p.add_argument("--tries", type=int, default=10, help="trainings killed and resumed (modes alternate)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random kill moments")
    p.add_argument("--keep", type=Path, default=None, help="a folder to keep the run folders in (default: a temp folder)")
    args = p.parse_args(argv)
    if args.tries < 1:
        raise ValueError(f"--tries={args.tries} must be >= 1")
    if args.keep is not None:
        result = campaign(args.tries, args.seed, args.keep)
    else:
        with tempfile.TemporaryDirectory(prefix="faults_") as tmp:
            result = campaign(args.tries, args.seed, Path(tmp))
    print(json.dumps(result))
