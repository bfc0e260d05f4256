"""Task registry: tasks are entries (``@register("imitation")``); variants are constructor arguments.

``make_task(name, ...)`` builds a registered task; an unknown name is an error listing the
registered ones (dm_control's ``suite`` pattern).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from envs.config import ConfigError, EnvSettings
from envs.reference import build_clip_bank
from platform.motion.clip import Clip

TASKS: dict[str, Callable[..., Any]] = {}


def register(name: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: register a task constructor under ``name``."""

    def add(constructor: Callable[..., Any]) -> Callable[..., Any]:
        if name in TASKS:
            raise ValueError(f"task {name!r} is registered twice")
        TASKS[name] = constructor
        return constructor

    return add


def build_task(settings: EnvSettings, clips: Sequence[Clip], clip_weights: Sequence[float] | None, *,
               task_class: Callable[..., Any] | None = None) -> Any:  # noqa: ANN401
    """The registered task of ``settings.task.name`` over a clip bank of ``clips``; ``task_class``: this constructor
    instead, with the same arguments (the tests' numpy oracle, tests/oracle/imitation.py)."""
    weights = None if clip_weights is None else np.asarray(clip_weights, dtype=np.float64)
    arguments = {"task": settings.task, "reference": settings.reference, "randomization": settings.randomization,
                 "bank": build_clip_bank(clips), "clip_weights": weights}
    if task_class is not None:
        return task_class(**arguments)
    return make_task(settings.task.name, **arguments)


def make_task(name: str, **arguments: Any) -> Any:  # noqa: ANN401 (each task states its own arguments)
    """Build the registered task ``name`` with its constructor's keyword arguments."""
    if name not in TASKS:
        raise ConfigError(f"task.name: unknown task {name!r}; registered tasks: {', '.join(sorted(TASKS))}")
    return TASKS[name](**arguments)


from envs.tasks import imitation as _imitation  # noqa: E402,F401  (registers "imitation")
