"""Run logs: <run_dir>/metrics.jsonl always, plus W&B (offline by default), CSV, or nothing.

metrics.jsonl holds one JSON object per iteration, iterations 1, 2, ... in order. A resume first cuts it back to
the checkpoint it resumes from (:func:`truncate_metrics`: a torn last line, cut by a kill mid-write, is dropped;
a line after which others follow that is no JSON object is an error naming the file and line) and rewrites
metrics.csv from it, so both go on from that iteration with nothing twice. Both files are opened with
O_NOFOLLOW: never written through a symbolic link.

W&B: the resolved config, every metric each iteration, evaluation videos (mp4 written by
imageio, logged with wandb.Video). Mode: logger.mode if set, else WANDB_MODE if set, else
"online" when an API key is configured (``wandb login``), else "offline" (``wandb sync`` later).
Inside a Hydra multirun the group is the sweep directory's name, so a sweep's runs sit together.
"""

from __future__ import annotations

import csv
import errno
import json
import os
import secrets
from pathlib import Path
from typing import IO, Any

from omegaconf import DictConfig, OmegaConf

from platform.learning.config import LoggerConfig
from platform.files import written_whole


class RunFileError(RuntimeError):
    """A run folder's file cannot be used as it is (a symbolic link, a corrupt line); the message names it."""


def open_run_file(path: Path, mode: str) -> IO[str]:
    """``path`` opened for text writing, "w" (truncated) or "a" (appended), never through a symbolic link."""
    flags = os.O_WRONLY | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | (os.O_APPEND if mode == "a" else os.O_TRUNC)
    try:
        fd = os.open(path, flags, 0o666)
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise RunFileError(f"{path} is a symbolic link: a run folder's files are written in place, never through "
                               "a link; remove the link") from None
        raise
    return os.fdopen(fd, mode, newline="")


def _json_lines(path: Path, strict: bool) -> list[tuple[str, dict]]:
    """(line, object) of each JSON line of ``path``. Not strict: a line that is no JSON object is skipped (a reader
    of a run still writing). Strict: a torn last line is dropped, any other such line is a RunFileError."""
    lines = path.read_text().splitlines()
    out = []
    for number, line in enumerate(lines, 1):
        try:
            row = json.loads(line)
            if not isinstance(row, dict) or not isinstance(row.get("iteration"), int):
                raise ValueError("no iteration")
        except ValueError:
            if strict and number < len(lines):
                raise RunFileError(f"{path}:{number} is no metrics line (a JSON object with an integer iteration): "
                                   f"{line[:80]!r}; fix or remove that line to resume") from None
            if strict:
                print(f"WARNING: {path}: the torn last line (an interrupted write) is dropped: {line[:80]!r}", flush=True)
            continue
        out.append((line, row))
    return out


def read_metrics(run_dir: Path) -> list[dict[str, float]]:
    """The run's metrics.jsonl as a list of dicts (one per iteration; a line cut by a kill is skipped)."""
    return [m for _, m in _json_lines(Path(run_dir) / "metrics.jsonl", strict=False)]


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """``rows`` as ``path`` (a CSV whose header is every key in the order it first appears), written whole."""
    header = list(dict.fromkeys(k for row in rows for k in row))
    with written_whole(path) as tmp, tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=header)
        writer.writeheader()
        writer.writerows(rows)


def truncate_metrics(run_dir: Path, iteration: int) -> list[dict[str, Any]]:
    """Cuts metrics.jsonl back to iterations 1 .. ``iteration`` (the checkpoint a resume loads), one line each in
    order (a line repeated later, by an earlier resume, is the later one), written whole; metrics.csv, where there
    is one, rewritten from the same rows. Returns the rows kept."""
    path = Path(run_dir) / "metrics.jsonl"
    if not path.is_file():
        return []
    latest = {row["iteration"]: (line, row) for line, row in _json_lines(path, strict=True) if row["iteration"] <= iteration}
    kept = [latest[i] for i in sorted(latest)]
    with written_whole(path) as tmp:
        tmp.write_text("".join(line + "\n" for line, _ in kept))
    csv_path = Path(run_dir) / "metrics.csv"
    if csv_path.is_file():
        write_csv(csv_path, [row for _, row in kept])
    return [row for _, row in kept]


def wandb_mode(cfg: LoggerConfig) -> str:
    """offline | online | disabled, per the rule in the module docstring."""
    if cfg.mode:
        return cfg.mode
    if os.environ.get("WANDB_MODE"):
        return os.environ["WANDB_MODE"]
    if os.environ.get("WANDB_API_KEY"):
        return "online"
    netrc = Path.home() / ".netrc"
    logged_in = netrc.is_file() and "api.wandb.ai" in netrc.read_text(errors="ignore")
    return "online" if logged_in else "offline"


def sweep_group(run_dir: Path) -> str | None:
    """The sweep directory's name when run_dir is a Hydra multirun job dir, else None."""
    try:
        from hydra.core.hydra_config import HydraConfig

        hc = HydraConfig.get()
    except (ImportError, ValueError):
        return None
    if str(hc.mode) != "RunMode.MULTIRUN":
        return None
    return Path(hc.sweep.dir).name


class MetricsLogger:
    """One JSON object per iteration into metrics.jsonl (flushed), mirrored to the backend."""

    def __init__(self, run_dir: Path, cfg: LoggerConfig, resolved: DictConfig, resume: bool) -> None:
        self.run_dir, self.cfg = run_dir, cfg
        self.path = run_dir / "metrics.jsonl"
        self._file = open_run_file(self.path, "a" if resume else "w")
        self._csv_path = run_dir / "metrics.csv"
        if not resume:  # a fresh run's CSV starts empty too (one a killed run left before its first checkpoint)
            self._csv_path.unlink(missing_ok=True)
        elif cfg.backend == "csv" and not self._csv_path.exists():  # csv chosen on resume: the rows so far first
            rows = read_metrics(run_dir)
            if rows:
                write_csv(self._csv_path, rows)
        self._wandb = None
        if cfg.backend == "wandb":
            self._wandb = self._start_wandb(resolved, resume)

    def _start_wandb(self, resolved: DictConfig, resume: bool) -> Any:
        import wandb

        run_id_file = self.run_dir / "wandb_run_id.txt"
        run_id = run_id_file.read_text().strip() if resume and run_id_file.is_file() else secrets.token_hex(4)
        run_id_file.write_text(run_id)
        return wandb.init(
            project=self.cfg.project,
            entity=self.cfg.entity,
            group=self.cfg.group or sweep_group(self.run_dir),
            name=self.run_dir.name,
            dir=str(self.run_dir),
            id=run_id,
            resume="allow",
            mode=wandb_mode(self.cfg),
            config=OmegaConf.to_container(resolved, resolve=True),
        )

    def log(self, metrics: dict[str, float]) -> None:
        self._file.write(json.dumps(metrics) + "\n")
        self._file.flush()
        if self._wandb is not None:
            self._wandb.log(metrics, step=int(metrics["iteration"]))
        if self.cfg.backend == "csv":
            self._write_csv(metrics)

    def _write_csv(self, metrics: dict[str, float]) -> None:
        """Appends a row; a key the header lacks (eval/..., the first losses) rewrites the file whole
        with the wider header (temp file + rename), so no column is ever dropped."""
        path = self._csv_path
        header: list[str] = []
        if path.exists():
            with path.open(newline="") as f:
                header = next(csv.reader(f), [])
        missing = [k for k in metrics if k not in header]
        if missing and header:  # the wider header: the file rewritten whole, this row with it
            with path.open(newline="") as f:
                rows = list(csv.DictReader(f))
            write_csv(path, [*rows, metrics])
            return
        with open_run_file(path, "a") as f:
            writer = csv.DictWriter(f, fieldnames=header + missing, extrasaction="ignore")
            if not header:
                writer.writeheader()
            writer.writerow(metrics)

    def log_video(self, path: Path, iteration: int, key: str = "eval/video") -> None:
        if self._wandb is not None:
            import wandb

            self._wandb.log({key: wandb.Video(str(path), format="mp4", caption=path.stem)}, step=iteration)

    def close(self) -> None:
        self._file.close()
        if self._wandb is not None:
            self._wandb.finish()
