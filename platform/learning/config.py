"""Typed schemas of the learning config groups (model/, algo/, logger/, trainer/), and the checks of the whole config.

The schemas hold each key's type only: every default, and what each key means, is in the group's YAML under
``conf/`` (one copy). Each Hydra node is merged into its dataclass schema (a key the YAML leaves out is an error
naming it), so an unknown key or a value of the wrong
type is an error naming the key (with the allowed keys, or the type), and impossible values are checked
here with a message naming the key and what is allowed. :func:`check_whole_config` checks what no one
group's schema sees: every number of the config is finite, every mandatory value is given, and the
files and folders the config names exist.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, OmegaConfBaseException

from platform.cli import ConfigError
from platform.paths import REPO


@dataclass
class ModelConfig:
    """conf/model/*.yaml: the policy and value network."""

    name: str
    hidden_size: int
    num_layers: int
    critic: str
    privileged_critic: bool
    std_init: float
    std_final: float
    std_schedule: str
    normalize_observations: bool
    recurrent_backend: str
    precision: str
    encoder: int


@dataclass
class AlgoConfig:
    """conf/algo/ppo.yaml: PPO with TorchRL's ClipPPOLoss and GAE."""

    name: str
    gamma: float
    lmbda: float
    clip_epsilon: float
    entropy_coeff: float
    critic_coeff: float
    loss_critic_type: str
    normalize_advantage: bool
    epochs: int
    minibatches: int
    lr: float
    lr_schedule: str
    desired_kl: float
    lr_min: float
    lr_max: float
    max_grad_norm: float
    parallel_critic: bool


@dataclass
class LoggerConfig:
    """conf/logger/*.yaml: where metrics go besides <run_dir>/metrics.jsonl."""

    backend: str
    project: str
    entity: str | None
    mode: str | None
    group: str | None
    video_every: int
    video_steps: int
    video_width: int
    video_height: int
    skill_videos: bool


@dataclass
class TrainerConfig:
    """conf/trainer/default.yaml: the loop's budget and bookkeeping."""

    total_frames: int
    max_minutes: float | None
    rollout_steps: int
    checkpoint_every: int
    keep_checkpoints: int
    eval_every: int
    eval_envs: int
    eval_steps: int
    torch_threads: int
    update_threads: int
    progress_bar: bool
    auto_resume: bool
    skill_weights: dict[str, float]
    ema_decay: float
    overlap: bool
    update_nice: int
    failure_sampling: float
    failure_sampling_decay: float
    skill_lead_in_s: float
    base_drift_from: float
    swa_start: float | None
    skills_every: int
    skills_trials: int
    learning_curve: bool
    eval_weights: str
    max_skipped_iterations: int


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
        merged = OmegaConf.merge(schema, node if node is not None else {})
    except ConfigKeyError as err:
        allowed = ", ".join(f.name for f in fields(SCHEMAS[group]))
        raise ConfigError(f"{group}.{err.full_key or err.key}: unknown key; allowed keys: {allowed}") from None
    except OmegaConfBaseException as err:
        key, first = getattr(err, "full_key", None) or "?", str(err).splitlines()[0]
        raise ConfigError(f"{group}.{key}: {first}") from None
    missing = sorted(OmegaConf.missing_keys(merged))
    if missing:
        raise ConfigError(f"{group}.{missing[0]} has no value: the {group} config (conf/{group}/*.yaml, or a run's stored "
                          f"config) must give every key of {SCHEMAS[group].__name__}")
    return merged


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


#: keys a run's stored config may lack (the run came before the key did), with the value that reproduces that run
#: where the YAML's default would build another network or another training; any other key a stored config lacks
#: takes the YAML's default (:func:`complete_stored_config`)
ADDED_KEYS: dict[str, Any] = {
    "model.encoder": 0,  # before the input projection: the LSTM read the observation
    "model.precision": "fp32",  # before the bf16 update
    "trainer.overlap": False,  # before the overlapped update
}
#: the reward's keys before each term held its own weight and parameters (task.reward.<term>.<key>): old key ->
#: (term, key); task.reward.weights.<term> -> (term, weight)
OLD_REWARD_KEYS: dict[str, tuple[str, str]] = {
    "velocity_scale": ("r_v", "scale"), "height_scale": ("r_h", "scale"), "posture_scale": ("r_b", "scale"),
    "torque_coef": ("r_tau", "torque_coef"), "torque_rate_coef": ("r_tau", "rate_coef"), "torque_mix": ("r_tau", "mix"),
    "joint_pos_scale": ("r_j", "pos_scale"), "joint_vel_scale": ("r_j", "vel_scale"),
    "joint_pos_weight": ("r_j", "pos_weight"), "joint_vel_weight": ("r_j", "vel_weight"),
}  # fmt: skip
#: the groups with a schema: the ones a stored config is completed in
TYPED_GROUPS = ("model", "algo", "logger", "trainer", "task", "reference", "randomization", "env", "robot")


@functools.lru_cache(maxsize=1)
def _yaml_defaults() -> dict[str, Any]:
    from envs.config import compose_config  # noqa: PLC0415 (Hydra's compose: only when a stored config is read)

    return OmegaConf.to_container(compose_config(), resolve=True)


def complete_stored_config(stored: dict[str, Any]) -> dict[str, Any]:
    """A run's stored config (a plain dict) with the keys of the typed groups it lacks filled in: ADDED_KEYS' value
    where it has one, else the YAML's default; a key it holds is never changed. An earlier run so stays loadable
    and resumable after a key is added to the config. The reward's earlier shape (``task.reward.weights`` and flat
    constants: OLD_REWARD_KEYS) is carried over to ``task.reward.<term>.<key>``."""
    def fill(node: dict[str, Any], default: dict[str, Any], path: str) -> None:
        for key, value in default.items():
            dotted = f"{path}.{key}" if path else key
            if key not in node:
                node[key] = copy.deepcopy(ADDED_KEYS.get(dotted, value))
            elif isinstance(node[key], dict) and isinstance(value, dict):
                fill(node[key], value, dotted)

    out = copy.deepcopy(stored)
    reward = out.get("task", {}).get("reward")
    if isinstance(reward, dict) and isinstance(reward.get("weights"), dict):  # the reward's earlier shape
        new: dict[str, dict[str, Any]] = {term: {"weight": w} for term, w in reward["weights"].items()}
        for key, (term, param) in OLD_REWARD_KEYS.items():
            if key in reward:
                new.setdefault(term, {})[param] = reward[key]
        out["task"]["reward"] = new
    defaults = _yaml_defaults()
    fill(out, {group: defaults[group] for group in TYPED_GROUPS}, "")
    return out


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
    """Every number of the config is finite: a NaN or an infinity (``task.reward.r_v.weight=nan``) is an error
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
