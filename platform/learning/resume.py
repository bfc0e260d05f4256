"""Resuming a run folder truthfully: the run's stored config, what a resume may change, and the folder's files.

A resume (``resume=RUN_DIR``, or the auto-resume of a folder that holds checkpoints) continues the run its
config.yaml describes. A setting the command gives is applied where the run can take it without becoming another
run (RESUMABLE: the budget, logging, threads, the progress bar, evaluation and checkpoint cadence) and refused
by name otherwise (the model, the task and its reward, the reference horizon, the env count, the algorithm, the
motion and randomization, the seed): never dropped in silence. ``resume=`` applies the command line's overrides;
an auto-resume compares the whole command config with the stored one. config.yaml is rewritten (whole) only once
the checkpoint has loaded, so it always describes a run that happened.

The folder's own files are written in place, never through a symbolic link planted there: a run file that is a
link (metrics.jsonl, config.yaml, ...) refuses the folder (RunFileError). Temp files that a killed writer left
(``.<name>.*.tmp`` of platform.files.written_whole, checkpoints' too) are removed when a training takes the folder.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from platform.learning import checkpoint as ckpt
from platform.learning.config import ConfigError, complete_stored_config
from platform.learning.logging import RunFileError

#: config keys (and the keys below them) a resume may change: budget, logging, threads, cadence, bookkeeping
RESUMABLE = (
    "trainer.total_frames", "trainer.max_minutes", "trainer.progress_bar", "trainer.learning_curve",
    "trainer.torch_threads", "trainer.update_threads", "trainer.update_nice", "trainer.checkpoint_every",
    "trainer.keep_checkpoints", "trainer.eval_every", "trainer.eval_envs", "trainer.eval_steps", "trainer.eval_weights",
    "trainer.skills_every", "trainer.skills_trials", "trainer.auto_resume", "trainer.max_skipped_iterations",
    "logger", "env.threads", "env.torch_threads",
)
#: keys the trainer itself sets (the resumed folder, the library it pinned): never a difference between two runs
BOOKKEEPING = ("resume", "motion.built_library")
#: the files of a run folder that a training writes
RUN_FILES = ("config.yaml", "metrics.jsonl", "metrics.csv", "run_info.json", "wandb_run_id.txt", "learning_curve.png")
_ABSENT = object()


def stored_config(run_dir: Path, warn: bool = True) -> DictConfig:
    """RUN_DIR/config.yaml; where it is missing, empty or unreadable, the config saved in the newest readable
    checkpoint (the same config, as of its last start), with a warning. A ConfigError names the folder where
    neither is there."""
    path = Path(run_dir) / "config.yaml"
    problem = "is missing"
    if path.is_file():
        try:
            stored = OmegaConf.load(path)
        except (OSError, ValueError, yaml.YAMLError, OmegaConfBaseException) as err:
            problem = f"is unreadable ({type(err).__name__})"
        else:
            if isinstance(stored, DictConfig) and len(stored) > 0:
                return OmegaConf.create(complete_stored_config(OmegaConf.to_container(stored)))
            problem = "is empty (or holds no mapping)"
    if not ckpt.list_checkpoints(run_dir):
        raise ConfigError(f"resume={run_dir}: {path} {problem} and the folder holds no checkpoint "
                          "(is it a run folder of platform.train?)")
    state, source = ckpt.load_checkpoint(Path(run_dir))
    if warn:
        print(f"WARNING: {path} {problem}: the run's config is taken from its checkpoint {source.name}", flush=True)
    return OmegaConf.create(state["cfg"])


def override_keys(overrides: Iterable[str]) -> list[str]:
    """The keys (or config groups) of Hydra command-line overrides: ``+trainer.max_minutes=5`` -> trainer.max_minutes."""
    return [o.lstrip("+~").split("=", 1)[0] for o in overrides]


def command_overrides() -> list[str]:
    """This Hydra job's command-line overrides of the task config (none outside a Hydra job)."""
    try:
        from hydra.core.hydra_config import HydraConfig

        return list(HydraConfig.get().overrides.task)
    except (ImportError, ValueError):
        return []


def changed_keys(stored: Any, given: Any, path: str = "") -> list[str]:
    """The dotted keys whose values differ between two config containers (a key that only one holds too)."""
    if isinstance(stored, dict) and isinstance(given, dict):
        out: list[str] = []
        for key in [*stored, *(k for k in given if k not in stored)]:
            dotted = f"{path}.{key}" if path else str(key)
            out += changed_keys(stored.get(key, _ABSENT), given.get(key, _ABSENT), dotted)
        return out
    return [] if stored == given else [path]


def _value(cfg: DictConfig, key: str) -> Any:
    value = OmegaConf.select(cfg, key, default=_ABSENT)
    return OmegaConf.to_container(value, resolve=True) if isinstance(value, DictConfig) else value


def apply_changes(base: DictConfig, given: DictConfig, keys: Sequence[str], allowed: Sequence[str], context: str) -> DictConfig:
    """A copy of ``base`` (a run's config) with the values of ``keys`` (dotted keys or config groups) taken from
    ``given`` (the command's config) where they are under ``allowed``; a key outside it whose value differs is a
    ConfigError naming the key, its value in the run, and what may change (``context`` opens the message)."""
    merged = OmegaConf.create(OmegaConf.to_container(base, resolve=True))
    for key in dict.fromkeys(keys):
        if any(key == b or key.startswith(b + ".") for b in BOOKKEEPING):
            continue
        old, new = _value(base, key), _value(given, key)
        if old == new and new is not _ABSENT:
            continue
        if new is _ABSENT or not any(key == k or key.startswith(k + ".") for k in allowed):
            now = f"{key} (a preset, or a key the config has no value for)" if new is _ABSENT else f"{key}={new}"
            was = f"no {key}" if old is _ABSENT else f"{key}={old}"
            raise ConfigError(f"{context}: {now} cannot be applied (the run has {was}); only "
                              f"{', '.join(allowed)} may change; start a new run for the rest")
        OmegaConf.update(merged, key, new, force_add=True, merge=False)
    return merged


def resumed_config(run_dir: Path, stored: DictConfig, given: DictConfig, keys: Sequence[str]) -> DictConfig:
    """``stored`` (the config of ``run_dir``: :func:`stored_config`) with the ``keys`` of ``given`` (the command's
    config) applied where a resume may change them (RESUMABLE); a ConfigError names the first key it may not change."""
    merged = apply_changes(stored, given, keys, RESUMABLE, f"resume={run_dir}")
    merged.resume = str(run_dir) if given.get("resume") else stored.get("resume")
    return merged


def check_no_links(run_dir: Path) -> None:
    """RunFileError where a run file of ``run_dir`` is a symbolic link (a training writes its files in place, and
    writing through a planted link would write wherever it points)."""
    for name in RUN_FILES:
        path = Path(run_dir) / name
        if path.is_symlink():
            raise RunFileError(f"{path} is a symbolic link (to {os.readlink(path)}): a run folder's files are written in "
                               "place, never through a link; remove the link")


def remove_temp_files(run_dir: Path) -> list[Path]:
    """Removes the temp files a killed writer left in ``run_dir`` and its checkpoints/ (platform.files.written_whole's
    ``.<name>.<random><suffix>`` ending in .tmp); the caller holds the folder's lock. Returns what was removed."""
    removed = []
    for folder in (Path(run_dir), Path(run_dir) / "checkpoints"):
        for path in sorted(folder.glob(".*.tmp")) if folder.is_dir() else ():
            if path.is_file() and not path.is_symlink():
                path.unlink(missing_ok=True)
                removed.append(path)
    if removed:
        print(f"removed {len(removed)} temp file(s) an interrupted writer left in {run_dir}: "
              f"{', '.join(p.name for p in removed[:4])}{' ...' if len(removed) > 4 else ''}", flush=True)
    return removed
