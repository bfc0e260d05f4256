"""One writer per run folder: a training holds <run_dir>/train.lock while it runs; a second training on the
folder (a fresh one, an auto-resume, a resume=) is refused by name and leaves the first's files as they were;
the lock of a killed training is recognized as stale and taken over; a multirun gives every job its own folder."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from platform.learning import run_lock
from platform.learning.checkpoint import list_checkpoints
from platform.learning.run_lock import RunFolderInUse, acquire, release
from platform.learning.trainer import read_metrics, train
from tests.test_train_loop import TINY

REPO = Path(__file__).resolve().parents[1]
HOST = socket.gethostname()
LOCO = [*TINY, "+exp=locomotion", "logger=none"]


def _cfg(*overrides: str):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        return compose("config", overrides=[*LOCO, *overrides])


def _train_in_background(run_dir: Path, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "platform.train", *LOCO, f"hydra.run.dir={run_dir}", *extra]
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_for(path: Path, proc: subprocess.Popen, timeout_s: float = 300) -> None:
    deadline = time.time() + timeout_s
    while not path.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    assert path.exists(), f"{path} never appeared: " + (proc.stdout.read()[-2000:] if proc.poll() is not None else "")


def _write_lock(run_dir: Path, **holder) -> Path:
    path = run_dir / run_lock.LOCK_NAME
    path.write_text(json.dumps({"host": HOST, "started": "2026-12-23T10:00:00+00:00", **holder}))
    return path


def _gone_pid() -> int:
    """The pid of a process that has ended (and been reaped)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_live_holder_refuses_the_folder_by_name_until_it_releases(tmp_path: Path) -> None:
    mine = acquire(tmp_path)
    held = json.loads((tmp_path / "train.lock").read_text())
    assert (held["pid"], held["host"]) == (os.getpid(), HOST) and held["started"] == mine["started"]
    in_use = f"run folder {tmp_path} is in use by pid {os.getpid()} on {HOST} since {mine['started']}"
    with pytest.raises(RunFolderInUse, match=re.escape(in_use) + "$"):
        acquire(tmp_path)
    release(tmp_path, mine)
    assert not (tmp_path / "train.lock").exists()
    release(tmp_path, acquire(tmp_path))  # free again


def test_a_stale_lock_is_taken_over_with_a_warning(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    dead = _gone_pid()
    _write_lock(tmp_path, pid=dead)
    mine = acquire(tmp_path)
    assert f"taking over the stale lock of pid {dead} on {HOST} since 2026-12-23T10:00:00+00:00" in capsys.readouterr().out
    assert json.loads((tmp_path / "train.lock").read_text())["token"] == mine["token"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["train.lock"]  # nothing left aside
    release(tmp_path, mine)
    # a live pid that is another process than the one that wrote the lock (pid reuse: another start time)
    _write_lock(tmp_path, pid=os.getpid(), process_start=mine["process_start"] - 1)
    release(tmp_path, acquire(tmp_path))
    assert "taking over the stale lock" in capsys.readouterr().out


def test_a_lock_from_another_host_refuses_unless_it_is_this_slurm_jobs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                        capsys: pytest.CaptureFixture) -> None:
    path = _write_lock(tmp_path, pid=4242, host="node-7", slurm_job="981")
    with pytest.raises(RunFolderInUse, match=f"in use by pid 4242 on node-7 since .*remove {re.escape(str(path))} if that training is gone"):
        acquire(tmp_path)
    monkeypatch.setenv("SLURM_JOB_ID", "981")  # the same job, requeued onto this node: its earlier run is over
    release(tmp_path, acquire(tmp_path))
    assert "taking over the stale lock of pid 4242 on node-7" in capsys.readouterr().out


def test_a_lock_file_that_names_no_holder_refuses(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(run_lock, "READ_TRIES", 2)
    (tmp_path / "train.lock").write_text("")
    with pytest.raises(RunFolderInUse, match="names no holder"):
        acquire(tmp_path)


def test_a_second_training_on_a_live_run_folder_is_refused_and_the_first_runs_on(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    again, resume = _cfg(), _cfg(f"resume={run_dir}")  # composed first: the second training is tried at once
    first = _train_in_background(run_dir, "trainer.total_frames=1000000000", "trainer.max_minutes=0.05")
    _wait_for(run_dir / "checkpoints" / "ckpt_000001.pt", first)
    holder = json.loads((run_dir / "train.lock").read_text())
    assert holder["pid"] == first.pid
    in_use = f"run folder {run_dir} is in use by pid {first.pid} on {HOST} since {holder['started']}"
    with pytest.raises(RunFolderInUse, match=re.escape(in_use)):  # the same folder again: an auto-resume of the live run
        train(again, run_dir=run_dir)
    with pytest.raises(RunFolderInUse, match=re.escape(in_use)):
        train(resume, run_dir=tmp_path / "resume_job")
    assert first.poll() is None, "the first training ended before the second was tried"
    assert first.wait(timeout=300) == 0, first.stdout.read()[-2000:]
    metrics = read_metrics(run_dir)
    assert [m["iteration"] for m in metrics] == list(range(1, len(metrics) + 1))  # nothing lost, nothing twice
    assert [m["frames"] for m in metrics] == [32 * m["iteration"] for m in metrics]
    assert list_checkpoints(run_dir)[-1].name == f"ckpt_{len(metrics):06d}.pt"
    assert not (run_dir / "train.lock").exists(), "the lock is removed when the training ends"
    assert not (tmp_path / "resume_job").exists()


def test_kill_9_then_a_new_training_takes_over_the_stale_lock(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    run_dir = tmp_path / "run"
    victim = _train_in_background(run_dir, "trainer.total_frames=1000000000", "trainer.max_minutes=10")
    _wait_for(run_dir / "checkpoints" / "ckpt_000002.pt", victim)
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait()
    assert json.loads((run_dir / "train.lock").read_text())["pid"] == victim.pid  # left behind by the kill
    last = int(list_checkpoints(run_dir)[-1].stem.split("_")[1])
    train(_cfg(f"trainer.total_frames={32 * (last + 2)}", "trainer.max_minutes=null"), run_dir=run_dir)
    out = capsys.readouterr().out
    assert f"taking over the stale lock of pid {victim.pid} on {HOST}" in out
    assert f"from ckpt_{last:06d}.pt" in out  # the auto-resume went on from the killed run's checkpoint
    assert [m["iteration"] for m in read_metrics(run_dir)] == list(range(1, last + 3))
    assert not (run_dir / "train.lock").exists()


def test_a_multirun_gives_jobs_with_the_same_overrides_their_own_folders(tmp_path: Path) -> None:
    # hydra.sweep.subdir starts with hydra.job.num: override_dirname alone is the same for equal overrides
    cmd = [sys.executable, "-m", "platform.train", "-m", *LOCO, "seed=0,0", f"hydra.sweep.dir={tmp_path}"]
    out = subprocess.run(cmd, check=False, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    jobs = sorted(p for p in tmp_path.iterdir() if p.is_dir() and not p.name.startswith("."))
    assert [p.name.split("_")[0] for p in jobs] == ["0", "1"]
    assert [[m["iteration"] for m in read_metrics(job)] for job in jobs] == [[1, 2], [1, 2]]
