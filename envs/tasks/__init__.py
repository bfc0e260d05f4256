"""Task registry: tasks are entries (``@register("imitation")``); variants are constructor arguments.

``make_task(name, ...)`` builds a registered task; an unknown name is an error listing the
registered ones (dm_control's ``suite`` pattern).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from envs.config import ConfigError

TASKS: dict[str, Callable[..., Any]] = {}


def register(name: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: register a task constructor under ``name``."""

    def add(constructor: Callable[..., Any]) -> Callable[..., Any]:
        if name in TASKS:
            raise ValueError(f"task {name!r} is registered twice")
        TASKS[name] = constructor
        return constructor

    return add


def make_task(name: str, **arguments: Any) -> Any:  # noqa: ANN401 (each task states its own arguments)
    """Build the registered task ``name`` with its constructor's keyword arguments."""
    if name not in TASKS:
        raise ConfigError(f"task.name: unknown task {name!r}; registered tasks: {', '.join(sorted(TASKS))}")
    return TASKS[name](**arguments)


from envs.tasks import imitation as _imitation  # noqa: E402,F401  (registers "imitation")
