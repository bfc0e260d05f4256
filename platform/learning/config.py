"""Typed schemas of the learning config groups (model/, algo/, logger/, trainer/), and the checks of the whole config.

Each Hydra node is merged into its dataclass schema, so an unknown key or a value of the wrong
type is an error naming the key (with the allowed keys, or the type), and impossible values are checked
here with a message naming the key and what is allowed. :func:`check_whole_config` checks what no one
group's schema sees: every number of the config is finite, every mandatory value is given, and the
files and folders the config names exist.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, OmegaConfBaseException

from platform.cli import ConfigError
from platform.paths import REPO


@dataclass
class ModelConfig:
    """conf/model/*.yaml: policy and value network."""

    name: str = "lstm"  # lstm | mlp
    hidden_size: int = 64  # paper 5.1: two layers of 64 units
    num_layers: int = 2
    critic: str = "lstm"  # lstm | mlp: value network architecture
    privileged_critic: bool = False  # the critic also reads keys.PRIVILEGED
    std_init: float = 1.0  # paper 5.1: action std starts at 1.0 ...
    std_final: float = 0.1  # ... and ends at 0.1
    std_schedule: str = "exponential"  # exponential | linear: ceiling on the std over training progress
    normalize_observations: bool = True  # running mean/var normalizer, saved with the policy
    recurrent_backend: str = "segments"  # recurrent (training) mode: segments (ours) | pad | scan (TorchRL's)
    precision: str = "bf16"  # bf16 | fp32: the training-mode LSTM under CPU bf16 autocast (segments only)
    encoder: int = 0  # > 0: a linear input projection to this width before each LSTM (a rank-limited input matrix); 0: none


@dataclass
class AlgoConfig:
    """conf/algo/ppo.yaml: PPO with TorchRL's ClipPPOLoss and GAE."""

    name: str = "ppo"
    gamma: float = 0.99
    lmbda: float = 0.95
    clip_epsilon: float = 0.2
    entropy_coeff: float = 0.0
    critic_coeff: float = 1.0
    loss_critic_type: str = "l2"
    normalize_advantage: bool = True
    epochs: int = 3
    minibatches: int = 4  # minibatches over environments (whole env trajectories)
    lr: float = 1.0e-3
    lr_schedule: str = "adaptive"  # adaptive (on KL, as rsl_rl) | linear | constant
    desired_kl: float = 0.01
    lr_min: float = 1.0e-5
    lr_max: float = 1.0e-2
    max_grad_norm: float = 1.0
    parallel_critic: bool = True  # the critic's loss and backward on a second thread beside the actor's (the same numbers)


@dataclass
class LoggerConfig:
    """conf/logger/*.yaml: where metrics go besides <run_dir>/metrics.jsonl."""

    backend: str = "wandb"  # wandb | csv | none
    project: str = "go1-motor-skills"
    entity: str | None = None
    mode: str | None = None  # wandb mode; null: offline unless the user is logged in
    group: str | None = None  # null: the sweep directory name inside a multirun, else none
    video_every: int = 0  # evaluation video every K iterations (0: never)
    video_steps: int = 300  # policy steps per video (100 Hz)
    video_width: int = 320
    video_height: int = 240
    skill_videos: bool = False  # with trainer.skills_every: at each round of trials, an MP4 per skill (videos/, W&B video/<skill>)


@dataclass
class TrainerConfig:
    """conf/trainer/default.yaml: the loop's budget and bookkeeping."""

    total_frames: int = 20_000_000  # stop after this many env frames ...
    max_minutes: float | None = None  # ... or after this much wall time, whichever comes first
    rollout_steps: int = 24  # policy steps per env per iteration (100 Hz)
    checkpoint_every: int = 20  # iterations between checkpoints (and one at the end)
    keep_checkpoints: int = 3
    eval_every: int = 0  # iterations between evaluation episodes (0: never)
    eval_envs: int = 16
    eval_steps: int = 500
    torch_threads: int = 1  # 0: same as env.threads
    update_threads: int = 1  # torch threads during the PPO update (the env is idle then); 0: env.threads
    progress_bar: bool = True
    auto_resume: bool = True  # a run dir that already holds checkpoints is resumed (SLURM requeue)
    skill_weights: dict[str, float] = field(default_factory=dict)  # per-skill clip weights; empty: equal
    ema_decay: float = 0.0  # > 0: also keep an exponential moving average of the weights (per iteration), saved as model_ema
    overlap: bool = False  # true: the PPO update of batch k runs on a second thread while batch k + 1 is collected (one update of policy lag)
    update_nice: int = 19  # with overlap: the update thread's nice value (0-19; higher yields the cores to MuJoCo's stepping threads)
    failure_sampling: float = 0.0  # > 0: each clip's sampling weight x (1 + this x its recent early-termination rate) (sampler.FailureWeights)
    failure_sampling_decay: float = 0.9  # the per-iteration moving average of each clip's termination rate: weight on the past
    skill_lead_in_s: float = 0.0  # > 0: the skill clips start after 0 .. this many seconds of stand, as evaluated (sampler.with_lead_in)
    base_drift_from: float = 0.0  # in [0, 1]: task.termination.max_base_drift applies from this training progress on (0: throughout)
    swa_start: float | None = None  # in [0, 1): from this training progress on, also keep the uniform average of the weights (of model_ema where kept), saved as model_swa; null: none
    skills_every: int = 0  # iterations between skill trials (bench skills' protocol: kick and jump from stand), logged as skills/...; 0: never
    skills_trials: int = 32  # trials per skill at each skills_every
    learning_curve: bool = True  # draw <run_dir>/learning_curve.png when the run ends (platform/learning/curves.py)
    eval_weights: str = "auto"  # the weights the periodic evaluation and videos run: auto (what load_run loads: swa, else ema, else live) | live | ema | swa
    max_skipped_iterations: int = 5  # iterations in a row whose every PPO gradient step is skipped (a non-finite loss or gradient) before training stops with TrainingDiverged


SCHEMAS: dict[str, type] = {
    "model": ModelConfig,
    "algo": AlgoConfig,
    "logger": LoggerConfig,
    "trainer": TrainerConfig,
}

_CHOICES: dict[tuple[str, str], tuple[str, ...]] = {
    ("model", "name"): ("lstm", "mlp"),
    ("model", "critic"): ("lstm", "mlp"),
    ("model", "std_schedule"): ("exponential", "linear"),
    ("model", "recurrent_backend"): ("segments", "pad", "scan"),
    ("model", "precision"): ("fp32", "bf16"),
    ("algo", "name"): ("ppo",),
    ("algo", "lr_schedule"): ("adaptive", "linear", "constant"),
    ("algo", "loss_critic_type"): ("l2", "l1", "smooth_l1"),
    ("logger", "backend"): ("wandb", "csv", "none"),
    ("trainer", "eval_weights"): ("auto", "live", "ema", "swa"),
}

_POSITIVE: dict[str, tuple[str, ...]] = {
    "model": ("hidden_size", "num_layers", "std_init", "std_final"),
    "algo": ("epochs", "minibatches", "lr", "desired_kl", "max_grad_norm", "clip_epsilon", "critic_coeff", "lr_min"),
    "logger": ("video_steps", "video_width", "video_height"),
    "trainer": ("total_frames", "rollout_steps", "checkpoint_every", "keep_checkpoints", "eval_envs", "eval_steps", "skills_trials",
                "max_skipped_iterations"),
}

_NOT_NEGATIVE: dict[str, tuple[str, ...]] = {  # 0 means off (a cadence), the machine's own setting (threads), or none
    "algo": ("entropy_coeff",),
    "logger": ("video_every",),
    "trainer": ("eval_every", "torch_threads", "update_threads"),
}

#: (group, option) -> the keys that option leaves mandatory, and what each holds
MANDATORY: dict[tuple[str, str], dict[str, str]] = {
    ("motion", "mocap"): {"mocap_dir": "a folder of *_joint_pos.txt dog captures"},
}


def _merge(group: str, node: Any) -> Any:
    schema = OmegaConf.structured(SCHEMAS[group])
    try:
        return OmegaConf.merge(schema, node if node is not None else {})
    except ConfigKeyError as err:
        allowed = ", ".join(f.name for f in fields(SCHEMAS[group]))
        raise ConfigError(f"{group}.{err.full_key or err.key}: unknown key; allowed keys: {allowed}") from None
    except OmegaConfBaseException as err:
        key, first = getattr(err, "full_key", None) or "?", str(err).splitlines()[0]
        raise ConfigError(f"{group}.{key}: {first}") from None


def _check_values(group: str, typed: Any) -> None:
    for (g, key), allowed in _CHOICES.items():
        if g == group and typed[key] not in allowed:
            raise ConfigError(f"{group}.{key}={typed[key]!r} is not allowed; choose one of {list(allowed)}")
    for key in _POSITIVE.get(group, ()):
        if not typed[key] > 0:
            raise ConfigError(f"{group}.{key}={typed[key]!r} must be > 0")
    for key in _NOT_NEGATIVE.get(group, ()):
        if not typed[key] >= 0:
            raise ConfigError(f"{group}.{key}={typed[key]!r} must be >= 0 (0: off)")
    if group == "algo":
        _check_algo(typed)
    if group == "model" and (not isinstance(typed.encoder, int) or typed.encoder < 0):
        raise ConfigError(f"model.encoder={typed.encoder!r} must be an integer >= 0 (0: the LSTM reads the observation)")
    if group == "model" and typed.std_final > typed.std_init:
        raise ConfigError(f"model.std_final={typed.std_final} must be <= model.std_init={typed.std_init}")
    if group == "trainer" and not 0.0 <= typed.ema_decay < 1.0:
        raise ConfigError(f"trainer.ema_decay={typed.ema_decay} must be in [0, 1) (0: no average)")
    if group == "trainer" and not typed.failure_sampling >= 0.0:
        raise ConfigError(f"trainer.failure_sampling={typed.failure_sampling} must be >= 0 (0: the fixed skill weights)")
    if group == "trainer" and not typed.skill_lead_in_s >= 0.0:
        raise ConfigError(f"trainer.skill_lead_in_s={typed.skill_lead_in_s} must be >= 0 (0: the skill clips as they are)")
    if group == "trainer" and typed.swa_start is not None and not 0.0 <= typed.swa_start < 1.0:
        raise ConfigError(f"trainer.swa_start={typed.swa_start} must be in [0, 1) (the training progress the tail average "
                          "starts at) or null (no tail average)")
    if group == "trainer" and not 0.0 <= typed.base_drift_from <= 1.0:
        raise ConfigError(f"trainer.base_drift_from={typed.base_drift_from} must be in [0, 1] (the training progress from "
                          "which task.termination.max_base_drift applies)")
    if group == "trainer" and not typed.skills_every >= 0:
        raise ConfigError(f"trainer.skills_every={typed.skills_every} must be >= 0 (0: no skill trials during training)")
    if group == "trainer" and typed.eval_weights == "ema" and typed.ema_decay == 0:
        raise ConfigError("trainer.eval_weights=ema needs trainer.ema_decay > 0 (no moving average is kept); use auto or live")
    if group == "trainer" and typed.eval_weights == "swa" and typed.swa_start is None:
        raise ConfigError("trainer.eval_weights=swa needs trainer.swa_start (no tail average is kept); use auto, live or ema")
    if group == "trainer" and not 0.0 <= typed.failure_sampling_decay < 1.0:
        raise ConfigError(f"trainer.failure_sampling_decay={typed.failure_sampling_decay} must be in [0, 1)")
    if group == "trainer" and not 0 <= typed.update_nice <= 19:
        raise ConfigError(f"trainer.update_nice={typed.update_nice} must be in [0, 19] (a thread may only lower its own priority)")
    if group == "trainer" and typed.max_minutes is not None and not typed.max_minutes > 0:
        raise ConfigError(f"trainer.max_minutes={typed.max_minutes} must be > 0 (or null)")


def _check_algo(typed: Any) -> None:
    """PPO's and GAE's ranges: a discount in (0, 1], GAE's lambda in [0, 1], the lr bounds ordered."""
    if not 0.0 < typed.gamma <= 1.0:
        raise ConfigError(f"algo.gamma={typed.gamma} must be in (0, 1] (the discount per policy step)")
    if not 0.0 <= typed.lmbda <= 1.0:
        raise ConfigError(f"algo.lmbda={typed.lmbda} must be in [0, 1] (GAE's lambda)")
    if not typed.lr_min <= typed.lr_max:
        raise ConfigError(f"algo.lr_min={typed.lr_min} must be <= algo.lr_max={typed.lr_max}")
    if typed.lr_schedule == "adaptive" and not typed.lr_min <= typed.lr <= typed.lr_max:
        raise ConfigError(f"algo.lr={typed.lr} must be in [algo.lr_min, algo.lr_max] = [{typed.lr_min}, {typed.lr_max}] "
                          "under algo.lr_schedule=adaptive")


def typed_group(cfg: DictConfig, group: str) -> Any:
    """cfg[group] merged into its schema and value-checked; raises ConfigError naming the key."""
    typed = _merge(group, cfg.get(group))
    _check_values(group, typed)
    return typed


def _numbers(node: Any, path: str = "") -> Iterator[tuple[str, float]]:
    """(dotted key, value) of every number in a config container, nested dicts and lists included."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in items:
        dotted = f"{path}.{key}" if path and isinstance(key, str) else f"{path}[{key}]" if path else str(key)
        if isinstance(value, (dict, list)):
            yield from _numbers(value, dotted)
        elif isinstance(value, float):
            yield dotted, value


def check_finite(cfg: DictConfig) -> None:
    """Every number of the config is finite: a NaN or an infinity (``task.reward.weights.r_v=nan``) is an error
    naming its key (a NaN passes every range check, and one reward weight of NaN makes every reward NaN)."""
    for key, value in _numbers(OmegaConf.to_container(cfg, resolve=True)):
        if not math.isfinite(value):
            raise ConfigError(f"{key}={value}: every numeric setting must be a finite number")


def check_mandatory(cfg: DictConfig) -> None:
    """Every mandatory value is given: the config's ``???`` and the keys a group option needs (MANDATORY:
    ``motion=mocap`` needs ``motion.mocap_dir``)."""
    missing = sorted(OmegaConf.missing_keys(cfg))
    if missing:
        raise ConfigError(f"{missing[0]} is mandatory and has no value (???): give it on the command line, {missing[0]}=...")
    for (group, option), needed in MANDATORY.items():
        node = cfg.get(group)
        if node is None or node.get("name") != option:
            continue
        for key, what in needed.items():
            if node.get(key) in (None, ""):
                raise ConfigError(f"{group}={option} needs {group}.{key} ({what}); give it, e.g. {group}.{key}=DIR")


def _exists(key: str, value: Any, kind: str, base: Path | None = None) -> None:
    """``value`` (a path; relative to ``base`` where given, else to the working folder) names an existing
    ``kind`` ("file" or "folder"), else a ConfigError naming ``key``."""
    if value in (None, ""):
        return
    path = Path(str(value))
    path = base / path if base is not None and not path.is_absolute() else path
    if not (path.is_file() if kind == "file" else path.is_dir()):
        raise ConfigError(f"{key}={value}: no such {kind} ({path})")


def check_paths(cfg: DictConfig) -> None:
    """The files and folders the config names exist: robot.mjcf, motion.mocap_dir (from the repository root, as
    the library reads it) and motion.library."""
    robot, motion = cfg.get("robot") or {}, cfg.get("motion") or {}
    _exists("robot.mjcf", robot.get("mjcf"), "file")
    _exists("motion.mocap_dir", motion.get("mocap_dir"), "folder", REPO)
    _exists("motion.library", motion.get("library"), "folder")


def check_whole_config(cfg: DictConfig) -> None:
    """What no group's schema sees: mandatory values, finite numbers, the paths named (ConfigError naming the key)."""
    check_mandatory(cfg)
    check_finite(cfg)
    check_paths(cfg)


def validate_learning_config(cfg: DictConfig) -> dict[str, Any]:
    """The whole config checked (:func:`check_whole_config`), then all learning groups typed and checked, plus
    the root keys the trainer reads."""
    check_whole_config(cfg)
    typed = {group: typed_group(cfg, group) for group in SCHEMAS}
    seed = cfg.get("seed", 0)
    if not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed={seed!r} must be an integer >= 0")
    return typed
