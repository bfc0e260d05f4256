"""Run logs: <run_dir>/metrics.jsonl always, plus W&B (offline by default), CSV, or nothing.

W&B: the resolved config, every metric each iteration, evaluation videos (mp4 written by
imageio, logged with wandb.Video). Mode: logger.mode if set, else WANDB_MODE if set, else
"online" when an API key is configured (``wandb login``), else "offline" (``wandb sync`` later).
Inside a Hydra multirun the group is the sweep directory's name, so a sweep's runs sit together.
"""

from __future__ import annotations

import csv
import json
import os
import secrets
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from platform.learning.config import LoggerConfig
from platform.files import written_whole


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
        self._file = self.path.open("a" if resume else "w")
        self._csv = None
        self._wandb = None
        if cfg.backend == "wandb":
            self._wandb = self._start_wandb(resolved, resume)
        elif cfg.backend == "csv":
            self._csv_path = run_dir / "metrics.csv"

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
        if missing and header:
            with path.open(newline="") as f:
                rows = list(csv.DictReader(f))
            with written_whole(path) as tmp, tmp.open("w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=header + missing)
                writer.writeheader()
                writer.writerows(rows)
        fields = header + missing
        with path.open("a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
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
