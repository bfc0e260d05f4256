"""Where a run's code came from: the repository's commit at every start of a run, in RUN_DIR/run_info.json.

``{"starts": [{"started": "2026-12-23T16:43:00+00:00", "commit": "6e86170...", "dirty": false, "host": "..."}, ...]}``:
one entry per start (a fresh run, then each resume), appended and written whole. An exported policy's
policy.json names the first start's commit (platform/export.py). Outside a git checkout the commit is null.
"""

from __future__ import annotations

import datetime
import json
import socket
import subprocess
from pathlib import Path
from typing import Any

from platform.files import written_whole
from platform.paths import REPO

RUN_INFO = "run_info.json"


def git_state(repo: Path = REPO) -> dict[str, Any]:
    """{"commit": HEAD's sha or None, "dirty": whether tracked files differ from it (None without git)}."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True, timeout=10, check=True)
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=repo, capture_output=True,
                                text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": head.stdout.strip() or None, "dirty": bool(status.stdout.strip())}


def read_run_info(run_dir: Path) -> dict[str, Any]:
    """The run's run_info.json ({"starts": []} where there is none or it is unreadable)."""
    path = Path(run_dir) / RUN_INFO
    try:
        info = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {"starts": []}
    return info if isinstance(info, dict) and isinstance(info.get("starts"), list) else {"starts": []}


def record_start(run_dir: Path) -> dict[str, Any]:
    """Append this start (time, commit, dirty, host) to RUN_DIR/run_info.json; returns the entry."""
    info = read_run_info(run_dir)
    entry = {"started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"), **git_state(),
             "host": socket.gethostname()}
    info["starts"].append(entry)
    with written_whole(Path(run_dir) / RUN_INFO, ".json.tmp") as tmp:
        tmp.write_text(json.dumps(info, indent=1) + "\n")
    return entry


def training_commit(run_dir: Path) -> str | None:
    """The commit the run was started from (its first start's), None where unknown."""
    starts = read_run_info(run_dir)["starts"]
    return starts[0].get("commit") if starts else None
