"""Checkpoints (written whole: temp file + os.replace) and loading a trained run.

A checkpoint <run_dir>/checkpoints/ckpt_<iteration:06d>.pt holds: the resolved config, the
model (actor + critic, with the observation normalizer and the std schedule's ceiling as
buffers), the optimizer and lr, iteration, frames, wall seconds so far, the torch / numpy /
python RNG states and the trainer's minibatch generator. The env restarts from a full reset
seeded by (seed, iteration) after every checkpoint in every run, so a resumed run and an
uninterrupted one see the same env from there on (see README: exact resume).

A checkpoint is read as data (platform.tensor_files): tensors, containers, numbers and strings, plus
CHECKPOINT_TYPES; a file carrying anything else is refused (RefusedCheckpoint), never unpickled in full.
"""

from __future__ import annotations

import errno
import json
import logging
import random
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict.nn import TensorDictModule
from torchrl.envs import InitTracker, TransformedEnv

from envs.factory import make_env
from envs.config import randomization_preset
from platform import tensor_files
from platform.learning.config import complete_stored_config, typed_group
from platform.learning.policy import ActorCritic, build_actor_critic
from platform.motion.clip import Clip
from platform.files import written_whole

log = logging.getLogger(__name__)

CKPT_RE = re.compile(r"ckpt_(\d{6})\.pt$")
_MT19937_KEY = np.zeros(0, np.uint32)  # the key array of numpy's global RNG state, as rng_state() saves it
# what a checkpoint holds beyond torch's defaults: numpy's RNG state ("rng"/"numpy", a tuple around that uint32
# array), pickled as numpy's array reconstructor, ndarray, dtype and the uint32 dtype's class
CHECKPOINT_TYPES = (_MT19937_KEY.__reduce__()[0], np.ndarray, np.dtype, type(_MT19937_KEY.dtype))


class CheckpointError(RuntimeError):
    """No readable checkpoint where one was asked for; the message names the file."""


class RefusedCheckpoint(CheckpointError):
    """A checkpoint carrying a type outside CHECKPOINT_TYPES (it could run code): never loaded, never skipped
    over for an older one; the message names the file and the type."""


def checkpoint_dir(run_dir: Path) -> Path:
    return Path(run_dir) / "checkpoints"


def list_checkpoints(run_dir: Path) -> list[Path]:
    """Checkpoint files of a run, oldest first."""
    d = checkpoint_dir(run_dir)
    return sorted(p for p in d.glob("ckpt_*.pt") if CKPT_RE.search(p.name)) if d.is_dir() else []


def save_checkpoint(run_dir: Path, state: dict[str, Any], iteration: int, keep: int) -> Path:
    """Writes state whole (platform.files.written_whole), then prunes to the newest ``keep`` files.

    A full disk (ENOSPC, or a quota: EDQUOT) raises CheckpointError naming the file; the temp file is removed
    and the older checkpoints are left as they were (pruning comes only after a whole write)."""
    d = checkpoint_dir(run_dir)
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"ckpt_{iteration:06d}.pt"
    try:
        # through a Python file object: a failed write raises OSError with its errno (torch's own writer does not)
        with written_whole(path, ".pt.tmp") as tmp, open(tmp, "wb") as f:
            torch.save(state, f)
    except OSError as err:
        if err.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        kept = [p.name for p in list_checkpoints(run_dir)]
        raise CheckpointError(f"checkpoint {path}: no space left on the device ({errno.errorcode[err.errno]}); "
                              f"nothing of it was kept, the older checkpoints are intact: {kept}") from None
    for old in list_checkpoints(run_dir)[:-keep]:
        old.unlink(missing_ok=True)
    return path


def _read(path: Path) -> dict[str, Any]:
    try:
        state = tensor_files.load(path, allowed=CHECKPOINT_TYPES)
    except tensor_files.RefusedFile as err:
        raise RefusedCheckpoint(f"checkpoint {err}") from None
    except Exception as err:  # torch raises several types for a truncated/corrupt zip
        raise CheckpointError(f"checkpoint {path} is unreadable ({type(err).__name__}: {err})") from err
    if not isinstance(state, dict) or "model" not in state:
        raise CheckpointError(f"checkpoint {path} is not a training checkpoint (no 'model' entry)")
    if isinstance(state.get("cfg"), dict):  # an earlier run's config: the keys added since filled in
        state["cfg"] = complete_stored_config(state["cfg"])
    return state


def load_checkpoint(run_dir: Path, which: str = "last") -> tuple[dict[str, Any], Path]:
    """The newest readable checkpoint ('last'), or ckpt of iteration ``which`` (an integer string).

    A corrupt newest file falls back to the previous good one with a loud warning; a refused one
    (RefusedCheckpoint: it carries more than data) stops the load.
    """
    files = list_checkpoints(run_dir)
    if not files:
        raise CheckpointError(f"no checkpoint under {checkpoint_dir(run_dir)} (expected ckpt_<iteration>.pt files)")
    if which == "best":
        which = str(best_choice(Path(run_dir))["iteration"])
    if which != "last":
        if not which.isdigit():
            raise CheckpointError(f"which={which!r}: use 'last', 'best' or an iteration number")
        path = checkpoint_dir(run_dir) / f"ckpt_{int(which):06d}.pt"
        if not path.is_file():
            raise CheckpointError(f"{path} does not exist; available: {[p.name for p in files]}")
        return _read(path), path
    errors = []
    for path in reversed(files):
        try:
            state = _read(path)
        except RefusedCheckpoint:
            raise
        except CheckpointError as err:
            errors.append(str(err))
            log.error("%s; FALLING BACK to the previous checkpoint", err)
            continue
        if errors:
            print(f"WARNING: {len(errors)} corrupt checkpoint(s) skipped, resuming from {path.name}", flush=True)
        return state, path
    raise CheckpointError("every checkpoint is unreadable: " + "; ".join(errors))


def best_choice(run_dir: Path) -> dict[str, Any]:
    """<run_dir>/best_checkpoint.json (written by ``python -m platform.bench skills --every N --select``):
    at least the chosen ``iteration`` (int) and the ``weights`` it was validated with."""
    path = run_dir / "best_checkpoint.json"
    if not path.is_file():
        raise CheckpointError(f"which='best': {path} does not exist; write it with "
                              f"python -m platform.bench skills --run {run_dir} --every 150 --select")
    try:
        choice = json.loads(path.read_text())
        return {**choice, "iteration": int(choice["iteration"]), "weights": str(choice.get("weights", "auto"))}
    except (ValueError, KeyError, TypeError) as err:
        raise CheckpointError(f"{path} is not a checkpoint choice (expected a JSON object with 'iteration'): {err}") from err


def rng_state() -> dict[str, Any]:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


@dataclass
class LoadedRun:
    """A trained run, ready to act: see load_run."""

    cfg: DictConfig  # the run's resolved config
    actor: TensorDictModule  # OBSERVATION (+ is_init, recurrent state) -> ACTION
    ac: ActorCritic
    frames: int
    iteration: int
    path: Path  # the checkpoint file it came from
    weights: str = "live"  # "live", "ema" or "swa" (see load_run)


WEIGHTS = ("auto", "live", "ema", "swa")
_WEIGHT_KEYS = {"live": "model", "ema": "model_ema", "swa": "model_swa"}


def load_run(run_dir: Path, which: str = "last", weights: str = "auto") -> LoadedRun:
    """The policy of a run: actor in eval mode, deterministic under ExplorationType.DETERMINISTIC.

    weights: "live" (the trained weights), "ema" (their moving average, trainer.ema_decay > 0), "swa"
    (the uniform tail average, trainer.swa_start), or "auto" (the tail average where the checkpoint holds
    one, else the moving average where it holds one, else the live weights; for which="best", the weights
    the choice was validated with).
    """
    if weights not in WEIGHTS:
        raise ValueError(f"weights={weights!r}: use one of {list(WEIGHTS)}")
    if which == "best" and weights == "auto":  # the weights the choice was validated with
        weights = best_choice(Path(run_dir))["weights"]
    state, path = load_checkpoint(Path(run_dir), which)
    if weights == "ema" and "model_ema" not in state:
        raise CheckpointError(f"{path} holds no weight average (model_ema): the run had trainer.ema_decay=0; use weights='live'")
    if weights == "swa" and "model_swa" not in state:
        raise CheckpointError(f"{path} holds no tail average (model_swa): the run had trainer.swa_start=null, or this "
                              "checkpoint comes before it; use weights='ema' or 'live'")
    if weights == "auto":
        weights = next(w for w in ("swa", "ema", "live") if _WEIGHT_KEYS[w] in state)
    cfg = OmegaConf.create(state["cfg"])
    ac = build_actor_critic(typed_group(cfg, "model"), **state["dims"])
    ac.modules().load_state_dict(state[_WEIGHT_KEYS[weights]])
    ac.modules().eval()
    return LoadedRun(cfg=cfg, actor=ac.actor, ac=ac, frames=int(state["frames"]), iteration=int(state["iteration"]), path=path,
                     weights=weights)


def average_checkpoints(run_dir: Path, first: int, out_dir: Path, last: int | None = None,
                        weights: str = "auto") -> Path:
    """A run folder at ``out_dir`` whose one checkpoint holds, as ``model_swa``, the uniform average of the stored
    checkpoints of ``run_dir`` from iteration ``first`` to ``last`` (default: the newest), each taken as its
    ``model_ema`` (weights="auto": where it holds one, else its live weights; or "ema" / "live"): the tail
    average of ``trainer.swa_start`` built after the fact from a run that kept its checkpoints
    (``trainer.keep_checkpoints``). Buffers (normalizer, std ceiling), config and counters are those of the last
    checkpoint averaged, so ``load_run(out_dir)`` and every bench command load the average as that checkpoint's
    policy. run_dir/config.yaml and metrics.jsonl are copied; nothing of run_dir is changed.
    """
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    if weights not in ("auto", "ema", "live"):
        raise ValueError(f"weights={weights!r}: average 'auto', 'ema' or 'live' weights")
    if out_dir.resolve() == run_dir.resolve() or list_checkpoints(out_dir):
        raise CheckpointError(f"--out {out_dir} holds checkpoints (or is the run itself): give a new folder")
    stored = {int(CKPT_RE.search(p.name).group(1)): p for p in list_checkpoints(run_dir)}
    iterations = [i for i in stored if i >= first and (last is None or i <= last)]
    paths = [stored[i] for i in iterations]
    if not paths:
        its = list(stored)
        raise CheckpointError(f"no checkpoint of {run_dir} between iterations {first} and {last or 'the newest'}; "
                              f"stored: {its[:3]} .. {its[-3:]}")
    total: dict[str, torch.Tensor] = {}
    names: list[str] = []
    for path in paths:
        state = _read(path)
        kind = "ema" if weights == "ema" or (weights == "auto" and "model_ema" in state) else "live"
        key = _WEIGHT_KEYS[kind]
        if key not in state:
            raise CheckpointError(f"{path} holds no weight average (model_ema); use weights='live'")
        if not names:
            cfg = OmegaConf.create(state["cfg"])
            names = [n for n, _ in build_actor_critic(typed_group(cfg, "model"), **state["dims"]).modules().named_parameters()]
        for name in names:
            value = state[key][name].double()
            total[name] = total[name] + value if name in total else value.clone()
    average = dict(state[key])  # the last checkpoint's buffers (normalizer, std ceiling)
    average.update({name: (total[name] / len(paths)).to(state[key][name].dtype) for name in names})
    state.update({"model_swa": average, "swa_updates": len(paths),
                  "swa_from": {"run": str(run_dir), "iterations": iterations,
                               "weights": kind}})
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in ("config.yaml", "metrics.jsonl"):
        if (run_dir / name).is_file():
            with written_whole(out_dir / name) as tmp:
                tmp.write_bytes((run_dir / name).read_bytes())
    return save_checkpoint(out_dir, state, int(state["iteration"]), keep=1)


def _with_overrides(cfg: DictConfig, init: str, randomization: str | DictConfig | None) -> DictConfig:
    cfg = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    if init not in ("start", "random"):
        raise ValueError(f"init={init!r}: use 'start' (frame 0 of each clip) or 'random' (reference state initialization)")
    if "task" in cfg and cfg.task is not None:
        cfg.task.init = init
        if cfg.task.get("termination") is not None and "max_base_drift" in cfg.task.termination:
            # a training signal, not an outcome: an evaluation lets a short landing land and measures it
            cfg.task.termination.max_base_drift = {}
    if isinstance(randomization, DictConfig):
        cfg.randomization = OmegaConf.create(OmegaConf.to_container(randomization))
    elif randomization is not None:
        cfg.randomization = randomization_preset(randomization)
    return cfg


def policy_transforms(env: TransformedEnv, ac: ActorCritic) -> TransformedEnv:
    """Adds what the policy reads and the env may lack: InitTracker (is_init) and the primer."""
    names = {type(t).__name__ for t in env.transform} if hasattr(env.transform, "__iter__") else {type(env.transform).__name__}
    if "InitTracker" not in names:
        env.append_transform(InitTracker(init_key="is_init"))
    primer = ac.primer()
    if primer is not None:
        env.append_transform(primer)
    return env


def make_policy_env(
    run: LoadedRun,
    clips: Sequence[Clip],
    *,
    num_envs: int,
    seed: int,
    init: str = "start",
    randomization: str | DictConfig | None = None,
    clip_weights: Sequence[float] | None = None,
) -> TransformedEnv:
    """The env the policy was trained in (config, InitTracker, recurrent-state primer).

    Observation normalization lives inside the actor (its RunningNorm), so it travels with it.
    init: "start" (frame 0 of each clip) or "random"; randomization: a preset name, a preset's config (randomization_preset) or None (the
    run's own); clip_weights: per-clip sampling weights (None: uniform).
    """
    cfg = _with_overrides(run.cfg, init, randomization)
    env = make_env(cfg, list(clips), clip_weights, num_envs=num_envs, seed=seed)
    return policy_transforms(env, run.ac)
