"""One writer per run folder: the lock a training holds on its run folder while it runs.

``<run_dir>/train.lock`` is created with O_CREAT | O_EXCL (one process wins, atomically, on a local folder and on NFS v3
and later) and holds JSON naming its holder: pid, host, start time (UTC), the process's start in clock ticks
since boot (Linux: tells a live holder from a later process that got the same pid) and the SLURM job id
(a requeued job runs again under the same id, on any node). It is removed when the training ends, by an
error too. A lock whose holder is gone (a kill -9, a crash, a reboot) is stale: the next training takes it
over with a warning. A live holder, or one on another host that this host cannot check, refuses the
folder with RunFolderInUse, before anything in it is written.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import socket
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

LOCK_NAME = "train.lock"
READ_TRIES, READ_WAIT_S = 20, 0.05  # a lock just created is empty until its holder's one write lands


class RunFolderInUse(RuntimeError):
    """Another training writes to this run folder; the message names the folder and the holder."""


def _process_start(pid: int) -> int | None:
    """Process ``pid``'s start time in clock ticks since boot (/proc/<pid>/stat field 22), None where
    unknown (no /proc, or no such process); a zombie (killed, not yet reaped) counts as gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) ": state is field 3
    return None if fields[0] in ("Z", "X") else int(fields[19])


def _alive_here(pid: int, start: int | None) -> bool:
    """Whether the process that wrote a lock on this host still runs: ``pid`` exists, is no zombie, and
    (where the lock recorded it) started when the lock's holder did."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        pass
    if Path("/proc/self/stat").is_file():
        now = _process_start(pid)
        return now is not None and (start is None or now == start)
    return True


def _holder() -> dict[str, Any]:
    """What this process writes into a lock it takes."""
    return {"pid": os.getpid(), "host": socket.gethostname(),
            "started": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "process_start": _process_start(os.getpid()), "slurm_job": os.environ.get("SLURM_JOB_ID"),
            "token": uuid.uuid4().hex}


def _read(path: Path) -> dict[str, Any] | None:
    """The holder a lock file names; None when the file is gone. A file that stays empty or is no JSON
    object (READ_TRIES x READ_WAIT_S) refuses the folder: nothing tells whose it is."""
    for _ in range(READ_TRIES):
        try:
            text = path.read_text()
        except FileNotFoundError:
            return None
        try:
            holder = json.loads(text)
            if isinstance(holder, dict) and isinstance(holder.get("pid"), int):
                return holder
        except json.JSONDecodeError:
            pass
        time.sleep(READ_WAIT_S)
    raise RunFolderInUse(f"run folder {path.parent} holds a lock file that names no holder ({path}: {text[:80]!r}); "
                         "remove it if no training uses the folder")


def _stale(holder: dict[str, Any]) -> bool:
    """Whether the lock's holder is gone: on this host, its process no longer runs; elsewhere, only when it
    is an earlier run of this very SLURM job (SLURM runs a job once at a time)."""
    if holder.get("host") == socket.gethostname():
        return not _alive_here(int(holder["pid"]), holder.get("process_start"))
    job = os.environ.get("SLURM_JOB_ID")
    return job is not None and holder.get("slurm_job") == job


def _in_use(path: Path, holder: dict[str, Any]) -> RunFolderInUse:
    where = ("" if holder.get("host") == socket.gethostname() else
             f"; that host's processes cannot be checked from here: remove {path} if that training is gone")
    return RunFolderInUse(f"run folder {path.parent} is in use by pid {holder['pid']} on {holder.get('host')} "
                          f"since {holder.get('started')}{where}")


def _take_over(path: Path, holder: dict[str, Any]) -> None:
    """Move a stale lock aside: renamed, then checked to be the one judged stale (a newcomer beside this one
    may have taken it over first; then its lock goes back and the next try sees a live holder)."""
    aside = path.with_name(f"{LOCK_NAME}.stale-{os.getpid()}")
    try:
        os.replace(path, aside)
    except FileNotFoundError:
        return
    moved = _read(aside)
    if moved is not None and moved.get("token") != holder.get("token"):
        with contextlib.suppress(FileExistsError):
            os.link(aside, path)
    elif moved is not None:
        print(f"WARNING: run folder {path.parent}: taking over the stale lock of pid {holder['pid']} on "
              f"{holder.get('host')} since {holder.get('started')} (that process is gone)", flush=True)
    aside.unlink(missing_ok=True)


def acquire(run_dir: Path) -> dict[str, Any]:
    """Takes ``run_dir``'s lock (the folder made if missing) and returns the holder written into it; raises
    RunFolderInUse when a live training holds it. A stale lock is taken over with a warning."""
    path = Path(run_dir) / LOCK_NAME
    path.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(3):  # a stale lock taken over, or a lock released between the tries
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            holder = _read(path)
            if holder is None:
                continue
            if not _stale(holder):
                raise _in_use(path, holder) from None
            _take_over(path, holder)
            continue
        mine = _holder()
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps(mine) + "\n")
        return mine
    holder = _read(path)
    raise _in_use(path, holder) if holder else RunFolderInUse(f"run folder {run_dir}: its lock changes hands too fast")


def release(run_dir: Path, mine: dict[str, Any]) -> None:
    """Removes ``run_dir``'s lock where it is still the one ``mine`` names (a training that outlived its
    lock, taken over meanwhile, leaves the new holder's)."""
    path = Path(run_dir) / LOCK_NAME
    with contextlib.suppress(FileNotFoundError, RunFolderInUse):
        holder = _read(path)
        if holder is not None and holder.get("token") == mine["token"]:
            path.unlink(missing_ok=True)


@contextlib.contextmanager
def run_lock(run_dir: Path) -> Iterator[dict[str, Any]]:
    """Holds ``run_dir``'s lock for the block (see acquire); released when the block ends, by an error too."""
    mine = acquire(run_dir)
    try:
        yield mine
    finally:
        release(run_dir, mine)
