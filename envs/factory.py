"""Build the environment from the Hydra config: ``make_env`` (TorchRL) and ``make_dm_control_env``.

``make_env`` reads cfg.env (num_envs, threads, device), cfg.task, cfg.robot, cfg.reference and
cfg.randomization, checks them (envs/config.py: an unknown key or a bad value names the key),
and returns ``ImitationTransformedEnv(ImitationEnv, Compose([ObservationNoise]))``
(a TorchRL ``TransformedEnv`` whose step and reset run on ``env.torch_threads`` torch threads).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from omegaconf import DictConfig
from torchrl.envs import Compose

from envs.batched_env import ImitationEnv, ImitationTransformedEnv
from envs.config import ConfigError, has_noise, parse_env_settings
from envs.dm_control_env import make_dm_control_env
from envs.physics import BatchedPhysics
from envs.tasks import build_task
from envs.transforms import ObservationNoise
from platform.motion.clip import Clip

__all__ = ["make_env", "make_dm_control_env", "build_task"]


def make_env(
    cfg: DictConfig,
    clips: Sequence[Clip],
    clip_weights: Sequence[float] | None = None,
    *,
    num_envs: int | None = None,
    seed: int | None = None,
    task_class: Callable[..., Any] | None = None,
) -> ImitationTransformedEnv:
    """The batched imitation env (TorchRL, batch_size [B]) with its transforms.

    Args:
        cfg: the composed root config (conf/config.yaml); groups env, task, robot, reference, randomization.
        clips: reference clips (platform.motion.clip.Clip), any fps (resampled to 100 Hz).
        clip_weights: per-clip sampling weights (C,) for the reset distribution; None: uniform.
        num_envs: B, overriding cfg.env.num_envs.
        seed: seed of the env's generators, overriding cfg.seed.
        task_class: the task's constructor instead of the registered task of ``task.name`` (the tests pass their
            numpy oracle, tests/oracle/imitation.py).
    """
    settings = parse_env_settings(cfg)
    b = settings.env.num_envs if num_envs is None else num_envs
    if b < 1:
        raise ConfigError(f"num_envs must be >= 1, got {b}")
    seed = cfg.get("seed") if seed is None else seed
    task = build_task(settings, clips, clip_weights, task_class=task_class)
    physics = BatchedPhysics(cfg.get("robot"), b, settings.env.threads)
    base = ImitationEnv(physics, task, seed=seed, keep_window=settings.reference.keep_window)
    transforms = []
    if has_noise(settings.randomization.noise):
        transforms.append(ObservationNoise(settings.randomization.noise, base.torch_generator, in_place=True))
    return ImitationTransformedEnv(base, Compose(*transforms), step_threads=settings.env.torch_threads)
