"""Typed structured configs of the environment (task, reference, randomization, env) and their checks.

The schemas hold each key's type only: every default, and what each key means, is in the group's YAML under
``conf/`` (one copy). A Hydra node is merged into its dataclass schema (:func:`parse`): an unknown key or one the
node leaves out is an error naming it (with the allowed keys), a wrong type names the key and the expected type, and
:meth:`check` methods reject impossible values with the allowed range. Configs are never
mutated: parsing builds new dataclass instances.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Sequence
from typing import Any, Optional, TypeVar

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, OmegaConfBaseException, ValidationError

from envs import rewards
from platform.actions import ACTION_MODES
from platform.cli import ConfigError
from platform.paths import CONFIG_DIR

T = TypeVar("T")


# --- task ------------------------------------------------------------------------------------
@dataclasses.dataclass
class TerminationConfig:
    """Early termination: falls and drift from the reference (thresholds; see envs/README.md)."""

    min_height: float  # m, trunk height below this is a fall
    max_tilt: float  # rad, angle between trunk z axis and world z
    trunk_contact: bool  # trunk touching the ground is a fall
    max_height_error: float  # m, |h - h_hat|
    max_posture_error: float  # ||r_g - rg_hat|| (0.8 = about 47 degrees)
    max_joint_error: float  # rad, RMS over the 12 joints of q_j - qj_hat
    #: per skill (m): the trunk's horizontal distance from where the reference has it, both measured from the
    #: episode's start (or its last divergence reset), beyond which the episode ends as drift; for non-looping
    #: clips only; null (the default) or {}: off. A short jump landing is not a fall; this makes it end the episode.
    max_base_drift: Optional[dict[str, float]]  # noqa: UP045 (OmegaConf reads Optional, not X | None)

    def check(self) -> None:
        if not self.min_height >= 0.0:
            raise ConfigError(f"task.termination.min_height must be >= 0 (m; 0: no height fall), got {self.min_height}")
        if not 0.0 < self.max_tilt <= math.pi:
            raise ConfigError(f"task.termination.max_tilt must be in (0, pi] (rad), got {self.max_tilt}")
        for key in ("max_height_error", "max_posture_error", "max_joint_error"):  # 0 or less: every step is drift
            _positive(f"task.termination.{key}", getattr(self, key))
        for skill, limit in (self.max_base_drift or {}).items():
            if not limit > 0:
                raise ConfigError(f"task.termination.max_base_drift.{skill} must be > 0 (m), got {limit}")


@dataclasses.dataclass
class TaskConfig:
    name: str
    init: str  # random: RSI at a random frame; start: frame 0 (evaluation)
    init_start_prob: float  # with init=random: this share of the episodes starts at frame 0 instead
    action_mode: str  # absolute | residual
    action_scale: float  # rad per unit action
    episode_seconds: float
    #: eq. (1): {term: {"weight": w, <the term's parameters>: value}} for every term of envs/rewards.py TERMS
    reward: dict[str, dict[str, Any]]  # numbers, checked (and ints made floats) by envs/rewards.py checked
    termination: TerminationConfig

    def check(self) -> None:
        _one_of("task.init", self.init, ("random", "start"))
        _one_of("task.action_mode", self.action_mode, ACTION_MODES)
        if not 0.0 <= self.init_start_prob <= 1.0:
            raise ConfigError(f"task.init_start_prob must be in [0, 1], got {self.init_start_prob}")
        _positive("task.action_scale", self.action_scale)
        _positive("task.episode_seconds", self.episode_seconds)
        self.termination.check()
        self.reward = rewards.checked(self.reward)  # parse's own new instance


# --- reference window --------------------------------------------------------------------------
@dataclasses.dataclass
class ReferenceConfig:
    horizon: int  # N: frames t+1 .. t+N in the observation
    pad_to: int  # frames after zero-padding (observation 30 + 19 * pad_to)
    keep_window: bool  # also emit keys.REFERENCE_WINDOW (B, pad_to, 19) beside the observation

    def check(self) -> None:
        if self.pad_to < 1:
            raise ConfigError(f"reference.pad_to must be >= 1, got {self.pad_to}")
        if not 1 <= self.horizon <= self.pad_to:
            raise ConfigError(
                f"reference.horizon must be in [1, reference.pad_to={self.pad_to}], got {self.horizon}"
            )


# --- randomization (paper Table 2 + pushes) ------------------------------------------------------
@dataclasses.dataclass
class NoiseConfig:
    """Observation noise standard deviations (zero-mean Gaussians)."""

    joint_pos: float  # rad
    joint_vel: float  # rad/s
    posture: float  # rad, rotation of r_g (see envs/README.md)
    angular_velocity: float  # rad/s


@dataclasses.dataclass
class PushConfig:
    """Random external wrenches on the trunk: each env waits U(interval) s, then is pushed for U(duration) s."""

    enabled: bool
    force_max: float  # N, horizontal force magnitude ~ U(0, force_max), random direction
    torque_max: float  # N m, torque magnitude ~ U(0, torque_max), random direction
    duration: tuple[float, float]  # s
    interval: tuple[float, float]  # s


@dataclasses.dataclass
class RandomizationConfig:
    name: str
    mass_std: float  # per-body mass (and inertia) x N(1, mass_std)
    size_std: float  # per-geom size x N(1, size_std)
    friction: tuple[float, float] | None  # floor sliding friction ~ U(low, high); None: the model's
    # each leg joint's viscous damping x U(low, high) of the model's (N m s/rad); None: the model's. The Go1's
    # published models disagree on it (this MJCF 1, Menagerie 1-2) and a policy trained on one value walks
    # slower and falls more on the other (platform/bench/sim2sim.py measures it)
    joint_damping: tuple[float, float] | None
    noise: NoiseConfig
    push: PushConfig

    def check(self) -> None:
        for key in ("mass_std", "size_std"):
            if not 0.0 <= getattr(self, key) < 0.5:
                raise ConfigError(f"randomization.{key} must be in [0, 0.5), got {getattr(self, key)}")
        if self.friction is not None:
            _range("randomization.friction", self.friction, low_bound=0.0)
        if self.joint_damping is not None:
            _range("randomization.joint_damping", self.joint_damping, low_bound=0.0)
        for f in dataclasses.fields(NoiseConfig):
            if getattr(self.noise, f.name) < 0:
                raise ConfigError(f"randomization.noise.{f.name} must be >= 0, got {getattr(self.noise, f.name)}")
        _range("randomization.push.duration", self.push.duration, low_bound=0.0)
        _range("randomization.push.interval", self.push.interval, low_bound=0.0)
        if self.push.force_max < 0 or self.push.torque_max < 0:
            raise ConfigError("randomization.push.force_max and torque_max must be >= 0")


# --- env ---------------------------------------------------------------------------------------
@dataclasses.dataclass
class EnvConfig:
    num_envs: int
    threads: int
    device: str
    torch_threads: int  # torch threads inside env step/reset (0: leave torch's setting); see envs/README.md

    def check(self) -> None:
        if self.num_envs < 1:
            raise ConfigError(f"env.num_envs must be >= 1, got {self.num_envs}")
        if self.threads < 1:
            raise ConfigError(f"env.threads must be >= 1, got {self.threads}")
        if self.torch_threads < 0:
            raise ConfigError(f"env.torch_threads must be >= 0 (0: torch's own setting), got {self.torch_threads}")
        if self.device != "cpu":
            raise ConfigError(f"env.device must be 'cpu' (MuJoCo runs on the CPU), got {self.device!r}")


@dataclasses.dataclass
class EnvSettings:
    """The four parsed groups ``make_env`` reads."""

    env: EnvConfig
    task: TaskConfig
    reference: ReferenceConfig
    randomization: RandomizationConfig


# --- helpers -----------------------------------------------------------------------------------
def _one_of(key: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f"{key} is {value!r}; allowed: {', '.join(allowed)}")


def _positive(key: str, value: float) -> None:
    if not value > 0:
        raise ConfigError(f"{key} must be > 0, got {value}")


def _range(key: str, value: tuple[float, float], low_bound: float) -> None:
    if len(value) != 2:
        raise ConfigError(f"{key} must be [low, high], got {list(value)}")
    low, high = value
    if low > high:
        raise ConfigError(f"{key}: low {low} > high {high}; need low <= high")
    if low < low_bound:
        raise ConfigError(f"{key}: low {low} must be >= {low_bound}")


def _nested(schema: type) -> dict[str, type]:
    """{field name: its dataclass type} for the fields of ``schema`` that are dataclasses themselves."""
    hints = typing.get_type_hints(schema)
    return {f.name: hints[f.name] for f in dataclasses.fields(schema) if dataclasses.is_dataclass(hints[f.name])}


def _allowed_keys(schema: type, path: str) -> str:
    node = schema
    for part in path.split(".")[:-1]:
        if part not in _nested(node):
            return ""
        node = _nested(node)[part]
    return ", ".join(f.name for f in dataclasses.fields(node))


def _failing_key(schema: type, node: DictConfig | dict | None) -> str:
    """The dotted key of ``node`` that does not merge into ``schema`` (a merge error that names none, e.g. a
    number where a group of keys belongs), found key by key; "?" where no single key fails."""
    for f in dataclasses.fields(schema):
        if node is None or f.name not in node:
            continue
        try:
            OmegaConf.merge(OmegaConf.structured(schema), {f.name: node[f.name]})
        except (ValidationError, OmegaConfBaseException):
            sub = node[f.name]
            if f.name in _nested(schema) and isinstance(sub, (dict, DictConfig)):
                inner = _failing_key(_nested(schema)[f.name], sub)
                return f.name if inner == "?" else f"{f.name}.{inner}"
            return f.name
    return "?"


def parse(node: DictConfig | dict | None, schema: type[T], group: str) -> T:
    """Merge a Hydra node into ``schema`` (a dataclass) and return a checked instance.

    Raises ConfigError naming ``group.key`` for an unknown key, a wrong type or a bad value.
    """
    if node is None:
        raise ConfigError(f"{group}: the config holds no {group} group (compose the config from conf/, e.g. "
                          "envs.config.compose_config())")
    base = OmegaConf.structured(schema)
    try:
        merged = OmegaConf.merge(base, node)
        missing = sorted(OmegaConf.missing_keys(merged))
        if missing:
            raise ConfigError(f"{group}.{missing[0]} has no value: the {group} config (conf/{group}/*.yaml, or a run's "
                              f"stored config) must give every key of {schema.__name__}")
        value = OmegaConf.to_object(merged)
    except ConfigKeyError as exc:
        key = exc.full_key or exc.key
        allowed = _allowed_keys(schema, str(key))
        raise ConfigError(f"{group}.{key}: unknown key; allowed keys: {allowed}") from None
    except (ValidationError, OmegaConfBaseException) as exc:
        key = getattr(exc, "full_key", None) or _failing_key(schema, node)
        raise ConfigError(f"{group}.{key}: {str(exc).splitlines()[0]}") from None
    value = _freeze_lists(value)
    if hasattr(value, "check"):
        value.check()
    return value


def _freeze_lists(value: Any) -> Any:
    """OmegaConf turns tuple fields into lists; give the dataclasses their tuples back."""
    if not dataclasses.is_dataclass(value):
        return value
    changes = {}
    for f in dataclasses.fields(value):
        item = getattr(value, f.name)
        if isinstance(item, list):
            changes[f.name] = tuple(item)
        elif dataclasses.is_dataclass(item):
            changes[f.name] = _freeze_lists(item)
    return dataclasses.replace(value, **changes)


def parse_env_settings(cfg: DictConfig) -> EnvSettings:
    """Parse and check cfg.env, cfg.task, cfg.reference and cfg.randomization (each a ConfigError where missing)."""
    get = cfg.get
    return EnvSettings(
        env=parse(get("env"), EnvConfig, "env"),
        task=parse(get("task"), TaskConfig, "task"),
        reference=parse(get("reference"), ReferenceConfig, "reference"),
        randomization=parse(get("randomization"), RandomizationConfig, "randomization"),
    )


def has_noise(noise: NoiseConfig) -> bool:
    """Whether any observation noise is switched on."""
    return any(v > 0 for v in (noise.joint_pos, noise.joint_vel, noise.posture, noise.angular_velocity))


def compose_config(overrides: Sequence[str] = ()) -> DictConfig:
    """The root config conf/config.yaml composed with Hydra's compose API (outside ``@hydra.main``).

    For tests, benchmarks and notebooks: ``compose_config(["randomization=none", "reference.horizon=8"])``.
    """
    from hydra import compose, initialize_config_dir  # noqa: PLC0415 (hydra is heavy; only here)
    from hydra.core.global_hydra import GlobalHydra  # noqa: PLC0415

    if GlobalHydra.instance().is_initialized():  # inside a Hydra app (platform.train's @hydra.main): its config
        return compose("config", overrides=list(overrides))  # search path is conf/, and Hydra nests no second one
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def randomization_preset(name: str, changes: Sequence[str] = ()) -> DictConfig:
    """conf/randomization/<name>.yaml as Hydra composes it (its defaults list resolved), with dotlist ``changes``
    (e.g. ``friction=[0.4,0.5]``, ``push.enabled=false``) applied; an unknown preset or key is a ConfigError
    naming it and what is allowed."""
    folder = CONFIG_DIR / "randomization"
    if not (folder / f"{name}.yaml").is_file():
        raise ConfigError(f"randomization={name!r} is no preset; allowed: {sorted(p.stem for p in folder.glob('*.yaml'))}")
    node = compose_config([f"randomization={name}"]).randomization
    cfg = OmegaConf.create(OmegaConf.to_container(node, resolve=True))
    OmegaConf.set_struct(cfg, True)
    for change in changes:
        key = change.split("=", 1)[0]
        if "=" not in change:
            raise ConfigError(f"randomization change {change!r}: write KEY=VALUE, e.g. friction=[0.4,0.5]")
        try:
            cfg.merge_with_dotlist([change])
        except Exception as err:  # omegaconf's ConfigKeyError / ValidationError
            raise ConfigError(f"randomization change {change!r}: no key {key!r} in preset {name!r} "
                              f"(keys: {sorted(OmegaConf.to_container(cfg))})") from err
    return cfg
